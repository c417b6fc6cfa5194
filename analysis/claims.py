"""The paper's seven claims (design.md §6) as data: each claim is a list of conditions, and one
judge decides every condition, over one training draw or many.

A **condition** has a name, a per-draw statistic (a pure function of one draw's tables: games.csv,
steps.csv, summary.csv, option_by_step.csv, trials.json), a comparison (``<``, ``<=``, ``>``,
``>=``) and a limit; its role is *judged* (it decides the claim), *premise* (the claim can only be
decided when it passes) or *shown* (printed beside the others, never judged). A statistic that its
tables cannot give raises ``NoData`` with the verdict that absence means (claim 5 fails on a
missing or errored setting; the others are not decidable).

**The one CI rule** (``rayso.common.stats``). Over one draw, a statistic that is a mean over the
held-out games (every manager plays the same seeds, so comparisons are per-game paired
differences) gets its seeded bootstrap CI over games; one read from a summary row keeps the CI the
row gives (over games, or the t CI over Tier II seeds); any other statistic (a share, a
Spearman, a count of phases) is a point, decided by its value. Over several draws every statistic
gets the same CI: the mean over draws with rliable's stratified bootstrap over draws, each
resampled draw also resampling its games when the statistic has them. The verdict reads that
CI against the limit (``stats.decide``): pass, fail, or not decidable; not decidable is never a
pass. A claim fails if a judged condition fails, passes only if every judged condition and
premise passes, and is otherwise not decidable.

Definitions (design.md §6): ``value(o) = regret(always_none) - regret(always_o)`` (paired per
game); ``price(o) = max_steps * c(o)``, read from games.csv as the mean cost of an always_o game.

The claims, as judged:

1. learned - best of the static schemes and random, score per game < 0 ("best" = lowest mean
   score over every draw); the differences to the others are shown.
2. premise value(both) > 0 (resources worth nothing, or less, make "close to always-both" true of
   a manager that never grants one); regret(learned) - regret(both) - 25% value(both) <= 0 and
   cost(learned) - 60% cost(both) <= 0, paired per game.
3. The learned manager's vision+both share in steps 0-9 >= 0.2, that share minus 1.5 x its share
   in steps 20-49 >= 0, and the phase detector (``phases.segment_phases``) finds >= 2 phases, the
   first ending by step 20. From steps.csv, or else from option_by_step.csv at the default setting
   (the weight grid at w = 1: the same manager and games as the Figs 3-4 evaluation).
4. Spearman(w, sum_o share(o) c(o)) over the 11 settings of the w grid <= -0.8 and share(none)
   >= 0.9 at the largest w.
5. At each of the 22 settings (``CLAIM_W_GRID`` x the w grid's cost pair, and ``CLAIM_COST_PAIRS``
   times the study's cost scale, ``study_cost_scale``) learned - random < 0 (a missing or errored
   setting fails the claim and is named), and Spearman(|log(c_v/c_c)|, relative margin (random -
   learned) / random, mean over seeds) over the 11 pairs >= 0.6.
6. At (10, 0.1) and (0.1, 10) (times the study's cost scale): the cheap resource alone >= 90% of the
   steps that use any resource, and >= 5% of all steps use a resource.
7. value(vision) >= 0.5 price(vision) and value(both) >= 0.5 price(both); value(comm) against half
   its price is shown, not judged.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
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
JUDGED, PREMISE, SHOWN = "judged", "premise", "shown"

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
CLAIM3_DEFAULT_W = 1.0  # the Figs 3-4 setting's w, where option_by_step.csv stands in for steps.csv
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
    "CI": f"{stats.CONFIDENCE:.0%}; one draw: over games {stats.BOOTSTRAP_KIND}, {stats.N_RESAMPLES} resamples, "
    f"over Tier II seeds {stats.T_KIND}, else a point; several draws: {stats.DRAWS_KIND}",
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
    "CLAIM3_DEFAULT_W": CLAIM3_DEFAULT_W,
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

Tables = Mapping[str, pd.DataFrame]


class _Draw(Mapping):
    """One draw's tables, and the frames the claims derive from them, each derived once (claim 5
    reads a grid's settings at each of its 22 settings)."""

    def __init__(self, tables: Tables):
        self._tables, self._derived = tables, {}

    def __getitem__(self, name: str) -> pd.DataFrame:
        return self._tables[name]

    def __iter__(self):
        return iter(self._tables)

    def __len__(self) -> int:
        return len(self._tables)

    def derived(self, key: tuple, make: Callable[[], Any]) -> Any:
        if key not in self._derived:
            self._derived[key] = make()
        return self._derived[key]


