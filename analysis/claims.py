"""The paper's seven claims (design.md §6) as checks a run can pass or fail, computed from the CSVs.

Every threshold is a named constant below, written as design.md §6 states it. All scores are losses
(lower is better). Each claim gets one of three verdicts:

* **pass**: every condition of the claim holds, each one decided by its numbers;
* **fail**: some condition is decided against the claim (or, claims 4-6, a setting it needs
  errored or is missing: claim 5 fails then, claims 4 and 6 are not decidable);
* **not decidable**: the data cannot decide it: a CI that contains its limit, a CI that is
  undefined, or data that are absent. It is never a pass.

**The CI rule** (``rayso.common.stats``). Managers play the same held-out seeds, so every comparison
of two managers uses the per-game differences on the shared ``seed``: their mean and a 95%
bootstrap CI (seeded: a rebuilt report shows the same numbers). With several training seeds at
a sweep setting, the CI is the t CI over seeds of the per-seed differences. A condition
"quantity < limit" passes when the whole CI lies below the limit, fails when the whole CI lies
above it, and is not decidable when the CI straddles the limit ("quantity > limit" mirrors
this). A claim of several conditions fails if any fails and passes only if all pass.

Definitions (design.md §6): ``value(o) = regret(always_none) - regret(always_o)`` (paired per game);
``price(o) = max_steps * c(o)``, read from games.csv as the mean cost of an always_o game (a
game costs c(o) at each of its max_steps steps).

The claims, as checked:

1. CI of (learned - best of the static schemes and random) score lies below 0; "best" = the
   lowest mean score; the differences to the others are shown.
2. regret(learned) - regret(both) - 25% value(both) <= 0 and cost(learned) - 60% cost(both)
   <= 0, both paired per game; not decidable unless value(both)'s CI lies above 0 (resources
   worth nothing, or less, make "close to always-both" true of a manager that never grants one).
3. vision+both share of the learned manager in steps 0-9 >= 0.2 and >= 1.5 x its share in
   steps 20-49, and the phase detector (``phases.segment_phases``) finds >= 2 phases, the first
   ending by step 20. Point estimates over the games of steps.csv.
4. Spearman(w, sum_o share(o) c(o)) over the 11 settings of the w grid <= -0.8 and share(none)
   >= 0.9 at the largest w.
5. At each of the 22 settings (``CLAIM_W_GRID`` x the w grid's cost pair, and ``CLAIM_COST_PAIRS``
   times the study's cost scale, ``study_cost_scale``)
   the CI of (learned - random) lies below 0; a missing or errored setting (``trials.json``)
   fails the claim and is named. Spearman(|log(c_v/c_c)|, relative margin (random - learned) /
   random, mean over seeds) over the 11 pairs >= 0.6.
6. At (10, 0.1) and (0.1, 10) (times the study's cost scale): the cheap resource alone >= 90% of the steps that use any
   resource, and >= 5% of all steps use a resource.
7. value(vision) >= 0.5 price(vision) and value(both) >= 0.5 price(both) (paired CIs against
   the limit); value(comm) is shown against its price, not judged.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from rayso.common import stats
from rayso.common.grids import paper_cost_pairs, paper_default_pair, paper_weights, scale_pairs
from rayso.common.schema import COSTS_GRID, STATIC_MANAGERS, WEIGHT_GRID
from rayso.heuristics import phases as phases_mod
from rayso.heuristics.settings import aggregate_settings
from rayso.heuristics.static import shares_by_setting

PASS, FAIL, UNDECIDED = stats.PASS, stats.FAIL, stats.UNDECIDED

# The settings of the study (design.md §4): the paper's grids of tune_configs/weight_ratio.yaml
# (11 w log-spaced 0.01..100) and tune_configs/costs.yaml (11 cost pairs).
CLAIM_W_GRID = paper_weights()
CLAIM_COST_PAIRS = paper_cost_pairs()
# The paper's default pair (c_v, c_c); a study's cost scale is its own default pair over this one.
CLAIM_DEFAULT_PAIR = paper_default_pair()
# Claim 1: the learned score beats the best static scheme and the random manager.
CLAIM1_BASELINES = (*STATIC_MANAGERS, "random")
# Claim 2: regret(learned) <= regret(both) + 25% value(both); cost <= 60% cost(both).
CLAIM2_VALUE_FRACTION = 0.25
CLAIM2_COST_FRACTION = 0.60
# Claim 3: vision+both early vs late, and the phase detector.
CLAIM3_EARLY_STEPS = (0, 9)  # inclusive
CLAIM3_LATE_STEPS = (20, 49)
CLAIM3_MIN_EARLY_SHARE = 0.2
CLAIM3_MIN_RATIO = 1.5
CLAIM3_MIN_PHASES = 2
CLAIM3_FIRST_PHASE_END = 20  # the first phase's last step is <= this
# Claim 4: cost-weighted resource use falls with w; almost none at the largest w.
CLAIM4_MAX_SPEARMAN = -0.8
CLAIM4_MIN_NONE_AT_MAX_W = 0.9
# Claim 5: learned < random at every setting; margin grows with |log(c_v / c_c)|.
CLAIM5_MIN_MARGIN_SPEARMAN = 0.6
# Claim 6: at the 100x pairs the cheap resource alone is >= 90% of the resource steps ("both"
# spends the expensive one, so it counts against), and >= 5% of all steps use a resource.
CLAIM6_PAIRS = {(10.0, 0.1): "comm", (0.1, 10.0): "vision"}
CLAIM6_MIN_CHEAP_SHARE = 0.9
CLAIM6_MIN_RESOURCE_SHARE = 0.05
# Claim 7: the calibration, value(o) >= 50% price(o) for the judged options.
CLAIM7_MIN_VALUE_FRACTION = 0.5
CLAIM7_JUDGED = ("vision", "both")
CLAIM7_SHOWN = ("vision", "comm", "both")

# The constants above in a JSON-ready form, for the report.
THRESHOLDS = {
    "CI": f"{stats.CONFIDENCE:.0%}; over games: {stats.BOOTSTRAP_KIND}, {stats.N_RESAMPLES} resamples; "
    f"over seeds: {stats.T_KIND}",
    "CLAIM_W_GRID": [round(w, 6) for w in CLAIM_W_GRID],
    "CLAIM_COST_PAIRS": [list(p) for p in CLAIM_COST_PAIRS],
    "CLAIM_DEFAULT_PAIR": list(CLAIM_DEFAULT_PAIR),
    "CLAIM1_BASELINES": list(CLAIM1_BASELINES),
    "CLAIM2_VALUE_FRACTION": CLAIM2_VALUE_FRACTION,
    "CLAIM2_COST_FRACTION": CLAIM2_COST_FRACTION,
    "CLAIM3_EARLY_STEPS": list(CLAIM3_EARLY_STEPS),
    "CLAIM3_LATE_STEPS": list(CLAIM3_LATE_STEPS),
    "CLAIM3_MIN_EARLY_SHARE": CLAIM3_MIN_EARLY_SHARE,
    "CLAIM3_MIN_RATIO": CLAIM3_MIN_RATIO,
    "CLAIM3_MIN_PHASES": CLAIM3_MIN_PHASES,
    "CLAIM3_FIRST_PHASE_END": CLAIM3_FIRST_PHASE_END,
    "CLAIM4_MAX_SPEARMAN": CLAIM4_MAX_SPEARMAN,
    "CLAIM4_MIN_NONE_AT_MAX_W": CLAIM4_MIN_NONE_AT_MAX_W,
    "CLAIM5_MIN_MARGIN_SPEARMAN": CLAIM5_MIN_MARGIN_SPEARMAN,
    "CLAIM6_PAIRS": {f"{cv:g},{cc:g}": cheap for (cv, cc), cheap in CLAIM6_PAIRS.items()},
    "CLAIM6_MIN_CHEAP_SHARE": CLAIM6_MIN_CHEAP_SHARE,
    "CLAIM6_MIN_RESOURCE_SHARE": CLAIM6_MIN_RESOURCE_SHARE,
    "CLAIM7_MIN_VALUE_FRACTION": CLAIM7_MIN_VALUE_FRACTION,
    "CLAIM7_JUDGED": list(CLAIM7_JUDGED),
}

CLAIM_TEXT = {
    1: "The learned manager's total score beats every static scheme and the random manager (Fig 3).",
    2: "Its regret is close to always-both, at a clearly lower resource cost (Fig 3).",
    3: "Early steps favour vision and both; later steps favour none and communication (Fig 4).",
    4: "Resource use falls as w rises; at the largest w the manager uses almost none (Fig 6).",
    5: "The learned manager beats random at every w and every cost pair (Figs 5, 7); the margin "
    "grows as the two costs diverge (Fig 7).",
    6: "At a 100x cost ratio the manager uses the cheap resource almost only (Fig 8).",
    7: "The costs are set so that choosing the same option during the game gives similar overall "
    "performance: value(vision) >= 0.5 price(vision), value(both) >= 0.5 price(both).",
}


class ClaimResult(NamedTuple):
    claim_id: int
    text: str
    status: str  # pass / fail / not decidable
    numbers: str  # the numbers (and CIs) that decide it
    details: dict[str, Any] = {}  # the deciding numbers, JSON-ready

    @property
    def passed(self) -> bool | None:
        """True / False, or None when not decidable."""
        return {PASS: True, FAIL: False}.get(self.status)

    def to_dict(self) -> dict:
        return {
            "id": self.claim_id,
            "text": self.text,
            "status": self.status,
            "passed": self.passed,
            "numbers": self.numbers,
            "details": self.details,
        }


def _result(claim_id: int, status: str, numbers: str, **details) -> ClaimResult:
    assert status in stats.VERDICTS, status
    return ClaimResult(claim_id, CLAIM_TEXT[claim_id], status, numbers, details)


def _f(x: float) -> str:
    return f"{x:.4g}" if x is not None and math.isfinite(x) else "nan"


def _ci_text(ci: stats.Interval, limit: float, verdict: str) -> str:
    """``mean [low, high]`` and, when the CI cannot decide, that it contains the limit."""
    text = ci.text()
    if verdict == UNDECIDED:
        text += " (CI undefined)" if not ci.defined else f" (CI contains {_f(limit)}: too wide)"
    return text


def _missing_managers(games: pd.DataFrame, needed) -> list[str]:
    present = set(games["manager"])
    return [m for m in needed if m not in present]


# ---------------------------------------------------------------- claims 1, 2, 7 (games.csv)


def claim1(games: pd.DataFrame | None) -> ClaimResult:
    if games is None:
        return _result(1, UNDECIDED, "games.csv absent")
    missing = _missing_managers(games, ("learned", *CLAIM1_BASELINES))
    if missing:
        return _result(1, UNDECIDED, f"games.csv lacks manager(s) {', '.join(missing)}")
    try:
        wide = stats.paired(games, ("learned", *CLAIM1_BASELINES), "score")
    except ValueError as err:
        return _result(1, UNDECIDED, f"games.csv cannot be paired: {err}")
    means = wide.mean()
    best = str(means[list(CLAIM1_BASELINES)].idxmin())
    diffs = {m: stats.bootstrap_ci(wide["learned"] - wide[m]) for m in CLAIM1_BASELINES}
    verdict = stats.below(diffs[best])
    others = "; ".join(f"{m} {diffs[m].text()}" for m in CLAIM1_BASELINES if m != best)
    return _result(
        1,
        verdict,
        f"learned - best ({best}, mean score {_f(means[best])}) = "
        f"{_ci_text(diffs[best], 0, verdict)} over {len(wide)} paired games (must lie "
        f"below 0); learned - others: {others}",
        best=best,
        diff={m: d.to_dict() for m, d in diffs.items()},
    )


def claim2(games: pd.DataFrame | None) -> ClaimResult:
    if games is None:
        return _result(2, UNDECIDED, "games.csv absent")
    needed = ("learned", "always_none", "always_both")
    missing = _missing_managers(games, needed)
    if missing:
        return _result(2, UNDECIDED, f"games.csv lacks manager(s) {', '.join(missing)}")
    try:
        regret = stats.paired(games, needed, "regret")
        cost = stats.paired(games, needed, "cost").loc[regret.index]
    except ValueError as err:
        return _result(2, UNDECIDED, f"games.csv cannot be paired: {err}")
    value = stats.bootstrap_ci(regret["always_none"] - regret["always_both"])
    excess = stats.bootstrap_ci(
        regret["learned"]
        - regret["always_both"]
        - CLAIM2_VALUE_FRACTION * (regret["always_none"] - regret["always_both"])
    )
    spend = stats.bootstrap_ci(cost["learned"] - CLAIM2_COST_FRACTION * cost["always_both"])
    v_regret, v_cost = stats.below(excess), stats.below(spend)
    premise = stats.above(value, 0.0)  # the resources are worth something to these workers
    verdict = stats.combine([v_regret, v_cost]) if premise == PASS else UNDECIDED
    numbers = (
        f"value(both) = regret(none) - regret(both) = {value.text()}"
        + {
            PASS: "",
            UNDECIDED: " (CI contains 0: the resources' worth is not established, "
            "so 'close to always-both' cannot be decided)",
            FAIL: " (CI below 0: both resources make these workers worse, so 'close to always-both' "
            "holds for a manager that never grants them and says nothing)",
        }[premise]
        + f"; regret(learned) - regret(both) - {CLAIM2_VALUE_FRACTION:.0%} value(both) = "
        f"{_ci_text(excess, 0, v_regret)} (must be <= 0; regret learned "
        f"{_f(regret['learned'].mean())}, both {_f(regret['always_both'].mean())}); "
        f"cost(learned) - {CLAIM2_COST_FRACTION:.0%} cost(both) = {_ci_text(spend, 0, v_cost)} "
        f"(must be <= 0; cost learned {_f(cost['learned'].mean())}, both "
        f"{_f(cost['always_both'].mean())})"
    )
    return _result(
        2, verdict, numbers, value_both=value.to_dict(), regret_excess=excess.to_dict(), cost_excess=spend.to_dict()
    )


def resource_values(games: pd.DataFrame | None) -> list[dict] | None:
    """Claim 7's table from the static schemes' games: per resource option, value(o) with its
    paired CI, price(o) (the mean cost of an always_o game = max_steps x c(o)), the ratio, and
    whether value >= 50% price (pass / fail / not decidable; only vision and both are judged)."""
    if games is None:
        return None
    needed = [f"always_{o}" for o in ("none", *CLAIM7_SHOWN)]
    if _missing_managers(games, needed):
        return None
    try:
        regret = stats.paired(games, needed, "regret")
        cost = stats.paired(games, needed, "cost").loc[regret.index]
    except ValueError:
        return None
    rows = []
    for o in CLAIM7_SHOWN:
        value = stats.bootstrap_ci(regret["always_none"] - regret[f"always_{o}"])
        price = float(cost[f"always_{o}"].mean())
        limit = CLAIM7_MIN_VALUE_FRACTION * price
        rows.append(
            {
                "option": o,
                "value": value.mean,
                "value_ci_low": value.low,
                "value_ci_high": value.high,
                "price": price,
                "value_over_price": value.mean / price if price > 0 else math.nan,
                "limit": limit,
                "judged": o in CLAIM7_JUDGED,
                "verdict": stats.above(value, limit) if o in CLAIM7_JUDGED else "shown",
                "games": value.n,
            }
        )
    return rows


def claim7(games: pd.DataFrame | None) -> ClaimResult:
    if games is None:
        return _result(7, UNDECIDED, "games.csv absent")
    missing = _missing_managers(games, [f"always_{o}" for o in ("none", *CLAIM7_SHOWN)])
    if missing:
        return _result(7, UNDECIDED, f"games.csv lacks manager(s) {', '.join(missing)}")
    rows = resource_values(games)
    if rows is None:
        return _result(7, UNDECIDED, "games.csv: the static managers' games cannot be paired by seed")
    parts = []
    for r in rows:
        ci = stats.Interval(r["value"], r["value_ci_low"], r["value_ci_high"], r["games"], stats.BOOTSTRAP_KIND)
        text = f"value({r['option']}) = {ci.text()} vs price {_f(r['price'])} (ratio {_f(r['value_over_price'])})"
        if r["judged"]:
            text += f", must be >= {_f(r['limit'])}"
            if r["verdict"] == UNDECIDED:
                text += " (CI contains the limit: too wide)"
            text += f": {r['verdict']}"
        else:
            text += " (shown, not judged)"
        parts.append(text)
    verdict = stats.combine(r["verdict"] for r in rows if r["judged"])
    return _result(7, verdict, "; ".join(parts), values=rows)


# ---------------------------------------------------------------- claim 3 (steps.csv)


def claim3(steps: pd.DataFrame | None) -> ClaimResult:
    if steps is None:
        return _result(3, UNDECIDED, "steps.csv absent")
    rows = steps[steps["manager"] == "learned"]
    if rows.empty:
        return _result(3, UNDECIDED, "steps.csv has no learned-manager steps")
    (e0, e1), (l0, l1) = CLAIM3_EARLY_STEPS, CLAIM3_LATE_STEPS
    early, late = rows[rows["t"].between(e0, e1)], rows[rows["t"].between(l0, l1)]
    if early.empty or late.empty:
        return _result(
            3,
            UNDECIDED,
            f"steps.csv has no learned steps in {e0}-{e1} or in {l0}-{l1} (steps {rows['t'].min()}-{rows['t'].max()})",
        )
    share = lambda frame: float(frame["option"].isin(("vision", "both")).mean())  # noqa: E731
    ve, vl = share(early), share(late)
    split = phases_mod.segment_phases(phases_mod.counts_from_steps(steps))
    n_phases, first_end = len(split.phases), split.phases[0].end
    conditions = {
        "early_share": ve >= CLAIM3_MIN_EARLY_SHARE,
        "early_vs_late": ve >= CLAIM3_MIN_RATIO * vl,
        "phases": n_phases >= CLAIM3_MIN_PHASES and first_end <= CLAIM3_FIRST_PHASE_END,
    }
    verdict = PASS if all(conditions.values()) else FAIL
    return _result(
        3,
        verdict,
        f"vision+both share steps {e0}-{e1}: {ve:.3f} (must be >= {CLAIM3_MIN_EARLY_SHARE}); "
        f"steps {l0}-{l1}: {vl:.3f} (early must be >= {CLAIM3_MIN_RATIO} x late = "
        f"{CLAIM3_MIN_RATIO * vl:.3f}); phase detector: {n_phases} phase(s), the first ending "
        f"at step {first_end} (need >= {CLAIM3_MIN_PHASES}, first ending by step "
        f"{CLAIM3_FIRST_PHASE_END}): {split.rule}",
        early_share=ve,
        late_share=vl,
        phases=n_phases,
        first_phase_end=first_end,
        conditions=conditions,
    )


# ---------------------------------------------------------------- claims 4-6 (summary.csv)


def _match(values, target: float) -> np.ndarray:
    return np.isclose(np.asarray(values, float), target, rtol=1e-4, atol=1e-9)


def _pair_rows(frame: pd.DataFrame, pair) -> pd.DataFrame:
    return frame[_match(frame["vision_cost"], pair[0]) & _match(frame["comm_cost"], pair[1])]


def _w_label(w: float) -> str:
    return f"w={w:.3g}"


def _pair_label(pair) -> str:
    return f"(c_v={pair[0]:g}, c_c={pair[1]:g})"


def study_cost_scale(summary: pd.DataFrame | None) -> float | None:
    """The factor the study's prices are the paper's times (design.md §1.9): its default pair, the
    one with the paper's default ratio c_v / c_c (in the w grid, else in the costs grid), over the
    paper's default pair. 1 without a summary; None when no such pair exists, or several."""
    if summary is None or summary.empty:
        return 1.0
    cv0, cc0 = CLAIM_DEFAULT_PAIR
    for grid in (WEIGHT_GRID, COSTS_GRID):
        rows = summary[summary["grid"] == grid]
        pairs = {(float(cv), float(cc)) for cv, cc in zip(rows["vision_cost"], rows["comm_cost"])}
        if grid == COSTS_GRID:
            pairs = {(cv, cc) for cv, cc in pairs if cc > 0 and math.isclose(cv / cc, cv0 / cc0, rel_tol=1e-6)}
        if len(pairs) == 1:
            ((cv, cc),) = pairs
            scale = cv / cv0
            return scale if scale > 0 and math.isclose(cc, scale * cc0, rel_tol=1e-6) else None
        if pairs:
            return None
    return None


