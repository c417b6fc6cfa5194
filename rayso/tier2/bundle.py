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
from ray.rllib.utils.schedules.piecewise_schedule import PiecewiseSchedule

from rayso.algorithms.dqn.dqn import update_stamp
from rayso.algorithms.dqn.replay import TransitionReplay
from rayso.algorithms.dqn.torch.stacked_dqn import StackedDQNStep, StackedQ
from rayso.common.io import write_json
from rayso.common.seeding import TRAIN_SEED_LIMIT, spawn_generators
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import ManagerWorlds, resolve_workers, single_thread_torch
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


def train_bundle(
    cfgs: Sequence[Tier2Config],
    workers_path: str,
    out_dirs: Sequence[str | Path],
    progress: Callable[[dict], None] | None = None,
) -> BundleOutcome:
    """Train one manager per member of ``cfgs`` (same world, workers and DQN settings; own w,
    costs and seed); write each to its ``out_dirs[k]`` as ``tier2.train`` does. A member whose loss
    or weights go non-finite is stopped and named (``failed.json`` in its folder) while the others
    finish. ``progress``
    gets one dict per iteration (200 games or more): games and each member's mean return."""
    check_members(cfgs)
    if len(out_dirs) != len(cfgs):
        raise ValueError(f"`out_dirs` holds {len(out_dirs)} folders for {len(cfgs)} members")
    single_thread_torch()
    cfg, K = cfgs[0], len(cfgs)
    env, d, E, T = cfg.env, cfg.dqn, cfg.tier2.num_envs, cfg.env.max_steps
    workers = resolve_workers(workers_spec(workers_path), env, cfg.tier2.workers_seed)
    settings = np.repeat([[c.env.weight, c.env.vision_cost, c.env.comm_cost] for c in cfgs], E, axis=0)
    worlds = ManagerWorlds(env, workers, K * E, settings=settings)  # member-major: worlds k*E .. k*E+E-1
    streams = [g for c in cfgs for g in spawn_generators(c.tier2.seed, E)]  # (K*E,) world-seed streams

    modules = []
    for c in cfgs:  # each member's initial weights from its own seed, as an RLlib module of its config
        torch.manual_seed(c.tier2.seed)
        modules.append(manager_module_spec(c, inference_only=False).build())
    q = StackedQ.from_modules(modules)
    target = StackedQ.from_modules(modules)
    step = StackedDQNStep(q, target, lr=d.lr, gamma=d.gamma, double_q=d.double_q, grad_clip=d.grad_clip,
                          target_update_steps=d.target_update_steps, tau=d.tau)  # fmt: skip
    replays = [TransitionReplay(d.buffer_size, env.manager_obs_dim, d.n_step, d.gamma, c.tier2.seed) for c in cfgs]
    # Each member explores from its own stream: what a member does never depends on the others.
    explore = [torch.Generator().manual_seed(c.tier2.seed) for c in cfgs]

    per_iteration = -(-GAMES_PER_ITERATION // E)  # rounds of E games per RLlib iteration
    rounds = -(-cfg.tier2.games // (per_iteration * E)) * per_iteration  # whole iterations past the budget
    t0, steps, credit, curve, returns = time.time(), 0, 0.0, [], []
    timers = {"sample_s": 0.0, "update_s": 0.0, "updates": 0}
    for game in range(rounds):
        ts = time.perf_counter()
        obs = [worlds.reset(np.array([int(g.integers(0, TRAIN_SEED_LIMIT)) for g in streams]))]  # (K*E, D)
        actions, rewards = [], []
        for t in range(T):
            epsilon = epsilon_at(cfg, steps + t * E)  # the member's env steps before this step
            with torch.no_grad():
                qs = q(torch.from_numpy(obs[-1]).view(K, E, -1))  # (K, E, A)
            greedy = qs.argmax(-1).reshape(-1)  # (K*E,)
            rand = torch.cat([torch.rand(E, generator=g) for g in explore]) < epsilon
            uniform = torch.cat([torch.randint(0, qs.shape[-1], (E,), generator=g) for g in explore])
            a = torch.where(rand, uniform, greedy).numpy()
            o, r, _, _, _ = worlds.step(a)
            obs.append(o)
            actions.append(a)
            rewards.append(r)
        ob, ac, rw = np.stack(obs), np.stack(actions), np.stack(rewards)  # (T+1, K*E, D), (T, K*E), (T, K*E)
        for i in range(K * E):  # each world's game into its member's replay
            replays[i // E].add_chunk(ob[:, i], ac[:, i], rw[:, i], terminated=False)
        returns.append(rw.sum(axis=0).reshape(K, E).mean(axis=1))  # (K,)
        sampled, steps = E * T, steps + E * T
        timers["sample_s"] += time.perf_counter() - ts
        if steps >= d.learning_starts:
            tu = time.perf_counter()
            credit += d.training_intensity * sampled / d.batch_size
            updates, credit = int(credit), credit % 1
            for k in range(updates):
                batches = [rp.sample(d.batch_size) for rp in replays]
                step.step({key: np.stack([b[key] for b in batches]) for key in batches[0]},
                          update_stamp(steps, sampled, k, updates))  # fmt: skip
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
    for k, (c, module, out) in enumerate(zip(cfgs, modules, out_dirs)):
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if k in step.failed:  # stopped: named, no manager saved, the other members unaffected
            failed[k] = step.failed[k]
            record = {"member": k, "members": K, "w": c.env.weight, "vision_cost": c.env.vision_cost,
                      "comm_cost": c.env.comm_cost, "seed": c.tier2.seed, "reason": step.failed[k]}  # fmt: skip
            write_json(out / FAILED_FILE, record)
            continue
        q.store_member(k, module)
        _save_module(module, out)
        member_curve = [{**row, "episode_return_mean": row["episode_return_mean"][k]} for row in curve]
        shared = {key: round(v, 2) for key, v in timers.items()}  # the bundle's, shared by its members
        info = run_info(c, workers_path, rounds * E, time.time() - t0, shared, member_curve,
                        bundle={"members": K, "member": k})  # fmt: skip
        write_json(out / RUN_INFO, info)
        trained[k] = out
    return BundleOutcome(trained, failed)