def _derived(tables: Tables, key: tuple, make: Callable[[], Any]) -> Any:
    return tables.derived(key, make) if isinstance(tables, _Draw) else make()


def _settings(tables: Tables, grid: str) -> pd.DataFrame:
    """``aggregate_settings`` of the draw's summary (read, never changed)."""
    return _derived(tables, ("settings", grid), lambda: aggregate_settings(tables.get("summary"), grid))


# ---------------------------------------------------------------- conditions and the judge


class NoData(Exception):
    """A statistic its tables cannot give; ``verdict`` is what that absence means for the claim."""

    def __init__(self, reason: str, verdict: str = UNDECIDED):
        super().__init__(reason)
        self.reason, self.verdict = reason, verdict


@dataclasses.dataclass(frozen=True)
class Estimate:
    """One draw's value of a statistic, with what its CI over that draw is made of: ``games``
    (the per-game values whose mean it is) or ``interval`` (a CI computed upstream); neither for
    a point."""

    value: float
    games: np.ndarray | None = None
    interval: stats.Interval | None = None

    def ci(self) -> stats.Interval:
        """The CI of this draw alone (the module docstring's rule)."""
        if self.interval is not None:
            return self.interval
        if self.games is not None:
            return stats.bootstrap_ci(self.games)
        return stats.point(self.value)


@dataclasses.dataclass(frozen=True)
class Condition:
    """One condition of a claim: ``statistic(tables) op limit``."""

    name: str  # stable key: claim<id>.<what>, and the setting when there is one
    label: str  # what the report prints before the number
    statistic: Callable[[Tables], Estimate]
    op: str
    limit: float
    role: str = JUDGED
    group: str | None = None  # conditions of one group (claim 5's settings) are summarised together


@dataclasses.dataclass(frozen=True)
class Judged:
    """A condition decided: its verdict, the CI it read, and each draw's own estimate and verdict."""

    condition: Condition
    verdict: str
    ci: stats.Interval | None
    iqm: float | None = None  # the interquartile mean over draws (several draws only)
    draws: tuple[float, ...] = ()
    draw_verdicts: tuple[str, ...] = ()
    reason: str = ""  # why there is no estimate

    def to_dict(self) -> dict[str, Any]:
        c = self.condition
        out: dict[str, Any] = {"name": c.name, "label": c.label, "op": c.op, "limit": c.limit, "role": c.role}
        out["verdict"] = self.verdict
        out.update(self.ci.to_dict() if self.ci is not None else {"reason": self.reason})
        if len(self.draws) > 1:
            out.update(iqm=self.iqm, draws=list(self.draws), draw_verdicts=list(self.draw_verdicts))
        return out


def judge(condition: Condition, draws: Sequence[Tables]) -> Judged:
    """Decide ``condition`` over the draws' tables (one CI rule, the module docstring's)."""
    estimates, reasons = [], []
    for tables in draws:
        try:
            estimates.append(condition.statistic(tables))
        except NoData as missing:
            reasons.append(missing)
    if reasons:  # a draw without the data decides nothing across draws either
        first = reasons[0]
        verdict = first.verdict if condition.role == JUDGED else UNDECIDED
        return Judged(condition, verdict, None, reason=first.reason)
    own = [e.ci() for e in estimates]
    verdicts = tuple(stats.decide(ci, condition.op, condition.limit) for ci in own)
    if len(estimates) == 1:
        return Judged(condition, verdicts[0], own[0], draws=(estimates[0].value,), draw_verdicts=verdicts)
    values = [e.value for e in estimates]
    games = [e.games for e in estimates] if all(e.games is not None for e in estimates) else None
    ci = stats.across_draws(values, games)
    return Judged(condition, stats.decide(ci, condition.op, condition.limit), ci, stats.iqm(values),
                  tuple(values), verdicts)  # fmt: skip


class ClaimResult(NamedTuple):
    claim_id: int
    text: str
    status: str  # pass / fail / not decidable
    numbers: str  # the numbers (and CIs) that decide it, rendered from the judged conditions
    details: dict[str, Any] = {}  # the judged conditions by name, JSON-ready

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


