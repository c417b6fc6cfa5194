"""Figures 3 and 4: the managers side by side, and the learned manager's choices over a game;
with several training draws, the same two across draws and the managers' performance profiles.

Each figure goes process -> plot: ``score_table`` / ``option_shares_by_step`` turn the tidy CSV
frames (``games.csv``, ``steps.csv``) into the numbers drawn, and ``plot_*`` draws them and
returns the ``Figure``. Saving is the caller's job (``analysis.figures``), so these functions
never touch the disk.

Every number is a loss: ``score = regret + w * cost``, lower is better.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from rayso.common.schema import OPTIONS  # noqa: E402
from rayso.common.stats import normal_half_width  # noqa: E402
from rayso.heuristics.settings import manager_order  # noqa: E402

# One colour and one display name per option, shared by every figure of the study.
OPTION_COLORS = {"none": "#9e9e9e", "vision": "#1f77b4", "comm": "#ff7f0e", "both": "#2ca02c"}
OPTION_LABELS = {"none": "none", "vision": "vision", "comm": "communication", "both": "both"}
MANAGER_LABELS = {
    "learned": "learned (DQN)",
    "always_none": "always none",
    "always_vision": "always vision",
    "always_comm": "always comm.",
    "always_both": "always both",
    "random": "random",
    "tree": "rule tree",
}
REGRET_COLOR = "#4c72b0"
COST_COLOR = "#dd8452"


def infer_weight(games: pd.DataFrame) -> float | None:
    """The weight ratio w behind ``score = regret + w * cost``, or None if no game paid a cost."""
    paid = games["cost"] > 0
    if not paid.any():
        return None
    return float(np.median((games.loc[paid, "score"] - games.loc[paid, "regret"]) / games.loc[paid, "cost"]))


def score_table(games: pd.DataFrame) -> pd.DataFrame:
    """Per manager: mean regret, mean weighted cost ``w * cost = score - regret`` and mean score,
    each with the half-width of its 95% CI over games. Rows in ``manager_order``."""
    frame = games.assign(weighted_cost=games["score"] - games["regret"])
    rows = []
    for manager in manager_order(frame["manager"]):
        g = frame[frame["manager"] == manager]
        n = len(g)
        row = {"manager": manager, "games": n}
        for col in ("regret", "cost", "weighted_cost", "score"):
            values = g[col].to_numpy(float)
            row[col] = float(values.mean())
            row[f"{col}_sd"] = float(values.std(ddof=1)) if n > 1 else 0.0
            row[f"{col}_ci95"] = normal_half_width(values)  # Fig 3's error bars
        rows.append(row)
    return pd.DataFrame(rows)


def _label_bars(ax, x, table: pd.DataFrame, top: float, ylabel: str) -> None:
    """Fig 3's bar labels (each mean score above its bar), its axes and its height."""
    for xi, score in zip(x, table["score"]):
        ax.annotate(f"{score:.3g}", (xi, score), xytext=(0, 6), textcoords="offset points", ha="center", fontsize=8)
    ax.set_ylim(0, top * 1.12 if top > 0 else 1)
    ax.set_xticks(x, [MANAGER_LABELS.get(m, m) for m in table["manager"]], rotation=20, ha="right")
    ax.set_xlabel("manager")
    ax.set_ylabel(ylabel)


