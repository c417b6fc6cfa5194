"""Tier II throughput: a trial split into sampling, DQN updates and evaluation, each beside a
baseline measured in the same run, and 1 vs 2 trials at once.

1. Sampling (64 worlds, exploring DQN module, one torch thread): RLlib's multi-agent runner
   (one-agent MultiAgentEnv, gymnasium sync vectorisation), RLlib's single-agent runner over
   ``ManagerVectorEnv`` (plain RLlib DQN, ``rllib_dqn_config``), ``ManagerEnvRunner`` (the lean
   loop Tier II samples with, one member), and the null-env ceiling of RLlib's runner.
2. DQN updates (batch 256, Q 256x128, Adam, target net, double Q, Huber, clip): ms per update of
   RLlib's ``LearnerGroup.update`` (plain RLlib DQN, torch's Adam), the Tier II Learner at one
   member (``StackedDQNTorchLearner.stacked_update``, fused Adam), and a pure-torch floor (plain
   ``nn.Sequential``, same math, fused Adam) at 1 and 2 torch threads.
3. Evaluation: learned + random on 1,000 held-out games (what a trial evaluates), all six managers.
4. A paper trial from the parts (1.5 M env steps, 46,875 updates, one evaluation), now and before,
   and the arithmetic that bounds it: FLOPs per update (from the layer shapes), the floor's
   GFLOP/s against this core's sgemm rate (a 1024^3 matmul, same run), what a 3-minute trial
   would need, and the paper profile's Tier II grids (44 trials) at the floor on all cores.
5. A short real trial (``train_and_evaluate``: training + evaluation; its own sample/update timers),
   twice one after the other, then twice at once (two processes, one torch thread each): the
   faster is the paper profile's ``tune.max_concurrent_trials``.

    python bench/tier2_throughput.py [--workers random_init|greedy|<tier1 dir>] [--trial-games 600] [--no-trials]

Default workers ``random_init``: untrained actors of the Tier I architecture, so a step costs
what it costs with trained workers. Every number is a ratio against a baseline of the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rayso.algorithms.adam import adam
from rayso.algorithms.dqn.members import Rollout
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import RANDOM_INIT, ManagerEnv, single_thread_torch
from rayso.tier2.train import build_dqn_config, dqn_training, env_config, q_model_config

# Sections 1-3 time with this clock (--clock): CPU time of this process by default, since on a
# shared machine a single-threaded job's wall time mostly measures the other jobs. Section 5
# (trials at once) is wall time by nature.
CLOCK = {"cpu": time.process_time, "wall": time.perf_counter}
clock = time.process_time
MA_ENV = "rayso_manager_ma"
NULL_ENV = "rayso_null_vector"


class NullVectorEnv:
    """Same spaces and 50-step games as the manager env, no physics and no workers: the rate
    RLlib's single-agent runner itself allows (the ceiling for the manager env)."""

    def __new__(cls, config):
        import gymnasium as gym

        from rayso.env.config import EnvConfig
        from rayso.tier2.manager_env import manager_spaces

        obs_space, act_space = manager_spaces(EnvConfig())
        n = int(config["num_envs"])

        class _Null(gym.vector.VectorEnv):
            metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

            def __init__(self):
                self.num_envs = n
                self.single_observation_space, self.single_action_space = obs_space, act_space
                self.observation_space = gym.vector.utils.batch_space(obs_space, n)
                self.action_space = gym.vector.utils.batch_space(act_space, n)
                self.t = 0

            def reset(self, *, seed=None, options=None):
                self.t = 0
                return np.zeros((n, obs_space.shape[0]), np.float32), {}

            def step(self, actions):
                if self.t >= 50:
                    return self.reset()[0], np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), {}
                self.t += 1
                return (
                    np.zeros((n, obs_space.shape[0]), np.float32),
                    np.zeros(n),
                    np.zeros(n, bool),
                    np.full(n, self.t >= 50),
                    {},
                )

        return _Null()


