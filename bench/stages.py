"""Every stage of the study against its floor, side by side in one run: ``make bench``.

Each row is measured in this run, on this machine, next to the floor it is judged against:

    sgemm                  one torch thread's fp32 rate on a 1024^3 product: the core's arithmetic
    env step               rayso's batched env (256 worlds) vs its bare core (physics, view, regret, cost)
    Tier I update          the fast path (RLlib learner, flat replay) vs the pure-torch stacked floor
    Tier I game            a real RLlib iteration of the paper profile, per game, at 1 and 2 torch
                           threads (wall), split into sampling (env runner), replay add, replay
                           sample, update and checkpoint; vs the floor's updates per game
    Tier II update K       RLlib's own one-module update (``Learner.update``) and the Tier II
                           Learner's update per setting at K = 1 and each bundle size; as a share
                           of sgemm and against RLlib's
    Tier II sampling K     per setting-game: a one-setting run (K = 1) and a K-bundle (shared
                           worker forward, stacked Q), both the one engine
    Tier II evaluation K   1,000 held-out games (learned + random) per setting: alone and batched
    Tier II trial K        a paper trial per setting, from the parts above and the paper schedule
                           (games, updates): K = 1 against a K-bundle's

Single-threaded rows use this process's CPU time, so other jobs on the machine cost them little;
the env rows use wall time. Writes ``bench/results.json`` (or ``--json``) and prints the table.

    python bench/stages.py [--sizes 4 8 11] [--updates 100] [--json bench/results.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from env_throughput import rayso_core, rayso_vector
from tier1_update import FloorStacked, build_algo, fill, floor_batch, real_iteration
from tier2_stacked import rllib_update_ms, stacked_ms
from tier2_throughput import sgemm_gflops, trial_schedule, update_flops

from rayso.common.io import write_json
from rayso.common.seeding import EVAL_SEED_BASE
from rayso.env.config import EnvConfig
from rayso.tier2.config import Tier2Config
from rayso.tier2.evaluate import evaluate, evaluate_bundle
from rayso.tier2.manager_env import RANDOM_INIT, resolve_workers
from rayso.tier2.managers import LearnedManager, RandomManager
from rayso.tier2.train import manager_module_spec, read_run_info, train_members

cpu = time.process_time


def tier1_game(fill_steps: int, threads: int) -> dict[str, float]:
    """Wall ms per game of a real paper-profile RLlib iteration at ``threads`` torch threads,
    split by the calls timed in place, with the floor update timed beside each update (at the
    same thread count); and a Tune checkpoint's save (replay included) per game at the paper's
    ``tier1.checkpoint_games``, the replay filled to ``fill_steps``."""
    import ray

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    algo, cfg = build_algo(True)
    fill(algo, True, fill_steps)
    torch.set_num_threads(threads)
    algo.train()  # books the fill; the next iteration samples and updates at the paper's ratio
    floor, batch = FloorStacked(), floor_batch()

    def floor_step(k):
        t0 = time.perf_counter()
        floor.update(*batch)
        return 0.0, time.perf_counter() - t0

    it = real_iteration(algo, True, floor_step)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        algo.save_to_path(tmp)
        save_s = time.perf_counter() - t0
    algo.stop()
    ray.shutdown()
    torch.set_num_threads(1)
    games = algo.config.min_sample_timesteps_per_iteration // cfg.env.max_steps  # games of one iteration
    wall = it["wall"] - it["updates"] * it["floor"]  # the floor steps timed inside are not the run's
    per_game = lambda s: 1e3 * s / games  # noqa: E731
    sample = per_game(it["updates"] * it["sample"])
    update = per_game(it["updates"] * it["update"])
    add = per_game(it["rl_add"]) if np.isfinite(it["rl_add"]) else 0.0
    return {
        "threads": threads,
        "games": games,
        "updates": it["updates"],
        "game_ms": per_game(wall),
        "replay_sample_ms": sample,
        "update_ms": update,
        "replay_add_ms": add,
        "sampling_and_rest_ms": per_game(wall) - sample - update - add,
        "checkpoint_ms": 1e3 * save_s / cfg.tier1.checkpoint_games,
        "checkpoint_replay_steps": fill_steps,
        "floor_ms": per_game(it["updates"] * it["floor"]),
        "floor_update_ms": 1e3 * it["floor"],
        "fast_update_ms": 1e3 * it["update"],
    }


def tier2_sampling(cfg: Tier2Config, sizes: list[int], games: int) -> dict[int, float]:
    """ms of sampling per setting-game of a K-setting run (K = 1: one setting), learning held off
    (the run's own sampling timer)."""
    import ray

    quiet = dataclasses.replace(cfg, dqn=dataclasses.replace(cfg.dqn, learning_starts=10**9),
                                tier2=dataclasses.replace(cfg.tier2, games=games))  # fmt: skip
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
        for k in [1, *sizes]:
            cfgs = [dataclasses.replace(quiet, env=dataclasses.replace(quiet.env, weight=float(i + 1)),
                                        tier2=dataclasses.replace(quiet.tier2, seed=i)) for i in range(k)]  # fmt: skip
            dirs = [Path(tmp) / f"b{k}_{i}" for i in range(k)]
            train_members(cfgs, RANDOM_INIT, dirs)
            timers = read_run_info(dirs[0])["timers"]
            out[k] = 1e3 * timers["sample_s"] / (games * k)
        ray.shutdown()
    return out


def tier2_evaluation(cfg: Tier2Config, sizes: list[int], games: int) -> dict[int, float]:
    """CPU ms per setting of ``games`` held-out games (learned + random): alone, and batched."""
    workers = resolve_workers(RANDOM_INIT, cfg.env)
    out = {}
    for k in [1, *sizes]:
        envs = [dataclasses.replace(cfg.env, weight=float(i + 1)) for i in range(k)]
        learned = []
        for i in range(k):
            torch.manual_seed(i)
            learned.append(LearnedManager(manager_module_spec(cfg).build()))
        t0 = cpu()
        if k == 1:
            evaluate({"learned": learned[0], "random": RandomManager(0)}, workers, envs[0], games, EVAL_SEED_BASE)
        else:
            evaluate_bundle(learned, envs, workers, games, EVAL_SEED_BASE, shared={"random": RandomManager(0)})
        out[k] = 1e3 * (cpu() - t0) / k
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 8, 11], help="bundle sizes K to measure")
    parser.add_argument("--updates", type=int, default=100, help="updates per Tier II update timing (best of 3)")
    parser.add_argument("--fill", type=int, default=100_000, help="env steps in Tier I's replay before timing")
    parser.add_argument("--sample-games", type=int, default=256, help="games of the Tier II sampling rows")
    parser.add_argument("--json", default=str(Path(__file__).with_name("results.json")))
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = Tier2Config.load("paper")
    t_start = time.time()
    rows: list[dict] = []

    def row(stage, value, unit, floor=None, floor_name="", ratio=None, target="", verdict=""):
        rows.append({"stage": stage, "value": value, "unit": unit, "floor": floor, "floor_name": floor_name,
                     "ratio": ratio, "target": target, "verdict": verdict})  # fmt: skip

    peak = sgemm_gflops()
    row("sgemm (1 thread, 1024^3)", peak, "GFLOP/s")
    env = EnvConfig()
    vec, core = rayso_vector(2.0, env, 256), rayso_core(2.0, env, 256)
    row("env step (256 worlds)", 1e6 / vec, "us/world-step", 1e6 / core, "bare core", core / vec)

    tier1 = {t: tier1_game(args.fill, t) for t in (1, 2)}
    for t, t1 in tier1.items():
        threads = f"{t} thread{'s' * (t > 1)}"
        update, floor = t1["fast_update_ms"], t1["floor_update_ms"]
        row(f"Tier I update (fast path, {threads})", update, "ms", floor, "stacked pure-torch floor", update / floor)
        game = t1["game_ms"] + t1["checkpoint_ms"]
        ratio = game / t1["floor_ms"]
        verdict = "met" if ratio <= 1.25 else "not met"
        row(f"Tier I game ({threads}, wall)", game, "ms/game", t1["floor_ms"], "its updates at the floor", ratio,
            "<= 1.25", verdict)  # fmt: skip
        for part in ("sampling_and_rest_ms", "replay_add_ms", "replay_sample_ms", "update_ms", "checkpoint_ms"):
            row(f"  of which {part[:-3].replace('_', ' ')}", t1[part], "ms/game")
    best_t = min(tier1, key=lambda t: tier1[t]["game_ms"] + tier1[t]["checkpoint_ms"])
    minutes = 30_000 * (tier1[best_t]["game_ms"] + tier1[best_t]["checkpoint_ms"]) / 6e4
    row(f"Tier I paper run (30,000 games, {best_t} thread(s))", minutes, "min", None, "", None, "<= 30",
        "met" if minutes <= 30 else "not met")  # fmt: skip

    flops = update_flops(cfg)
    today = rllib_update_ms(cfg, args.updates)
    row("Tier II update (RLlib's Learner.update)", today, "ms/setting", 1e3 * flops / (peak * 1e9), "sgemm rate",
        today / (1e3 * flops / (peak * 1e9)))  # fmt: skip
    update = {}
    for k in [1, *args.sizes]:
        update[k] = stacked_ms(cfg, k, max(20, args.updates // k)) / k
        share = flops / (update[k] / 1e3) / 1e9 / peak
        speed = today / update[k]
        row(f"Tier II update K={k} (stacked)", update[k], "ms/setting", 1e3 * flops / (peak * 1e9), "sgemm rate",
            update[k] / (1e3 * flops / (peak * 1e9)), ">= 60% sgemm, >= 2x RLlib's",
            f"{share:.0%} sgemm, {speed:.2f}x: " + ("met" if share >= 0.6 and speed >= 2 else "not met"))  # fmt: skip

    sample = tier2_sampling(cfg, args.sizes, args.sample_games)
    for k, ms in sample.items():
        row(f"Tier II sampling K={k}", ms, "ms/setting-game", sample[1], "K = 1", ms / sample[1])
    evals = tier2_evaluation(cfg, args.sizes, 1000)
    for k, ms in evals.items():
        row(f"Tier II evaluation K={k} (1,000 games)", ms, "ms/setting", evals[1], "alone", ms / evals[1])

    steps, updates = trial_schedule(cfg)
    games = steps // cfg.env.max_steps
    trial = {k: (games * sample[k] + updates * update[k] + evals[k]) / 1e3 for k in [1, *args.sizes]}
    for k, s in trial.items():
        r = s / trial[1]
        row(f"Tier II paper trial K={k} (from parts)", s, "s/setting", trial[1], "K = 1", r,
            "<= 0.5" if k > 1 else "", ("met" if r <= 0.5 else "not met") if k > 1 else "")  # fmt: skip
    best = min(args.sizes, key=lambda k: trial[k])

    machine = {
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "load_average_1m_at_end": round(os.getloadavg()[0], 2),
        "torch": torch.__version__,
        "torch_threads": 1,
    }
    cpu_model = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")),
                     None) if os.path.exists("/proc/cpuinfo") else None  # fmt: skip
    machine["cpu"] = cpu_model or machine["cpu"]
    result = {
        "machine": machine,
        "wall_s": round(time.time() - t_start, 1),
        "paper_trial": {"games": games, "updates": updates},
        "best_bundle_size": best,
        "tier1": tier1,
        "rows": rows,
    }
    write_json(Path(args.json), result)
    print(f"rayso stages against their floors ({machine['cpu']}, {machine['cores']} cores, torch {torch.__version__}, "
          f"1 thread; load {machine['load_average_1m_at_end']}; {result['wall_s']:.0f} s)")  # fmt: skip
    print(f"{'stage':<42} {'value':>9} {'unit':<16} {'floor':>9}  {'ratio':>6}  {'target':<26} verdict")
    for r in rows:
        floor = f"{r['floor']:9.3g}" if r["floor"] is not None else " " * 9
        ratio = f"{r['ratio']:6.2f}" if r["ratio"] is not None else " " * 6
        print(f"{r['stage']:<42} {r['value']:9.3g} {r['unit']:<16} {floor}  {ratio}  {r['target']:<26} {r['verdict']}")
    print(f"floors: {', '.join(sorted({r['floor_name'] for r in rows if r['floor_name']}))}")
    print(f"best bundle size for a paper trial: K = {best} ({trial[best] / trial[1]:.2f} of a K = 1 run per setting)")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
