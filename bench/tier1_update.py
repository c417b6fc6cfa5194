"""Tier I updates: today's RLlib path, the fast path and a pure-torch floor, in one run.

The maths of one update, everywhere: N = 3 independent DDPG modules (actor 256x128, critic
512x512x256, the paper's sizes), batch 256 per module, Adam (actor lr 1e-4, critic 1e-3), the
TD target through the target actor and critic, Polyak tau 0.01. Rows, at 1 and 2 torch threads:

  floor (separate)  pure torch: 3 nn.Modules, each its own forward/backward/Adam/Polyak
  floor (stacked)   pure torch: the 3 modules' layers as one baddbmm each, one Adam, one Polyak
  today             RLlib: MultiAgentEpisodeReplayBuffer + learner connectors + 3 module updates
                    (``ddpg.fast_path: false``)
  fast path         RLlib: flat transition replay + one stacked learner update
                    (``ddpg.fast_path: true``, the default)

Both RLlib rows run on a replay buffer filled to the paper run's size (``--fill``, 10^6 env
steps, from sampled games and copies of them: once full, eviction is what a long run pays).
The machine is shared, so its load drifts: the four rows take turns update by update and each
row's median is reported. Then, per RLlib row, one real ``algo.train()`` iteration at the
paper's ratio (4,000 env steps, 80 updates) times its own replay-sample and update calls in
place, with one floor update run beside each (same moment, same load); the bench checks

* its own per-update time agrees with the real iteration's within 20 %, each in units of the
  floor update measured beside it (raw times are printed too; the load drifts between them);
* RLlib's timers (``replay_buffer_sampling_timer``, ``learner_update_timer``; EMAs with
  coefficient 0.01 from the iteration's first call) agree within 20 % with the same EMA of the
  calls timed in place (RLlib's update timer also wraps the floor step run beside it).

Targets: fast path >= 80 % of the floor's updates/s, >= 2x today's, side by side.

    python bench/tier1_update.py [--fill 1000000] [--updates 20] [--threads 1 2]
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import os
import time
import uuid

import numpy as np
import torch
from torch import nn

N, OBS, ACT, BATCH = 3, 14, 2, 256
GAMMA, TAU, LR_ACTOR, LR_CRITIC = 0.95, 0.01, 1e-4, 1e-3


# -- the pure-torch floor ------------------------------------------------------------------------
def mlp(i: int, hiddens: list[int], o: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hiddens:
        layers += [nn.Linear(i, h), nn.ReLU()]
        i = h
    return nn.Sequential(*layers, nn.Linear(i, o))


class FloorModule:
    def __init__(self):
        self.pi, self.qf = mlp(OBS, [256, 128], ACT), mlp(OBS + ACT, [512, 512, 256], 1)
        self.tpi, self.tqf = copy.deepcopy(self.pi), copy.deepcopy(self.qf)
        self.opt_pi = torch.optim.Adam(self.pi.parameters(), lr=LR_ACTOR)
        self.opt_qf = torch.optim.Adam(self.qf.parameters(), lr=LR_CRITIC)

    def update(self, o, a, r, o2, d):
        with torch.no_grad():
            y = r + GAMMA * (1 - d) * self.tqf(torch.cat([o2, torch.tanh(self.tpi(o2))], -1)).squeeze(-1)
        critic = ((self.qf(torch.cat([o, a], -1)).squeeze(-1) - y) ** 2).mean()
        for p in self.qf.parameters():
            p.requires_grad_(False)
        actor = -self.qf(torch.cat([o, torch.tanh(self.pi(o))], -1)).mean()
        for p in self.qf.parameters():
            p.requires_grad_(True)
        self.opt_pi.zero_grad(set_to_none=True)
        self.opt_qf.zero_grad(set_to_none=True)
        (critic + actor).backward()
        self.opt_qf.step()
        self.opt_pi.step()
        with torch.no_grad():
            for main, target in ((self.pi, self.tpi), (self.qf, self.tqf)):
                t = list(target.parameters())
                torch._foreach_mul_(t, 1 - TAU)
                torch._foreach_add_(t, list(main.parameters()), alpha=TAU)


class FloorStacked:
    """The N modules' layers stacked: (N, out, in) weights, one baddbmm per layer."""

    def __init__(self):
        mods = [FloorModule() for _ in range(N)]

        def stack(nets, grad):
            out = []
            for lins in zip(*[[m for m in n if isinstance(m, nn.Linear)] for n in nets]):
                w = torch.stack([x.weight.detach() for x in lins]).requires_grad_(grad)
                b = torch.stack([x.bias.detach() for x in lins]).requires_grad_(grad)
                out.append((w, b))
            return out

        self.pi, self.qf = stack([m.pi for m in mods], True), stack([m.qf for m in mods], True)
        self.tpi, self.tqf = stack([m.tpi for m in mods], False), stack([m.tqf for m in mods], False)
        flat = lambda layers: [t for wb in layers for t in wb]  # noqa: E731
        self.params = {k: flat(getattr(self, k)) for k in ("pi", "qf", "tpi", "tqf")}
        self.opt_pi = torch.optim.Adam(self.params["pi"], lr=LR_ACTOR)
        self.opt_qf = torch.optim.Adam(self.params["qf"], lr=LR_CRITIC)

    @staticmethod
    def f(layers, x, frozen=False):
        for j, (w, b) in enumerate(layers):
            if frozen:
                w, b = w.detach(), b.detach()
            x = torch.baddbmm(b.unsqueeze(1), x, w.transpose(1, 2))
            if j < len(layers) - 1:
                x = torch.relu(x)
        return x

    def update(self, o, a, r, o2, d):
        f = self.f
        with torch.no_grad():
            y = r + GAMMA * (1 - d) * f(self.tqf, torch.cat([o2, torch.tanh(f(self.tpi, o2))], -1)).squeeze(-1)
        critic = ((f(self.qf, torch.cat([o, a], -1)).squeeze(-1) - y) ** 2).mean(1)
        actor = -f(self.qf, torch.cat([o, torch.tanh(f(self.pi, o))], -1), frozen=True).mean(1)
        self.opt_pi.zero_grad(set_to_none=True)
        self.opt_qf.zero_grad(set_to_none=True)
        (critic + actor).sum().backward()
        self.opt_qf.step()
        self.opt_pi.step()
        with torch.no_grad():
            for main, target in (("pi", "tpi"), ("qf", "tqf")):
                torch._foreach_mul_(self.params[target], 1 - TAU)
                torch._foreach_add_(self.params[target], self.params[main], alpha=TAU)


