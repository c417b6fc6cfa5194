"""analysis.scaling: each table's row follows from a planted study's own files (its claims from
the report written over them), one draw and several, and a folder that is not a study is named
in a one-line error."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from support.synthetic import make_draws, make_games, make_option_by_step, make_steps, make_summary, with_default_steps

from analysis import scaling
from analysis.report import write_report
from rayso.common.io import write_csv
from rayso.common.schema import TIER1_DRAWS_FILE

# The planted workers at N = 6: the costs at twice N = 3's, so the prices are 20 / 10 / 30 a game.
ENV = {"num_agents": 6, "num_landmarks": 6, "max_steps": 50, "vision_cost": 0.4, "comm_cost": 0.2}
REGRET = {"none": 100.0, "vision": 85.0, "comm": 88.0, "both": 60.0}  # values 15 / 12 / 40
COORDINATED = {"none": 90.0, "vision": 70.0, "comm": 75.0, "both": 50.0}
CONFIG = {"tier1": {"shared": True}, "ddpg": {"encoder": "set", "entity_pool": "mean_max"}}


def _plant(folder, draws: int = 1, shift: float = 0.0):
    """A study of ``draws`` draws: in draw d the learned manager scores ``d * shift`` worse and the
    workers' regret under vision is ``5 * d`` lower (vision worth 15, 20, 25: its price from draw 1)."""
    folder.mkdir()
    games, steps, summary = make_games(), make_steps(games=40), make_summary()
    one = {"games": games, "steps": steps, "summary": summary}
    one["option_by_step"] = with_default_steps(make_option_by_step(summary), steps)
    study = make_draws(draws, one, shift=shift) if draws > 1 else one
    for name, frame in study.items():
        write_csv(folder / f"{name}.csv", frame)
    (folder / "manifest.json").write_text(json.dumps({"env": ENV}))
    rows = {
        name: {"regret": r, "value": {o: r["none"] - r[o] for o in r}}
        for name, r in (("learned", REGRET), ("coordinated", COORDINATED))
    }
    table = {
        "games": 1000,
        "seed": 10**9,
        "price": {"none": 0.0, "vision": 10.0, "comm": 5.0, "both": 15.0},
        "rows": rows,
    }
    (folder / "tier1_eval.json").write_text(json.dumps({"config": CONFIG, "resource_value": table}))
    if draws > 1:
        tier1 = []
        for d in range(draws):
            regret = {**REGRET, "vision": REGRET["vision"] - 5 * d}
            tier1 += [{"draw": d, "option": o, "regret": r, "value": regret["none"] - r} for o, r in regret.items()]
        write_csv(folder / TIER1_DRAWS_FILE, pd.DataFrame(tier1))
    write_report(folder, draw_figures=False)  # its claims judged, as a sweep's report judges them
    return games


def _mean_score(games: pd.DataFrame, manager: str) -> float:
    return float(games.loc[games["manager"] == manager, "score"].mean())


def test_one_draw_row_is_the_draws_own_tables(tmp_path):
    games = _plant(tmp_path / "n6")
    row = scaling.study(tmp_path / "n6")
    assert (row["n"], row["draws"], row["workers"]) == (6, 1, "shared, sets (mean_max)")
    # the prices at the manifest's costs, not the file's
    assert row["price"] == pytest.approx({"vision": 20.0, "comm": 10.0, "both": 30.0})
    assert row["value"] == {"vision": 15.0, "comm": 12.0, "both": 40.0}
    assert row["worth"] == {"vision": 0, "comm": 1, "both": 1}
    assert row["over_coordinated"] == pytest.approx(60.0 / 50.0)
    for manager in scaling.MANAGERS:
        assert row["scores"][manager] == pytest.approx(_mean_score(games, manager))
    # Claim 1: learned against the best static scheme or random (always_none, regret 70, no cost).
    best = min(_mean_score(games, m) for m in scaling.MANAGERS if m != "learned")
    assert best == pytest.approx(_mean_score(games, "always_none"))
    c1 = row["claim1"]
    assert c1["mean"] == pytest.approx(_mean_score(games, "learned") - best)
    assert c1["ci_low"] < c1["mean"] < c1["ci_high"] < 0
    assert row["claims"][1] == "pass"
    assert "draws_passing" not in row
    text = scaling.render([row])
    assert "| n6 | 6 | 1 | shared, sets (mean_max) | 100.0 / 85.0 / 88.0 / 60.0 | +15.0 / +12.0 / +40.0 " in text
    assert "| 20 / 10 / 30 | 0/1 / 1/1 / 1/1 | 1.20 |" in text


def test_several_draws_give_means_over_draws_and_the_draws_that_pass_alone(tmp_path):
    """Learned scores 50, 62 and 74 at draws 0-2 against always_none's 70: claim 1 passes at two."""
    games = _plant(tmp_path / "n6_draws3", draws=3, shift=12.0)
    row = scaling.study(tmp_path / "n6_draws3")
    assert row["draws"] == 3
    assert row["scores"]["learned"] == pytest.approx(_mean_score(games, "learned") + 12.0)
    assert row["scores"]["always_none"] == pytest.approx(_mean_score(games, "always_none"))
    assert row["value"]["vision"] == pytest.approx(20.0) and row["worth"]["vision"] == 2  # 15, 20, 25 vs 20
    assert row["regret"]["vision"] == pytest.approx(80.0)
    assert row["draws_passing"][1] == 2
    gap = _mean_score(games, "learned") + 12.0 - _mean_score(games, "always_none")
    assert row["claim1"]["mean"] == pytest.approx(gap)
    assert "| 1 | " + row["claims"][1] + " (2/3) |" in scaling.render([row])


def test_a_folder_without_a_manifest_is_named(tmp_path, capsys):
    _plant(tmp_path / "n6")
    (tmp_path / "empty").mkdir()
    assert scaling.main([str(tmp_path / "n6"), str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(tmp_path / "empty") in err and "manifest.json" in err


def test_the_workers_column_names_the_set_workers_pooling_and_features():
    assert scaling._workers({"ddpg": {"encoder": "set"}}) == "shared, sets (mean)"
    relational = {"ddpg": {"encoder": "set", "entity_pool": "mean", "entity_features": "relational"}}
    assert scaling._workers(relational) == "shared, sets (mean, relational)"


def test_the_workers_column_names_a_script_whatever_its_profile_trains_otherwise():
    scripted = {"tier1": {"mode": "coordinated", "shared": True}, "ddpg": {"encoder": "set"}}
    assert scaling._workers(scripted) == "scripted (coordinated)"
    assert scaling._workers({"tier1": {"mode": "two_tier", "shared": True}}) == "shared"
