"""Tier II as a stacked population: K grid settings trained at once, one manager each.

The members of a bundle share the world and the frozen workers, and differ only in their
weight ratio w, their costs (c_v, c_c) and their seed. Their K x E worlds step together in one
``ManagerWorlds`` (each world booked at its member's own w and costs, one worker forward for
all), their K Q-networks act and learn as one ``StackedQ`` (``StackedDQNStep``: one batched
update of every member, each on its own replay), and each member is saved as the one-setting
trial saves its manager: an RLlib DQN module under ``<out_k>/manager`` and ``<out_k>/tier2.json``.

Per member, the schedule is a one-setting trial's (``tier2.train``): rounds of one game in each of
its E worlds, grouped as RLlib groups them into iterations of at least 200 games, iterations until
``tier2.games`` games are played (so a member plays exactly the games a trial plays), each round's
transitions into the member's own replay, ``dqn.training_intensity`` transitions
replayed per transition sampled once ``dqn.learning_starts`` env steps are sampled, each update
stamped with its env step for the target copies, epsilon-greedy on RLlib's piecewise-linear
schedule, world seeds from the member's ``tier2.seed`` streams (``SeedSequence(seed).spawn(E)``).
The loop itself is rayso's, not RLlib's Algorithm: RLlib has no trial of several configs.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModule
from ray.rllib.utils.schedules.piecewise_schedule import PiecewiseSchedule

from rayso.algorithms.dqn.dqn import update_stamp
from rayso.algorithms.dqn.replay import TransitionReplay
from rayso.algorithms.dqn.torch.stacked_dqn import StackedDQNStep, StackedQ
from rayso.common.io import write_json
from rayso.common.seeding import TRAIN_SEED_LIMIT, spawn_generators
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import ManagerWorlds, resolve_workers, single_thread_torch
from rayso.tier2.team_env import module_ids
from rayso.tier2.teams import Team
from rayso.tier2.train import RUN_INFO, _save_module, epsilon_schedule, manager_module_spec, run_info, workers_spec

FAILED_FILE = "failed.json"  # in a stopped member's folder, instead of its manager
GAMES_PER_ITERATION = 200  # RLlib's iteration of a one-setting trial (build_dqn_config's reporting)
# What members may differ in: their setting and their seed. Anything else is one bundle's.
MEMBER_KEYS = {("env", "weight"), ("env", "vision_cost"), ("env", "comm_cost"), ("tier2", "seed")}


@dataclasses.dataclass(frozen=True)
class BundleOutcome:
    """The members' folders: ``trained`` (member -> folder with its manager) and ``failed``
    (member -> why it was stopped: a loss or weights that went non-finite)."""

    trained: dict[int, Path]
    failed: dict[int, str]


def check_members(cfgs: Sequence[Tier2Config]) -> None:
    """ValueError naming the first key (``section.key``) in which a member differs from the first
    other than its setting and seed."""
    if not cfgs:
        raise ValueError("a bundle needs at least one member")
    first = dataclasses.asdict(cfgs[0])
    for k, cfg in enumerate(cfgs[1:], start=1):
        for section, values in dataclasses.asdict(cfg).items():
            for key, value in values.items():
                if (section, key) not in MEMBER_KEYS and value != first[section][key]:
                    raise ValueError(
                        f"bundle member {k} differs from member 0 in `{section}.{key}` ({value!r} vs "
                        f"{first[section][key]!r}): only w, costs and seed may differ"
                    )


def epsilon_at(cfg: Tier2Config, env_steps: int) -> float:
    """Epsilon after ``env_steps`` sampled env steps: RLlib's piecewise schedule of a trial."""
    return float(PiecewiseSchedule(epsilon_schedule(cfg), outside_value=cfg.dqn.epsilon_floor).value(env_steps))


def unit_seed(seed: int, m: int) -> int:
    """The seed of unit m of a member seeded ``seed``: the member's own for unit 0 (so a single
    manager draws what it always drew), a disjoint stream's for the others."""
    return int(seed) if m == 0 else int(np.random.SeedSequence([int(seed), m]).generate_state(1)[0])