def combine(judged: Sequence[Judged]) -> str:
    """A claim's verdict: a failed judged condition fails it; it passes only when every judged
    condition and premise passes; anything else is not decidable."""
    verdicts = [j.verdict for j in judged if j.condition.role == JUDGED]
    premises = [j.verdict for j in judged if j.condition.role == PREMISE]
    verdict = stats.combine(verdicts)
    return verdict if all(p == PASS for p in premises) else UNDECIDED


# ---------------------------------------------------------------- rendering


def _f(x: float | None) -> str:
    return f"{x:.4g}" if x is not None and math.isfinite(x) else "nan"


def _judged_text(j: Judged) -> str:
    c = j.condition
    if j.ci is None:
        return f"{c.label}: {j.reason}"
    number = _f(j.ci.mean) if j.ci.kind == stats.POINT_KIND else j.ci.text()
    text = f"{c.label} = {number}"
    if j.iqm is not None:
        text += f" (IQM {_f(j.iqm)}; per draw {', '.join(_f(v) for v in j.draws)})"
    if c.role == SHOWN:
        return text + f" (shown, not judged; {c.op} {_f(c.limit)}: {j.verdict})"
    text += f" (must be {c.op} {_f(c.limit)})"
    if j.verdict == UNDECIDED:
        text += " (CI undefined)" if not j.ci.defined else " (CI contains the limit: too wide)"
    elif c.role == PREMISE and j.verdict == FAIL:
        text += " (premise fails: the claim says nothing here)"
    return text


def _group_text(group: str, judged: Sequence[Judged]) -> str:
    wins = sum(j.verdict == PASS for j in judged)
    kinds = " / ".join(sorted({j.ci.kind for j in judged if j.ci is not None})) or "no CI"
    parts = [f"{group} at {wins}/{len(judged)} settings ({kinds})"]
    for verdict, what in ((FAIL, "against"), (UNDECIDED, "CI contains the limit (too wide)")):
        bad = [j for j in judged if j.verdict == verdict]
        if bad:
            items = [j.condition.label + (f" {j.ci.text()}" if j.ci is not None else f": {j.reason}") for j in bad]
            parts.append(f"{what}: " + "; ".join(items))
    return "; ".join(parts)


def render(judged: Sequence[Judged]) -> str:
    """The claim's deciding numbers: one phrase per condition, a group's conditions summarised."""
    parts, groups = [], {}
    for j in judged:
        g = j.condition.group
        if g is None:
            parts.append(_judged_text(j))
        elif g not in groups:
            groups[g] = [k for k in judged if k.condition.group == g]
            parts.append(_group_text(g, groups[g]))
    return "; ".join(parts)


@dataclasses.dataclass(frozen=True)
class Claim:
    """A claim: its text and the conditions it is made of (built from the study's draws: the
    settings it reads and the limits that depend on the study, such as a price)."""

    claim_id: int
    conditions: Callable[[Sequence[Tables]], list[Condition]]
    note: Callable[[Sequence[Tables]], str] | None = None  # context printed after the conditions

    @property
    def text(self) -> str:
        return CLAIM_TEXT[self.claim_id]

    def judge(self, draws: Sequence[Tables]) -> ClaimResult:
        try:
            conditions = self.conditions(draws)
        except NoData as missing:
            return ClaimResult(self.claim_id, self.text, missing.verdict, missing.reason, {})
        judged = [judge(c, draws) for c in conditions]
        details = {"draws": len(draws), "conditions": {j.condition.name: j.to_dict() for j in judged}}
        numbers = render(judged)
        if self.note is not None:
            try:
                numbers += f"; {self.note(draws)}"
            except NoData:
                pass  # the conditions already say what is missing
        return ClaimResult(self.claim_id, self.text, combine(judged), numbers, details)


# ---------------------------------------------------------------- statistics over the tables


def _table(tables: Tables, name: str) -> pd.DataFrame:
    frame = tables.get(name)
    if frame is None:
        raise NoData(f"{name}.csv absent")
    return frame


def _paired(tables: Tables, managers: Sequence[str], column: str) -> pd.DataFrame:
    games = _table(tables, "games")
    played = _derived(tables, ("managers",), lambda: set(games["manager"].unique()))
    missing = [m for m in managers if m not in played]
    if missing:
        raise NoData(f"games.csv lacks manager(s) {', '.join(missing)}")
    try:
        return stats.paired(games, managers, column)
    except ValueError as err:
        raise NoData(f"games.csv cannot be paired: {err}") from None