def plot_scores(table: pd.DataFrame, w: float | None = None) -> plt.Figure:
    """Fig 3: per manager, mean regret with mean ``w * cost`` stacked on top."""
    x = np.arange(len(table))
    fig, ax = plt.subplots(figsize=(10.0, 5.0), layout="constrained")
    ax.bar(x, table["regret"], color=REGRET_COLOR, label="regret (workers)")
    ax.bar(x, table["weighted_cost"], bottom=table["regret"], color=COST_COLOR, label="w × resource cost")
    # Two error bars per bar: one on the regret segment, one on the total score.
    ax.errorbar(x - 0.12, table["regret"], yerr=table["regret_ci95"], fmt="none", ecolor="black", capsize=3, lw=1)
    ax.errorbar(
        x + 0.12,
        table["score"],
        yerr=table["score_ci95"],
        fmt="none",
        ecolor="black",
        capsize=3,
        lw=1,
        label="95% CI of the mean over games",
    )
    top = float((table["score"] + table["score_ci95"]).max())
    _label_bars(ax, x, table, top, "mean loss per game (lower is better)")
    w_text = f"w = {w:.3g}" if w is not None else "w unknown (no cost paid)"
    games = int(table["games"].min()) if len(table) else 0
    ax.set_title(
        f"Fig 3 — score = regret + w·cost per manager ({w_text}, ≥{games} games each)\n"
        "stacked: regret + weighted resource cost; number = mean score; lower is better"
    )
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return fig


def option_shares_by_step(steps: pd.DataFrame, manager: str = "learned") -> pd.DataFrame:
    """Share of games in which ``manager`` chose each option at each step: index t, one column
    per option (in ``OPTIONS`` order), rows summing to 1."""
    rows = steps[steps["manager"] == manager]
    if rows.empty:
        raise ValueError(f"no steps of manager `{manager}`")
    counts = pd.crosstab(rows["t"], rows["option"]).reindex(columns=list(OPTIONS), fill_value=0)
    return counts.div(counts.sum(axis=1), axis=0)


def plot_option_by_step_units(steps: pd.DataFrame, manager: str = "learned") -> plt.Figure:
    """Fig 4 per manager of a team (steps.csv's ``unit`` and ``group``): one panel each."""
    units = steps[steps["manager"] == manager].groupby(["unit", "group"], sort=True)
    fig, axes = plt.subplots(
        1, len(units), figsize=(3.6 * len(units) + 1.6, 3.8), sharey=True, layout="constrained", squeeze=False
    )
    for ax, ((unit, group), rows) in zip(axes[0], units):
        shares = option_shares_by_step(rows, manager)
        t = shares.index.to_numpy()
        ax.stackplot(t, *[shares[o].to_numpy() for o in OPTIONS], colors=[OPTION_COLORS[o] for o in OPTIONS], alpha=0.9)
        ax.set_xlim(t.min(), t.max())
        ax.set_ylim(0, 1)
        ax.set_title(f"manager {unit}: workers {str(group).replace('+', ', ')}")
        ax.set_xlabel("time step t")
    axes[0][0].set_ylabel("share of games choosing the option")
    handles = [plt.Rectangle((0, 0), 1, 1, color=OPTION_COLORS[o]) for o in OPTIONS]
    fig.legend(handles, [OPTION_LABELS[o] for o in OPTIONS], loc="outside right center", title="option")
    fig.suptitle(f"Fig 4 per manager — {MANAGER_LABELS.get(manager, manager)}: option ratio at each step")
    return fig


def plot_option_by_step(shares: pd.DataFrame, games: int | None = None, manager: str = "learned") -> plt.Figure:
    """Fig 4: stacked area of the option shares over the steps of a game."""
    fig, ax = plt.subplots(figsize=(8.5, 4.5), layout="constrained")
    t = shares.index.to_numpy()
    ax.stackplot(
        t,
        *[shares[o].to_numpy() for o in OPTIONS],
        labels=[OPTION_LABELS[o] for o in OPTIONS],
        colors=[OPTION_COLORS[o] for o in OPTIONS],
        alpha=0.9,
    )
    ax.set_xlim(t.min(), t.max())
    ax.set_ylim(0, 1)
    ax.set_xlabel("time step t of the game")
    ax.set_ylabel("share of games choosing the option")
    over = f" over {games} games" if games else ""
    ax.set_title(
        f"Fig 4 — {MANAGER_LABELS.get(manager, manager)} manager: option ratio at each "
        f"step{over}\n(shares at each step sum to 1)"
    )
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), title="option")
    return fig


# ---------------------------------------------------------------- several training draws (analysis.across)


