"""Cost as the work grows: per 50-step game, for N = L = 3, 6, 12, 24 (N workers, L landmarks), each
world at the paper's density (``env.arena`` sqrt(N / 3), design.md §1.9).

Columns (all per game, i.e. per 50 steps of one world, measured on 64 worlds stepped together):

- env step: ``SoSVectorEnv`` (set the step's options, step the physics, regret, cost); beside it
  its pieces timed alone on the same states: geometry (entity distances, N (L + N)), contact
  forces (pairwise collisions, N^2), the vision mask with communication's one-hop relay
  (N^2 (L + N)), the rest (integration, slots, regret, Python);
- Tier I update: the DDPG update a game pays for at ``updates_per_step`` 0.02 (one stacked update
  of all N modules per game), through the shipped path (``ddpg.fast_path``: RLlib's LearnerGroup
  over the stacked learner, a batch drawn from the flat transition replay), on the paper's sizes
  (actor 256x128, critic 512x512x256, batch 256 per module, Adam, target actor and critic,
  Polyak); ``shared`` = one module for all agents (``tier1.shared``) on the same path; ``shared
  set`` = that module reading its view as sets of entities (``ddpg.encoder: set``, design.md §2.7);
  ``relational``: the same with each entity's relations to the others in view
  (``ddpg.entity_features: relational``: L x (N - 1) pair distances per observation);
- Tier II trial: sampling through ``ManagerEnvRunner`` (untrained workers of the Tier I
  architecture, the manager's Q module exploring) + the game's 1.5625 DQN updates (the Tier II
  Learner at one member, ``StackedDQNTorchLearner.stacked_update``, Q 256x128 on the N * D
  manager observation); ``set``: the manager that reads its workers as a set (``dqn.encoder: set``,
  head 128, design.md §3.3).

The ratio columns divide by N = 3 measured in the same run; ``exp`` is the growth exponent
log(t(12) / t(3)) / log 4 (1 linear in N, 2 quadratic). One torch thread. Times are this
process's CPU time by default (``--clock wall`` for wall time): on a shared machine the wall
time of a single-threaded job mostly measures the other jobs.

    python bench/scaling.py [--sizes 3,6,12,24] [--games 4]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

import numpy as np

CLOCK = {"cpu": time.process_time, "wall": time.perf_counter}
clock = time.process_time


def best_s(fn, repeats: int) -> float:
    fn()  # warm-up
    best = float("inf")
    for _ in range(repeats):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def env_parts(env, worlds: int, games: int) -> dict[str, tuple]:
    """name -> (callable, games it plays): the env step and its pieces."""
    from rayso.env.vector import SoSVectorEnv

    env = dataclasses.replace(env, resource="none")
    vec = SoSVectorEnv(env, worlds)
    rng = np.random.default_rng(0)
    N, T = env.num_agents, env.max_steps
    actions = rng.uniform(-1, 1, (T, worlds, N, 2)).astype(np.float32)
    options = rng.integers(0, 4, (T, worlds))

    def play():
        for _ in range(games):
            vec.reset(rng.integers(0, 10**9, worlds))
            for t in range(T):
                vec.set_options(options[t])
                vec.step(actions[t])

    vec.reset(rng.integers(0, 10**9, worlds))
    core, state = vec.core, vec.state
    both = np.full(worlds, 3)
    reps = 20

    def geometry():
        for _ in range(reps):
            state._cache.clear()
            core._geometry(state)

    def contact():  # the physics step with the geometry cached: contact forces + integration
        core._geometry(state)
        for _ in range(reps):
            core.step(state, actions[0])

    def vision():  # the vision mask and the one-hop relay ("both": vision + comm), slots cached
        core._full_slots(state)
        for _ in range(reps):
            core.observe(state, both)

    per = reps * worlds / T  # games' worth of steps in one call of a piece
    return {
        "env step": (play, games * worlds),
        "geometry": (geometry, per),
        "contact": (contact, per),
        "vision+relay": (vision, per),
    }


def ddpg_update(env):
    """The Tier I update of one game at the paper's sizes: (independent, shared, shared set,
    shared set relational) callables, each a replay draw + ``LearnerGroup.update`` on the algorithm ``rayso
    train-workers`` builds."""
    from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch

    from rayso.tier1.config import Tier1Config
    from rayso.tier1.train import build_ddpg_config

    calls = []
    for shared, encoder, features in (
        (False, "mlp", "position"),
        (True, "mlp", "position"),
        (True, "set", "position"),
        (True, "set", "relational"),
    ):
        cfg = Tier1Config.load("paper")
        cfg = dataclasses.replace(
            cfg,
            env=dataclasses.replace(
                cfg.env, num_agents=env.num_agents, num_landmarks=env.num_landmarks, arena=env.arena
            ),
            tier1=dataclasses.replace(cfg.tier1, torch_threads=1, shared=shared),
            ddpg=dataclasses.replace(
                cfg.ddpg,
                fast_path=True,
                learning_starts=0,
                initial_random_steps=0,
                encoder=encoder,
                entity_features=features,
            ),
        )
        algo = build_ddpg_config(cfg).build_algo()
        size = cfg.ddpg.batch_size
        while not algo.transitions.ready(size):
            algo.transitions.add_episodes(algo.env_runner.sample(num_timesteps=400, random_actions=True))
        ts = {"num_env_steps_sampled_lifetime": 10**7}

        def update(algo=algo, ts=ts, size=size):
            cols = algo.transitions.sample(size, joint=algo.config.centralised_critic)
            batch = MultiAgentBatch({m: SampleBatch(c) for m, c in cols.items()}, env_steps=size)
            algo.learner_group.update(batch=batch, timesteps=ts, _no_metrics_reduce=True)

        calls.append(update)
    return tuple(calls)


def tier2_parts(env, steps: int, updates: int, encoder: str = "mlp"):
    """(sample, update, games per sample, updates per game): callables of a Tier II trial."""
    from rayso.common.config import to_dict
    from rayso.tier2.config import Tier2Config
    from rayso.tier2.runner import ManagerEnvRunner
    from rayso.tier2.train import build_dqn_config

    dqn = {"encoder": encoder, "head_hiddens": [128] if encoder == "set" else []}
    cfg = Tier2Config.load("paper", overrides={"env": to_dict(env), "dqn": dqn})
    config = build_dqn_config(cfg, "random_init")
    runner = ManagerEnvRunner(config=config)
    runner.sample(num_timesteps=runner.num_envs * env.max_steps, explore=True)
    n = -(-steps // (runner.num_envs * env.max_steps)) * runner.num_envs * env.max_steps
    learner = config.build_learner()
    rng = np.random.default_rng(0)
    K, B = env.manager_obs_dim, cfg.dqn.batch_size
    batch = {
        "obs": rng.normal(size=(B, K)).astype(np.float32),
        "new_obs": rng.normal(size=(B, K)).astype(np.float32),
        "actions": rng.integers(0, 4, B),
        "rewards": rng.normal(size=B).astype(np.float32),
        "terminateds": np.zeros(B, bool),
        "n_step": np.ones(B, np.float32),
        "weights": np.ones(B, np.float32),
    }
    batch = {key: v[None] for key, v in batch.items()}  # (1, B, ...): the run's one member
    ts = {"num_env_steps_sampled_lifetime": 0}
    per_game = cfg.dqn.training_intensity * env.max_steps / cfg.dqn.batch_size
    return (
        lambda: runner.sample(num_timesteps=n, explore=True),
        lambda: [learner.stacked_update(batch, ts) for _ in range(updates)],
        n / env.max_steps,
        per_game,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="3,6,12,24", help="N = L values")
    parser.add_argument("--games", type=int, default=4, help="games (x 64 worlds) per env timing")
    parser.add_argument("--tier2-steps", type=int, default=6400, help="env steps per Tier II sampling timing")
    parser.add_argument("--tier2-updates", type=int, default=40, help="DQN updates per timing")
    parser.add_argument("--rounds", type=int, default=4, help="timing rounds over N (best of)")
    parser.add_argument(
        "--clock",
        choices=CLOCK,
        default="cpu",
        help="cpu (default): this process's CPU time, robust to other jobs on the cores; wall",
    )
    args = parser.parse_args()
    global clock
    clock = CLOCK[args.clock]
    from rayso.env.config import EnvConfig
    from rayso.tier2.manager_env import single_thread_torch

    single_thread_torch()
    sizes = [int(s) for s in args.sizes.split(",")]
    load0 = os.getloadavg()[0]
    rows, parts = {}, {}
    for n in sizes:
        env = dataclasses.replace(EnvConfig(), num_agents=n, num_landmarks=n, arena=math.sqrt(n / 3))
        rows[n] = {}
        parts[n] = (
            ddpg_update(env),
            *tier2_parts(env, args.tier2_steps, args.tier2_updates),
            env_parts(env, 64, args.games),
            tier2_parts(env, args.tier2_steps, args.tier2_updates, encoder="set"),
        )
    # The torch-heavy parts in rounds over N (best of the rounds): load swings hit every N alike.
    best: dict[tuple[int, str], float] = {}
    for _ in range(args.rounds):
        for n in sizes:
            (ddpg, ddpg_shared, ddpg_set, ddpg_rel), sample, update, games_per_sample, _, pieces, set_parts = parts[n]
            set_sample, set_update, set_games, _ = set_parts
            for key, fn, per in (
                ("ddpg", ddpg, 1),
                ("ddpg shared", ddpg_shared, 1),
                ("ddpg set", ddpg_set, 1),
                ("ddpg relational", ddpg_rel, 1),
                ("sample", sample, games_per_sample),
                ("update", update, args.tier2_updates),
                ("set sample", set_sample, set_games),
                ("set update", set_update, args.tier2_updates),
                *((name, fn, g) for name, (fn, g) in pieces.items()),
            ):
                t = best_s(fn, 1) / per
                best[n, key] = min(best.get((n, key), float("inf")), t)
    for n in sizes:
        per_game = parts[n][4]
        rows[n].update({name: best[n, name] for name in parts[n][5]})
        rows[n].update(
            {
                "tier1 independent": best[n, "ddpg"],
                "tier1 shared": best[n, "ddpg shared"],
                "tier1 shared set": best[n, "ddpg set"],
                "tier1 relational": best[n, "ddpg relational"],
                "tier2 sampling": best[n, "sample"],
                "tier2 updates": best[n, "update"] * per_game,
            }
        )
        rows[n]["tier2 trial"] = rows[n]["tier2 sampling"] + rows[n]["tier2 updates"]
        rows[n]["tier2 trial set"] = best[n, "set sample"] + best[n, "set update"] * per_game
    cols = [
        "env step",
        "geometry",
        "contact",
        "vision+relay",
        "tier1 independent",
        "tier1 shared",
        "tier1 shared set",
        "tier1 relational",
        "tier2 sampling",
        "tier2 updates",
        "tier2 trial",
        "tier2 trial set",
    ]
    base = rows[sizes[0]]
    print(
        f"\nms per 50-step game, {args.clock} time (64 worlds together; one torch thread; {os.cpu_count()} cores, "
        f"load average {load0:.1f} at start, {os.getloadavg()[0]:.1f} at end)"
    )
    print(f"{'':<18}" + "".join(f"{'N=' + str(n):>10}{'x':>7}" for n in sizes) + f"{'exp':>7}")
    for c in cols:
        line = f"{c:<18}"
        for n in sizes:
            line += f"{rows[n][c] * 1e3:>10.3f}{rows[n][c] / base[c]:>6.1f}x"
        if len(sizes) > 1:
            line += f"{math.log(rows[sizes[-1]][c] / base[c]) / math.log(sizes[-1] / sizes[0]):>7.2f}"
        print(line)
    for n in sizes:
        r = rows[n]
        quad = r["contact"] + r["vision+relay"]
        print(
            f"N = L = {n}: pairwise pieces (contact + vision/relay) {quad / r['env step']:.0%} of the env step "
            f"(geometry {r['geometry'] / r['env step']:.0%}); env step {r['env step'] / r['tier2 trial']:.0%} of "
            f"a Tier II training game; Tier I independent / shared {r['tier1 independent'] / r['tier1 shared']:.0f}x"
        )


if __name__ == "__main__":
    main()
