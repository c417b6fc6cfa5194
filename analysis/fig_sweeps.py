"""Figures 5-8: the two sweeps of ``summary.csv``, learned manager vs the random baseline.

``aggregate_settings`` is the one process step: it collapses the sweep trials of one grid to one
row per (setting, manager) with the mean over seeds and a 95% CI (``rayso.common.stats``). Its rule for
the CI, written into the ``err_kind`` column and the figure legends:

* two or more training seeds at a setting: the t CI over seeds of the per-seed mean score;
* one seed: that trial's bootstrap CI over its evaluation games (``score_ci_low/high`` of
  summary.csv);
* several seeds that agree exactly, as a manager that does not depend on the training seed does
  (random, on the evaluation seeds every trial shares): that one evaluation's CI over games, not
  a zero-width t CI that would claim certainty the seeds never tested.

The paired difference to the random manager (``diff_random``) is aggregated the same way.

Every score is a loss, ``regret + w * cost``: lower is better.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker as ticker  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analysis.fig_managers import OPTION_COLORS, OPTION_LABELS  # noqa: E402
from rayso.common.schema import OPTIONS, RESOURCE_OPTIONS  # noqa: E402
from rayso.heuristics.settings import resource_shares  # noqa: E402

LEARNED_STYLE = dict(color="#1f77b4", marker="o", ms=6, lw=1.5, capsize=3)
RANDOM_STYLE = dict(color="#d62728", marker="*", ms=11, lw=0, elinewidth=1, capsize=3)


def error_bars(rows: pd.DataFrame) -> np.ndarray:
    """``yerr`` of the score's CI as drawn: (2, n) distances below and above the mean (0 where
    the CI is undefined, e.g. one seed and one game)."""
    low = (rows["score"] - rows["score_ci_low"]).to_numpy(float)
    high = (rows["score_ci_high"] - rows["score"]).to_numpy(float)
    return np.nan_to_num(np.clip(np.vstack([low, high]), 0, None))


def _err_note(rows: pd.DataFrame) -> str:
    unit = "draws" if "draws" in rows else "seeds"  # rows across training draws (analysis.across)
    seeds = sorted(set(rows[unit]))
    kinds = " / ".join(sorted(set(rows["err_kind"])))
    return f"mean, bars: {kinds}; {unit} per setting: {', '.join(map(str, seeds))}"


def _loss_axis(ax, scores) -> None:
    # Scores of the two managers span orders of magnitude across a sweep (random pays w·cost
    # at every step), so a log axis when every score is positive, symlog otherwise.
    scores = np.asarray(scores, float)
    if len(scores) and np.all(scores > 0):
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(ticker.LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(ticker.NullFormatter())
    else:
        ax.set_yscale("symlog", linthresh=1.0)


def _manager_rows(agg: pd.DataFrame, manager: str) -> pd.DataFrame:
    return agg[agg["manager"] == manager].reset_index(drop=True)


def _score_lines(ax, agg: pd.DataFrame, x: Callable[[pd.DataFrame], Any]) -> None:
    """Figs 5 and 7: the learned and the random manager's mean score with its error bars, each
    manager's rows drawn at ``x(rows)``."""
    for manager, style, name in (
        ("learned", LEARNED_STYLE, "learned manager"),
        ("random", RANDOM_STYLE, "random manager"),
    ):
        rows = _manager_rows(agg, manager)
        if len(rows):
            ax.errorbar(x(rows), rows["score"], yerr=error_bars(rows), label=f"{name} ({_err_note(rows)})", **style)


def _score_axes(ax, agg: pd.DataFrame, xlabel: str, title: str) -> None:
    """Figs 5 and 7: the loss axis, the labels, the legend and the grid."""
    _loss_axis(ax, agg["score"])
    ax.set_xlabel(xlabel)
    ax.set_ylabel("mean loss per game (lower is better)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")


def plot_score_vs_w(agg: pd.DataFrame) -> plt.Figure:
    """Fig 5: mean score vs weight ratio w (log axis), learned vs random."""
    fig, ax = plt.subplots(figsize=(8.0, 4.8), layout="constrained")
    _score_lines(ax, agg, lambda rows: rows["w"])
    ax.set_xscale("log")
    _score_axes(
        ax,
        agg,
        "weight ratio w (loss = regret + w·cost)",
        "Fig 5 — score vs weight ratio w: learned vs random manager\nlower is better",
    )
    return fig


def _stacked_share_bars(ax, labels, shares: dict[str, np.ndarray]) -> None:
    x = np.arange(len(labels))
    bottom = np.zeros(len(labels))
    for o, values in shares.items():
        values = np.nan_to_num(np.asarray(values, float))
        ax.bar(x, values, bottom=bottom, color=OPTION_COLORS[o], label=OPTION_LABELS[o], width=0.75)
        bottom += values
    ax.set_xticks(x, labels, rotation=35, ha="right")
    ax.set_ylim(0, 1)
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), title="option")


def plot_shares_vs_w(agg: pd.DataFrame) -> plt.Figure:
    """Fig 6: the learned manager's option shares at each w (stacked, mean over seeds)."""
    learned = _manager_rows(agg, "learned")
    fig, ax = plt.subplots(figsize=(8.5, 4.8), layout="constrained")
    _stacked_share_bars(ax, [f"{w:.3g}" for w in learned["w"]], {o: learned[f"share_{o}"].to_numpy() for o in OPTIONS})
    ax.set_xlabel("weight ratio w (loss = regret + w·cost)")
    ax.set_ylabel("share of steps (mean over seeds)")
    ax.set_title("Fig 6 — learned manager's option usage vs weight ratio w")
    return fig


def plot_score_vs_costs(agg: pd.DataFrame) -> plt.Figure:
    """Fig 7: mean score per cost pair (categorical axis), learned vs random."""
    labels = list(dict.fromkeys(agg["label"]))
    pos = {label: i for i, label in enumerate(labels)}
    fig, ax = plt.subplots(figsize=(9.0, 5.0), layout="constrained")
    _score_lines(ax, agg, lambda rows: [pos[label] for label in rows["label"]])
    ax.set_xticks(range(len(labels)), labels, rotation=35, ha="right")
    _score_axes(
        ax,
        agg,
        "resource cost pair (vision cost c_v, communication cost c_c)",
        "Fig 7 — score vs resource cost pair: learned vs random manager\nlower is better",
    )
    return fig


def plot_shares_vs_costs(agg: pd.DataFrame) -> plt.Figure:
    """Fig 8: the learned manager's resource shares per cost pair, "none" excluded."""
    learned = _manager_rows(agg, "learned")
    shares = resource_shares(learned)
    fig, ax = plt.subplots(figsize=(9.0, 5.0), layout="constrained")
    _stacked_share_bars(ax, list(learned["label"]), {o: shares[o].to_numpy() for o in RESOURCE_OPTIONS})
    for i, total in enumerate(shares.sum(axis=1, min_count=1)):
        if np.isnan(total):
            ax.annotate("no resource\nused", (i, 0.5), ha="center", fontsize=7)
    ax.set_xlabel("resource cost pair (vision cost c_v, communication cost c_c)")
    ax.set_ylabel("share among steps that used a resource\n(mean over seeds)")
    ax.set_title(
        "Fig 8 — learned manager's resource usage vs cost pair\n"
        '("none" excluded, the other options renormalised to sum to 1)'
    )
    return fig