def train_bundle(
    cfgs: Sequence[Tier2Config],
    workers_path: str,
    out_dirs: Sequence[str | Path],
    progress: Callable[[dict], None] | None = None,
    team_path: bool = False,
) -> BundleOutcome:
    """Train one manager per member of ``cfgs`` (same world, workers and DQN settings; own w,
    costs and seed); write each to its ``out_dirs[k]`` as ``tier2.train`` does. A member whose loss
    or weights go non-finite is stopped and named (``failed.json`` in its folder) while the others
    finish. ``progress`` gets one dict per iteration (200 games or more): games and each member's
    mean return.

    With several managers (``tier2.groups``, ``rayso.tier2.teams``) a member is a team of M units,
    each exploring and replaying on its own: independent units are M more networks of the stack,
    a shared one is the member's single network fed every unit's view with its one-hot index, on
    batches drawn evenly from the units' replays. A team's manager is saved as an RLlib
    ``MultiRLModule`` (``manager_<m>`` or ``shared``). ``team_path`` runs a single manager
    through the team code (tests hold the two to bit-identity)."""
    check_members(cfgs)
    if len(out_dirs) != len(cfgs):
        raise ValueError(f"`out_dirs` holds {len(out_dirs)} folders for {len(cfgs)} members")
    single_thread_torch()
    cfg, K = cfgs[0], len(cfgs)
    env, d, E, T = cfg.env, cfg.dqn, cfg.tier2.num_envs, cfg.env.max_steps
    team = cfg.team
    teamed = team_path or not team.single
    M = team.units
    shared_net = teamed and team.sharing == "shared"
    nets = 1 if shared_net else M  # networks per member
    workers = resolve_workers(workers_spec(workers_path), env, cfg.tier2.workers_seed)
    settings = np.repeat([[c.env.weight, c.env.vision_cost, c.env.comm_cost] for c in cfgs], E, axis=0)
    worlds = ManagerWorlds(env, workers, K * E, settings=settings, team=team if teamed else None)  # member-major
    streams = [g for c in cfgs for g in spawn_generators(c.tier2.seed, E)]  # (K*E,) world-seed streams
    width = team.obs_dim if teamed else env.manager_obs_dim

    specs, modules = [], []  # (K * nets,) member-major; each member's initial weights from its own seed
    for c in cfgs:
        torch.manual_seed(c.tier2.seed)
        for m in range(nets):
            dim = None if not teamed else (team.obs_dim if shared_net else team.view_dims[m])
            specs.append(manager_module_spec(c, inference_only=False, obs_dim=dim))
            modules.append(specs[-1].build())
    q = StackedQ.from_modules(modules)
    target = StackedQ.from_modules(modules)
    step = StackedDQNStep(q, target, lr=d.lr, gamma=d.gamma, double_q=d.double_q, grad_clip=d.grad_clip,
                          target_update_steps=d.target_update_steps, tau=d.tau)  # fmt: skip
    # One replay and one exploration stream per unit: what a unit does never depends on the others.
    seeds = [unit_seed(c.tier2.seed, m) for c in cfgs for m in range(M)]  # (K * M,)
    replays = [TransitionReplay(d.buffer_size, width, d.n_step, d.gamma, s) for s in seeds]
    explore = [torch.Generator().manual_seed(s) for s in seeds]
    # A shared network's batch: batch_size transitions drawn evenly from its M units' replays.
    shares = [d.batch_size // M + (m < d.batch_size % M) for m in range(M)] if shared_net else None

    def q_values(obs: np.ndarray) -> torch.Tensor:
        """(K*E, M, width) views -> (K, E, M, A) Q values of every unit."""
        x = torch.from_numpy(obs).view(K, E, M, width)
        if shared_net:
            return q(x.reshape(K, E * M, width)).view(K, E, M, -1)
        out = q(x.transpose(1, 2).reshape(K * M, E, width))  # (K*M, E, A)
        return out.view(K, M, E, -1).transpose(1, 2)

    def batch() -> dict[str, np.ndarray]:
        if shared_net:
            parts = [[replays[k * M + m].sample(shares[m]) for m in range(M)] for k in range(K)]
            batches = [{key: np.concatenate([p[key] for p in ps]) for key in ps[0]} for ps in parts]
        else:
            batches = [rp.sample(d.batch_size) for rp in replays]
        return {key: np.stack([b[key] for b in batches]) for key in batches[0]}

    per_iteration = -(-GAMES_PER_ITERATION // E)  # rounds of E games per RLlib iteration
    rounds = -(-cfg.tier2.games // (per_iteration * E)) * per_iteration  # whole iterations past the budget
    t0, steps, credit, curve, returns = time.time(), 0, 0.0, [], []
    timers = {"sample_s": 0.0, "update_s": 0.0, "updates": 0}
    for game in range(rounds):
        ts = time.perf_counter()
        o = worlds.reset(np.array([int(g.integers(0, TRAIN_SEED_LIMIT)) for g in streams]))
        obs = [o.reshape(K * E, M, width)]  # (K*E, M, width)
        actions, rewards = [], []
        for t in range(T):
            epsilon = epsilon_at(cfg, steps + t * E)  # the member's env steps before this step
            with torch.no_grad():
                qs = q_values(obs[-1])  # (K, E, M, A)
            greedy = qs.argmax(-1)  # (K, E, M)
            rand = torch.stack([torch.rand(E, generator=g) for g in explore]).view(K, M, E).transpose(1, 2) < epsilon
            uniform = torch.stack([torch.randint(0, qs.shape[-1], (E,), generator=g) for g in explore])
            a = torch.where(rand, uniform.view(K, M, E).transpose(1, 2), greedy).reshape(K * E, M).numpy()
            o, r, _, _, _ = worlds.step(a if teamed else a[:, 0])
            obs.append(o.reshape(K * E, M, width))
            actions.append(a)
            rewards.append(np.asarray(r).reshape(K * E, M))
        ob, ac, rw = np.stack(obs), np.stack(actions), np.stack(rewards)  # (T+1, K*E, M, ·), (T, K*E, M) x2
        for i in range(K * E):  # each world's game into its units' replays
            for m in range(M):
                replays[(i // E) * M + m].add_chunk(ob[:, i, m], ac[:, i, m], rw[:, i, m], terminated=False)
        team_return = rw[..., 0] if team.reward == "team" else rw.sum(axis=-1)  # (T, K*E)
        returns.append(team_return.sum(axis=0).reshape(K, E).mean(axis=1))  # (K,)
        sampled, steps = E * T, steps + E * T
        timers["sample_s"] += time.perf_counter() - ts
        if steps >= d.learning_starts:
            tu = time.perf_counter()
            credit += d.training_intensity * sampled / d.batch_size
            updates, credit = int(credit), credit % 1
            for k in range(updates):
                step.step(batch(), update_stamp(steps, sampled, k, updates))
            timers["update_s"] += time.perf_counter() - tu
            timers["updates"] += updates
        if (game + 1) % per_iteration == 0:
            row = {"games": (game + 1) * E, "env_steps": steps, "time_s": round(time.time() - t0, 2),
                   "episode_return_mean": [float(x) for x in np.mean(returns, axis=0)]}  # fmt: skip
            curve.append(row)
            returns = []
            if progress is not None:
                progress(row)

    step.check_weights()
    trained, failed = {}, {}
    for k, (c, out) in enumerate(zip(cfgs, out_dirs)):
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        stopped = [step.failed[j] for j in range(k * nets, (k + 1) * nets) if j in step.failed]
        if stopped:  # stopped: named, no manager saved, the other members unaffected
            failed[k] = stopped[0]
            record = {"member": k, "members": K, "w": c.env.weight, "vision_cost": c.env.vision_cost,
                      "comm_cost": c.env.comm_cost, "seed": c.tier2.seed, "reason": stopped[0]}  # fmt: skip
            write_json(out / FAILED_FILE, record)
            continue
        for j in range(k * nets, (k + 1) * nets):
            q.store_member(j, modules[j])
        member = modules[k * nets : (k + 1) * nets]
        saved = team_module(team, specs[k * nets : (k + 1) * nets], member) if teamed and not team_path else member[0]
        _save_module(saved, out)
        member_curve = [{**row, "episode_return_mean": row["episode_return_mean"][k]} for row in curve]
        shared = {key: round(v, 2) for key, v in timers.items()}  # the bundle's, shared by its members
        info = run_info(c, workers_path, rounds * E, time.time() - t0, shared, member_curve,
                        bundle={"members": K, "member": k})  # fmt: skip
        write_json(out / RUN_INFO, info)
        trained[k] = out
    return BundleOutcome(trained, failed)


def team_module(team: Team, specs, modules) -> MultiRLModule:
    """A team's trained networks as one RLlib ``MultiRLModule``, keyed as RLlib's multi-agent DQN
    keys them (``rayso.tier2.team_env``): ``manager_<m>`` per manager, or one ``shared``."""
    ids = list(dict.fromkeys(module_ids(team)))
    multi = MultiRLModule(rl_module_specs=dict(zip(ids, specs)))
    for i, module in zip(ids, modules):
        multi[i].set_state(module.get_state())
    return multi