def per_game(fn: Callable[[Tables], pd.Series | np.ndarray]) -> Callable[[Tables], Estimate]:
    """A statistic that is the mean over the held-out games of per-game values."""

    def statistic(tables: Tables) -> Estimate:
        x = np.asarray(fn(tables), dtype=float)
        return Estimate(float(x.mean()) if len(x) else math.nan, games=x)

    return statistic


def point_of(fn: Callable[[Tables], float]) -> Callable[[Tables], Estimate]:
    """A statistic with nothing to resample within a draw."""
    return lambda tables: Estimate(float(fn(tables)))


def _diff(a: str, b: str, column: str = "score") -> Callable[[Tables], Estimate]:
    def values(tables: Tables) -> pd.Series:
        wide = _paired(tables, (a, b), column)
        return wide[a] - wide[b]

    return per_game(values)


def _mean_over_draws(draws: Sequence[Tables], manager: str, column: str) -> float:
    means = []
    for tables in draws:
        games = _table(tables, "games")
        rows = games[games["manager"] == manager]
        if rows.empty:
            raise NoData(f"games.csv lacks manager(s) {manager}")
        means.append(float(rows[column].mean()))
    return float(np.mean(means))


# ---------------------------------------------------------------- claims 1, 2, 7 (games.csv)


def _claim1(draws: Sequence[Tables]) -> list[Condition]:
    means = {m: _mean_over_draws(draws, m, "score") for m in CLAIM1_BASELINES}
    _mean_over_draws(draws, "learned", "score")  # the learned manager must be there too
    best = min(CLAIM1_BASELINES, key=lambda m: means[m])
    conditions = [Condition("claim1.learned_minus_best", f"learned - best ({best}, mean score {_f(means[best])})",
                            _diff("learned", best), "<", 0.0)]  # fmt: skip
    for m in CLAIM1_BASELINES:
        if m != best:
            conditions.append(Condition(f"claim1.learned_minus_{m}", f"learned - {m}", _diff("learned", m), "<", 0.0,
                                        role=SHOWN))  # fmt: skip
    return conditions


def _claim2(draws: Sequence[Tables]) -> list[Condition]:
    def value_both(tables: Tables) -> pd.Series:
        r = _paired(tables, ("always_none", "always_both"), "regret")
        return r["always_none"] - r["always_both"]

    def regret_excess(tables: Tables) -> pd.Series:
        r = _paired(tables, ("learned", "always_none", "always_both"), "regret")
        value = r["always_none"] - r["always_both"]
        return r["learned"] - r["always_both"] - CLAIM2_VALUE_FRACTION * value

    def cost_excess(tables: Tables) -> pd.Series:
        c = _paired(tables, ("learned", "always_both"), "cost")
        return c["learned"] - CLAIM2_COST_FRACTION * c["always_both"]

    return [
        Condition(
            "claim2.value_both",
            "value(both) = regret(none) - regret(both)",
            per_game(value_both),
            ">",
            0.0,
            role=PREMISE,
        ),  # fmt: skip
        Condition(
            "claim2.regret_excess",
            f"regret(learned) - regret(both) - {CLAIM2_VALUE_FRACTION:.0%} value(both)",
            per_game(regret_excess),
            "<=",
            0.0,
        ),  # fmt: skip
        Condition(
            "claim2.cost_excess",
            f"cost(learned) - {CLAIM2_COST_FRACTION:.0%} cost(both)",
            per_game(cost_excess),
            "<=",
            0.0,
        ),  # fmt: skip
    ]


def _value(option: str) -> Callable[[Tables], Estimate]:
    def values(tables: Tables) -> pd.Series:
        r = _paired(tables, ("always_none", f"always_{option}"), "regret")
        return r["always_none"] - r[f"always_{option}"]

    return per_game(values)


def _claim7(draws: Sequence[Tables]) -> list[Condition]:
    conditions = []
    for o in CLAIM7_SHOWN:
        price = _mean_over_draws(draws, f"always_{o}", "cost")  # max_steps x c(o): the same every game
        limit = CLAIM7_MIN_VALUE_FRACTION * price
        conditions.append(
            Condition(
                f"claim7.value_{o}",
                f"value({o}) vs price {_f(price)}",
                _value(o),
                ">=",
                limit,
                role=JUDGED if o in CLAIM7_JUDGED else SHOWN,
            )  # fmt: skip
        )
    return conditions