def _ma_env_class():
    from ray.rllib.env.multi_agent_env import MultiAgentEnv

    class ManagerMultiAgentEnv(MultiAgentEnv):
        """The same world, as a one-agent MultiAgentEnv (the multi-agent runner's format)."""

        def __init__(self, config=None):
            super().__init__()
            self._env = ManagerEnv(dict(config or {}))
            self.agents = self.possible_agents = ["manager"]
            self.observation_spaces = {"manager": self._env.observation_space}
            self.action_spaces = {"manager": self._env.action_space}

        def reset(self, *, seed=None, options=None):
            obs, info = self._env.reset(seed=seed)
            return {"manager": obs}, {"manager": info}

        def step(self, actions):
            obs, r, term, trunc, info = self._env.step(actions["manager"])
            return (
                {"manager": obs},
                {"manager": r},
                {"manager": term, "__all__": term},
                {"manager": trunc, "__all__": trunc},
                {"manager": info},
            )

    return ManagerMultiAgentEnv


def rate(runner, steps: int, repeats: int = 3) -> float:
    """Best-of-``repeats`` env steps per second of ``runner.sample(num_timesteps=steps)``."""
    runner.sample(num_timesteps=min(steps, 500), explore=True)  # warm-up: first reset, caches
    best = 0.0
    for _ in range(repeats):
        t0 = clock()
        episodes = runner.sample(num_timesteps=steps, explore=True)
        n = sum(e.env_steps if isinstance(e, Rollout) else len(e) for e in episodes)  # Tier II's Rollouts or episodes
        best = max(best, n / (clock() - t0))
    return best


def rllib_dqn_config(cfg: Tier2Config, workers: str):
    """Plain RLlib DQN over the manager's vector env: RLlib's own runner, learner and replay."""
    from ray.rllib.algorithms.dqn import DQNConfig

    from rayso.tier2.manager_env import ENV_NAME, register_manager_env

    register_manager_env()
    return (
        DQNConfig()
        .environment(ENV_NAME, env_config=env_config(cfg, workers))
        .framework("torch")
        .env_runners(num_env_runners=0, num_envs_per_env_runner=cfg.tier2.num_envs,
                     gym_env_vectorize_mode="vector_entry_point", rollout_fragment_length=cfg.env.max_steps)
        .learners(num_learners=0)
        .rl_module(model_config=q_model_config(cfg))
        .training(replay_buffer_config={"type": "EpisodeReplayBuffer", "capacity": cfg.dqn.buffer_size},
                  **dqn_training(cfg))
        .debugging(seed=cfg.tier2.seed, log_level="ERROR")
    )  # fmt: skip


def single_agent_runner(cfg: Tier2Config, workers: str, num_envs: int):
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

    config = rllib_dqn_config(cfg, workers).env_runners(num_envs_per_env_runner=num_envs)
    return SingleAgentEnvRunner(config=config)


def multi_agent_runner(cfg: Tier2Config, workers: str, num_envs: int):
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
    from ray.tune.registry import register_env

    cls = _ma_env_class()
    register_env(MA_ENV, lambda c: cls(c))
    config = (
        rllib_dqn_config(cfg, workers)
        .environment(MA_ENV)
        .env_runners(num_envs_per_env_runner=num_envs, gym_env_vectorize_mode="sync")
        .multi_agent(policies={"manager"}, policy_mapping_fn=lambda aid, *a, **k: "manager")
    )
    return MultiAgentEnvRunner(config=config)


def null_runner(cfg: Tier2Config, num_envs: int):
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner
    from ray.tune.registry import register_env

    register_env(NULL_ENV, lambda c: NullVectorEnv(c))
    config = rllib_dqn_config(cfg, RANDOM_INIT).environment(NULL_ENV).env_runners(num_envs_per_env_runner=num_envs)
    return SingleAgentEnvRunner(config=config)


def lean_runner(cfg: Tier2Config, workers: str, num_envs: int):
    from rayso.tier2.runner import ManagerEnvRunner

    one = dataclasses.replace(cfg, tier2=dataclasses.replace(cfg.tier2, num_envs=num_envs))
    return ManagerEnvRunner(config=build_dqn_config(one, workers))


