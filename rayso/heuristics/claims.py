"""The paper's six claims (SPEC §6) as checks a run can pass or fail, computed from the CSVs.

Every threshold is a named constant below, chosen so that "pass" means what the paper's words
mean and could plausibly come out either way. A claim whose data is absent is "not run": its
``passed`` is None, never True. All scores are losses (lower is better).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from analysis.fig_sweeps import COSTS_GRID, WEIGHT_GRID, aggregate_settings
from rayso.heuristics.static import shares_by_setting
from rayso.schema import STATIC_MANAGERS

# Claim 1: the learned mean score is below every static scheme's and the random manager's.
CLAIM1_BASELINES = (*STATIC_MANAGERS, "random")
# Claim 2: "close to always-both" regret, "clearly lower" cost.
CLAIM2_REGRET_TOLERANCE = 0.15  # learned regret <= (1 + 15%) * always_both regret
CLAIM2_COST_FRACTION = 0.60  # learned cost <= 60% of always_both cost
# Claim 3: early vs late windows of the mission (steps counted from the first step in the data).
CLAIM3_EARLY_STEPS = 10
CLAIM3_LATE_STEPS = 20
CLAIM3_MIN_DIFFERENCE = 0.05  # "favour" = at least 5 points more share, not just any excess
# Claim 4: resource use (1 - share_none) falls with w; the largest w is almost resource-free.
CLAIM4_MAX_SPEARMAN = -0.5  # a clear monotone fall, not merely a negative sign
CLAIM4_MIN_NONE_AT_MAX_W = 0.9
CLAIM4_MIN_SETTINGS = 3
# Claim 5: learned < random at every setting of both grids; the relative margin
# (random - learned) / random at each extreme cost pair exceeds the balanced pair's.
CLAIM5_EXTREME_PAIRS = ((10.0, 0.1), (0.1, 10.0))
CLAIM5_BALANCED_PAIR = (0.1, 0.1)
# Claim 6: at the 100x pairs the cheap resource alone is >= 90% of the steps that use any
# resource ("both" spends the expensive one, so it counts against).
CLAIM6_PAIRS = {(10.0, 0.1): "comm", (0.1, 10.0): "vision"}
CLAIM6_MIN_CHEAP_SHARE = 0.9

# The constants above in a JSON-ready form, for the report.
THRESHOLDS = {
    "CLAIM1_BASELINES": list(CLAIM1_BASELINES),
    "CLAIM2_REGRET_TOLERANCE": CLAIM2_REGRET_TOLERANCE,
    "CLAIM2_COST_FRACTION": CLAIM2_COST_FRACTION,
    "CLAIM3_EARLY_STEPS": CLAIM3_EARLY_STEPS,
    "CLAIM3_LATE_STEPS": CLAIM3_LATE_STEPS,
    "CLAIM3_MIN_DIFFERENCE": CLAIM3_MIN_DIFFERENCE,
    "CLAIM4_MAX_SPEARMAN": CLAIM4_MAX_SPEARMAN,
    "CLAIM4_MIN_NONE_AT_MAX_W": CLAIM4_MIN_NONE_AT_MAX_W,
    "CLAIM4_MIN_SETTINGS": CLAIM4_MIN_SETTINGS,
    "CLAIM5_EXTREME_PAIRS": [list(p) for p in CLAIM5_EXTREME_PAIRS],
    "CLAIM5_BALANCED_PAIR": list(CLAIM5_BALANCED_PAIR),
    "CLAIM6_PAIRS": {f"{cv:g},{cc:g}": cheap for (cv, cc), cheap in CLAIM6_PAIRS.items()},
    "CLAIM6_MIN_CHEAP_SHARE": CLAIM6_MIN_CHEAP_SHARE,
}

CLAIM_TEXT = {
    1: "The learned manager's total score beats every static scheme and the random manager (Fig 3).",
    2: "Its regret is close to always-both, at a clearly lower resource cost (Fig 3).",
    3: "Early steps favour vision and both; later steps favour none and communication (Fig 4).",
    4: "Resource use falls as w rises; at the largest w the manager uses almost none (Fig 6).",
    5: "The learned manager beats random at every w and every cost pair (Figs 5, 7); the margin "
       "grows as the two costs diverge (Fig 7).",
    6: "At a 100x cost ratio the manager uses the cheap resource almost only (Fig 8).",
}


class ClaimResult(NamedTuple):
    claim_id: int
    text: str
    passed: bool | None  # None: not run (its data is missing)
    numbers: str  # the numbers that decide it

    @property
    def status(self) -> str:
        return "not run" if self.passed is None else ("pass" if self.passed else "fail")

    def to_dict(self) -> dict:
        return {"id": self.claim_id, "text": self.text, "status": self.status,
                "passed": self.passed, "numbers": self.numbers}


def _result(claim_id: int, passed, numbers: str) -> ClaimResult:
    return ClaimResult(claim_id, CLAIM_TEXT[claim_id], None if passed is None else bool(passed), numbers)


def _f(x: float) -> str:
    return f"{x:.4g}"


def _manager_means(games: pd.DataFrame) -> pd.DataFrame:
    return games.groupby("manager")[["regret", "cost", "score"]].mean()


def claim1(games: pd.DataFrame | None) -> ClaimResult:
    if games is None:
        return _result(1, None, "games.csv absent")
    means = _manager_means(games)
    missing = [m for m in ("learned", *CLAIM1_BASELINES) if m not in means.index]
    if missing:
        return _result(1, None, f"games.csv lacks manager(s) {', '.join(missing)}")
    learned = means.loc["learned", "score"]
    best = means.loc[list(CLAIM1_BASELINES), "score"].idxmin()
    others = ", ".join(f"{m} {_f(means.loc[m, 'score'])}" for m in CLAIM1_BASELINES)
    return _result(1, learned < means.loc[best, "score"],
                   f"mean score learned {_f(learned)} vs best baseline {best} "
                   f"{_f(means.loc[best, 'score'])} ({others})")


def claim2(games: pd.DataFrame | None) -> ClaimResult:
    if games is None:
        return _result(2, None, "games.csv absent")
    means = _manager_means(games)
    missing = [m for m in ("learned", "always_both") if m not in means.index]
    if missing:
        return _result(2, None, f"games.csv lacks manager(s) {', '.join(missing)}")
    rl, rb = means.loc["learned", "regret"], means.loc["always_both", "regret"]
    cl, cb = means.loc["learned", "cost"], means.loc["always_both", "cost"]
    regret_ok = rl <= (1 + CLAIM2_REGRET_TOLERANCE) * rb
    cost_ok = cl <= CLAIM2_COST_FRACTION * cb
    rel = (rl - rb) / rb if rb else np.inf
    frac = cl / cb if cb else np.inf
    return _result(2, regret_ok and cost_ok,
                   f"regret learned {_f(rl)} vs always_both {_f(rb)} ({rel:+.1%}, limit "
                   f"+{CLAIM2_REGRET_TOLERANCE:.0%}); cost {_f(cl)} vs {_f(cb)} ({frac:.0%} of it, "
                   f"limit {CLAIM2_COST_FRACTION:.0%})")


def claim3(steps: pd.DataFrame | None) -> ClaimResult:
    if steps is None:
        return _result(3, None, "steps.csv absent")
    rows = steps[steps["manager"] == "learned"]
    if rows.empty:
        return _result(3, None, "steps.csv has no learned-manager steps")
    t0, t1 = rows["t"].min(), rows["t"].max()
    if t1 - t0 + 1 < CLAIM3_EARLY_STEPS + CLAIM3_LATE_STEPS:
        return _result(3, None, f"only {t1 - t0 + 1} steps; the windows need "
                                f"{CLAIM3_EARLY_STEPS + CLAIM3_LATE_STEPS}")
    early = rows[rows["t"] < t0 + CLAIM3_EARLY_STEPS]["option"].value_counts(normalize=True)
    late = rows[rows["t"] > t1 - CLAIM3_LATE_STEPS]["option"].value_counts(normalize=True)
    share = lambda s, opts: float(sum(s.get(o, 0.0) for o in opts))  # noqa: E731
    ve, vl = share(early, ("vision", "both")), share(late, ("vision", "both"))
    ne, nl = share(early, ("none", "comm")), share(late, ("none", "comm"))
    passed = ve - vl >= CLAIM3_MIN_DIFFERENCE and nl - ne >= CLAIM3_MIN_DIFFERENCE
    return _result(3, passed,
                   f"vision+both share first {CLAIM3_EARLY_STEPS} steps {ve:.3f} vs last "
                   f"{CLAIM3_LATE_STEPS} {vl:.3f}; none+comm {ne:.3f} vs {nl:.3f} "
                   f"(each must differ by >= {CLAIM3_MIN_DIFFERENCE})")


def claim4(summary: pd.DataFrame | None, option_by_step: pd.DataFrame | None = None) -> ClaimResult:
    tables = shares_by_setting(summary, option_by_step)
    table = tables.get(WEIGHT_GRID)
    if table is None or len(table) < CLAIM4_MIN_SETTINGS:
        return _result(4, None, f"fewer than {CLAIM4_MIN_SETTINGS} weight_ratio settings")
    use = 1 - table["share_none"]
    rho = spearmanr(table["w"], use).statistic if use.nunique() > 1 else np.nan
    none_at_max = float(table.loc[table["w"].idxmax(), "share_none"])
    passed = bool(rho <= CLAIM4_MAX_SPEARMAN) and none_at_max >= CLAIM4_MIN_NONE_AT_MAX_W
    rho_text = "undefined (constant use)" if np.isnan(rho) else f"{rho:.3f}"
    return _result(4, passed,
                   f"Spearman(w, 1 - share_none) = {rho_text} over {len(table)} settings (limit "
                   f"<= {CLAIM4_MAX_SPEARMAN}); share_none at w={table['w'].max():g}: "
                   f"{none_at_max:.3f} (limit >= {CLAIM4_MIN_NONE_AT_MAX_W})")


def _pair_row(frame: pd.DataFrame, pair) -> pd.DataFrame:
    return frame[np.isclose(frame["vision_cost"], pair[0]) & np.isclose(frame["comm_cost"], pair[1])]


def claim5(summary: pd.DataFrame | None) -> ClaimResult:
    if summary is None:
        return _result(5, None, "summary.csv absent")
    paired = {}
    for grid in (WEIGHT_GRID, COSTS_GRID):
        agg = aggregate_settings(summary, grid)
        wide = agg.pivot_table(index=["w", "vision_cost", "comm_cost"], columns="manager",
                               values="score").reset_index() if len(agg) else pd.DataFrame()
        if wide.empty or not {"learned", "random"} <= set(wide.columns):
            return _result(5, None, f"summary.csv lacks learned and random rows of grid {grid}")
        paired[grid] = wide.dropna(subset=["learned", "random"])
    costs = paired[COSTS_GRID]
    margin = {}
    for pair in (*CLAIM5_EXTREME_PAIRS, CLAIM5_BALANCED_PAIR):
        row = _pair_row(costs, pair)
        if row.empty:
            return _result(5, None, f"costs grid lacks the pair {pair}")
        r, l_ = float(row["random"].iloc[0]), float(row["learned"].iloc[0])
        margin[pair] = (r - l_) / abs(r) if r else np.nan
    losses = []
    for grid, wide in paired.items():
        for row in wide.itertuples():
            if not row.learned < row.random:
                name = f"w={row.w:g}" if grid == WEIGHT_GRID else f"(c_v={row.vision_cost:g}, c_c={row.comm_cost:g})"
                losses.append(f"{name}: {_f(row.learned)} vs {_f(row.random)}")
    n = sum(len(w) for w in paired.values())
    grows = all(margin[p] > margin[CLAIM5_BALANCED_PAIR] for p in CLAIM5_EXTREME_PAIRS)
    margins = ", ".join(f"({p[0]:g}, {p[1]:g}) {margin[p]:.1%}" for p in (*CLAIM5_EXTREME_PAIRS, CLAIM5_BALANCED_PAIR))
    beaten = f"learned < random at {n - len(losses)}/{n} settings"
    if losses:
        beaten += " (not at " + "; ".join(losses[:4]) + ("; ..." if len(losses) > 4 else "") + ")"
    return _result(5, not losses and grows,
                   f"{beaten}; relative margin (random - learned)/random: {margins} "
                   "(extremes must exceed the balanced pair)")


def claim6(summary: pd.DataFrame | None, option_by_step: pd.DataFrame | None = None) -> ClaimResult:
    table = shares_by_setting(summary, option_by_step).get(COSTS_GRID)
    if table is None:
        return _result(6, None, "no costs-grid shares (summary.csv / option_by_step.csv)")
    parts, passed = [], True
    for pair, cheap in CLAIM6_PAIRS.items():
        row = _pair_row(table, pair)
        if row.empty:
            return _result(6, None, f"costs grid lacks the pair {pair}")
        share = float(row[f"resource_{cheap}"].iloc[0])
        if np.isnan(share):
            parts.append(f"({pair[0]:g}, {pair[1]:g}): no resource used at all")
            passed = False
        else:
            parts.append(f"({pair[0]:g}, {pair[1]:g}): {cheap} {share:.3f} of resource steps")
            passed = passed and share >= CLAIM6_MIN_CHEAP_SHARE
    return _result(6, passed, "; ".join(parts) + f" (limit >= {CLAIM6_MIN_CHEAP_SHARE})")


def check_claims(tables: dict[str, pd.DataFrame]) -> list[ClaimResult]:
    """All six claims from the tables of ``analysis.figures.load_results`` (any may be absent)."""
    games, steps = tables.get("games"), tables.get("steps")
    summary, obs = tables.get("summary"), tables.get("option_by_step")
    return [claim1(games), claim2(games), claim3(steps), claim4(summary, obs), claim5(summary),
            claim6(summary, obs)]
