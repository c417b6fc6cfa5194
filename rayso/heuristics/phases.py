"""Dynamic heuristics: split the mission into phases where the manager's option mix changes.

The paper (section 4.2.1) splits the 50 steps into three phases by eye. Here the split is an
exact optimum of a stated criterion. With ``p_t`` the share vector of the four options at step
t (counts over the evaluation games, normalised), a split into K phases costs

    C(K) = sum over phases P, over t in P, of ||p_t - mean_P(p)||^2      (L2, exact DP)

and the number of phases minimises ``C(K) + beta * K`` over K = 1..MAX_PHASES, with

    beta = max(MIN_PHASE_STEPS * MIN_SHIFT**2,  4 * sigma2 * log(T)).

The first term is an effect-size floor: a new phase of m steps whose share vector moves by
delta away from its neighbour lowers C by about m * ||delta||^2, so a phase has to be worth a
shift of MIN_SHIFT held for MIN_PHASE_STEPS steps (or a larger shift held for fewer steps). It
keeps a slow drift in a real policy from being cut into many near-identical phases. The second
term is BIC for Gaussian noise of known variance (3 free shares + 1 change point per extra phase),
with ``sigma2`` the mean multinomial sampling variance of one per-step share; it governs when few
games are evaluated and noise alone could pay for the floor. Penalised L2 with a fixed penalty is
what ``ruptures.Pelt(model="l2")`` optimises; the DP here gives the same split and also the whole
curve C(K), which the report prints so the choice can be checked.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from rayso.common.schema import COSTS_GRID, OPTIONS, SETTING_KEYS, WEIGHT_GRID
from rayso.heuristics.settings import order_settings

MAX_PHASES = 8
MIN_SHIFT = 0.2  # L2 norm of a share-vector change: 0.2 ~ 14 points moving between two options
MIN_PHASE_STEPS = 5  # 10% of a 50-step mission
BIC_PARAMS_PER_PHASE = 4  # 3 free shares (they sum to 1) + 1 change point
DOMINANT_MIN_SHARE = 0.15  # an option is named in a phase's rule from this share on
OPTION_WORDS = {"none": "no resource", "vision": "vision only", "comm": "communication only", "both": "both resources"}
CRITERION = (
    "exact DP minimising sum of squared deviations of the per-step option-share vectors from "
    f"their phase mean + beta * (number of phases), K <= {MAX_PHASES}; "
    f"beta = max({MIN_PHASE_STEPS} * {MIN_SHIFT}^2, {BIC_PARAMS_PER_PHASE} * sigma2 * log T) "
    "(effect-size floor: a shift of 0.2 in the share vector held for 5 steps; BIC noise term "
    "with sigma2 the mean multinomial variance of a per-step share)"
)


@dataclass(frozen=True)
class Phase:
    start: int  # first step of the phase
    end: int  # last step, inclusive
    shares: dict[str, float]  # pooled option shares over the phase's steps
    dominant: tuple[str, ...]  # options with share >= DOMINANT_MIN_SHARE, largest first
    rule: str  # e.g. "steps 22–49: no resource (81%), communication only (15%)"


@dataclass(frozen=True)
class PhaseSplit:
    phases: tuple[Phase, ...]
    rule: str  # the phases' rules joined with "; "
    penalty: float  # beta
    sigma2: float
    cost_by_phases: tuple[float, ...]  # C(K) for K = 1, 2, ...

    def to_dict(self) -> dict:
        out = asdict(self)
        out["phases"] = [asdict(p) for p in self.phases]
        return out


def _steps_text(start: int, end: int) -> str:
    return f"step {start}" if start == end else f"steps {start}–{end}"


def phase_rule(start: int, end: int, shares: dict[str, float]) -> tuple[tuple[str, ...], str]:
    """The dominant options of a phase and its one-line rule in plain words."""
    ranked = sorted(OPTIONS, key=lambda o: -shares[o])
    dominant = tuple([ranked[0]] + [o for o in ranked[1:] if shares[o] >= DOMINANT_MIN_SHARE])
    words = ", ".join(f"{OPTION_WORDS[o]} ({shares[o]:.0%})" for o in dominant)
    return dominant, f"{_steps_text(start, end)}: {words}"


def _segment_costs(x: np.ndarray) -> np.ndarray:
    """cost[a, b] = sum of squared deviations of rows a..b-1 of x from their mean."""
    T = len(x)
    s1 = np.vstack([np.zeros(x.shape[1]), np.cumsum(x, axis=0)])  # (T+1, d)
    s2 = np.concatenate([[0.0], np.cumsum((x**2).sum(axis=1))])  # (T+1,)
    a, b = np.triu_indices(T + 1, k=1)
    cost = np.full((T + 1, T + 1), np.inf)
    diff = s1[b] - s1[a]
    cost[a, b] = np.maximum(s2[b] - s2[a] - (diff**2).sum(axis=1) / (b - a), 0.0)
    return cost


def optimal_splits(x: np.ndarray, max_phases: int) -> tuple[list[float], list[list[int]]]:
    """Exact least-squares segmentation of the rows of x into K = 1..max_phases pieces: the cost
    C(K) and the segment ends (exclusive, the last is T) of each K's optimum."""
    T = len(x)
    cost = _segment_costs(x)
    max_phases = min(max_phases, T)
    best = np.full((max_phases + 1, T + 1), np.inf)  # best[k, b]: rows 0..b-1 in k pieces
    back = np.zeros((max_phases + 1, T + 1), dtype=int)
    best[0, 0] = 0.0
    for k in range(1, max_phases + 1):
        # total[a, b] = best[k-1, a] + cost[a, b]; minimise over the last piece's start a.
        total = best[k - 1][:, None] + cost
        back[k] = np.argmin(total, axis=0)
        best[k] = total[back[k], np.arange(T + 1)]
    costs, ends = [], []
    for k in range(1, max_phases + 1):
        costs.append(float(best[k, T]))
        cut, b = [], T
        for kk in range(k, 0, -1):
            cut.append(b)
            b = back[kk, b]
        ends.append(sorted(cut))
    return costs, ends


