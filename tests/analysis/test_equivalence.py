"""``rayso equivalence``: two studies of the same draws, B − A per draw, judged against the margins."""

import json

import numpy as np
import pandas as pd
import pytest

from analysis import equivalence as eq
from rayso.common import stats
from rayso.common.schema import OPTIONS, TIER1_DRAWS_FILE

DRAWS, GAMES = 5, 200


def write_study(folder, *, value_shift=0.0, score_shift=0.0, seeds=None, game_seed0=10**9):
    """A planted study of DRAWS draws: draw d's Tier I regret and its learned manager's games."""
    folder.mkdir(parents=True)
    seeds = seeds or list(range(DRAWS))
    manifest = {"draws": [{"draw": d, "tier1_seed": s} for d, s in enumerate(seeds)]}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    rows, games = [], []
    for d in range(DRAWS):
        regret = {"none": 80.0 + d, "vision": 68.0 + d, "comm": 74.0 + d, "both": 56.0 + d - value_shift}
        for o in OPTIONS:
            rows.append({"draw": d, "option": o, "regret": regret[o], "value": regret["none"] - regret[o]})
        rng = np.random.default_rng(d)  # the same games at every draw of both studies
        for g, score in enumerate(60.0 + d + rng.normal(0, 5, GAMES) + score_shift):
            games.append({"manager": "learned", "game": g, "seed": game_seed0 + g, "score": score, "draw": d})
            games.append({"manager": "random", "game": g, "seed": game_seed0 + g, "score": 99.0, "draw": d})
    pd.DataFrame(rows).to_csv(folder / TIER1_DRAWS_FILE, index=False)
    pd.DataFrame(games).to_csv(folder / "games.csv", index=False)
    return folder


def by_quantity(table):
    return table.set_index("quantity")


def test_the_same_draws_are_equivalent_and_a_planted_shift_past_the_margin_is_not(tmp_path):
    a = write_study(tmp_path / "a")
    same = write_study(tmp_path / "same", score_shift=0.2)
    far = write_study(tmp_path / "far", value_shift=3.0, score_shift=2.5)
    near = by_quantity(eq.equivalence(a, same, tmp_path / "out_same"))
    assert near.loc["value(both)", "delta"] == pytest.approx(0.0)
    assert near.loc["learned score", "delta"] == pytest.approx(0.2)
    assert (near.loc[list(eq.MARGINS), "verdict"] == eq.EQUIVALENT).all()
    assert near.loc["regret(none)", "verdict"] == "-"  # no margin: reported, not judged
    shifted = by_quantity(eq.equivalence(a, far, tmp_path / "out_far"))
    assert shifted.loc["value(both)", "delta"] == pytest.approx(3.0)
    assert shifted.loc["regret(both)", "delta"] == pytest.approx(-3.0)
    assert shifted.loc["value(both)", "verdict"] == eq.NOT_EQUIVALENT
    assert shifted.loc["learned score", "verdict"] == eq.NOT_EQUIVALENT
    report = (tmp_path / "out_far" / eq.REPORT_FILE).read_text()
    assert "not shown equivalent" in report and "+3.00" in report


def test_a_ci_that_crosses_the_margin_is_not_decidable_and_needs_both_intervals_inside():
    boot = stats.Interval(0.5, -0.4, 1.4, 5, "")
    assert eq.judge(boot, stats.Interval(0.5, -0.5, 1.49, 5, ""), 1.5) == eq.EQUIVALENT
    assert eq.judge(boot, stats.Interval(0.5, -0.6, 1.6, 5, ""), 1.5) == "not decidable"  # t CI too wide
    assert eq.judge(stats.Interval(1.2, 0.2, 2.2, 5, ""), boot, 1.5) == "not decidable"
    assert eq.judge(stats.Interval(2.0, 1.6, 2.4, 5, ""), boot, 1.5) == eq.NOT_EQUIVALENT
    assert eq.judge(boot, boot, None) == "-"


def test_studies_of_other_draws_or_other_games_are_refused(tmp_path):
    a = write_study(tmp_path / "a")
    with pytest.raises(ValueError, match="not the same draws"):
        eq.equivalence(a, write_study(tmp_path / "b", seeds=[0, 1, 2, 3, 9]), tmp_path / "o1")
    with pytest.raises(ValueError, match="same held-out games at draw 0"):
        eq.equivalence(a, write_study(tmp_path / "c", game_seed0=10**9 + 7), tmp_path / "o2")
    with pytest.raises(ValueError, match="has no manifest.json"):
        eq.equivalence(a, tmp_path, tmp_path / "o3")
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o2").exists()