def resource_values(games: pd.DataFrame | None) -> list[dict] | None:
    """Claim 7's table from the static schemes' games of one draw: per resource option, value(o)
    with its paired CI, price(o), the ratio, and the verdict of value >= 50% price (only vision
    and both are judged)."""
    if games is None:
        return None
    try:
        conditions = _claim7([{"games": games}])
    except NoData:
        return None
    rows = []
    for c in conditions:
        j = judge(c, [{"games": games}])
        if j.ci is None:
            return None
        price = c.limit / CLAIM7_MIN_VALUE_FRACTION
        rows.append(
            {
                "option": c.name.rsplit("_", 1)[1],
                "value": j.ci.mean,
                "value_ci_low": j.ci.low,
                "value_ci_high": j.ci.high,
                "price": price,
                "value_over_price": j.ci.mean / price if price > 0 else math.nan,
                "limit": c.limit,
                "judged": c.role == JUDGED,
                "verdict": j.verdict if c.role == JUDGED else "shown",
                "games": j.ci.n,
            }
        )
    return rows


# ---------------------------------------------------------------- claim 3 (steps or option_by_step)


def _match(values, target: float) -> np.ndarray:
    return np.isclose(np.asarray(values, float), target, rtol=1e-4, atol=1e-9)


def learned_counts(tables: Tables) -> pd.DataFrame:
    """The learned manager's option counts per step (index t, columns ``OPTIONS``) of the Figs 3-4
    evaluation: from steps.csv, or from option_by_step.csv at the default setting (the same
    manager and games)."""
    steps = tables.get("steps")
    if steps is not None:
        if not (steps["manager"] == "learned").any():
            raise NoData("steps.csv has no learned-manager steps")
        return phases_mod.counts_from_steps(steps)
    obs = tables.get("option_by_step")
    if obs is None:
        raise NoData("steps.csv absent")
    rows = obs[(obs["manager"] == "learned") & (obs["grid"] == WEIGHT_GRID) & _match(obs["w"], CLAIM3_DEFAULT_W)]
    if rows.empty:
        raise NoData(f"steps.csv absent, and option_by_step.csv has no learned rows at w = {CLAIM3_DEFAULT_W:g}")
    return phases_mod.counts_from_option_by_step(rows)


def _share(counts: pd.DataFrame, steps: tuple[int, int]) -> float:
    rows = counts.loc[(counts.index >= steps[0]) & (counts.index <= steps[1])]
    if rows.to_numpy().sum() == 0:
        raise NoData(f"no learned steps in {steps[0]}-{steps[1]} (steps {counts.index.min()}-{counts.index.max()})")
    return float(rows[["vision", "both"]].to_numpy().sum() / rows.to_numpy().sum())


def _early_excess(tables: Tables) -> float:
    counts = learned_counts(tables)
    return _share(counts, CLAIM3_EARLY_STEPS) - CLAIM3_MIN_RATIO * _share(counts, CLAIM3_LATE_STEPS)


def _phases(tables: Tables) -> phases_mod.PhaseSplit:
    return phases_mod.segment_phases(learned_counts(tables))


def _claim3(draws: Sequence[Tables]) -> list[Condition]:
    (e0, e1), (l0, l1) = CLAIM3_EARLY_STEPS, CLAIM3_LATE_STEPS
    try:
        late = [_share(learned_counts(t), CLAIM3_LATE_STEPS) for t in draws]
        late_text = f" (late share {', '.join(f'{x:.3f}' for x in late)})"
    except NoData:
        late_text = ""
    return [
        Condition("claim3.early_share", f"vision+both share steps {e0}-{e1}",
                  point_of(lambda t: _share(learned_counts(t), CLAIM3_EARLY_STEPS)), ">=", CLAIM3_MIN_EARLY_SHARE),
        Condition("claim3.early_vs_late", f"early share - {CLAIM3_MIN_RATIO} x share steps {l0}-{l1}{late_text}",
                  point_of(_early_excess), ">=", 0.0),
        Condition("claim3.phases", "phases found by the detector", point_of(lambda t: len(_phases(t).phases)),
                  ">=", CLAIM3_MIN_PHASES),
        Condition("claim3.first_phase_end", "last step of the first phase",
                  point_of(lambda t: _phases(t).phases[0].end), "<=", CLAIM3_FIRST_PHASE_END),
    ]  # fmt: skip