def segment_phases(
    counts,
    steps=None,
    *,
    max_phases: int = MAX_PHASES,
    min_shift: float = MIN_SHIFT,
    min_phase_steps: int = MIN_PHASE_STEPS,
) -> PhaseSplit:
    """Phases of a (T, 4) table of option counts per step (columns in ``OPTIONS`` order; a
    DataFrame indexed by step works too). ``steps`` labels the rows (default 0..T-1)."""
    if isinstance(counts, pd.DataFrame):
        steps = counts.index.to_numpy() if steps is None else steps
        counts = counts.reindex(columns=list(OPTIONS), fill_value=0).to_numpy()
    counts = np.asarray(counts, dtype=float)  # (T, 4)
    if counts.ndim != 2 or counts.shape[1] != len(OPTIONS) or len(counts) == 0:
        raise ValueError(f"`counts` must have shape (T, {len(OPTIONS)}), got {counts.shape}")
    totals = counts.sum(axis=1)
    if np.any(totals <= 0):
        raise ValueError("`counts` has a step with no decisions")
    steps = np.arange(len(counts)) if steps is None else np.asarray(steps)
    T = len(counts)
    shares = counts / totals[:, None]  # (T, 4)
    sigma2 = float(np.mean(shares * (1 - shares) / totals[:, None]))
    penalty = max(min_phase_steps * min_shift**2, BIC_PARAMS_PER_PHASE * sigma2 * np.log(T))
    costs, ends = optimal_splits(shares, max_phases)
    k = int(np.argmin([c + penalty * (i + 1) for i, c in enumerate(costs)]))
    phases, start = [], 0
    for end in ends[k]:
        pooled = counts[start:end].sum(axis=0)
        share = {o: float(v) for o, v in zip(OPTIONS, pooled / pooled.sum())}
        first, last = int(steps[start]), int(steps[end - 1])
        dominant, rule = phase_rule(first, last, share)
        phases.append(Phase(first, last, share, dominant, rule))
        start = end
    return PhaseSplit(tuple(phases), "; ".join(p.rule for p in phases), float(penalty), sigma2, tuple(costs))


def counts_from_steps(steps: pd.DataFrame, manager: str = "learned") -> pd.DataFrame:
    """Option counts per step of one manager from ``steps.csv``: index t, columns ``OPTIONS``."""
    rows = steps[steps["manager"] == manager]
    return pd.crosstab(rows["t"], rows["option"]).reindex(columns=list(OPTIONS), fill_value=0)


def counts_from_option_by_step(frame: pd.DataFrame) -> pd.DataFrame:
    """Option counts per step from rows of ``option_by_step.csv`` (summed over what is given)."""
    table = frame.pivot_table(index="t", columns="option", values="count", aggfunc="sum", fill_value=0)
    return table.reindex(columns=list(OPTIONS), fill_value=0).sort_index()


def phases_per_setting(option_by_step: pd.DataFrame, manager: str = "learned", **kwargs) -> list[dict]:
    """One ``PhaseSplit`` per sweep setting (grid, w, vision_cost, comm_cost), the counts of its
    seeds pooled: a list of dicts with those keys, ``seeds`` and ``split``."""
    rows = option_by_step[option_by_step["manager"] == manager]
    keys = ["grid", *SETTING_KEYS]
    settings = rows[keys].drop_duplicates()
    # The figures' order: the weight grid by w, then the cost pairs in the paper's order.
    grids = [g for g in (WEIGHT_GRID, COSTS_GRID) if g in set(settings["grid"])]
    grids += sorted(set(settings["grid"]) - set(grids))
    ordered = (
        pd.concat([order_settings(settings[settings["grid"] == g], g) for g in grids]) if len(settings) else settings
    )
    groups = rows.groupby(keys, sort=False)
    out = []
    for grid, w, cv, cc in ordered.itertuples(index=False):
        g = groups.get_group((grid, w, cv, cc))
        out.append(
            {
                "grid": grid,
                "w": float(w),
                "vision_cost": float(cv),
                "comm_cost": float(cc),
                "seeds": int(g["seed"].nunique()),
                "split": segment_phases(counts_from_option_by_step(g), **kwargs),
            }
        )
    return out
