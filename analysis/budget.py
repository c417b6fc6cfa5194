"""Whether a study's Tier II budget is enough: the end of each trial's training curve (curves.csv).

A trial's curve is its training-game score (``-episode_return_mean``, a loss: lower is better) at
each Tier II iteration. Its **late change** is the score averaged over the last quarter of the
curve's points minus the same average over the quarter before (with the quick and the paper's
epsilon schedules both quarters lie after the exploration ends). Negative: the manager was still
getting better when its games ran out. Beside it, the run's **improvement**: the first quarter's
score minus the last quarter's, so that a late change can be read as a share of what the run
learned.

Per grid and over all of a study's trials, the late change is the mean over the trials: with
several draws, the mean over draws of each draw's trial mean, with the stratified bootstrap CI
over draws and their trials (``analysis.across.band``); with one draw, the t CI over its trials.
The budget is **short** where that CI lies below 0 (the trials were still improving), and
otherwise **enough**: no gain is decided over the last quarter.

A joint run's curve (design.md §3.4) is its manager's while the workers still learn and explore,
so its late change is the team's, not the manager's alone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import pandas as pd

from analysis.across import band
from rayso.common import stats

QUARTER = 0.25  # the share of a curve's points in each of the two windows compared
SHORT, ENOUGH = "short", "enough"


def trial_changes(curves: pd.DataFrame) -> pd.DataFrame:
    """One row per trial of one draw's curves: grid, trial, late change, improvement, games."""
    rows = []
    for (grid, trial), c in curves.sort_values("games").groupby(["grid", "trial"], sort=True):
        score = -c["episode_return_mean"].to_numpy(float)
        k = max(1, int(round(QUARTER * len(score))))
        if len(score) < 2 * k:
            continue
        last, before = score[-k:].mean(), score[-2 * k : -k].mean()
        rows.append(
            {
                "grid": grid,
                "trial": trial,
                "late_change": float(last - before),
                "improvement": float(score[:k].mean() - last),
                "games": int(c["games"].max()),
            }
        )
    return pd.DataFrame(rows, columns=["grid", "trial", "late_change", "improvement", "games"])


def _interval(per_draw: Sequence[pd.DataFrame], column: str) -> stats.Interval:
    if len(per_draw) == 1:
        return stats.t_ci(per_draw[0][column].to_numpy(float))
    return band([d[column].mean() for d in per_draw], [d[column].to_numpy(float) for d in per_draw])


def budget_section(per_draw: Sequence[Mapping[str, pd.DataFrame]]) -> dict | None:
    """Per grid and over all trials: trials, games, late change and improvement with their CIs,
    and the verdict; None when the study has no curves.csv."""
    changes = []
    for tables in per_draw:
        curves = tables.get("curves")
        if curves is None or not len(curves):
            return None
        changes.append(trial_changes(curves))
    rows = []
    for grid in [*sorted(set().union(*(set(c["grid"]) for c in changes))), None]:
        sub = [c if grid is None else c[c["grid"] == grid] for c in changes]
        if any(not len(s) for s in sub):
            continue
        late, gain = _interval(sub, "late_change"), _interval(sub, "improvement")
        rows.append(
            {
                "grid": grid or "all",
                "trials": int(sum(len(s) for s in sub)),
                "games": int(max(s["games"].max() for s in sub)),
                "late_change": late.to_dict(),
                "improvement": gain.to_dict(),
                "share": late.mean / gain.mean if gain.mean else float("nan"),
                "verdict": SHORT if late.defined and late.high < 0 else ENOUGH,
            }
        )
    return {"draws": len(per_draw), "quarter": QUARTER, "rows": rows}


def render(section: dict | None) -> list[str]:
    """Markdown lines of the section (none without curves)."""
    if not section:
        return []
    # A grid of one trial has no CI: NaN in memory, null once the report's content is JSON.
    num = lambda x: "n/a" if x is None or not math.isfinite(x) else f"{x:+.2f}"  # noqa: E731
    span = lambda b: f"{num(b['mean'])} [{num(b['ci_low'])}, {num(b['ci_high'])}]"  # noqa: E731
    over = "its trials (t CI)" if section["draws"] == 1 else "draws and their trials (stratified bootstrap)"
    out = [
        "## Tier II budget: the end of the learning curves",
        "",
        "Each trial's training-game score (curves.csv; a loss) over the last quarter of its curve minus the "
        "quarter before (`late change`; negative: still improving when its games ran out), and over the first "
        f"quarter minus the last (`improvement`): mean over {over}, 95% CI. `short`: the late change's CI lies "
        "below 0; `enough`: no gain is decided over the last quarter.",
        "",
        "| grid | trials | games | late change | improvement | late / improvement | budget |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in section["rows"]:
        out.append(
            f"| {r['grid']} | {r['trials']} | {r['games']} | {span(r['late_change'])} | {span(r['improvement'])} "
            f"| {r['share']:+.1%} | {r['verdict']} |"
        )
    return out + [""]


__all__ = ["budget_section", "render", "trial_changes"]
