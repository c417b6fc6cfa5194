"""Comparisons across training draws: rayso.common.stats' probability of improvement, IQM CI and
performance profile against rliable's definitions, and analysis.across on planted draws.

The reference is rliable 1.2.0 itself, transcribed here (``rliable/metrics.py``:
``aggregate_iqm``, ``probability_of_improvement``; ``rliable/library.py``: the stratified
bootstrap's index rule and its percentile interval, ``run_score_deviation``). rliable is not a
test dependency: it installs, but its ``library`` module does not import beside pandas 3 (its
pinned ``arch`` < 8 fails at import), so its interval estimates cannot be called; the
transcriptions are short and follow its code line by line, loops and all, so they are an
implementation independent of the vectorised one under test.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats
from support.synthetic import make_draws, make_games, make_steps

from analysis import across
from analysis import draws as draws_mod
from rayso.common import stats

# ---------------------------------------------------------------- rliable, transcribed


def rliable_aggregate_iqm(scores: np.ndarray) -> float:
    return scipy.stats.trim_mean(scores, proportiontocut=0.25, axis=None)


def rliable_probability_of_improvement(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """P(X > Y), higher is better, (runs x tasks) each."""
    num_tasks = scores_x.shape[1]
    task_improvement_probabilities = []
    num_runs_x, num_runs_y = scores_x.shape[0], scores_y.shape[0]
    for task in range(num_tasks):
        if np.array_equal(scores_x[:, task], scores_y[:, task]):
            task_improvement_prob = 0.5
        else:
            task_improvement_prob, _ = scipy.stats.mannwhitneyu(
                scores_x[:, task], scores_y[:, task], alternative="greater"
            )
            task_improvement_prob /= num_runs_x * num_runs_y
        task_improvement_probabilities.append(task_improvement_prob)
    return float(np.mean(task_improvement_probabilities))


def _stratified_indices(rs: np.random.RandomState, shape: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    # StratifiedBootstrap.update_indices: a run index for every (run, task) cell, the task kept
    return (rs.choice(shape[0], shape, replace=True), np.ogrid[tuple(slice(x) for x in (0, *shape[1:]))][1])


def _percentile(values, size: float = 0.95) -> np.ndarray:
    return np.percentile(values, [100 * (1 - size) / 2, 100 * (1 + size) / 2], axis=0)


def rliable_interval(scores: np.ndarray, func, reps: int, seed: int) -> np.ndarray:
    """get_interval_estimates with one score array: StratifiedBootstrap, percentile."""
    rs = np.random.RandomState(seed)
    return _percentile([func(scores[_stratified_indices(rs, scores.shape)]) for _ in range(reps)])


def rliable_independent_interval(x: np.ndarray, y: np.ndarray, func, reps: int, seed: int) -> np.ndarray:
    """get_interval_estimates with a list of arrays: StratifiedIndependentBootstrap, percentile."""
    rs = np.random.RandomState(seed)
    out = []
    for _ in range(reps):
        out.append(func(x[_stratified_indices(rs, x.shape)], y[_stratified_indices(rs, y.shape)]))
    return _percentile(out)


def rliable_score_distribution(scores: np.ndarray, taus) -> np.ndarray:
    return np.array([np.mean(scores > tau) for tau in taus])  # run_score_deviation, vectorised over taus


def _noise(reference, *args, seeds=(1, 2, 3), **kwargs) -> np.ndarray:
    """The spread of rliable's own CI endpoints over bootstrap seeds: the noise to agree within."""
    ends = np.array([reference(*args, seed=s, **kwargs) for s in seeds])
    return ends.mean(axis=0), ends.std(axis=0, ddof=1)


# ---------------------------------------------------------------- probability of improvement


def test_probability_of_improvement_by_hand_and_its_direction():
    x, y = np.array([1.0, 2.0, 3.0]), np.array([2.0, 2.0, 4.0])
    # lower is better: x=1 beats all 3; x=2 ties twice (0.5 each) and beats 4; x=3 beats 4 only
    assert stats.probability_of_improvement(x, y, better=stats.LOWER) == pytest.approx(6 / 9)
    assert stats.probability_of_improvement(x, y, better=stats.HIGHER) == pytest.approx(3 / 9)
    assert stats.probability_of_improvement(y, x, better=stats.HIGHER) == pytest.approx(6 / 9)
    with pytest.raises(ValueError, match="better"):
        stats.probability_of_improvement(x, y, better="smaller")