def _scale_text(scale: float) -> str:
    return "" if scale == 1.0 else f"cost pairs at {scale:g} x the paper's (design.md §1.9); "


def claim4(summary: pd.DataFrame | None, option_by_step: pd.DataFrame | None = None) -> ClaimResult:
    table = shares_by_setting(summary, option_by_step).get(WEIGHT_GRID)
    if table is None:
        return _result(4, UNDECIDED, "no weight_ratio shares (summary.csv / option_by_step.csv)")
    rows, missing = [], []
    for w in CLAIM_W_GRID:
        hit = table[_match(table["w"], w)]
        if hit.empty:
            missing.append(_w_label(w))
        else:
            rows.append(hit.iloc[0])
    if missing:
        return _result(
            4,
            UNDECIDED,
            f"weight_ratio grid lacks {len(missing)} of {len(CLAIM_W_GRID)} settings: {', '.join(missing)}",
            missing=missing,
        )
    t = pd.DataFrame(rows)
    use = (
        t["share_vision"] * t["vision_cost"]
        + t["share_comm"] * t["comm_cost"]
        + t["share_both"] * (t["vision_cost"] + t["comm_cost"])
    )
    rho = float(spearmanr(t["w"], use).statistic) if use.nunique() > 1 else math.nan
    none_at_max = float(t["share_none"].iloc[-1])
    verdict = (
        PASS
        if (math.isfinite(rho) and rho <= CLAIM4_MAX_SPEARMAN and none_at_max >= CLAIM4_MIN_NONE_AT_MAX_W)
        else FAIL
    )
    rho_text = "undefined (constant use)" if not math.isfinite(rho) else f"{rho:.3f}"
    return _result(
        4,
        verdict,
        f"Spearman(w, sum share(o) c(o)) = {rho_text} over {len(t)} settings (must be <= "
        f"{CLAIM4_MAX_SPEARMAN}); share_none at w={t['w'].iloc[-1]:g}: {none_at_max:.3f} "
        f"(must be >= {CLAIM4_MIN_NONE_AT_MAX_W})",
        spearman=rho,
        none_at_max_w=none_at_max,
        cost_weighted_use=list(map(float, use)),
    )


