"""Tier II's one engine against the two it replaced: training seconds per setting, in one run.

Baseline, measured in the same run from a source tree of the commit before the one engine (a
``git worktree``, passed as ``--baseline``): at K = 1 its one-setting trial (``tier2.train``:
RLlib's DQN on a one-module Learner step), at K > 1 its hand-written population loop
(``tier2.bundle.train_bundle``). Against it: ``tier2.train.train_members`` of the same K settings.

    git worktree add --detach /tmp/rayso_before <commit before the one engine>
    python bench/tier2_engine.py --baseline /tmp/rayso_before [--profile paper] [--games 640]
                                 [--sizes 1 6] [--repeats 3]

Each measurement is its own process (fresh imports; the baseline's from its tree, first on
PYTHONPATH), baseline and new alternated ``--repeats`` times, so a drift of the shared machine's
speed falls on both. Timed inside the process, in its CPU time (training is single-threaded; CPU
time is what other jobs on the shared machine change least): the training call only (building
the RLlib run included, Ray's start and the imports not), at ``--games`` and at twice that.
Printed per K, per setting: the whole call at 2 x ``--games``, and the marginal cost per game
between the two budgets, which is what a paper trial (30,000 games) is made of; new / baseline
as the median of the pairwise ratios. Workers ``random_init``: Tier I networks of the profile's
shape, untrained (a worker forward costs what a trained one costs).

``--updates N`` first times the part that is most of a paper trial, the gradient update, inside
this one process: the baseline's stacked update (its ``StackedDQNStep``, loaded from its tree)
against the Tier II Learner's ``stacked_update``, at each K on the same batches, alternated, best
of 5 rounds of N updates each in CPU time.

``--scores 1,2,3`` compares what the two engines learn instead (a long run: not for ``make bench``):
per Tier II seed, the K settings trained once by each (K = 1 through the baseline's one-setting
trial, K > 1 through its population loop), every manager on the same ``--eval-games`` held-out
games at its setting; printed per (setting, seed) the paired score difference new - baseline with
its 95% CI, and over all of them the mean difference with a 95% t-interval (the unit is a
training run: two runs of one setting differ by their seeds' luck).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WEIGHTS = (1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 0.5, 0.2, 0.1, 3.0)  # member k's w (costs as configured)


def child(
    engine: str, k: int, games: int, profile: str, seed: int = 0, keep: Path | None = None, workers: str = "random_init"
) -> dict:
    """One training run in this process: ``engine`` is ``new`` or ``baseline``; ``keep``: where the
    managers stay (``m<i>/``), else a temporary folder."""
    import ray

    from rayso.tier2 import train as tier2
    from rayso.tier2.config import Tier2Config

    cfgs = [Tier2Config.load(profile, overrides={"w": WEIGHTS[i], "games": games, "seed": seed}) for i in range(k)]
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    with tempfile.TemporaryDirectory(prefix="rayso_bench_") as tmp:
        outs = [Path(keep or tmp) / f"m{i}" for i in range(k)]
        t0, c0 = time.perf_counter(), time.process_time()
        if engine == "new":
            tier2.train_members(cfgs, workers, outs)
        elif k == 1:
            tier2.train(cfgs[0], workers, outs[0], progress=False)
        else:
            from rayso.tier2.bundle import train_bundle  # only in the baseline's tree

            train_bundle(cfgs, workers, outs)
        train_s, cpu_s = time.perf_counter() - t0, time.process_time() - c0
        games_trained = json.loads((outs[0] / "tier2.json").read_text())["games_trained"]
    ray.shutdown()
    return {"train_s": train_s, "cpu_s": cpu_s, "games_trained": games_trained}


def scores(args) -> None:
    """``--scores``: new - baseline held-out scores per (setting, seed), and pooled (docstring)."""
    import numpy as np
    import scipy.stats

    from rayso.common import stats
    from rayso.common.seeding import EVAL_SEED_BASE
    from rayso.tier2.config import Tier2Config
    from rayso.tier2.evaluate import evaluate
    from rayso.tier2.manager_env import resolve_workers
    from rayso.tier2.managers import make_manager

    k, diffs = args.sizes[-1], []
    root = Path(tempfile.mkdtemp(prefix="rayso_scores_"))
    for seed in [int(x) for x in args.scores.split(",")]:
        dirs = {}
        for engine, tree in (("baseline", args.baseline.resolve()), ("new", ROOT)):
            out = root / f"{engine}_{seed}"
            env = {**os.environ, "PYTHONPATH": str(tree)}
            cmd = [sys.executable, str(Path(__file__).resolve()), "--child", engine, "--k", str(k), "--games",
                   str(args.games), "--profile", args.profile, "--seed", str(seed), "--keep", str(out),
                   "--workers", args.workers]  # fmt: skip
            done = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                raise SystemExit(f"{engine} seed {seed} failed:\n{done.stderr[-3000:]}")
            dirs[engine] = out
        for i in range(k):
            cfg = Tier2Config.load(args.profile, overrides={"w": WEIGHTS[i], "seed": seed})
            managers = {e: make_manager("learned", checkpoint=dirs[e] / f"m{i}") for e in ("new", "baseline")}
            games, _ = evaluate(managers, resolve_workers(args.workers, cfg.env), cfg.env, args.eval_games,
                                EVAL_SEED_BASE)  # fmt: skip
            ci = stats.paired_diff(games, "new", "baseline")
            diffs.append(ci.mean)
            print(f"  seed {seed} w={WEIGHTS[i]:g}: new - baseline {ci.mean:+.2f} [{ci.low:+.2f}, {ci.high:+.2f}]",
                  flush=True)  # fmt: skip
    d = np.array(diffs)
    half = scipy.stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
    print(f"pooled over {len(d)} training runs: new - baseline {d.mean():+.2f} [{d.mean() - half:+.2f}, "
          f"{d.mean() + half:+.2f}]")  # fmt: skip


def baseline_stacked_step(tree: Path):
    """The baseline's ``stacked_dqn`` module, loaded from its file (its loss import pointed at
    today's ``dqn_loss``, the same function; ``bench`` is not a package, so no name clashes)."""
    import importlib.util
    import types

    from rayso.algorithms.dqn.torch import dqn_loss

    shim = types.ModuleType("rayso.algorithms.dqn.torch.dqn_step")
    shim.dqn_losses = dqn_loss.dqn_losses
    sys.modules.setdefault("rayso.algorithms.dqn.torch.dqn_step", shim)
    spec = importlib.util.spec_from_file_location(
        "baseline_stacked_dqn", tree / "rayso/algorithms/dqn/torch/stacked_dqn.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _batches(rng, k: int, batch_size: int, obs_dim: int) -> list[dict]:
    """Four stacked batches (K, B, ...) of random transitions."""
    import numpy as np

    out = []
    for _ in range(4):
        rows = [
            {
                "obs": rng.normal(size=(batch_size, obs_dim)).astype(np.float32),
                "new_obs": rng.normal(size=(batch_size, obs_dim)).astype(np.float32),
                "actions": rng.integers(0, 4, batch_size),
                "rewards": rng.normal(size=batch_size).astype(np.float32),
                "terminateds": rng.random(batch_size) < 0.02,
                "n_step": np.ones(batch_size, np.float32),
                "weights": np.ones(batch_size, np.float32),
            }
            for _ in range(k)
        ]
        out.append({key: np.stack([r[key] for r in rows]) for key in rows[0]})
    return out


def update_ratio(old, cfg, k: int, updates: int) -> dict[str, float]:
    """ms per setting-update at K of the baseline's stacked step and the Tier II Learner, both
    from the same initial weights on the same batches (best of 5 alternated rounds)."""
    import dataclasses

    import numpy as np
    import torch

    from rayso.tier2.manager_env import RANDOM_INIT
    from rayso.tier2.train import build_dqn_config

    d = cfg.dqn
    cfgs = [dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, weight=WEIGHTS[i])) for i in range(k)]
    learner = build_dqn_config(cfgs, RANDOM_INIT).build_learner()
    modules = [learner.module[mid] for mid in learner.mids]
    targets = [torch.nn.Sequential(*(t for _, t in m.get_target_network_pairs())) for m in modules]
    step = old.StackedDQNStep(old.StackedQ.from_modules(modules), old.StackedQ.from_modules(targets), lr=d.lr,
                              gamma=d.gamma, double_q=d.double_q, grad_clip=d.grad_clip,
                              target_update_steps=d.target_update_steps, tau=d.tau)  # fmt: skip
    batches = _batches(np.random.default_rng(0), k, d.batch_size, cfg.env.manager_obs_dim)
    stamp = iter(range(10, 10**9, 10))  # env steps: target copies on both rules as in a run
    paths = {
        "baseline": lambda i: step.step(batches[i % 4], next(stamp)),
        "new": lambda i: learner.stacked_update(batches[i % 4], {"num_env_steps_sampled_lifetime": next(stamp)}),
    }
    best = {name: float("inf") for name in paths}
    for _ in range(5):
        for name, fn in paths.items():
            for i in range(10):
                fn(i)
            t0 = time.process_time()
            for i in range(updates):
                fn(i)
            best[name] = min(best[name], 1e3 * (time.process_time() - t0) / (updates * k))
    return best