def test_probability_of_improvement_is_rliables():
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, (6, 3)).round(1)  # rounded: ties across the two sides
    y = rng.normal(0.4, 1, (8, 3)).round(1)
    y[:, 2] = np.concatenate([x[:, 2], x[:2, 2]])  # a task where Y repeats X's runs
    assert (x[:, None, :] == y[None, :, :]).any()
    assert stats.probability_of_improvement(x, y, better=stats.HIGHER) == pytest.approx(
        rliable_probability_of_improvement(x, y)
    )
    # losses: "X better" is X lower, i.e. rliable's P(-X > -Y)
    assert stats.probability_of_improvement(x, y, better=stats.LOWER) == pytest.approx(
        rliable_probability_of_improvement(-x, -y)
    )
    same = rng.normal(size=(5, 2))
    assert stats.probability_of_improvement(same, same, better=stats.LOWER) == 0.5


def test_b_better_at_every_draw_gives_a_probability_of_improvement_with_its_ci_above_half():
    # A planted pair of studies: B's mean score is 2 below A's at every draw (scores are losses).
    rng = np.random.default_rng(1)
    a = 50 + rng.normal(0, 1, 8)
    b = a - 2.0
    assert (b < a).all()
    ci = stats.improvement_across_draws(b, a, better=stats.LOWER)
    assert ci.low > 0.5 and ci.mean > 0.5 and ci.n == 8 and ci.kind == stats.POI_KIND
    reverse = stats.improvement_across_draws(a, b, better=stats.LOWER)
    assert reverse.high < 0.5
    assert reverse.mean == pytest.approx(1 - ci.mean)
    # the same numbers read as rewards say the opposite
    assert stats.improvement_across_draws(b, a, better=stats.HIGHER).high < 0.5
    # two studies of one distribution: the CI contains 0.5
    null = stats.improvement_across_draws(a, 50 + rng.normal(0, 1, 8), better=stats.LOWER)
    assert null.low < 0.5 < null.high
    # fewer than MIN_DRAWS runs: a value, no CI
    short = stats.improvement_across_draws(b[: stats.MIN_DRAWS - 1], a, better=stats.LOWER)
    assert short.mean == stats.probability_of_improvement(b[: stats.MIN_DRAWS - 1], a, better=stats.LOWER)
    assert not short.defined


def test_probability_of_improvement_ci_agrees_with_rliables_independent_bootstrap():
    rng = np.random.default_rng(2)
    x, y = rng.normal(0, 1, (8, 3)), rng.normal(0.5, 1, (7, 3))
    ci = stats.improvement_across_draws(x, y, better=stats.HIGHER, n_resamples=4000)
    ref, noise = _noise(rliable_independent_interval, x, y, rliable_probability_of_improvement, reps=600)
    assert ci.mean == pytest.approx(rliable_probability_of_improvement(x, y))
    # within the bootstrap's noise, and never apart by more than a few pair steps (1 / (n m))
    np.testing.assert_allclose([ci.low, ci.high], ref, atol=max(4 * noise.max(), 2 / (8 * 7)))


# ---------------------------------------------------------------- IQM


def test_iqm_and_its_ci_agree_with_rliables():
    rng = np.random.default_rng(3)
    matrix = rng.gamma(2.0, 10.0, (10, 4))  # (runs, tasks), skewed, as per-draw scores can be
    assert stats.iqm(matrix) == pytest.approx(rliable_aggregate_iqm(matrix))
    values = matrix[:, 0]  # one task: each draw's mean score on the held-out games
    ci = stats.across_draws(values, aggregate=stats.iqm, n_resamples=4000)
    assert ci.mean == pytest.approx(rliable_aggregate_iqm(values[:, None]))
    ref, noise = _noise(rliable_interval, values[:, None], rliable_aggregate_iqm, reps=1000)
    np.testing.assert_allclose([ci.low, ci.high], ref, atol=4 * noise.max())
    assert ci.high - ci.low > 8 * noise.max()  # the agreement is not that of two tiny intervals


# ---------------------------------------------------------------- performance profiles


def test_score_profile_is_the_fraction_at_or_below_tau_and_rliables_for_rewards():
    rng = np.random.default_rng(4)
    scores = rng.normal(50, 5, (4, 30)).round()  # ties with the taus
    taus = np.arange(35, 66, 0.5)
    expected = np.array([(scores <= tau).mean() for tau in taus])
    np.testing.assert_allclose(stats.score_profile(scores, taus, better=stats.LOWER), expected)
    np.testing.assert_allclose(
        stats.score_profile(scores, taus, better=stats.HIGHER), rliable_score_distribution(scores, taus)
    )
    low, high = stats.profile_band(scores, taus, better=stats.HIGHER, n_resamples=2000)
    ref, noise = _noise(rliable_interval, scores, lambda s: rliable_score_distribution(s, taus), reps=300)
    np.testing.assert_allclose(low, ref[0], atol=4 * noise[0].max() + 1e-9)
    np.testing.assert_allclose(high, ref[1], atol=4 * noise[1].max() + 1e-9)


