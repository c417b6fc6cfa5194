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
* **Across training draws** (rliable): ``across_draws``, the stratified bootstrap over draws (each
  resampled draw also resampling its games); ``improvement_across_draws``, the probability that
  one manager's draw beats another's with its CI (the two sides resampled independently);
  ``score_profile`` and ``profile_band``, the performance profile and its band. Scores here are
  losses: every comparison says which way is better (``LOWER`` / ``HIGHER``).
* Degenerate data: constant values give the CI ``[v, v]``; fewer than two values give a NaN CI,
  which no verdict reads as decided.

**Verdicts.** A condition "quantity < limit" is *pass* when the whole CI lies below the limit,
*fail* when the whole CI lies above it, and *not decidable* when the CI contains the limit or
is undefined (NaN). "quantity > limit" is the mirror image. A claim made of several conditions
fails if any fails, passes only if all pass, and is otherwise not decidable. Undecidable is
never pass.
"""

from __future__ import annotations

import functools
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
    low, high = _bootstrap_bounds(x.tobytes(), confidence, n_resamples, seed)
    return Interval(mean, low, high, n, BOOTSTRAP_KIND)


@functools.lru_cache(maxsize=256)
def _bootstrap_bounds(data: bytes, confidence: float, n_resamples: int, seed: int) -> tuple[float, float]:
    """``bootstrap_ci``'s bounds for the float64 values in ``data``. The claims read one draw's
    games under several conditions, so the same values come back: they are resampled once."""
    x = np.frombuffer(data, dtype=float)
    for method in (BOOTSTRAP_METHOD, "percentile"):  # BCa can fail on near-degenerate data
        res = sps.bootstrap(
            (x,),
            np.mean,
            confidence_level=confidence,
            n_resamples=n_resamples,
            method=method,
            vectorized=True,
            random_state=np.random.default_rng(seed),
        )
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(low) and math.isfinite(high):
            break
    return low, high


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


@functools.lru_cache(maxsize=4)
def _draw_resamples(seed: int, n_resamples: int, d: int, games: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    """``across_draws``' resamples, drawn from one generator seeded with ``seed``: which of the
    ``d`` draws fills each slot (R, D), then for each draw of ``games[i]`` games which of its
    games fill its resample (R, games[i]). The same for every statistic over draws of the same
    sizes, so drawn once (read-only, int32: the gather is faster than over int64)."""
    rng = np.random.default_rng(seed)
    out = [rng.integers(0, n, size=(n_resamples, n)).astype(np.int32) for n in (d, *games)]
    for a in out:
        a.setflags(write=False)
    return tuple(out)


def _resample_means(values: np.ndarray, picks: np.ndarray, block: int = 1024) -> np.ndarray:
    """``values[picks].mean(axis=1)``, ``block`` resamples at a time: each row's mean is the same
    (one row, one order), and the gathered block stays in the cache (a third faster at 9,999 x 1,000)."""
    return np.concatenate([values[picks[i : i + block]].mean(axis=1) for i in range(0, len(picks), block)])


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
    d = len(x)
    if games is None:
        (picks,) = _draw_resamples(seed, n_resamples, d, ())
        samples = x[picks]  # (R, D)
    else:
        per_draw = [np.asarray(g, dtype=float) for g, k in zip(games, keep) if k]
        picks, *rows = _draw_resamples(seed, n_resamples, d, tuple(len(g) for g in per_draw))
        # (D, R): each draw's mean over a resample of its own games
        means = np.stack([_resample_means(g, r) for g, r in zip(per_draw, rows)])
        samples = means[picks, np.arange(n_resamples)[:, None]]  # (R, D)
    stat = np.apply_along_axis(aggregate, 1, samples) if aggregate is not np.mean else samples.mean(axis=1)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(stat, [alpha, 1 - alpha])
    return Interval(float(aggregate(x)), float(low), float(high), d, kind)


# ---------------------------------------------------------------- comparisons across draws (rliable)

# Which way a score is better. rliable's own convention is higher; this study's scores are losses.
LOWER, HIGHER = "lower", "higher"
POI_KIND = (
    f"{CONFIDENCE:.0%} stratified bootstrap CI over training draws, each side's draws resampled independently "
    f"(percentile, seed {BOOTSTRAP_SEED})"
)


def _runs_by_tasks(values) -> np.ndarray:
    """(runs, tasks): a 1-D array is one task; a 1-D array drops its non-finite runs, a 2-D one
    must be finite (a run missing on one task has no place in the others' columns)."""
    x = np.asarray(values, dtype=float)
    if x.ndim == 1:
        return x[np.isfinite(x)][:, None]
    if x.ndim != 2 or not np.isfinite(x).all():
        raise ValueError(f"scores must be (runs,) or finite (runs, tasks), got shape {x.shape}")
    return x


def _signed(better: str) -> float:
    if better not in (LOWER, HIGHER):
        raise ValueError(f"`better` must be {LOWER!r} or {HIGHER!r}, got {better!r}")
    return -1.0 if better == LOWER else 1.0  # a loss is compared as a reward by its negative


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of (..., n, T) against (..., m, T): per task the mean over all (i, j) of
    [x_i > y_j] + 0.5 [x_i == y_j] (the Mann-Whitney U over n m), then the mean over tasks."""
    xi, yj = x[..., :, None, :], y[..., None, :, :]  # (..., n, 1, T) vs (..., 1, m, T)
    wins = (xi > yj).mean(axis=(-3, -2)) + 0.5 * (xi == yj).mean(axis=(-3, -2))  # (..., T)
    return wins.mean(axis=-1)


def probability_of_improvement(x, y, *, better: str) -> float:
    """rliable's probability of improvement of X over Y: the chance that a run of X is better than
    a run of Y, ties counting half, averaged over tasks. ``x`` and ``y`` are (runs,) or
    (runs, tasks) with the same tasks (here a run is a training draw, and its value the manager's
    mean score over the held-out games). ``better`` is required: ``LOWER`` for losses (this
    study's scores: "X better" is X's score below Y's), ``HIGHER`` for rewards (rliable's own)."""
    sign = _signed(better)
    x, y = _runs_by_tasks(x), _runs_by_tasks(y)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"X has {x.shape[1]} tasks, Y has {y.shape[1]}")
    if not len(x) or not len(y):
        return math.nan
    return float(_improvement(sign * x, sign * y))


def improvement_across_draws(
    x,
    y,
    *,
    better: str,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> Interval:
    """``probability_of_improvement`` with rliable's CI for it: the stratified bootstrap over runs,
    X's and Y's runs resampled independently within each task (rliable's
    ``StratifiedIndependentBootstrap``), percentile. Fewer than ``MIN_DRAWS`` runs on either side
    leave the CI undefined, as ``across_draws`` does."""
    sign = _signed(better)
    value = probability_of_improvement(x, y, better=better)
    x, y = sign * _runs_by_tasks(x), sign * _runs_by_tasks(y)
    n, m, tasks = len(x), len(y), x.shape[1]
    if min(n, m) < MIN_DRAWS:
        return Interval(value, math.nan, math.nan, min(n, m), POI_KIND)
    rng = np.random.default_rng(seed)
    cols = np.arange(tasks)
    stat = np.empty(n_resamples)
    for start in range(0, n_resamples, 1000):  # chunks keep the (R, n, m, T) comparison small
        r = min(1000, n_resamples - start)
        xs = x[rng.integers(0, n, size=(r, n, tasks)), cols]  # (r, n, T): runs drawn per task
        ys = y[rng.integers(0, m, size=(r, m, tasks)), cols]  # (r, m, T)
        stat[start : start + r] = _improvement(xs, ys)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(stat, [alpha, 1 - alpha])
    return Interval(value, float(low), float(high), min(n, m), POI_KIND)


def score_profile(scores, taus, *, better: str) -> np.ndarray:
    """rliable's performance profile (its score distribution) at each threshold of ``taus``: the
    fraction of all (run, task) scores that reach it; for losses (``LOWER``) the fraction <= tau,
    for rewards (``HIGHER``, rliable's own) the fraction > tau."""
    _signed(better)
    x = np.sort(np.asarray(scores, dtype=float).ravel())
    taus = np.asarray(taus, dtype=float)
    if not len(x):
        return np.full(len(taus), math.nan)
    below = np.searchsorted(x, taus, side="right") / len(x)  # fraction <= tau
    return below if better == LOWER else 1.0 - below


def profile_band(
    scores,
    taus,
    *,
    better: str,
    confidence: float = CONFIDENCE,
    n_resamples: int = 2000,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[np.ndarray, np.ndarray]:
    """The percentile CI of ``score_profile`` at each tau under rliable's stratified bootstrap of a
    (runs, tasks) array: within each task (column), runs are drawn with replacement. Here the runs
    are training draws and the tasks the held-out games every draw plays. ``n_resamples`` is
    rliable's default for profiles (2,000)."""
    _signed(better)
    x = np.asarray(scores, dtype=float)
    if x.ndim != 2 or not np.isfinite(x).all():
        raise ValueError(f"scores must be finite (runs, tasks), got shape {x.shape}")
    taus = np.asarray(taus, dtype=float)
    runs, tasks = x.shape
    # reached[d, g, k]: run d reaches tau k on task g; a resample's profile is then the mean over
    # (slot, task) of reached[pick, task, k], i.e. counts of each run per task times reached.
    reached = (x[:, :, None] > taus) if better == HIGHER else (x[:, :, None] <= taus)  # (D, G, K)
    flat = reached.reshape(runs * tasks, len(taus)).astype(float)  # (D G, K)
    rng = np.random.default_rng(seed)
    out = np.empty((n_resamples, len(taus)))
    for start in range(0, n_resamples, 250):
        r = min(250, n_resamples - start)
        picks = rng.integers(0, runs, size=(r, runs, tasks))  # (r, D slots, G)
        # counts[i, d, g]: how often resample i drew run d for task g, as one bincount over cells
        cells = (np.arange(r)[:, None, None] * runs + picks) * tasks + np.arange(tasks)
        counts = np.bincount(cells.ravel(), minlength=r * runs * tasks).reshape(r, runs * tasks)
        out[start : start + r] = counts @ flat / (runs * tasks)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(out, [alpha, 1 - alpha], axis=0)
    return low, high
