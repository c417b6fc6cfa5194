"""A team's report judges each manager's behaviour alone (analysis.units), from per-unit rows.

Two planted managers: manager 0 grants vision in the first ten steps of every game and nothing
after (claim 3's phases), manager 1 grants nothing ever; their verdicts must differ accordingly.
units.csv's rows are each unit's share of the team's games.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.units import render_units, units_section
from rayso.common.schema import UNIT_COLUMNS
from rayso.sweep.config import TrialPoint
from rayso.sweep.trial import unit_summary_rows

G, T = 40, 50


def planted_steps(seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for manager in ("learned", "random"):
        for game in range(G):
            for t in range(T):
                for unit, group in ((0, "0+1"), (1, "2")):
                    if manager == "random":
                        option = rng.choice(["none", "vision", "comm", "both"])
                    else:
                        option = "vision" if unit == 0 and t < 10 else "none"
                    cost = {"none": 0.0, "vision": 0.2, "comm": 0.1, "both": 0.3}[option] * (
                        2 / 3 if unit == 0 else 1 / 3
                    )
                    rows.append((manager, game, t, option, rng.uniform(0, 1), cost, unit, group))
    return pd.DataFrame(rows, columns=["manager", "game", "t", "option", "regret", "cost", "unit", "group"])


def team_games(steps: pd.DataFrame) -> pd.DataFrame:
    games = steps.groupby(["manager", "game"], sort=False)[["regret", "cost"]].sum().reset_index()
    return games.assign(seed=10**9 + games["game"], score=games["regret"] + games["cost"])


def test_unit_rows_split_the_team_games():
    steps = planted_steps()
    point = TrialPoint("weight_ratio", "weight_ratio_05", 1.0, 0.2, 0.1, 0)
    units = unit_summary_rows(point, team_games(steps), steps, iterations=3)
    assert list(units.columns) == list(UNIT_COLUMNS) and len(units) == 4  # 2 units x (learned, random)
    learned = units[units["manager"] == "learned"].set_index("unit")
    team = team_games(steps).query("manager == 'learned'")
    assert np.isclose(learned["regret"].sum(), team["regret"].mean())
    assert np.isclose(learned["cost"].sum(), team["cost"].mean())
    assert np.isclose(learned.loc[0, "share_vision"], 10 / T) and learned.loc[1, "share_none"] == 1.0


def test_each_manager_judged_alone():
    section = units_section({"steps": planted_steps()}, decisions=None)
    first, second = section["managers"]
    assert (first["group"], second["group"]) == ("0+1", "2")
    claim3 = {m["unit"]: m["claims"][0] for m in section["managers"]}
    assert claim3[0]["id"] == 3 and claim3[0]["status"] == "pass"
    assert claim3[1]["status"] == "fail"
    # claims 4 and 6 need the sweep's units.csv: absent, they are not decidable, never a pass
    assert {c["status"] for m in section["managers"] for c in m["claims"][1:]} == {"not decidable"}
    assert section["team_claims"] == [1, 2, 5, 7]
    text = "\n".join(render_units(section, fmt=lambda x: f"{x:.3g}"))
    assert "Manager 1 (workers 2)" in text and "claim 3, **fail**" in text


def test_one_manager_has_no_section():
    steps = planted_steps().drop(columns=["unit", "group"])
    assert units_section({"steps": steps}, decisions=None) is None
    assert render_units(None, fmt=str) == []
