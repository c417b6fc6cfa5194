"""K training draws as one study against K one-draw studies run one after another, in one run.

Both sides are whole ``rayso sweep`` processes from empty folders on this machine, on a reduced
quick recipe (``--tier1-games`` Tier I games, ``--tier2-games`` Tier II games per setting, the
quick grids and held-out games), so that the line runs in minutes:

    baseline   K one-draw studies, each ``rayso sweep`` with the Tier I seed of draw k and the Tier
               II seeds of draw k (the same work as draw k of the draws study), one after another
    draws      ``rayso sweep --draws K``: the draws' workers trained at once, each draw's grids
               and evaluation as soon as its workers are out, then the study of all draws and
               its report

Prints the wall seconds of each side and their ratio (the target: at most 0.6), and writes
``bench/draws.json`` (or ``--json``).

    python bench/draws.py [--draws 3] [--tier1-games 600] [--tier2-games 600]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from rayso.common.config import config_path
from rayso.common.grids import load_grid
from rayso.common.io import write_json
from rayso.common.seeding import draw_seed
from rayso.tier1.config import Tier1Config

REPO = Path(__file__).resolve().parent.parent


def write_config(root: Path, tier1_games: int, tier2_games: int, draw: int | None) -> Path:
    """A copy of the sweep's configs under ``root`` whose ``bench`` profile is the quick one at the
    given budgets; ``draw`` set: that one draw's study as a one-draw study (its Tier I seed and
    its grids' Tier II seeds)."""
    cfg_dir = root / "configs"
    cfg_dir.mkdir(parents=True)
    base_seed = Tier1Config.load("quick").tier1.seed
    for name in ("weight_ratio", "costs"):
        body = yaml.safe_load(config_path(f"{name}.yaml").read_text())
        bench = {"extends": "quick"}
        if draw is not None:
            bench["seeds"] = [draw_seed(s, draw) for s in load_grid(name, "quick").seeds]
        body["profiles"]["bench"] = bench
        (cfg_dir / f"{name}.yaml").write_text(yaml.safe_dump(body))
    body = yaml.safe_load(config_path("sweep.yaml").read_text())
    tier1 = {"tier1": {"games": tier1_games, "checkpoint_games": tier1_games}}
    if draw is not None:
        tier1["tier1"]["seed"] = base_seed + draw
    body["profiles"]["bench"] = {
        "extends": "quick",
        "results": str(root / "results"),
        "checkpoints": str(root / "checkpoints"),
        "tier1": {"overrides": tier1},
        "tier2": {"overrides": {"tier2": {"games": tier2_games}}},
    }
    path = cfg_dir / "sweep.yaml"
    path.write_text(yaml.safe_dump(body))
    return path


def timed_sweep(config: Path, *extra: str) -> float:
    t0 = time.time()
    cmd = [sys.executable, "-m", "rayso.cli", "sweep", "--profile", "bench", "--config", str(config), *extra]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"bench/draws.py: `{' '.join(cmd)}` failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return time.time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=3)
    ap.add_argument("--tier1-games", type=int, default=600)
    ap.add_argument("--tier2-games", type=int, default=600)
    ap.add_argument("--json", default=str(REPO / "bench" / "draws.json"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="rayso_bench_draws_") as tmp:
        tmp = Path(tmp)
        alone = [
            timed_sweep(write_config(tmp / f"alone_{k}", args.tier1_games, args.tier2_games, k), "--draws", "1")
            for k in range(args.draws)
        ]
        together = timed_sweep(write_config(tmp / "draws", args.tier1_games, args.tier2_games, None), "--draws",
                               str(args.draws))  # fmt: skip
    row = {
        "draws": args.draws,
        "tier1_games": args.tier1_games,
        "tier2_games": args.tier2_games,
        "one_draw_studies_s": [round(t, 1) for t in alone],
        "baseline_s": round(sum(alone), 1),
        "draws_s": round(together, 1),
        "ratio": round(together / sum(alone), 3),
    }
    print(
        f"{args.draws} one-draw studies one after another (baseline): {row['baseline_s']:.0f} s "
        f"({', '.join(f'{t:.0f}' for t in alone)})\n"
        f"--draws {args.draws} as one study:                      {row['draws_s']:.0f} s\n"
        f"ratio draws / baseline: {row['ratio']:.3f} (target <= 0.6)"
    )
    write_json(args.json, row)


if __name__ == "__main__":
    main()