def floor_batch():
    """One (N, B, ...) batch of random transitions: the floor is pure compute."""
    g = torch.Generator().manual_seed(0)
    return (
        torch.randn(N, BATCH, OBS, generator=g),
        torch.rand(N, BATCH, ACT, generator=g) * 2 - 1,
        torch.randn(N, BATCH, generator=g),
        torch.randn(N, BATCH, OBS, generator=g),
        (torch.rand(N, BATCH, generator=g) < 0.02).float(),
    )


# -- the RLlib paths ---------------------------------------------------------------------------
def build_algo(fast: bool):
    from rayso.tier1.config import Tier1Config
    from rayso.tier1.train import build_ddpg_config

    cfg = Tier1Config.load("paper")
    cfg = dataclasses.replace(
        cfg,
        tier1=dataclasses.replace(cfg.tier1, torch_threads=1),
        ddpg=dataclasses.replace(cfg.ddpg, fast_path=fast, learning_starts=0, initial_random_steps=0),
    )
    return build_ddpg_config(cfg).build_algo(), cfg


def clone_episode(ep):
    """A finished MultiAgentEpisode under fresh ids, sharing its arrays (fills the buffer fast)."""
    c = copy.copy(ep)
    c.id_ = uuid.uuid4().hex
    c.agent_episodes = {}
    for aid, sa in ep.agent_episodes.items():
        s = copy.copy(sa)
        s.id_ = uuid.uuid4().hex
        s.multi_agent_episode_id = c.id_
        c.agent_episodes[aid] = s
    return c