def _errored(trials: pd.DataFrame | None) -> pd.DataFrame:
    if trials is None or trials.empty or "status" not in trials:
        return pd.DataFrame(columns=["grid", "w", "vision_cost", "comm_cost", "trial", "error"])
    bad = trials[trials["status"] != "finished"]
    return bad.assign(error=bad["error"] if "error" in bad else "errored")


def _relative_margins(summary: pd.DataFrame) -> pd.DataFrame:
    """Per costs-grid trial: (random - learned) / |random|, from the trial's two summary rows."""
    rows = summary[summary["grid"] == COSTS_GRID]
    wide = rows.pivot_table(
        index=["trial", "vision_cost", "comm_cost"], columns="manager", values="score"
    ).reset_index()
    if not {"learned", "random"} <= set(wide.columns):
        return pd.DataFrame(columns=["vision_cost", "comm_cost", "margin"])
    wide["margin"] = (wide["random"] - wide["learned"]) / wide["random"].abs()
    return wide


def _same_setting(a: tuple, b: tuple) -> bool:
    """Two (grid, w, pair) settings of claim 5: w compared on the w grid, the pair on the costs grid."""
    if a[0] != b[0]:
        return False
    if a[0] == WEIGHT_GRID:
        return bool(_match([a[1]], b[1])[0])
    return bool(_match([a[2][0]], b[2][0])[0] and _match([a[2][1]], b[2][1])[0])