def _batch(rng, n: int, obs_dim: int) -> dict:
    return {
        "obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
        "new_obs": rng.normal(size=(n, obs_dim)).astype(np.float32),
        "actions": rng.integers(0, 4, n),
        "rewards": rng.normal(size=n).astype(np.float32),
        "terminateds": rng.random(n) < 0.02,
        "n_step": np.ones(n, np.float32),
        "weights": np.ones(n, np.float32),
    }


def _ms_per_call(fn, n: int, repeats: int = 3, timer=None) -> float:
    clock_ = timer or clock
    for _ in range(10):
        fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = clock_()
        for _ in range(n):
            fn()
        best = min(best, (clock_() - t0) / n * 1e3)
    return best


def torch_floor(cfg: Tier2Config, threads: int, n: int) -> float:
    """ms per pure-torch double-DQN step: Sequential Q net, target net, fused Adam, Huber, clip."""
    import copy

    import torch
    from torch import nn

    torch.set_num_threads(threads)
    K, B, d = cfg.env.manager_obs_dim, cfg.dqn.batch_size, cfg.dqn
    layers, width = [], K
    for h in d.hiddens:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    q = nn.Sequential(*layers, nn.Linear(width, 4))
    target = copy.deepcopy(q)
    opt = adam(q.parameters(), lr=d.lr)
    batch = {k: torch.from_numpy(v) for k, v in _batch(np.random.default_rng(0), B, K).items()}

    def step():
        qs = q(batch["obs"])
        with torch.no_grad():
            best = q(batch["new_obs"]).argmax(-1, keepdim=True)
            q_best = target(batch["new_obs"]).gather(-1, best).squeeze(-1)
        y = batch["rewards"] + d.gamma ** batch["n_step"] * (1 - batch["terminateds"].float()) * q_best
        loss = nn.functional.huber_loss(qs.gather(-1, batch["actions"][:, None]).squeeze(-1), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(q.parameters(), d.grad_clip)
        opt.step()

    # 2 threads: wall time (CPU time would add both threads up)
    ms = _ms_per_call(step, n, timer=time.perf_counter if threads > 1 else None)
    torch.set_num_threads(1)
    return ms


def update_costs(cfg: Tier2Config, n: int) -> dict[str, float]:
    """ms per update: RLlib's LearnerGroup.update, the Tier II Learner (one member), pure-torch floor."""
    from ray.rllib.core import DEFAULT_MODULE_ID
    from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch

    from rayso.tier2.manager_env import manager_spaces

    group = rllib_dqn_config(cfg, RANDOM_INIT).build_learner_group(spaces={DEFAULT_MODULE_ID: manager_spaces(cfg.env)})
    rng = np.random.default_rng(0)
    batches = [_batch(rng, cfg.dqn.batch_size, cfg.env.manager_obs_dim) for _ in range(8)]
    ts = {"num_env_steps_sampled_lifetime": 10**6, "num_agent_steps_sampled_lifetime": 10**6}
    k = iter(range(10**9))

    def rllib():
        batch = batches[next(k) % 8]
        group.update(
            batch=MultiAgentBatch({DEFAULT_MODULE_ID: SampleBatch(batch)}, env_steps=len(batch["obs"])), timesteps=ts
        )

    out = {"LearnerGroup.update": _ms_per_call(rllib, n)}
    learner = build_dqn_config(cfg, RANDOM_INIT).build_learner()
    stacked = [{key: v[None] for key, v in b.items()} for b in batches]  # (1, B, ...): one member
    out["Tier II Learner"] = _ms_per_call(lambda: learner.stacked_update(stacked[next(k) % 8], ts), n)
    out["torch floor, 1 thread"] = torch_floor(cfg, 1, n)
    out["torch floor, 2 threads (wall)"] = torch_floor(cfg, 2, n)
    return out


def update_flops(cfg: Tier2Config) -> float:
    """FLOPs of one double-DQN update (matmuls only; ReLU, Huber and Adam are O(parameters)):
    the forward on ``obs`` with its backward (weight grads on every layer, input grads on all but
    the first), and two no-grad forwards on ``new_obs`` (online argmax, target value)."""
    widths = [cfg.env.manager_obs_dim, *cfg.dqn.hiddens, 4]
    macs = [a * b for a, b in zip(widths, widths[1:])]
    forward = 2 * cfg.dqn.batch_size * sum(macs)
    return forward * 4 + 2 * cfg.dqn.batch_size * sum(macs[1:])


def sgemm_gflops(n: int = 1024, repeats: int = 5) -> float:
    """One torch thread's best fp32 matmul rate here (GFLOP/s of an n x n x n product)."""
    import torch

    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    best = float("inf")
    for _ in range(repeats):
        t0 = clock()
        a @ b
        best = min(best, clock() - t0)
    return 2 * n**3 / best / 1e9


def trial_schedule(cfg: Tier2Config) -> tuple[int, int]:
    """(env steps, updates) of one trial as ``tier2.train`` runs it: samples of num_envs whole
    games, iterations of >= 200 games, updates once learning starts (training_intensity)."""
    fragment = cfg.tier2.num_envs * cfg.env.max_steps
    per_iteration = -(-200 * cfg.env.max_steps // fragment) * fragment
    steps = -(-cfg.env_steps // per_iteration) * per_iteration
    credit, updates = 0.0, 0
    for k in range(1, steps // fragment + 1):
        if k * fragment >= cfg.dqn.learning_starts:
            credit += cfg.dqn.training_intensity * fragment / cfg.dqn.batch_size
            updates, credit = updates + int(credit), credit % 1
    return steps, updates


def trial_child(games: int, workers: str, out: str) -> None:
    """One short trial (train + evaluate learned and random on 1,000 games); JSON on stdout."""
    from rayso.sweep.config import TrialInputs, TrialPoint, setting_overrides
    from rayso.sweep.trial import train_and_evaluate
    from rayso.tier2.config import Tier2Config
    from rayso.tier2.train import RUN_INFO

    t0 = time.time()
    point = TrialPoint("bench", "bench_0", 1.0, 0.2, 0.1, 0)
    cfg = Tier2Config.load("paper", overrides=setting_overrides(point, {"tier2": {"games": games}}))
    info = train_and_evaluate(point, TrialInputs({point.trial: cfg}, workers, None, 1000, None), Path(out))
    timers = json.loads((Path(out) / "manager" / RUN_INFO).read_text())["timers"]
    import resource

    usage = resource.getrusage(resource.RUSAGE_SELF)
    print(
        "RESULT "
        + json.dumps(
            {
                "wall_s": time.time() - t0,
                "cpu_s": usage.ru_utime + usage.ru_stime,
                "train_s": info["train_s"],
                "eval_s": info["wall_s"] - info["train_s"],
                **timers,
            }
        ),
        flush=True,
    )


def run_trials(n: int, games: int, workers: str, concurrent: bool) -> tuple[float, list[dict]]:
    """Wall time of ``n`` short trials (separate processes), all at once or one after another."""
    env = {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")]),
    }
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, __file__, "--workers", workers, "--child-trial", str(games)]
        t0 = time.perf_counter()
        results: list[dict] = []
        procs = []
        for i in range(n):
            p = subprocess.Popen(
                [*cmd, "--child-out", f"{tmp}/t{i}"],
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
                env=env,
            )
            if concurrent:
                procs.append(p)
            else:
                results.append(_result(p))
        results += [_result(p) for p in procs]
        return time.perf_counter() - t0, results


def _result(p: subprocess.Popen) -> dict:
    out, _ = p.communicate()
    lines = [line for line in out.splitlines() if line.startswith("RESULT ")]
    if p.returncode != 0 or not lines:
        raise RuntimeError(f"bench trial failed (exit {p.returncode}): {out[-2000:]}")
    return json.loads(lines[-1][len("RESULT ") :])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", default=RANDOM_INIT, help="random_init (default), greedy or a Tier I checkpoint")
    parser.add_argument("--manager", default=None, help="Tier II checkpoint for the evaluation timing")
    parser.add_argument("--steps", type=int, default=12_800, help="env steps per timed sample (64 worlds)")
    parser.add_argument("--updates", type=int, default=200, help="updates per timed update loop")
    parser.add_argument("--trial-games", type=int, default=600, help="training games of each short trial (5.)")
    parser.add_argument("--clock", choices=CLOCK, default="cpu", help="clock of sections 1-3: cpu (default) or wall")
    parser.add_argument("--no-trials", action="store_true", help="skip section 5 (1 vs 2 trials at once)")
    parser.add_argument("--child-trial", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--child-out", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    single_thread_torch()
    global clock
    clock = CLOCK[args.clock]
    workers = args.workers
    if args.child_trial is not None:
        return trial_child(args.child_trial, workers, args.child_out)
    cfg = Tier2Config.load("paper")
    load = [os.getloadavg()[0]]
    print(
        f"Tier II trial costs (paper profile; workers: {workers}; sections 1-3 in {args.clock} time; "
        "one torch thread unless said; "
        f"{os.cpu_count()} cores, load average {load[0]:.1f} at start)"
    )

    # 1. sampling
    num_envs = cfg.tier2.num_envs
    rates = {}
    for name, make in (
        ("multi-agent runner", lambda: multi_agent_runner(cfg, workers, num_envs)),
        ("RLlib single-agent runner", lambda: single_agent_runner(cfg, workers, num_envs)),
        ("ManagerEnvRunner (Tier II)", lambda: lean_runner(cfg, workers, num_envs)),
        ("RLlib ceiling (null env)", lambda: null_runner(cfg, num_envs)),
    ):
        runner = make()
        rates[name] = rate(runner, args.steps)
        runner.stop()
    before = rates["RLlib single-agent runner"]
    print(f"\n1. sampling, {num_envs} worlds (env steps/s; ratio to RLlib's single-agent runner)")
    for name, r in rates.items():
        print(f"   {name:<36} {r:>10,.0f}  {r / before:5.2f}x")

    # 2. updates
    costs = update_costs(cfg, args.updates)
    floor = costs["torch floor, 1 thread"]
    print(
        f"\n2. DQN update, batch {cfg.dqn.batch_size}, Q {list(cfg.dqn.hiddens)} (ms/update; ratio to the "
        "1-thread pure-torch floor)"
    )
    for name, ms in costs.items():
        print(f"   {name:<36} {ms:>10.2f}  {ms / floor:5.2f}x")
    load.append(os.getloadavg()[0])

    # 3. evaluation
    from rayso.tier2.evaluate import DEFAULT_MANAGERS, evaluate
    from rayso.tier2.manager_env import resolve_workers
    from rayso.tier2.managers import LearnedManager, make_manager
    from rayso.tier2.train import manager_module_spec

    frozen = resolve_workers(workers, cfg.env)
    learned = (
        make_manager("learned", checkpoint=args.manager)
        if args.manager
        else LearnedManager(manager_module_spec(cfg).build())
    )  # untrained: same forward cost
    games, seed = cfg.eval.games, cfg.eval.seed
    evaluate({"learned": learned}, frozen, cfg.env, 10, seed)  # warm-up
    t0 = clock()
    evaluate({"learned": learned, "random": make_manager("random")}, frozen, cfg.env, games, seed)
    trial_eval = clock() - t0
    managers = {n: (learned if n == "learned" else make_manager(n)) for n in DEFAULT_MANAGERS}
    t0 = clock()
    evaluate(managers, frozen, cfg.env, games, seed)
    six = clock() - t0
    print(
        f"\n3. evaluation, {games} games x {cfg.env.max_steps} steps: learned + random {trial_eval:.2f} s, "
        f"all {len(managers)} managers {six:.2f} s"
    )

    # 4. a paper trial from its parts
    steps, updates = trial_schedule(cfg)
    now = (steps / rates["ManagerEnvRunner (Tier II)"], updates * costs["Tier II Learner"] / 1e3, trial_eval)
    old = (steps / before, updates * costs["LearnerGroup.update"] / 1e3, trial_eval)
    floor_s = (now[0], updates * floor / 1e3, trial_eval)
    print(
        f"\n4. a paper trial ({cfg.tier2.games:,} games = {steps:,} env steps, {updates:,} updates, one "
        "evaluation), from the parts (s)"
    )
    print(f"   {'':<26} {'sampling':>9} {'updates':>9} {'eval':>7} {'total':>8}")
    for name, parts in (("plain RLlib", old), ("Tier II", now), ("Tier II, torch-floor updates", floor_s)):
        print(f"   {name:<26} {parts[0]:>9.1f} {parts[1]:>9.1f} {parts[2]:>7.1f} {sum(parts):>8.1f}")
    print(f"   Tier II / plain RLlib: {sum(now) / sum(old):.2f}; updates share of Tier II: {now[1] / sum(now):.0%}")
    flops, peak = update_flops(cfg), sgemm_gflops()
    achieved = flops / (floor / 1e3) / 1e9
    budget = 180.0 - now[0] - now[2]  # what a 3-minute trial leaves its updates
    need = flops * updates / max(budget, 1e-9) / 1e9
    cores = os.cpu_count() or 1
    grid_s = 44 * sum(floor_s) / cores
    print(
        f"   arithmetic: {flops / 1e6:.0f} MFLOP per update; the floor runs at {achieved:.0f} GFLOP/s, "
        f"{achieved / peak:.0%} of this core's sgemm rate ({peak:.0f} GFLOP/s, 1024^3, same run)"
    )
    print(
        f"   a 180-s trial leaves {budget:.0f} s for {updates:,} updates: {budget / updates * 1e3:.2f} ms each, "
        f"{need:.0f} GFLOP/s = {need / peak:.2f}x this core's sgemm rate"
    )
    print(
        f"   the paper profile's 44 trials at the floor on {cores} cores, perfectly packed: "
        f"{grid_s / 60:.0f} min (Tier I comes on top: bench/tier1_update.py)"
    )

    # 5. 1 vs 2 trials at once
    if args.no_trials:
        return
    g = args.trial_games
    seq_s, seq = run_trials(2, g, workers, concurrent=False)
    load.append(os.getloadavg()[0])
    par_s, par = run_trials(2, g, workers, concurrent=True)
    load.append(os.getloadavg()[0])
    print(
        f"\n5. two short trials ({g} games + 1,000-game evaluation each, separate processes, one torch "
        "thread each; wall time)"
    )
    for name, wall, res in (("one after the other", seq_s, seq), ("both at once", par_s, par)):
        parts = "; ".join(
            f"cpu {r['cpu_s']:.1f} s, train {r['train_s']:.1f} s (sampling {r['sample_s']:.1f}, {r['updates']} updates "
            f"{r['update_s']:.1f}), eval {r['eval_s']:.1f} s"
            for r in res
        )
        print(f"   {name:<20} {wall:7.1f} s wall   [{parts}]")
    best = 2 if par_s < seq_s else 1
    print(f"   2 at once / 1 at a time: {par_s / seq_s:.2f} -> faster: max_concurrent_trials = {best}")
    r = seq[0]
    pred = r["sample_s"] / (g * cfg.env.max_steps) * steps + r["update_s"] / max(r["updates"], 1) * updates
    print(
        f"   a trial's own (wall) timers: {r['update_s'] / max(r['updates'], 1) * 1e3:.2f} ms/update "
        f"(section 2's Tier II Learner / this: "
        f"{costs['Tier II Learner'] / (r['update_s'] / max(r['updates'], 1) * 1e3):.2f}), "
        f"{g * cfg.env.max_steps / r['sample_s']:,.0f} env steps/s incl. replay inserts; paper-scale "
        f"training from them: {pred:.0f} s"
    )
    print(
        "load average (1 min) at start / after 2 / after 5 (sequential) / after 5 (concurrent): "
        + " / ".join(f"{x:.1f}" for x in load)
        + f" on {os.cpu_count()} cores"
    )


if __name__ == "__main__":
    main()
