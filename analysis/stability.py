"""How stable a study's learning is across its training draws: for ``rayso compare``.

The paper's argument against joint learning is that it "can be quite unstable" (design.md §3.4).
Across draws, at each shared setting, a study's stability is read three ways:

- the **spread** of the learned manager's held-out mean score over the draws: its standard
  deviation and its interquartile range (the draws' mean and IQM beside them);
- the **draws that fail to learn**, by the threshold design.md §3.4 states before the runs: the
  learned manager does not beat random there, i.e. the paired 95% CI over the held-out games of
  learned − random (summary.csv's ``diff_random_ci_high``) does not lie below 0;
- the **learning curves** (curves.csv: each trial's training-game score per iteration), drawn
  over the games both tiers have played since training began: a two-tier manager's curve starts
  after its workers' Tier I games, a joint run's at 0. The line is the mean over draws, the band
  the interquartile range over draws, each draw a thin line.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analysis.draws import DRAW  # noqa: E402
from rayso.common import stats  # noqa: E402
from rayso.common.io import atomic_write  # noqa: E402

CURVES_FIGURE = "curves_compare.png"


def spread(summary: pd.DataFrame, trials: dict[int, str]) -> dict[str, float]:
    """The learned manager's held-out mean score over the draws at one setting (``trials``: draw ->
    the setting's trial there): draws, mean, IQM, sd, IQR, and how many draws fail to learn."""
    learned = summary[summary["manager"] == "learned"]
    rows = [learned[(learned[DRAW] == d) & (learned["trial"] == t)].iloc[0] for d, t in sorted(trials.items())]
    scores = np.array([float(r["score"]) for r in rows])
    failed = [d for d, r in zip(sorted(trials), rows) if not float(r["diff_random_ci_high"]) < 0.0]
    q25, q75 = np.percentile(scores, [25, 75])
    return {
        "draws": len(scores),
        "mean": float(scores.mean()),
        "iqm": stats.iqm(scores),
        "sd": float(scores.std(ddof=1)) if len(scores) > 1 else 0.0,
        "iqr": float(q75 - q25),
        "failed": len(failed),
        "failed_draws": failed,
    }


def training_curves(curves: pd.DataFrame | None, trials: dict[int, str]) -> pd.DataFrame | None:
    """(games since training began, draw) -> training-game score at one setting, or None."""
    if curves is None or not len(curves):
        return None
    frames = []
    for d, t in trials.items():
        c = curves[(curves[DRAW] == d) & (curves["trial"] == t)]
        if not len(c):
            return None
        frames.append(pd.DataFrame({"games": c["games"] + c["workers_games_before"], DRAW: d,
                                    "score": -c["episode_return_mean"]}))  # fmt: skip
    wide = pd.concat(frames).pivot_table(index="games", columns=DRAW, values="score")
    return wide.dropna()


def draw_curves(named: list[tuple[str, pd.DataFrame]], setting: str, out: Path) -> Path | None:
    """The studies' learning curves at one setting on one figure; None when none has curves."""
    named = [(n, c) for n, c in named if c is not None and len(c)]
    if not named:
        return None
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, (name, wide) in enumerate(named):
        x, y = wide.index.to_numpy(), wide.to_numpy()
        color = f"C{i}"
        for column in y.T:
            ax.plot(x, column, color=color, lw=0.4, alpha=0.35)
        q25, q75 = np.percentile(y, [25, 75], axis=1)
        ax.fill_between(x, q25, q75, color=color, alpha=0.25, lw=0)
        ax.plot(x, y.mean(axis=1), color=color, lw=1.8, label=f"{name}: mean of {y.shape[1]} draws, IQR band")
    ax.set_xlabel("games played since training began (Tier I, then Tier II; or the joint run)")
    ax.set_ylabel("training-game score (lower is better)")
    ax.set_title(f"Learning curves of the manager at {setting}", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = atomic_write(out / CURVES_FIGURE, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)
    return Path(path)