def update_ratios(args) -> None:
    """``--updates``: ms per setting-update, baseline's stacked step vs the Tier II Learner."""
    import torch

    from rayso.tier2.config import Tier2Config

    torch.set_num_threads(1)
    old = baseline_stacked_step(args.baseline.resolve())
    cfg = Tier2Config.load(args.profile)
    for k in args.sizes:
        best = update_ratio(old, cfg, k, args.updates)
        print(f"  K = {k:2d} update, ms per setting: baseline's stacked step {best['baseline']:.3f}  "
              f"Tier II Learner {best['new']:.3f}  new / baseline {best['new'] / best['baseline']:.3f}",
              flush=True)  # fmt: skip


def measure(engine: str, tree: Path, k: int, games: int, args) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", engine, "--k", str(k), "--games",
           str(games), "--profile", args.profile]  # fmt: skip
    # Run from the tree itself: `import rayso` must resolve to it (checked in the child's output).
    out = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{engine} K={k} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, help="source tree of the commit before the one engine")
    parser.add_argument("--profile", default="paper")
    parser.add_argument("--games", type=int, default=640, help="training games per setting")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 6], help="settings K per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--updates", type=int, default=0, help="also time N updates per round in-process")
    parser.add_argument("--scores", default=None, help="comma-separated Tier II seeds: compare learned scores")
    parser.add_argument("--workers", default="random_init", help="Tier I workers (--scores: a Tier I folder or greedy)")
    parser.add_argument("--eval-games", type=int, default=500, help="held-out games per manager (--scores)")
    parser.add_argument("--child", choices=("new", "baseline"), help=argparse.SUPPRESS)
    parser.add_argument("--k", type=int, default=1, help=argparse.SUPPRESS)
    parser.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--keep", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        import rayso

        result = child(args.child, args.k, args.games, args.profile, args.seed, args.keep, args.workers)
        print(json.dumps({**result, "rayso": str(Path(rayso.__file__).parent.parent)}))
        return
    if args.baseline is None or not (args.baseline / "rayso" / "tier2" / "bundle.py").is_file():
        raise SystemExit("`--baseline` must be a source tree of the commit before the one engine (with its bundle.py)")
    if args.scores:
        scores(args)
        return
    if args.updates:
        print(f"Tier II update ({args.profile} sizes), one torch thread, CPU time, best of 5 rounds of {args.updates}")
        update_ratios(args)
    if args.repeats < 1:
        return
    G = args.games
    print(f"Tier II training, {args.profile} profile at {G} and {2 * G} games per setting, random_init workers, "
          f"CPU time; baseline {args.baseline.resolve()}, {args.repeats} alternating repeats")  # fmt: skip
    rows = {}
    for k in args.sizes:
        runs = {"baseline": [], "new": []}  # per repeat: (cpu at G, cpu at 2G, games at G, games at 2G)
        for _ in range(args.repeats):
            for engine, tree in (("baseline", args.baseline.resolve()), ("new", ROOT)):
                short, full = measure(engine, tree, k, G, args), measure(engine, tree, k, 2 * G, args)
                if {short["rayso"], full["rayso"]} != {str(tree)}:
                    raise SystemExit(f"imported the wrong tree for {engine}: {short['rayso']}, {full['rayso']}")
                runs[engine].append((short["cpu_s"], full["cpu_s"], short["games_trained"], full["games_trained"]))
        if {r[2:] for r in runs["baseline"]} != {r[2:] for r in runs["new"]}:
            raise SystemExit(f"K={k}: the engines trained different games: {runs}")
        whole = {e: [r[1] / k for r in rs] for e, rs in runs.items()}
        marginal = {e: [1e3 * (r[1] - r[0]) / (k * (r[3] - r[2])) for r in rs] for e, rs in runs.items()}
        name = "one-setting trial (RLlib DQN)" if k == 1 else f"population loop, K = {k}"
        rows[k] = {"whole_s": whole, "marginal_ms_per_game": marginal}
        for label, unit, data in (
            (f"whole call, {runs['new'][0][3]} games", "s", whole),
            ("marginal per game", "ms", marginal),
        ):
            ratios = [x / y for x, y in zip(data["new"], data["baseline"])]
            rows[k][f"ratio_{unit}"] = statistics.median(ratios)
            print(f"  K = {k:2d} {label:<24} per setting, baseline ({name}) {statistics.median(data['baseline']):8.2f} "
                  f"{unit}  new {statistics.median(data['new']):8.2f} {unit}  new / baseline "
                  f"{statistics.median(ratios):.3f} (pairs: {', '.join(f'{r:.3f}' for r in ratios)})",
                  flush=True)  # fmt: skip
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
