"""rayso.common.stats: verdicts and seeded, paired bootstrap CIs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats


def test_stats_verdicts_never_read_undecided_as_pass():
    from rayso.common import stats as rstats

    ci = lambda lo, hi: rstats.Interval((lo + hi) / 2, lo, hi, 10, "test")  # noqa: E731
    assert rstats.below(ci(-3, -1)) == "pass" and rstats.below(ci(1, 3)) == "fail"
    assert rstats.below(ci(-1, 1)) == "not decidable" and rstats.above(ci(-1, 1), 0.5) == "not decidable"
    assert rstats.below(ci(float("nan"), float("nan"))) == "not decidable"
    assert rstats.above(ci(2, 3), 1) == "pass" and rstats.above(ci(2, 3), 4) == "fail"
    assert rstats.combine(["pass", "not decidable"]) == "not decidable"
    assert rstats.combine(["pass", "not decidable", "fail"]) == "fail"
    assert rstats.combine(["pass", "pass"]) == "pass" and rstats.combine([]) == "not decidable"


def test_stats_bootstrap_is_seeded_and_pairs_on_seed():
    from rayso.common import stats as rstats

    x = np.random.default_rng(1).exponential(5, 300)
    a, b = rstats.bootstrap_ci(x), rstats.bootstrap_ci(x)
    assert a == b and a.low < x.mean() < a.high  # reproducible: the report's numbers are stable
    assert rstats.bootstrap_ci(x, seed=1) != a
    # the 95% CI of a mean of 300 exponential(5) draws: about +-1.96 * 5 / sqrt(300) = +-0.57
    assert 0.9 < a.high - a.low < 1.4
    assert rstats.bootstrap_ci([4.0] * 5)[1:3] == (4.0, 4.0) and np.isnan(rstats.bootstrap_ci([4.0]).low)
    t = rstats.t_ci([1.0, 2.0, 6.0])
    assert t.high - t.mean == pytest.approx(stats.t.ppf(0.975, 2) * np.std([1, 2, 6], ddof=1) / np.sqrt(3))
    games = pd.DataFrame(
        {
            "manager": ["a"] * 3 + ["b"] * 4,
            "seed": [1, 2, 3, 3, 2, 1, 9],
            "score": [10.0, 20.0, 30.0, 31.0, 22.0, 13.0, 99.0],
        }
    )
    wide = rstats.paired(games, ["a", "b"])
    assert list(wide.index) == [1, 2, 3] and list(wide["a"] - wide["b"]) == [-3.0, -2.0, -1.0]
    with pytest.raises(ValueError, match="share no"):
        rstats.paired(games.assign(seed=[1, 2, 3, 4, 5, 6, 7]), ["a", "b"])


def test_a_bootstrap_asked_again_gives_scipys_bounds_for_the_values_it_is_given_now():
    from rayso.common import stats as rstats

    def scipy_bounds(x):
        res = stats.bootstrap((x,), np.mean, n_resamples=rstats.N_RESAMPLES, method=rstats.BOOTSTRAP_METHOD,
                              vectorized=True, random_state=np.random.default_rng(rstats.BOOTSTRAP_SEED))  # fmt: skip
        return res.confidence_interval.low, res.confidence_interval.high

    x = np.random.default_rng(2).normal(3.0, 2.0, 200)
    first = rstats.bootstrap_ci(x)
    assert first[1:3] == scipy_bounds(x)
    assert rstats.bootstrap_ci(list(x)) == first  # the same values, however they come
    x[:50] += 5.0  # the caller's array changed: its new values are resampled, not the old ones
    assert rstats.bootstrap_ci(x)[1:3] == scipy_bounds(x) != first[1:3]
    assert rstats.bootstrap_ci(x, confidence=0.5)[1:3] != rstats.bootstrap_ci(x)[1:3]


def test_normal_half_width_is_z_sd_over_root_n():
    """Fig 3's error bars: 1.96 (the 95% normal z, to 1e-3) times the ddof-1 sd over sqrt(n)."""
    from rayso.common import stats as rstats

    assert rstats.NORMAL_Z == pytest.approx(stats.norm.ppf(0.5 + rstats.CONFIDENCE / 2), abs=1e-3)
    # values 1, 2, 3, 6: mean 3, squared deviations 4 + 1 + 0 + 9 = 14, sd = sqrt(14 / 3)
    assert rstats.normal_half_width([1.0, 2.0, 3.0, 6.0]) == pytest.approx(1.96 * np.sqrt(14 / 3) / 2, rel=1e-12)
    assert rstats.normal_half_width([5.0]) == 0.0