def _claim5_settings(aggs: dict[str, pd.DataFrame], errored: pd.DataFrame, pairs: list[tuple]) -> list[tuple]:
    """The 22 settings of the study, then any other setting the sweep ran or tried (an errored
    trial off the study's grid is named too)."""
    settings = [(WEIGHT_GRID, w, None) for w in CLAIM_W_GRID] + [(COSTS_GRID, None, p) for p in pairs]
    for grid in (WEIGHT_GRID, COSTS_GRID):
        seen = pd.concat(
            [
                aggs[grid][aggs[grid]["manager"] == "learned"][["w", "vision_cost", "comm_cost"]],
                errored[errored["grid"] == grid][["w", "vision_cost", "comm_cost"]],
            ]
        )
        for w, cv, cc in seen.itertuples(index=False):
            key = (grid, float(w), None) if grid == WEIGHT_GRID else (grid, None, (float(cv), float(cc)))
            if not any(_same_setting(key, other) for other in settings):
                settings.append(key)
    return settings


def _no_scale(claim_id: int) -> ClaimResult:
    return _result(
        claim_id,
        UNDECIDED,
        f"the study's cost pairs are no multiple of the paper's: no single pair with the paper's default "
        f"ratio c_v/c_c = {CLAIM_DEFAULT_PAIR[0] / CLAIM_DEFAULT_PAIR[1]:g} to scale them by",
    )