def fill(algo, fast: bool, steps: int) -> float:
    """Fill the replay to `steps` env steps: real sampled games, then copies of them."""
    t0 = time.perf_counter()
    pool = []
    while sum(e.env_steps() for e in pool) < min(steps, 8_000):
        pool += algo.env_runner.sample(num_timesteps=400, random_actions=True)
    if fast:
        algo.transitions.add_episodes(pool)
        # Further transitions: the pooled games' columns, tiled (same layout as add_episodes).
        for ring in algo.transitions.rings.values():
            n0 = ring.size
            while ring.size < min(steps, ring.capacity):
                m = min(n0, min(steps, ring.capacity) - ring.size)
                ring.put(ring.obs[:m], ring.next_obs[:m], ring.actions[:m], ring.rewards[:m], ring.terminateds[:m])
    else:
        buf = algo.local_replay_buffer
        buf.add(pool)
        added = sum(e.env_steps() for e in pool)
        while added < steps:
            chunk = [clone_episode(e) for e in pool[: max(1, min(len(pool), (steps - added) // 50))]]
            buf.add(chunk)
            added += sum(e.env_steps() for e in chunk)
    return time.perf_counter() - t0


def sample_fn(algo, fast: bool):
    from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch

    if fast:
        return lambda: {
            "batch": MultiAgentBatch(
                {m: SampleBatch(c) for m, c in algo.transitions.sample(BATCH).items()}, env_steps=BATCH
            )
        }
    cfg = algo.config
    return lambda: {
        "episodes": algo.local_replay_buffer.sample(
            num_items=cfg.total_train_batch_size,
            n_step=cfg.n_step,
            batch_length_T=0,
            lookback=0,
            min_batch_length_T=0,
            gamma=cfg.gamma,
            beta=cfg.replay_buffer_config.get("beta"),
            sample_episodes=True,
        )
    }


def timesteps(algo) -> dict:
    from ray.rllib.utils.metrics import NUM_ENV_STEPS_SAMPLED_LIFETIME

    return {NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**7}


def interleaved(algos: dict, updates: int) -> dict[str, tuple[float, float]]:
    """Median seconds per update of every row, the rows taking turns update by update (the
    machine's load drifts; side by side, every row sees the same load). RLlib rows give
    (replay sample, learner update) apart; floor rows (0, update)."""
    from ray.rllib.algorithms.dqn.dqn import calculate_rr_weights

    steps, times = {}, {}
    for name, (algo, fast) in algos.items():
        sample, group, ts = sample_fn(algo, fast), algo.learner_group, timesteps(algo)
        # As in each path's training step: today's reduces the learner metrics after every
        # update, the fast path once per round of `per_round` updates.
        per_round = calculate_rr_weights(algo.config)[1] if fast else 1

        def step(k, sample=sample, group=group, ts=ts, per_round=per_round):
            t0 = time.perf_counter()
            data = sample()
            t1 = time.perf_counter()
            group.update(**data, timesteps=ts, **({"_no_metrics_reduce": True} if (k + 1) % per_round else {}))
            return t1 - t0, time.perf_counter() - t1

        steps[name] = step
    for kind in ("separate", "stacked"):
        model = FloorStacked() if kind == "stacked" else [FloorModule() for _ in range(N)]
        batch = floor_batch()

        def fstep(k, model=model, batch=batch):
            t0 = time.perf_counter()
            if isinstance(model, list):
                for i, m in enumerate(model):
                    m.update(*(x[i] for x in batch))
            else:
                model.update(*batch)
            return 0.0, time.perf_counter() - t0

        steps[f"floor ({kind})"] = fstep
    for name, step in steps.items():  # warm-up
        step(0), step(1)
        times[name] = []
    for k in range(updates):
        for name, step in steps.items():
            times[name].append(step(k))
    return {name: tuple(float(v) for v in np.median(np.array(ts), axis=0)) for name, ts in times.items()}, steps


def real_iteration(algo, fast: bool, floor_step) -> dict:
    """One algo.train() at the paper's ratio; its sample and update calls timed in place, and
    after each update one floor update (`floor_step`), timed too: same moment, same load."""
    from ray.rllib.utils.metrics import (
        LEARNER_UPDATE_TIMER,
        REPLAY_BUFFER_ADD_DATA_TIMER,
        REPLAY_BUFFER_SAMPLE_TIMER,
        TIMERS,
    )

    owner, name = (algo.transitions, "sample") if fast else (algo.local_replay_buffer, "sample")
    group = algo.learner_group
    orig_sample, orig_update = getattr(owner, name), group.update
    calls: dict[str, list[float]] = {"sample": [], "update": [], "floor": []}

    def timed(key, fn):
        def wrapper(*a, **k):
            t = time.perf_counter()
            out = fn(*a, **k)
            calls[key].append(time.perf_counter() - t)
            if key == "update":
                calls["floor"].append(floor_step(len(calls["floor"]))[1])
            return out

        return wrapper

    # RLlib's timers are EMAs over the algorithm's whole life: start them afresh, so they
    # describe this iteration (not the fill's or the warm-up's first calls).
    for key in (REPLAY_BUFFER_SAMPLE_TIMER, LEARNER_UPDATE_TIMER, REPLAY_BUFFER_ADD_DATA_TIMER):
        algo.metrics.delete(TIMERS, key, key_error=False)
    setattr(owner, name, timed("sample", orig_sample))
    group.update = timed("update", orig_update)
    t0 = time.perf_counter()
    result = algo.train()
    wall = time.perf_counter() - t0
    setattr(owner, name, orig_sample)
    group.update = orig_update
    timers = result.get(TIMERS, {})
    return {
        "wall": wall,
        "updates": len(calls["update"]),
        "sample": float(np.mean(calls["sample"])),
        "update": float(np.mean(calls["update"])),
        "floor": float(np.mean(calls["floor"])),
        "ema_sample": ema(calls["sample"]),
        # RLlib's learner_update_timer wraps the update call and so the floor step run in it.
        "ema_update": ema([u + f for u, f in zip(calls["update"], calls["floor"])]),
        "rl_sample": timers.get(REPLAY_BUFFER_SAMPLE_TIMER, float("nan")),
        "rl_update": timers.get(LEARNER_UPDATE_TIMER, float("nan")),
        "rl_add": timers.get(REPLAY_BUFFER_ADD_DATA_TIMER, float("nan")),
    }


def ema(xs: list[float], coeff: float = 0.01) -> float:
    """RLlib's timer statistic (MetricsLogger.log_time): an EMA from the first value."""
    value = xs[0]
    for x in xs[1:]:
        value = (1 - coeff) * value + coeff * x
    return value


def within(a: float, b: float, tol: float = 0.2) -> str:
    return "ok" if abs(a - b) <= tol * b else "DISAGREE"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fill", type=int, default=1_000_000, help="env steps in the replay buffer")
    parser.add_argument("--updates", type=int, default=20, help="timed updates per row and thread count")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    import ray

    print(
        f"Tier I update bench: N = {N} modules, actor 256x128, critic 512x512x256, batch {BATCH}, "
        f"replay filled to {args.fill:,} env steps; load average {os.getloadavg()[0]:.2f} "
        f"on {os.cpu_count()} cores",
        flush=True,
    )
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    torch.set_num_threads(1)
    algos = {}
    for fast, label in ((False, "today"), (True, "fast path")):
        algo, _ = build_algo(fast)
        took = fill(algo, fast, args.fill)
        # One short iteration first: it books the fill's sampled steps, so the timed
        # iterations below sample (and update) at the configured ratio.
        algo.train()
        algos[label] = (algo, fast)
        print(f"  {label}: replay filled to {args.fill:,} env steps in {took:.0f} s", flush=True)

    rates, checks = {}, []
    for t in args.threads:
        torch.set_num_threads(t)
        med, steps = interleaved(algos, args.updates)
        best = max(("floor (separate)", "floor (stacked)"), key=lambda k: 1.0 / sum(med[k]))
        for name, (s, u) in med.items():
            rates[(name, t)] = 1.0 / (s + u)
            print(
                f"  {t} thread(s)  {name:<17} {rates[(name, t)]:6.1f} updates/s"
                + (
                    f"  (replay sample {1e3 * s:6.1f} ms + learner update {1e3 * u:6.1f} ms)"
                    if s
                    else f"  ({1e3 * u:6.1f} ms)"
                ),
                flush=True,
            )
        for label, (algo, fast) in algos.items():
            s, u = med[label]
            it = real_iteration(algo, fast, steps[best])
            real, rl, rl_ema = (
                it["sample"] + it["update"],
                it["rl_sample"] + it["rl_update"],
                it["ema_sample"] + it["ema_update"],
            )
            # The load drifts between the loop and the iteration: compare each in units of
            # the floor update measured beside it.
            loop_cost, real_cost = (s + u) / sum(med[best]), real / it["floor"]
            checks += [within(loop_cost, real_cost), within(rl, rl_ema)]
            rates[(f"{label} (iteration)", t)] = 1.0 / real
            rates[(f"floor beside {label} (iteration)", t)] = 1.0 / it["floor"]
            print(
                f"  {t} thread(s)  {label} in a real iteration ({it['updates']} updates, {it['wall']:.1f} s wall): "
                f"sample {1e3 * it['sample']:.1f} + update {1e3 * it['update']:.1f} ms per update (mean), "
                f"{real_cost:.2f} floor updates vs the bench's {loop_cost:.2f} -> {within(loop_cost, real_cost)}; "
                f"RLlib's timers replay_buffer_sampling_timer {1e3 * it['rl_sample']:.1f} ms, "
                f"learner_update_timer {1e3 * it['rl_update']:.1f} ms (replay_buffer_add_data_timer "
                f"{1e3 * it['rl_add']:.1f} ms) vs the same EMA of the calls timed in place "
                f"(update + the floor step inside it) "
                f"{1e3 * it['ema_sample']:.1f} + {1e3 * it['ema_update']:.1f} ms -> {within(rl, rl_ema)}; "
                f"{best} beside it {1e3 * it['floor']:.1f} ms; "
                f"load {os.getloadavg()[0]:.1f}",
                flush=True,
            )
    for algo, _ in algos.values():
        algo.stop()

    print("ratios (same run, rows interleaved update by update):")
    for t in args.threads:
        floor = max(rates[("floor (separate)", t)], rates[("floor (stacked)", t)])
        fast, today = rates[("fast path", t)], rates[("today", t)]
        print(
            f"  {t} thread(s): fast path / floor {fast / floor:.0%} (target >= 80%; floor = the faster pure-torch "
            f"row, {floor:.1f} updates/s), fast path / today {fast / today:.2f}x (target >= 2x), "
            f"today / floor {today / floor:.0%}"
        )
        fi, ti = rates[("fast path (iteration)", t)], rates[("today (iteration)", t)]
        fr, tr = (
            fi / rates[("floor beside fast path (iteration)", t)],
            ti / rates[("floor beside today (iteration)", t)],
        )
        print(
            f"  {t} thread(s), inside real iterations (a floor update beside each update): fast path / floor "
            f"{fr:.0%}, today / floor {tr:.0%}, fast path / today {fr / tr:.2f}x in floor units "
            f"({fi:.1f} vs {ti:.1f} updates/s raw, the two iterations at different loads)"
        )
    if len(args.threads) > 1:
        a, b = args.threads[:2]
        print(
            f"  threads {b} vs {a}: fast path {rates[('fast path', b)] / rates[('fast path', a)]:.2f}x, "
            f"floor {rates[('floor (stacked)', b)] / rates[('floor (stacked)', a)]:.2f}x"
        )
    print(f"timer checks (within 20%): {checks.count('ok')}/{len(checks)} ok")


if __name__ == "__main__":
    main()