# ---------------------------------------------------------------- claims 4-6 (summary.csv)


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


def _scale(draws: Sequence[Tables]) -> float:
    scale = study_cost_scale(draws[0].get("summary"))
    if scale is None:
        raise NoData(
            f"the study's cost pairs are no multiple of the paper's: no single pair with the paper's default "
            f"ratio c_v/c_c = {CLAIM_DEFAULT_PAIR[0] / CLAIM_DEFAULT_PAIR[1]:g} to scale them by"
        )
    return scale


def _scale_label(scale: float) -> str:
    return "" if scale == 1.0 else f"cost pairs at {scale:g} x the paper's (design.md §1.9): "


def _shares(tables: Tables, grid: str) -> pd.DataFrame:
    by_grid = _derived(
        tables, ("shares",), lambda: shares_by_setting(tables.get("summary"), tables.get("option_by_step"))
    )
    table = by_grid.get(grid)
    if table is None:
        raise NoData(f"no {grid} shares (summary.csv / option_by_step.csv)")
    return table


def _w_table(tables: Tables) -> pd.DataFrame:
    table = _shares(tables, WEIGHT_GRID)
    rows, missing = [], []
    for w in CLAIM_W_GRID:
        hit = table[_match(table["w"], w)]
        (missing.append(_w_label(w)) if hit.empty else rows.append(hit.iloc[0]))
    if missing:
        raise NoData(f"weight_ratio grid lacks {len(missing)} of {len(CLAIM_W_GRID)} settings: {', '.join(missing)}")
    return pd.DataFrame(rows)


def _use_spearman(tables: Tables) -> float:
    t = _w_table(tables)
    use = (
        t["share_vision"] * t["vision_cost"]
        + t["share_comm"] * t["comm_cost"]
        + t["share_both"] * (t["vision_cost"] + t["comm_cost"])
    )
    if use.nunique() < 2:  # use that does not move with w does not fall with it
        raise NoData("undefined (constant use)", FAIL)
    return float(spearmanr(t["w"], use).statistic)


def _claim4(draws: Sequence[Tables]) -> list[Condition]:
    return [
        Condition("claim4.spearman", f"Spearman(w, sum share(o) c(o)) over {len(CLAIM_W_GRID)} settings",
                  point_of(_use_spearman), "<=", CLAIM4_MAX_SPEARMAN),
        Condition("claim4.none_at_max_w", f"share_none at w={CLAIM_W_GRID[-1]:g}",
                  point_of(lambda t: float(_w_table(t)["share_none"].iloc[-1])), ">=", CLAIM4_MIN_NONE_AT_MAX_W),
    ]  # fmt: skip


def _errored(trials: pd.DataFrame | None) -> pd.DataFrame:
    if trials is None or trials.empty or "status" not in trials:
        return pd.DataFrame(columns=["grid", "w", "vision_cost", "comm_cost", "trial", "error"])
    bad = trials[trials["status"] != "finished"]
    return bad.assign(error=bad["error"] if "error" in bad else "errored")


def _setting_rows(frame: pd.DataFrame, grid: str, w: float | None, pair) -> pd.DataFrame:
    rows = frame[frame["grid"] == grid]
    return rows[_match(rows["w"], w)] if grid == WEIGHT_GRID else _pair_rows(rows, pair)


def _learned_minus_random(grid: str, w: float | None, pair) -> Callable[[Tables], Estimate]:
    """Claim 5 at one setting: learned - random from its summary rows (mean over Tier II seeds,
    with the CI those rows give). A missing or errored trial fails it; a setting that the study's
    trials (``trials.json``) do not hold leaves it not decidable."""

    def statistic(tables: Tables) -> Estimate:
        bad = _setting_rows(_errored(tables.get("trials")), grid, w, pair)
        if len(bad):
            raise NoData(f"trial {', '.join(map(str, bad['trial']))} errored ({str(bad['error'].iloc[0])[:80]})", FAIL)
        _table(tables, "summary")  # NoData when the draw has none
        agg = _settings(tables, grid)
        learned = _setting_rows(agg[agg["manager"] == "learned"], grid, w, pair)
        if learned.empty or not math.isfinite(float(learned["diff_random"].iloc[0])):
            trials = tables.get("trials")
            if trials is not None and not trials.empty and _setting_rows(trials, grid, w, pair).empty:
                # Not in the study's grids (one grid, or the joint study's one setting): a study
                # of fewer settings by design says nothing of this one.
                raise NoData("not in the study's grids", UNDECIDED)
            raise NoData("missing", FAIL)
        r = learned.iloc[0]
        ci = stats.Interval(float(r["diff_random"]), float(r["diff_random_ci_low"]), float(r["diff_random_ci_high"]),
                            int(r["seeds"]), str(r["err_kind"]))  # fmt: skip
        return Estimate(ci.mean, games=_paired_games(tables, grid, w, pair), interval=ci)

    return statistic


