"""The study's confidence intervals and how a claim reads them, in one place.

Used by the sweep's summary rows (``rayso.sweep.trial``), the figures' aggregation
(``analysis.fig_sweeps``), the claims and the report (``analysis.claims``, ``analysis.report``).

* **Over games** (one trained manager, 1,000 held-out games): the mean and a 95% bootstrap CI,
  ``scipy.stats.bootstrap`` (BCa, ``N_RESAMPLES`` resamples, generator seeded with
  ``BOOTSTRAP_SEED``), so a report rebuilt from the same CSVs shows the same numbers.
* **Two managers compared**: every manager plays the same held-out seeds, so the comparison is
  *paired*: the per-game differences on the shared ``seed`` column, their mean and the bootstrap
  CI above. ``paired`` lines the managers up (only the seeds all of them played).
* **Several training seeds at a setting**: the mean over seeds of the per-seed means and the
  t-distribution CI ``mean ± t(0.975, n-1) · sd / sqrt(n)``.
* **Fig 3's error bars** (``normal_half_width``): the normal-approximation half-width
  ``NORMAL_Z · sd / sqrt(n)`` of a mean over games.
* Degenerate data: constant values give the CI ``[v, v]``; fewer than two values give a NaN CI,
  which no verdict reads as decided.

**Verdicts.** A condition "quantity < limit" is *pass* when the whole CI lies below the limit,
*fail* when the whole CI lies above it, and *not decidable* when the CI contains the limit or
is undefined (NaN). "quantity > limit" is the mirror image. A claim made of several conditions
fails if any fails, passes only if all pass, and is otherwise not decidable. Undecidable is
never pass.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy import stats as sps

CONFIDENCE = 0.95
N_RESAMPLES = 9999
BOOTSTRAP_SEED = 0
BOOTSTRAP_METHOD = "BCa"

PASS, FAIL, UNDECIDED = "pass", "fail", "not decidable"
VERDICTS = (PASS, FAIL, UNDECIDED)


class Interval(NamedTuple):
    """A mean with its CI; ``kind`` says which CI (it is printed beside it)."""

    mean: float
    low: float
    high: float
    n: int
    kind: str

    @property
    def defined(self) -> bool:
        return math.isfinite(self.low) and math.isfinite(self.high)

    def contains(self, value: float = 0.0) -> bool:
        """True also when the CI is undefined: it excludes nothing."""
        return not self.defined or self.low <= value <= self.high

    def text(self, digits: int = 4) -> str:
        f = lambda x: f"{x:.{digits}g}" if math.isfinite(x) else "nan"  # noqa: E731
        return f"{f(self.mean)} [{f(self.low)}, {f(self.high)}]"

    def shift(self, by: float) -> Interval:
        return self._replace(mean=self.mean + by, low=self.low + by, high=self.high + by)

    def to_dict(self) -> dict:
        return {"mean": self.mean, "ci_low": self.low, "ci_high": self.high, "n": self.n, "ci": self.kind}


BOOTSTRAP_KIND = f"{CONFIDENCE:.0%} bootstrap CI over games ({BOOTSTRAP_METHOD}, seed {BOOTSTRAP_SEED})"
T_KIND = f"{CONFIDENCE:.0%} t CI over seeds"


def _finite(values, kind: str) -> tuple[np.ndarray, Interval | None]:
    """The finite values, and the Interval itself when fewer than two leave no CI to compute."""
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return x, Interval(math.nan, math.nan, math.nan, 0, kind)
    if len(x) < 2:
        return x, Interval(float(x.mean()), math.nan, math.nan, 1, kind)
    return x, None


def bootstrap_ci(
    values, *, confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> Interval:
    """Mean of ``values`` with its seeded bootstrap CI (see the module docstring)."""
    x, short = _finite(values, BOOTSTRAP_KIND)
    if short is not None:
        return short
    n, mean = len(x), float(x.mean())
    if np.ptp(x) <= 1e-12 * max(1.0, abs(mean)):
        return Interval(mean, mean, mean, n, BOOTSTRAP_KIND)
    res = sps.bootstrap(
        (x,),
        np.mean,
        confidence_level=confidence,
        n_resamples=n_resamples,
        method=BOOTSTRAP_METHOD,
        vectorized=True,
        random_state=np.random.default_rng(seed),
    )
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (math.isfinite(low) and math.isfinite(high)):  # BCa can fail on near-degenerate data
        res = sps.bootstrap(
            (x,),
            np.mean,
            confidence_level=confidence,
            n_resamples=n_resamples,
            method="percentile",
            vectorized=True,
            random_state=np.random.default_rng(seed),
        )
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return Interval(mean, low, high, n, BOOTSTRAP_KIND)


def t_ci(values, *, confidence: float = CONFIDENCE) -> Interval:
    """Mean over seeds with the t-distribution CI; NaN CI for fewer than two values."""
    x, short = _finite(values, T_KIND)
    if short is not None:
        return short
    n, mean = len(x), float(x.mean())
    half = float(sps.t.ppf(0.5 + confidence / 2, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return Interval(mean, mean - half, mean + half, n, T_KIND)


# z of the two-sided normal CI at CONFIDENCE (norm.ppf(0.975) = 1.95996...), rounded to 1.96 as
# Fig 3 has always drawn it.
NORMAL_Z = 1.96


def normal_half_width(values) -> float:
    """Half-width ``NORMAL_Z · sd / sqrt(n)`` of the normal-approximation CI of the mean of
    ``values`` (sd with ddof 1; one value gives 0): the error bars of Fig 3."""
    x = np.asarray(values, dtype=float).ravel()
    sd = float(x.std(ddof=1)) if len(x) > 1 else 0.0
    return NORMAL_Z * sd / np.sqrt(len(x))


def paired(games: pd.DataFrame, managers: Iterable[str], column: str = "score", on: str = "seed") -> pd.DataFrame:
    """``column`` of each manager, one row per ``on`` value that every manager played (index
    ``on``, one column per manager). ``ValueError`` naming the manager if one has no games or a
    seed twice, or if the managers share no seed."""
    managers = list(managers)
    wide = {}
    for m in managers:
        g = games.loc[games["manager"] == m, [on, column]]
        if g.empty:
            raise ValueError(f"no games of manager `{m}`")
        if g[on].duplicated().any():
            raise ValueError(f"manager `{m}` played {on} {g[on][g[on].duplicated()].iloc[0]} twice")
        wide[m] = g.set_index(on)[column]
    frame = pd.DataFrame(wide).dropna()
    if frame.empty:
        raise ValueError(f"managers {', '.join(managers)} share no `{on}`")
    return frame.sort_index()


def paired_diff(games: pd.DataFrame, a: str, b: str, column: str = "score", on: str = "seed", **kwargs) -> Interval:
    """Mean of the per-game ``a - b`` on the shared seeds with its bootstrap CI."""
    frame = paired(games, (a, b), column, on)
    return bootstrap_ci(frame[a] - frame[b], **kwargs)


def below(ci: Interval, limit: float = 0.0) -> str:
    """Verdict of "quantity < limit": pass / fail / not decidable (module docstring)."""
    if not ci.defined:
        return UNDECIDED
    if ci.high < limit:
        return PASS
    if ci.low > limit:
        return FAIL
    return UNDECIDED


def above(ci: Interval, limit: float = 0.0) -> str:
    """Verdict of "quantity > limit"."""
    if not ci.defined:
        return UNDECIDED
    if ci.low > limit:
        return PASS
    if ci.high < limit:
        return FAIL
    return UNDECIDED


def combine(verdicts: Iterable[str]) -> str:
    """All conditions of a claim: any fail -> fail; all pass -> pass; else not decidable."""
    verdicts = list(verdicts)
    if FAIL in verdicts:
        return FAIL
    if verdicts and all(v == PASS for v in verdicts):
        return PASS
    return UNDECIDED


# ---------------------------------------------------------------- one rule for every condition

POINT_KIND = "point estimate (no resampling unit)"
DRAWS_KIND = f"{CONFIDENCE:.0%} stratified bootstrap CI over training draws (percentile, seed {BOOTSTRAP_SEED})"
DRAWS_GAMES_KIND = (
    f"{CONFIDENCE:.0%} stratified bootstrap CI over training draws and their games (percentile, seed {BOOTSTRAP_SEED})"
)
OPS = ("<", "<=", ">", ">=")
# Fewer draws than this give no across-draw CI (a bootstrap over two values covers nothing): such a
# study's verdicts are not decidable, and each draw's own verdict is still shown.
MIN_DRAWS = 3


def point(value: float) -> Interval:
    """A statistic with nothing to resample (one draw of a Spearman, a share): the CI is the value."""
    v = float(value)
    return Interval(v, v, v, 1, POINT_KIND)


def decide(ci: Interval, op: str, limit: float) -> str:
    """Verdict of "quantity ``op`` limit": pass when every value of the CI satisfies it, fail when
    none does, not decidable otherwise or when the CI is undefined. A point (``point``) is decided
    by its value alone; ``<=`` and ``>=`` count a value equal to the limit as satisfying."""
    if op not in OPS:
        raise ValueError(f"unknown comparison `{op}` (one of {', '.join(OPS)})")
    if not ci.defined:
        return UNDECIDED
    low, high = ci.low, ci.high
    # pass: every value of [low, high] satisfies the comparison; fail: none does
    passes, fails = {
        "<": (high < limit, low >= limit),
        "<=": (high <= limit, low > limit),
        ">": (low > limit, high <= limit),
        ">=": (low >= limit, high < limit),
    }[op]
    if passes:
        return PASS
    if fails:
        return FAIL
    return UNDECIDED


def iqm(values) -> float:
    """Interquartile mean (rliable): the mean of the middle 50% of the values (25% trimmed each end)."""
    x = np.asarray(values, dtype=float).ravel()
    return float(sps.trim_mean(x, 0.25)) if len(x) else math.nan


def across_draws(
    values,
    games: list | None = None,
    *,
    aggregate=np.mean,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> Interval:
    """``aggregate`` over training draws of one statistic (one value per draw) with rliable's
    stratified bootstrap CI (percentile): draws resampled with replacement; when ``games`` gives
    each draw's per-game values (whose mean is that draw's value), each resampled draw is also a
    resample of its own games, so the CI carries the evaluation noise as well as the training
    noise. Fewer than ``MIN_DRAWS`` finite draws leave the CI undefined."""
    x = np.asarray(values, dtype=float).ravel()
    kind = DRAWS_KIND if games is None else DRAWS_GAMES_KIND
    keep = np.isfinite(x)
    if keep.sum() < MIN_DRAWS:
        return Interval(
            float(aggregate(x[keep])) if keep.any() else math.nan, math.nan, math.nan, int(keep.sum()), kind
        )
    x = x[keep]
    rng = np.random.default_rng(seed)
    d = len(x)
    picks = rng.integers(0, d, size=(n_resamples, d))  # (R, D): which draw fills each slot
    if games is None:
        samples = x[picks]  # (R, D)
    else:
        per_draw = [np.asarray(g, dtype=float) for g, k in zip(games, keep) if k]
        # (D, R): each draw's mean over a resample of its own games
        means = np.stack([g[rng.integers(0, len(g), size=(n_resamples, len(g)))].mean(axis=1) for g in per_draw])
        samples = means[picks, np.arange(n_resamples)[:, None]]  # (R, D)
    stat = np.apply_along_axis(aggregate, 1, samples) if aggregate is not np.mean else samples.mean(axis=1)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(stat, [alpha, 1 - alpha])
    return Interval(float(aggregate(x)), float(low), float(high), d, kind)
