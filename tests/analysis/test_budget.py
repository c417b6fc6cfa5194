"""Whether a study's Tier II budget is enough, from the end of its trials' training curves
(analysis/budget.py): a curve still falling at its end is `short`, a flat one `enough`."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from analysis.budget import ENOUGH, SHORT, budget_section, render, trial_changes
from rayso.common import stats
from rayso.common.io import json_text


def _curves(scores: dict[tuple[str, str], np.ndarray]) -> pd.DataFrame:
    rows = [
        {"grid": g, "trial": t, "games": 256 * (i + 1), "episode_return_mean": -s}
        for (g, t), curve in scores.items()
        for i, s in enumerate(curve)
    ]
    return pd.DataFrame(rows)


def test_the_late_change_is_the_last_quarter_against_the_quarter_before():
    curve = np.array([100, 90, 80, 70, 60, 50, 40, 30, 29, 28, 27, 26.0])  # 12 points: quarters of 3
    got = trial_changes(_curves({("w", "w_00"): curve})).iloc[0]
    assert got["late_change"] == pytest.approx(27 - 33)  # mean(28, 27, 26) - mean(40, 30, 29)
    assert got["improvement"] == pytest.approx(90 - 27)
    assert got["games"] == 3072


def test_still_falling_curves_are_short_and_flat_ones_enough():
    rng = np.random.default_rng(0)
    falling = lambda: np.linspace(100, 40, 12) + rng.normal(0, 0.5, 12)  # noqa: E731
    wobble = np.array([0.5, -0.5, 0.3, -0.3, 0.4, -0.4])  # the last two quarters: no trend, some noise
    flat = lambda: np.r_[np.linspace(100, 40, 6), 40 + rng.permutation(wobble)]  # noqa: E731
    trials = lambda: {("w", f"w_{k}"): falling() for k in range(4)} | {("c", f"c_{k}"): flat() for k in range(4)}  # noqa: E731
    draws = [{"curves": _curves(trials())} for _ in range(3)]
    rows = {r["grid"]: r for r in budget_section(draws)["rows"]}
    assert rows["w"]["verdict"] == SHORT and rows["w"]["late_change"]["ci_high"] < 0
    late = rows["c"]["late_change"]
    assert rows["c"]["verdict"] == ENOUGH and late["ci_low"] < 0 < late["ci_high"]
    assert rows["all"]["trials"] == 24 and rows["w"]["late_change"]["ci"] == stats.DRAWS_GAMES_KIND
    one = {r["grid"]: r for r in budget_section(draws[:1])["rows"]}  # one draw: the t CI over its trials
    per_trial = trial_changes(draws[0]["curves"])
    assert one["w"]["late_change"] == stats.t_ci(per_trial[per_trial["grid"] == "w"]["late_change"]).to_dict()
    assert "| w | 4 | 3072 |" in "\n".join(render(budget_section(draws[:1])))


def test_a_study_without_curves_has_no_budget_section():
    assert budget_section([{"games": pd.DataFrame()}]) is None and render(None) == []


def test_a_grid_of_one_trial_has_its_change_and_no_ci():
    section = budget_section([{"curves": _curves({("c", "c_00"): np.array([9, 8, 7, 6.0])})}])
    (row,) = [r for r in section["rows"] if r["grid"] == "c"]
    assert row["late_change"]["mean"] == pytest.approx(-1.0) and not np.isfinite(row["late_change"]["ci_low"])
    line = "| c | 1 | 1024 | -1.00 [n/a, n/a] | +3.00 [n/a, n/a] |"
    assert line in "\n".join(render(section))
    assert line in "\n".join(render(json.loads(json_text(section))))  # as the report reads it back