def claim5(summary: pd.DataFrame | None, trials: pd.DataFrame | None = None) -> ClaimResult:
    if summary is None:
        return _result(5, UNDECIDED, "summary.csv absent")
    scale = study_cost_scale(summary)
    if scale is None:
        return _no_scale(5)
    pairs = scale_pairs(CLAIM_COST_PAIRS, scale)
    errored = _errored(trials)
    aggs = {grid: aggregate_settings(summary, grid) for grid in (WEIGHT_GRID, COSTS_GRID)}
    settings = _claim5_settings(aggs, errored, pairs)
    verdicts, lost, undecided, failed_trials, missing = [], [], [], [], []
    per_setting = []
    for grid, w, pair in settings:
        label = _w_label(w) if grid == WEIGHT_GRID else _pair_label(pair)
        agg, err = aggs[grid], errored[errored["grid"] == grid]
        if grid == WEIGHT_GRID:
            learned, bad = agg[(agg["manager"] == "learned") & _match(agg["w"], w)], err[_match(err["w"], w)]
        else:
            learned, bad = _pair_rows(agg[agg["manager"] == "learned"], pair), _pair_rows(err, pair)
        if len(bad):
            failed_trials.append(
                f"{label}: trial {', '.join(map(str, bad['trial']))} errored ({str(bad['error'].iloc[0])[:80]})"
            )
            verdicts.append(FAIL)
            continue
        if learned.empty or not math.isfinite(float(learned["diff_random"].iloc[0])):
            missing.append(label)
            verdicts.append(FAIL)
            continue
        r = learned.iloc[0]
        ci = stats.Interval(
            float(r["diff_random"]),
            float(r["diff_random_ci_low"]),
            float(r["diff_random_ci_high"]),
            int(r["seeds"]),
            str(r["err_kind"]),
        )
        v = stats.below(ci)
        verdicts.append(v)
        per_setting.append({"setting": label, "seeds": int(r["seeds"]), **ci.to_dict(), "verdict": v})
        if v == FAIL:
            lost.append(f"{label} {ci.text()}")
        elif v == UNDECIDED:
            undecided.append(f"{label} {ci.text()}")
    # The margin's growth over the 11 pairs.
    margins = _relative_margins(summary)
    points = []
    for pair in pairs:
        hit = _pair_rows(margins, pair)
        if len(hit):
            points.append((abs(math.log(pair[0] / pair[1])), float(hit["margin"].mean()), pair))
    if len(points) == len(pairs) and len({m for _, m, _ in points}) > 1:
        rho = float(spearmanr([x for x, _, _ in points], [m for _, m, _ in points]).statistic)
    else:
        rho = math.nan
    margin_verdict = PASS if math.isfinite(rho) and rho >= CLAIM5_MIN_MARGIN_SPEARMAN else FAIL
    verdict = stats.combine([*verdicts, margin_verdict])
    n = len(settings)
    wins = sum(v == PASS for v in verdicts)
    kinds = " / ".join(sorted({s["ci"] for s in per_setting})) or "no CI"
    parts = [f"{_scale_text(scale)}learned - random CI below 0 at {wins}/{n} settings ({kinds})"]
    if failed_trials:
        parts.append("errored: " + "; ".join(failed_trials))
    if missing:
        parts.append("missing: " + ", ".join(missing))
    if lost:
        parts.append("random better: " + "; ".join(lost))
    if undecided:
        parts.append("CI contains 0 (too wide): " + "; ".join(undecided))
    margin_text = ", ".join(f"({p[0]:g}, {p[1]:g}) {m:.1%}" for _, m, p in points)
    rho_text = (
        f"{rho:.3f}"
        if math.isfinite(rho)
        else (
            f"undefined ({len(points)} of {len(pairs)} pairs)"
            if len(points) < len(pairs)
            else "undefined (constant margin)"
        )
    )
    parts.append(
        f"Spearman(|log(c_v/c_c)|, relative margin) = {rho_text} (must be >= "
        f"{CLAIM5_MIN_MARGIN_SPEARMAN}); margins (random - learned)/random: {margin_text}"
    )
    return _result(
        5,
        verdict,
        "; ".join(parts),
        settings=per_setting,
        errored=failed_trials,
        missing=missing,
        margin_spearman=rho,
        cost_scale=scale,
    )