def _dominated_draws(k: int) -> list[dict]:
    """k draws of games.csv where random's score is the learned manager's plus a positive amount on
    every game: learned dominates random."""
    out = []
    for d in range(k):
        games = make_games(seed=d)
        games = games[games["manager"].isin(["learned", "random"])].copy()
        learned = games["manager"] == "learned"
        gap = np.random.default_rng(10 + d).uniform(0.1, 30, learned.sum())
        games.loc[~learned, "score"] = games.loc[learned, "score"].to_numpy() + gap
        out.append({"games": games})
    return out


@pytest.mark.parametrize("k", [2, 4])
def test_a_dominating_manager_has_a_profile_at_least_the_others_at_every_tau(k):
    per_draw = draws_mod.split(make_draws(k, _dominated_draws(k), shift=0.0))
    profiles = across.profiles(per_draw)
    learned, rand = profiles["managers"]["learned"], profiles["managers"]["random"]
    assert (learned["profile"] >= rand["profile"]).all()
    assert (learned["profile"] > rand["profile"]).any()
    taus = profiles["taus"]
    scores = across.score_matrix(per_draw, "random")
    assert scores.shape == (k, 50)
    np.testing.assert_allclose(rand["profile"], [(scores <= t).mean() for t in taus])
    for p in (learned, rand):
        assert (p["low"] <= p["profile"] + 1e-12).all() and (p["profile"] <= p["high"] + 1e-12).all()
    # two draws give no across-draw CI: the band is the draws' own profiles, min and max
    assert profiles["kind"] == (across.PROFILE_KIND if k >= stats.MIN_DRAWS else across.MINMAX_KIND)
    if k < stats.MIN_DRAWS:
        own = [stats.score_profile(row, taus, better=stats.LOWER) for row in scores]
        np.testing.assert_allclose(rand["low"], np.minimum(*own))


# ---------------------------------------------------------------- analysis.across on planted draws


def test_across_draws_means_bands_and_the_probability_of_improvement():
    tables = {"games": make_games(), "steps": make_steps(games=30)}
    per_draw = draws_mod.split(make_draws(4, tables, shift=3.0))
    table = across.managers_table(per_draw).set_index("manager")
    base = tables["games"].groupby("manager")["score"].mean()
    # planted: draw d's learned scores are 3 d higher, so the mean over draws is 4.5 higher
    assert table.loc["learned", "score"] == pytest.approx(base["learned"] + 4.5)
    assert table.loc["random", "score"] == pytest.approx(base["random"])
    assert table.loc["learned", "score_ci_low"] < table.loc["learned", "score"] < table.loc["learned", "score_ci_high"]
    assert set(table["draws"]) == {4}
    rows = {r["baseline"]: r for r in across.improvement(per_draw)}
    assert list(rows) == list(across.BASELINES)
    # every learned draw (mean <= 50 + 9) beats every draw of every baseline (>= 70)
    assert all(r["p_learned_better"] == 1.0 and r["ci_low"] == 1.0 for r in rows.values())
    np.testing.assert_allclose(rows["random"]["learned_draw_means"], base["learned"] + 3.0 * np.arange(4))
    assert "5 of 5 baselines" in across.improvement_reading(list(rows.values()))

    # a learned manager (score 75-76.5) worse than always_none (70) at every draw and better than
    # always_both (88): P below 0.5 against the one, above against the other, and the reading says so
    mixed = draws_mod.split(make_draws(4, {"games": make_games(learned=(45.0, 30.0))}, shift=0.5))
    rows = {r["baseline"]: r for r in across.improvement(mixed)}
    assert rows["always_none"]["ci_high"] < 0.5 < rows["always_both"]["ci_low"]
    assert "below 0.5 against always_none" in across.improvement_reading(list(rows.values()))


def test_fig4_across_draws_is_the_mean_of_each_draws_shares():
    per = [{"steps": make_steps(games=40, seed=d)} for d in range(3)]
    shares = across.shares_by_step(draws_mod.split(make_draws(3, per)))
    own = []
    for one in per:
        s = one["steps"]
        counts = s.groupby(["t", "option"]).size().unstack(fill_value=0)
        own.append(counts.div(counts.sum(axis=1), axis=0).reindex(columns=shares["mean"].columns, fill_value=0))
    expected = sum(own) / 3
    np.testing.assert_allclose(shares["mean"].to_numpy(), expected.to_numpy())
    lo, hi = shares["low"].to_numpy(), shares["high"].to_numpy()
    assert (lo <= shares["mean"].to_numpy() + 1e-12).all() and (shares["mean"].to_numpy() <= hi + 1e-12).all()
    assert (hi - lo).max() > 0 and shares["kind"] == stats.DRAWS_KIND