def plot_scores_across(table: pd.DataFrame, w: float | None = None) -> plt.Figure:
    """Fig 3 across draws: per manager, the mean over draws of its per-draw mean regret with the
    weighted cost stacked on top; the error bar is the score's band across draws
    (``analysis.across.managers_table``)."""
    x = np.arange(len(table))
    fig, ax = plt.subplots(figsize=(10.0, 5.0), layout="constrained")
    ax.bar(x, table["regret"], color=REGRET_COLOR, label="regret (workers)")
    ax.bar(x, table["weighted_cost"], bottom=table["regret"], color=COST_COLOR, label="w × resource cost")
    low = np.nan_to_num(np.clip(table["score"] - table["score_ci_low"], 0, None))
    high = np.nan_to_num(np.clip(table["score_ci_high"] - table["score"], 0, None))
    kind = " / ".join(sorted(set(table["ci"])))
    ax.errorbar(x, table["score"], yerr=[low, high], fmt="none", ecolor="black", capsize=3, lw=1, label=kind)
    top = float(np.nanmax(np.maximum(table["score_ci_high"].fillna(table["score"]), table["score"])))
    _label_bars(ax, x, table, top, "mean loss per game, mean over draws (lower is better)")
    w_text = f"w = {w:.3g}" if w is not None else "w unknown (no cost paid)"
    draws = int(table["draws"].max()) if len(table) else 0
    ax.set_title(
        f"Fig 3 — score = regret + w·cost per manager over {draws} training draws ({w_text})\n"
        "bars: mean over draws of each draw's mean over games; number = mean score; lower is better"
    )
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.25), fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return fig


def plot_option_by_step_across(shares: dict, manager: str = "learned") -> plt.Figure:
    """Fig 4 across draws: each option's share of games at each step, mean over draws (line) with
    its band across draws (``analysis.across.shares_by_step``)."""
    fig, ax = plt.subplots(figsize=(8.5, 4.5), layout="constrained")
    mean, low, high = shares["mean"], shares["low"], shares["high"]
    t = mean.index.to_numpy()
    for o in OPTIONS:
        ax.plot(t, mean[o], color=OPTION_COLORS[o], lw=1.6, label=OPTION_LABELS[o])
        ax.fill_between(t, low[o], high[o], color=OPTION_COLORS[o], alpha=0.25, lw=0)
    ax.set_xlim(t.min(), t.max())
    ax.set_ylim(0, 1)
    ax.set_xlabel("time step t of the game")
    ax.set_ylabel("share of games choosing the option")
    ax.set_title(
        f"Fig 4 — {MANAGER_LABELS.get(manager, manager)} manager: option ratio at each step over "
        f"{shares['draws']} training draws\nline: mean over draws; band: {shares['kind']}"
    )
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), title="option")
    return fig


def plot_profiles(profiles: dict) -> plt.Figure:
    """Performance profiles (rliable's score distributions, for losses): per manager the fraction
    of its (draw, game) scores at or below tau, with its band across draws
    (``analysis.across.profiles``). A curve above another is better."""
    fig, ax = plt.subplots(figsize=(8.5, 4.8), layout="constrained")
    taus = profiles["taus"]
    colors = plt.get_cmap("tab10")
    for i, (m, p) in enumerate(profiles["managers"].items()):
        ax.plot(taus, p["profile"], color=colors(i), lw=1.6, label=MANAGER_LABELS.get(m, m))
        ax.fill_between(taus, p["low"], p["high"], color=colors(i), alpha=0.2, lw=0)
    ax.set_ylim(0, 1)
    ax.set_xlabel("score threshold τ (loss per game = regret + w·cost; lower is better)")
    ax.set_ylabel("fraction of (draw, game) scores ≤ τ")
    ax.set_title(
        f"Performance profiles over {profiles['draws']} training draws (higher curve is better)\n"
        f"band: {profiles['kind']}"
    )
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), title="manager")
    ax.grid(alpha=0.3)
    return fig