def claim6(summary: pd.DataFrame | None, option_by_step: pd.DataFrame | None = None) -> ClaimResult:
    table = shares_by_setting(summary, option_by_step).get(COSTS_GRID)
    if table is None:
        return _result(6, UNDECIDED, "no costs-grid shares (summary.csv / option_by_step.csv)")
    scale = study_cost_scale(summary)
    if scale is None:
        return _no_scale(6)
    parts, verdicts, details = [], [], {"cost_scale": scale}
    for paper_pair, cheap in CLAIM6_PAIRS.items():
        (pair,) = scale_pairs([paper_pair], scale)
        row = _pair_rows(table, pair)
        if row.empty:
            parts.append(f"{_pair_label(pair)}: missing")
            verdicts.append(UNDECIDED)
            continue
        used = 1.0 - float(row["share_none"].iloc[0])
        share = float(row[f"resource_{cheap}"].iloc[0])
        ok = used >= CLAIM6_MIN_RESOURCE_SHARE and math.isfinite(share) and share >= CLAIM6_MIN_CHEAP_SHARE
        verdicts.append(PASS if ok else FAIL)
        share_text = (
            "no resource used at all"
            if not math.isfinite(share)
            else f"{cheap} alone {share:.3f} of the resource steps"
        )
        parts.append(f"{_pair_label(pair)}: {share_text}, resource steps {used:.4f} of all steps")
        details[f"{pair[0]:g},{pair[1]:g}"] = {"cheap": cheap, "cheap_share": share, "resource_share": used}
    verdict = stats.combine(verdicts)
    return _result(
        6,
        verdict,
        _scale_text(scale) + "; ".join(parts) + f" (cheap share must be >= {CLAIM6_MIN_CHEAP_SHARE}, "
        f"resource steps >= {CLAIM6_MIN_RESOURCE_SHARE})",
        **details,
    )


def check_claims(tables: dict[str, pd.DataFrame]) -> list[ClaimResult]:
    """All seven claims from the tables of ``analysis.figures.load_results`` (any may be absent),
    plus ``trials`` (``trials.json``'s rows: which sweep trials errored)."""
    games, steps = tables.get("games"), tables.get("steps")
    summary, obs = tables.get("summary"), tables.get("option_by_step")
    return [
        claim1(games),
        claim2(games),
        claim3(steps),
        claim4(summary, obs),
        claim5(summary, tables.get("trials")),
        claim6(summary, obs),
        claim7(games),
    ]