def _paired_games(tables: Tables, grid: str, w: float | None, pair) -> np.ndarray | None:
    """Claim 5 at one setting, per held-out game: learned - random (mean over the setting's Tier II
    seeds), from trial_games.csv when it keeps random's games; None when it does not. Over one draw
    the summary row's CI decides; across draws these games are resampled within each draw."""
    games = tables.get("trial_games")
    summary = tables.get("summary")
    if games is None or "manager" not in games or summary is None:
        return None
    trials = _setting_rows(summary[summary["manager"] == "learned"], grid, w, pair)["trial"].unique()
    # every trial's games pivoted once a draw; a manager none of these trials played drops out
    every = _derived(
        tables, ("trial_games",), lambda: games.pivot_table(index=["trial", "seed"], columns="manager", values="score")
    )
    wide = every[every.index.get_level_values("trial").isin(trials)].dropna(axis=1, how="all")
    if not {"learned", "random"} <= set(wide.columns) or wide.empty:
        return None
    diff = (wide["learned"] - wide["random"]).groupby(level="seed").mean()  # (games,) over the seeds
    return diff.to_numpy()


def _same_setting(a: tuple, b: tuple) -> bool:
    """Two (grid, w, pair) settings of claim 5: w compared on the w grid, the pair on the costs grid."""
    if a[0] != b[0]:
        return False
    if a[0] == WEIGHT_GRID:
        return bool(_match([a[1]], b[1])[0])
    return bool(_match([a[2][0]], b[2][0])[0] and _match([a[2][1]], b[2][1])[0])


def _claim5_settings(tables: Tables, pairs) -> list[tuple]:
    """The 22 settings of the study, then any other setting the sweep ran or tried (an errored
    trial off the study's grid is named too)."""
    settings = [(WEIGHT_GRID, w, None) for w in CLAIM_W_GRID] + [(COSTS_GRID, None, p) for p in pairs]
    errored = _errored(tables.get("trials"))
    for grid in (WEIGHT_GRID, COSTS_GRID):
        agg = _settings(tables, grid)
        seen = pd.concat(
            [
                agg[agg["manager"] == "learned"][["w", "vision_cost", "comm_cost"]],
                errored[errored["grid"] == grid][["w", "vision_cost", "comm_cost"]],
            ]
        )
        for w, cv, cc in seen.itertuples(index=False):
            key = (grid, float(w), None) if grid == WEIGHT_GRID else (grid, None, (float(cv), float(cc)))
            if not any(_same_setting(key, other) for other in settings):
                settings.append(key)
    return settings


def _margin_spearman(pairs) -> Callable[[Tables], float]:
    def statistic(tables: Tables) -> float:
        rows = _table(tables, "summary")
        rows = rows[rows["grid"] == COSTS_GRID]
        wide = rows.pivot_table(index=["trial", "vision_cost", "comm_cost"], columns="manager", values="score")
        wide = wide.reset_index()
        if not {"learned", "random"} <= set(wide.columns):
            raise NoData("the costs grid has no learned and random rows")
        wide["margin"] = (wide["random"] - wide["learned"]) / wide["random"].abs()
        points = [(abs(math.log(p[0] / p[1])), float(_pair_rows(wide, p)["margin"].mean())) for p in pairs]
        points = [(x, m) for x, m in points if math.isfinite(m)]
        if len(points) < len(pairs):
            raise NoData(f"margins at {len(points)} of {len(pairs)} pairs", FAIL)
        if len({m for _, m in points}) < 2:
            raise NoData("constant margin", FAIL)
        return float(spearmanr(*zip(*points)).statistic)

    return statistic


