"""What a study of several training draws shows across them: the numbers behind the across-draw
figures (``analysis.figures``), the paper-ready tables (``analysis.tables``) and the report's
probability of improvement (``analysis.report``).

Every function takes the study's tables split by draw (``analysis.draws.split``) and reduces each
draw as a single-draw study is reduced (a manager's mean score over the held-out games, the
learned manager's option shares at each step, ``aggregate_settings`` at each sweep setting), then
aggregates over draws with the CIs of ``rayso.common.stats``:

* **band** of a per-draw statistic: the mean over draws with the across-draw stratified bootstrap
  CI (each resampled draw also resampling its games when the statistic has them); with fewer than
  ``stats.MIN_DRAWS`` draws no such CI exists, and the band is the per-draw min and max, named so.
* **probability of improvement**: P(learned better than Y), better = lower score (losses), over the
  draws' mean scores, with its stratified bootstrap CI (``stats.improvement_across_draws``).
* **performance profile**: for each manager, the fraction of its (draw, game) scores <= tau, with
  its stratified bootstrap band over draws within each game (every draw plays the same games), or
  the per-draw profiles' min and max with fewer than ``stats.MIN_DRAWS`` draws.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from analysis import claims as claims_mod
from rayso.common import stats
from rayso.common.schema import OPTIONS, SETTING_KEYS, STATIC_MANAGERS
from rayso.heuristics.settings import aggregate_settings, manager_order, order_settings

Tables = Mapping[str, pd.DataFrame]
MINMAX_KIND = f"per-draw min and max (fewer than {stats.MIN_DRAWS} draws: no across-draw CI)"
# P(learned better) is reported against the baselines of claim 1: every static scheme and random.
BASELINES = (*STATIC_MANAGERS, "random")
PROFILE_KIND = (
    f"{stats.CONFIDENCE:.0%} stratified bootstrap over draws within each game (percentile, seed {stats.BOOTSTRAP_SEED})"
)
PROFILE_POINTS = 201  # taus of the performance profile, evenly spaced over the scores' range


def band(values, games: Sequence[np.ndarray] | None = None) -> stats.Interval:
    """Mean over draws of a per-draw statistic with its band (the module docstring's rule)."""
    x = np.asarray(values, dtype=float)
    finite = x[np.isfinite(x)]
    if len(finite) >= stats.MIN_DRAWS:
        return stats.across_draws(x, games)
    if not len(finite):
        return stats.Interval(np.nan, np.nan, np.nan, 0, MINMAX_KIND)
    return stats.Interval(float(finite.mean()), float(finite.min()), float(finite.max()), len(finite), MINMAX_KIND)


def _games(tables: Tables) -> pd.DataFrame:
    games = tables.get("games")
    if games is None:
        raise ValueError("games.csv absent")
    return games


def managers(per_draw: Sequence[Tables]) -> list[str]:
    """The managers every draw's games.csv holds, in the report's order."""
    common = set.intersection(*(set(_games(t)["manager"]) for t in per_draw))
    return manager_order(sorted(common))


def draw_games(per_draw: Sequence[Tables], manager: str, column: str = "score") -> list[np.ndarray]:
    """Each draw's per-game ``column`` of ``manager`` (games.csv)."""
    out = []
    for tables in per_draw:
        games = _games(tables)
        out.append(games.loc[games["manager"] == manager, column].to_numpy(float))
    return out


def draw_means(per_draw: Sequence[Tables], manager: str, column: str = "score") -> np.ndarray:
    """Each draw's mean over the held-out games of ``manager``'s ``column``: the runs of rliable."""
    return np.array([g.mean() if len(g) else np.nan for g in draw_games(per_draw, manager, column)])


def managers_table(per_draw: Sequence[Tables]) -> pd.DataFrame:
    """Fig 3 across draws: per manager the mean over draws of its per-draw mean regret, weighted
    cost and score; the score's band (games resampled within draws)."""
    rows = []
    for m in managers(per_draw):
        scores = draw_games(per_draw, m)
        regret = draw_means(per_draw, m, "regret")
        ci = band([s.mean() for s in scores], scores)
        rows.append(
            {
                "manager": m,
                "draws": len(per_draw),
                "games": int(min(len(s) for s in scores)),
                "regret": float(np.mean(regret)),
                "weighted_cost": ci.mean - float(np.mean(regret)),
                "score": ci.mean,
                "score_ci_low": ci.low,
                "score_ci_high": ci.high,
                "ci": ci.kind,
            }
        )
    return pd.DataFrame(rows)


def improvement(per_draw: Sequence[Tables], baselines: Sequence[str] = BASELINES) -> list[dict]:
    """P(learned better than Y) for each baseline Y that every draw played: over the draws' mean
    scores, better = lower (scores are losses), with its CI."""
    have = set(managers(per_draw))
    if "learned" not in have:
        return []
    learned = draw_means(per_draw, "learned")
    rows = []
    for b in baselines:
        if b not in have:
            continue
        other = draw_means(per_draw, b)
        ci = stats.improvement_across_draws(learned, other, better=stats.LOWER)
        rows.append(
            {
                "baseline": b,
                "p_learned_better": ci.mean,
                "ci_low": ci.low,
                "ci_high": ci.high,
                "draws": ci.n,
                "ci": ci.kind,
                "learned_draw_means": learned.tolist(),
                "baseline_draw_means": other.tolist(),
            }
        )
    return rows


def improvement_reading(rows: Sequence[dict]) -> str:
    """One line: against how many baselines the learned manager is better with the CI above 0.5."""
    if not rows:
        return "no baseline to compare with"
    above = [r["baseline"] for r in rows if r["ci_low"] is not None and r["ci_low"] > 0.5]
    below = [r["baseline"] for r in rows if r["ci_high"] is not None and r["ci_high"] < 0.5]
    text = (
        f"a draw of the learned manager scores lower than a draw of the baseline with probability above 0.5 "
        f"(whole CI) against {len(above)} of {len(rows)} baselines"
    )
    if above:
        text += f" ({', '.join(above)})"
    if below:
        text += f"; below 0.5 against {', '.join(below)}"
    undecided = len(rows) - len(above) - len(below)
    if undecided:
        text += f"; {undecided} with a CI that contains 0.5 (or none)"
    return text


def shares_by_step(per_draw: Sequence[Tables]) -> dict[str, pd.DataFrame] | None:
    """Fig 4 across draws: the learned manager's share of games choosing each option at each step
    (``claims.learned_counts``: steps.csv, or the default setting of option_by_step.csv), mean over
    draws with its band; ``{"mean", "low", "high"}`` frames (index t, columns ``OPTIONS``) and the
    band's ``kind``. None when a draw has no learned steps."""
    shares = []
    for tables in per_draw:
        try:
            counts = claims_mod.learned_counts(tables)
        except claims_mod.NoData:
            return None
        shares.append(counts.div(counts.sum(axis=1), axis=0).reindex(columns=list(OPTIONS), fill_value=0.0))
    steps = sorted(set().union(*(s.index for s in shares)))
    stacked = np.stack([s.reindex(steps).to_numpy(float) for s in shares])  # (D, T, options)
    out = {
        k: pd.DataFrame(np.nan, index=pd.Index(steps, name="t"), columns=list(OPTIONS)) for k in ("mean", "low", "high")
    }
    kind = ""
    for i, t in enumerate(steps):
        for j, o in enumerate(OPTIONS):
            ci = band(stacked[:, i, j])
            out["mean"].at[t, o], out["low"].at[t, o], out["high"].at[t, o], kind = ci.mean, ci.low, ci.high, ci.kind
    return {**out, "kind": kind, "draws": len(per_draw)}


def score_matrix(per_draw: Sequence[Tables], manager: str) -> np.ndarray:
    """(draws, games): ``manager``'s score on each held-out game (the seeds every draw played)."""
    columns = []
    for tables in per_draw:
        games = _games(tables)
        columns.append(games.loc[games["manager"] == manager].set_index("seed")["score"])
    wide = pd.concat(columns, axis=1, keys=range(len(columns))).dropna()
    if wide.empty:
        raise ValueError(f"the draws share no held-out game of manager `{manager}`")
    return wide.to_numpy(float).T


def profiles(per_draw: Sequence[Tables], points: int = PROFILE_POINTS) -> dict:
    """Performance profiles of every manager over one tau grid: ``taus``, and per manager its
    ``profile`` with ``low`` / ``high``; ``kind`` names the band."""
    matrices = {m: score_matrix(per_draw, m) for m in managers(per_draw)}
    everything = np.concatenate([x.ravel() for x in matrices.values()])
    taus = np.linspace(everything.min(), everything.max(), points)
    out = {}
    for m, x in matrices.items():
        profile = stats.score_profile(x, taus, better=stats.LOWER)
        if len(x) >= stats.MIN_DRAWS:
            low, high = stats.profile_band(x, taus, better=stats.LOWER)
        else:
            own = np.stack([stats.score_profile(row, taus, better=stats.LOWER) for row in x])
            low, high = own.min(axis=0), own.max(axis=0)
        out[m] = {"profile": profile, "low": low, "high": high}
    kind = PROFILE_KIND if len(per_draw) >= stats.MIN_DRAWS else MINMAX_KIND
    return {"taus": taus, "managers": out, "kind": kind, "draws": len(per_draw)}


def settings_table(per_draw: Sequence[Tables], grid: str) -> pd.DataFrame:
    """Figs 5-8 across draws, one row per (setting, manager) of ``grid``: each draw's
    ``aggregate_settings`` score (its mean over Tier II seeds) averaged over draws with its band,
    and the option shares averaged over draws; the columns Figs 5-8 read, ``draws`` for ``seeds``."""
    per = []
    for d, tables in enumerate(per_draw):
        summary = tables.get("summary")
        if summary is None:
            return pd.DataFrame()
        per.append(aggregate_settings(summary, grid).assign(_draw=d))
    rows = []
    share_cols = [f"share_{o}" for o in OPTIONS]
    for key, g in pd.concat(per).groupby([*SETTING_KEYS, "manager"], sort=False):
        ci = band(g["score"])
        rows.append(
            {
                "grid": grid,
                **dict(zip([*SETTING_KEYS, "manager"], key)),
                "draws": int(g["_draw"].nunique()),
                "score": ci.mean,
                "score_ci_low": ci.low,
                "score_ci_high": ci.high,
                "err_kind": ci.kind,  # aggregate_settings' name: Figs 5-8 draw these rows as they draw its
                **{c: float(g[c].mean()) for c in share_cols},
                "label": g["label"].iloc[0],
            }
        )
    return order_settings(pd.DataFrame(rows), grid) if rows else pd.DataFrame()
