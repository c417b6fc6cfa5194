"""A Tier II bundle against one-setting trials: training time per setting and the managers' scores.

Baseline, in the same run: four one-setting trials (``tier2.train``, RLlib's DQN, one after the
other in one Ray session). Against it: the same four settings as one bundle
(``tier2.bundle.train_bundle``). Each manager then plays the same held-out games at its own
setting; the paired per-game score difference (bundle - trial) is printed with its 95% CI.

    python bench/tier2_bundle.py [--profile quick] [--games 3000] [--workers coordinated] [--eval-games 500]
                                 [--seeds 0]

The members' random streams are not the trials' (RLlib seeds its own), so the pairs compare two
training runs of one setting: expect differences of the size seed-to-seed noise makes. With
several ``--seeds`` (one bundle and four trials per seed), the last line pools the training runs:
the mean over (setting, seed) of the score difference, with a 95% t-interval over those runs,
which is the comparison that can tell a bias of the bundle from one seed's luck.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import ray
import scipy.stats

from rayso.common import stats
from rayso.common.seeding import EVAL_SEED_BASE
from rayso.tier2 import train as tier2
from rayso.tier2.bundle import train_bundle
from rayso.tier2.config import Tier2Config
from rayso.tier2.evaluate import evaluate
from rayso.tier2.manager_env import resolve_workers
from rayso.tier2.managers import make_manager

SETTINGS = ((1.0, 0.2, 0.1), (1.0, 0.5, 0.1), (1.0, 0.1, 0.5), (10.0, 0.2, 0.1))  # (w, c_v, c_c)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="quick")
    parser.add_argument("--games", type=int, default=3000)
    parser.add_argument("--workers", default="coordinated")
    parser.add_argument("--eval-games", type=int, default=500)
    parser.add_argument("--seeds", default="0", help="comma-separated Tier II seeds, one bundle each")
    args = parser.parse_args()
    runs = []
    for seed in [int(x) for x in args.seeds.split(",")]:
        runs += compare(args, seed)
    if len(runs) > 1:
        diffs = np.array(runs)
        half = scipy.stats.t.ppf(0.975, len(diffs) - 1) * diffs.std(ddof=1) / np.sqrt(len(diffs))
        print(f"pooled over {len(diffs)} training runs (settings x seeds): bundle - trial {diffs.mean():+.2f} "
              f"[{diffs.mean() - half:+.2f}, {diffs.mean() + half:+.2f}]")  # fmt: skip


def compare(args, seed: int) -> list[float]:
    """One bundle and four trials at ``seed``: timings and paired scores; the mean differences."""
    cfgs = [
        Tier2Config.load(args.profile, overrides={"w": w, "vision_cost": cv, "comm_cost": cc, "seed": seed,
                                                  "games": args.games})
        for w, cv, cc in SETTINGS
    ]  # fmt: skip
    root = Path(tempfile.mkdtemp(prefix="rayso_bundle_"))
    t0 = time.perf_counter()
    outcome = train_bundle(cfgs, args.workers, [root / f"bundle_{k}" for k in range(len(cfgs))])
    if outcome.failed:
        raise SystemExit(f"bundle members stopped: {outcome.failed}")
    bundle = [outcome.trained[k] for k in range(len(cfgs))]
    bundle_s = time.perf_counter() - t0
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    t0 = time.perf_counter()
    trials = [tier2.train(c, args.workers, root / f"trial_{k}", progress=False) for k, c in enumerate(cfgs)]
    trials_s = time.perf_counter() - t0
    ray.shutdown()
    print(f"seed {seed}: {len(cfgs)} settings x {args.games} games ({args.profile}, workers {args.workers}): training "
          f"{bundle_s / len(cfgs):.1f} s per setting in a bundle, {trials_s / len(cfgs):.1f} s per one-setting trial "
          f"(ratio {bundle_s / trials_s:.2f})")  # fmt: skip
    workers = resolve_workers(args.workers, cfgs[0].env)
    diffs = []
    for (w, cv, cc), cfg, b, t in zip(SETTINGS, cfgs, bundle, trials):
        managers = {"bundle": make_manager("learned", checkpoint=b), "trial": make_manager("learned", checkpoint=t)}
        games, _ = evaluate(managers, workers, cfg.env, args.eval_games, EVAL_SEED_BASE)
        ci = stats.paired_diff(games, "bundle", "trial")
        means = games.groupby("manager")["score"].mean()
        verdict = "differs" if ci.low > 0 or ci.high < 0 else "no difference decided"
        print(f"  w={w:g} c_v={cv:g} c_c={cc:g}: score bundle {means['bundle']:.2f}, trial {means['trial']:.2f}, "
              f"bundle - trial {ci.mean:+.2f} [{ci.low:+.2f}, {ci.high:+.2f}]: {verdict}")  # fmt: skip
        diffs.append(ci.mean)
    return diffs


if __name__ == "__main__":
    main()