def _margins_text(summary: pd.DataFrame, pairs) -> str:
    rows = summary[summary["grid"] == COSTS_GRID]
    means = rows.pivot_table(index=["vision_cost", "comm_cost"], columns="manager", values="score").reset_index()
    parts = []
    for p in pairs:
        hit = _pair_rows(means, p)
        if len(hit) and {"learned", "random"} <= set(hit.columns):
            r = hit.iloc[0]
            parts.append(f"({p[0]:g}, {p[1]:g}) {(r['random'] - r['learned']) / abs(r['random']):.1%}")
    return ", ".join(parts)


def _claim5(draws: Sequence[Tables]) -> list[Condition]:
    _table(draws[0], "summary")
    scale = _scale(draws)
    pairs = scale_pairs(CLAIM_COST_PAIRS, scale)
    group = f"{_scale_label(scale)}learned - random < 0"
    conditions = []
    for grid, w, pair in _claim5_settings(draws[0], pairs):
        label = _w_label(w) if grid == WEIGHT_GRID else _pair_label(pair)
        name = f"claim5.{grid}.{label}"
        conditions.append(Condition(name, label, _learned_minus_random(grid, w, pair), "<", 0.0, group=group))
    conditions.append(
        Condition(
            "claim5.margin_spearman",
            "Spearman(|log(c_v/c_c)|, relative margin)",
            point_of(_margin_spearman(pairs)),
            ">=",
            CLAIM5_MIN_MARGIN_SPEARMAN,
        )  # fmt: skip
    )
    return conditions


def _claim5_note(draws: Sequence[Tables]) -> str:
    pairs = scale_pairs(CLAIM_COST_PAIRS, _scale(draws))
    return "margins (random - learned)/random: " + " | ".join(_margins_text(_table(t, "summary"), pairs) for t in draws)


def _cheap(pair, cheap: str, column: str) -> Callable[[Tables], float]:
    def statistic(tables: Tables) -> float:
        row = _pair_rows(_shares(tables, COSTS_GRID), pair)
        if row.empty:
            raise NoData("missing")
        used = 1.0 - float(row["share_none"].iloc[0])
        return used if column == "used" else float(row[f"resource_{cheap}"].iloc[0])

    return statistic


def _claim6(draws: Sequence[Tables]) -> list[Condition]:
    _shares(draws[0], COSTS_GRID)
    scale = _scale(draws)
    conditions = []
    for paper_pair, cheap in CLAIM6_PAIRS.items():
        (pair,) = scale_pairs([paper_pair], scale)
        label, key = _scale_label(scale) + _pair_label(pair), f"{pair[0]:g},{pair[1]:g}"
        conditions += [
            Condition(f"claim6.{key}.cheap_share", f"{label}: {cheap} alone, share of the resource steps",
                      point_of(_cheap(pair, cheap, "cheap")), ">=", CLAIM6_MIN_CHEAP_SHARE),
            Condition(f"claim6.{key}.resource_share", f"{label}: resource steps, share of all steps",
                      point_of(_cheap(pair, cheap, "used")), ">=", CLAIM6_MIN_RESOURCE_SHARE),
        ]  # fmt: skip
    return conditions


# ---------------------------------------------------------------- the claims

CLAIMS = {
    1: Claim(1, _claim1),
    2: Claim(2, _claim2),
    3: Claim(3, _claim3, lambda draws: "phases: " + " | ".join(_phases(t).rule for t in draws)),
    4: Claim(4, _claim4),
    5: Claim(5, _claim5, _claim5_note),
    6: Claim(6, _claim6),
    7: Claim(7, _claim7),
}


def judge_claims(draws: Sequence[Tables], ids: Sequence[int] = tuple(CLAIMS)) -> list[ClaimResult]:
    """The claims ``ids`` judged over the training draws' tables (one dict per draw, as
    ``analysis.figures.load_results`` gives them, plus ``trials``: which sweep trials errored).
    One draw is today's single study; several are judged by the across-draw CI."""
    if not draws:
        raise ValueError("no draws to judge")
    draws = [_Draw(t) for t in draws]
    return [CLAIMS[i].judge(draws) for i in ids]


def check_claims(tables: Tables, ids: Sequence[int] = tuple(CLAIMS)) -> list[ClaimResult]:
    """All seven claims (or ``ids``) over one study's tables."""
    return judge_claims([tables], ids)
