"""Sweep rows -> one row per setting: the mean over training seeds with its 95% CI, in plotting
order. The one process step between ``summary.csv`` and the figures, the static heuristics and
the claims.

``aggregate_settings`` collapses the sweep trials of one grid to one row per (setting, manager)
with the mean over seeds and a 95% CI (``rayso.common.stats``). Its rule for the CI, written
into the ``err_kind`` column and the figure legends:

* two or more training seeds at a setting: the t CI over seeds of the per-seed mean score;
* one seed: that trial's bootstrap CI over its evaluation games (``score_ci_low/high`` of
  summary.csv);
* several seeds that agree exactly, as a manager that does not depend on the training seed does
  (random, on the evaluation seeds every trial shares): that one evaluation's CI over games, not
  a zero-width t CI that would claim certainty the seeds never tested.

The paired difference to the random manager (``diff_random``) is aggregated the same way.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from rayso.common import stats
from rayso.common.schema import COSTS_GRID, MANAGERS, RESOURCE_OPTIONS, SETTING_KEYS, SHARE_COLUMNS


def manager_order(names) -> list[str]:
    """The learned manager first, then the schema's order, then anything unknown (sorted)."""
    names = list(dict.fromkeys(names))
    known = [m for m in MANAGERS if m in names]
    return known + sorted(m for m in names if m not in MANAGERS)


def cost_pair_label(vision_cost: float, comm_cost: float) -> str:
    return f"c_v={vision_cost:g}, c_c={comm_cost:g}"


def _mean(x: np.ndarray) -> float:
    """pandas' skip-NaN mean, to the bit: NaN counted out, summed as zero."""
    keep = ~np.isnan(x)
    n = int(keep.sum())
    return float(np.where(keep, x, 0.0).sum() / n) if n else float("nan")


def _over_seeds(x: np.ndarray, low: np.ndarray, high: np.ndarray) -> tuple[float, float, float, str]:
    """(mean, CI low, CI high, kind) of one column at one setting (``x``, one value per seed):
    the t CI over seeds, or with one seed (or seeds that agree exactly) the first trial's own CI
    (``low``, ``high``: its ``<col>_ci_low/high``)."""
    if len(x) > 1 and len(np.unique(x[~np.isnan(x)])) > 1:
        ci = stats.t_ci(x)
        return ci.mean, ci.low, ci.high, ci.kind
    return float(x[0]), float(low[0]), float(high[0]), stats.BOOTSTRAP_KIND


def aggregate_settings(summary: pd.DataFrame, grid: str) -> pd.DataFrame:
    """One row per (setting, manager) of ``grid``: means over seeds; ``score_ci_low/high`` and
    ``err_kind`` (see the module docstring); ``diff_random`` with ``diff_random_ci_low/high``
    the same way; ``seeds`` (how many trials were averaged).
    Rows are in plotting order: increasing w, or the cost pairs in ``COST_PAIRS`` order."""
    rows = summary[summary["grid"] == grid]
    means = ("regret", "cost", *SHARE_COLUMNS, "iterations")
    with_ci = [f"{c}{end}" for c in ("score", "diff_random") for end in ("", "_ci_low", "_ci_high")]
    # the columns once as arrays: a setting's rows are then a take, not a frame per column
    col = {c: rows[c].to_numpy(dtype=float) for c in (*means, *with_ci)}
    keys = [rows[k].to_numpy() for k in (*SETTING_KEYS, "manager")]
    groups = rows.groupby([*SETTING_KEYS, "manager"], sort=False).ngroup().to_numpy()
    out = []
    for k in range(groups.max() + 1 if len(groups) else 0):
        pos = np.flatnonzero(groups == k)
        w, cv, cc, manager = (v[pos[0]] for v in keys)
        row = {"grid": grid, "w": w, "vision_cost": cv, "comm_cost": cc, "manager": manager, "seeds": len(pos)}
        for c in means:
            row[c] = _mean(col[c][pos])
        for c in ("score", "diff_random"):
            mean, low, high, kind = _over_seeds(*(col[f"{c}{end}"][pos] for end in ("", "_ci_low", "_ci_high")))
            row[c], row[f"{c}_ci_low"], row[f"{c}_ci_high"] = mean, low, high
            if c == "score":
                row["err_kind"] = kind
        row["label"] = cost_pair_label(cv, cc) if grid == COSTS_GRID else f"w={w:.3g}"
        out.append(row)
    columns = [
        "grid",
        *SETTING_KEYS,
        "manager",
        "seeds",
        "score",
        "score_ci_low",
        "score_ci_high",
        "err_kind",
        "diff_random",
        "diff_random_ci_low",
        "diff_random_ci_high",
        "regret",
        "cost",
        *SHARE_COLUMNS,
        "iterations",
        "label",
    ]
    return order_settings(pd.DataFrame(out, columns=columns), grid)


def order_settings(frame: pd.DataFrame, grid: str) -> pd.DataFrame:
    """Rows of one grid in plotting order: increasing w, or the cost pairs in ``COST_PAIRS``
    order (decreasing c_v / c_c); then by manager if there is such a column."""
    if frame.empty:
        return frame.reset_index(drop=True)
    then = ["manager"] if "manager" in frame.columns else []
    if grid == COSTS_GRID:
        ratio = -np.log(frame["vision_cost"] / frame["comm_cost"])
        total = frame["vision_cost"] + frame["comm_cost"]
        frame = frame.assign(_k0=ratio, _k1=total).sort_values(["_k0", "_k1", *then], kind="stable")
        frame = frame.drop(columns=["_k0", "_k1"])
    else:
        frame = frame.sort_values(["w", "vision_cost", "comm_cost", *then], kind="stable")
    return frame.reset_index(drop=True)


def resource_shares(table: pd.DataFrame) -> pd.DataFrame:
    """Shares of vision / comm / both among the steps that used any resource ("none" excluded,
    the rest renormalised to sum to 1); NaN where no resource was used at all."""
    used = table[[f"share_{o}" for o in RESOURCE_OPTIONS]].sum(axis=1)
    out = pd.DataFrame(index=table.index)
    for o in RESOURCE_OPTIONS:
        out[o] = table[f"share_{o}"].where(used > 0) / used.where(used > 0)
    return out
