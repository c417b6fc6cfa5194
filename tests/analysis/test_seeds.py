"""The seeds table reads each seed's own report and Tier I values, and counts verdicts strictly."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from analysis.seeds import majority, render, write_seeds
from rayso.common.schema import OPTIONS

PRICE = {"none": 0.0, "vision": 10.0, "comm": 5.0, "both": 15.0}


def _plant(root, name, statuses, value_vision):
    """A seed's study folder (heuristics.json) and workers folder (tier1_eval.json)."""
    results, workers = root / name, root / f"{name}_tier1"
    results.mkdir()
    workers.mkdir()
    claims = [{"id": i, "status": s, "numbers": f"claim {i} numbers of {name}"} for i, s in enumerate(statuses, 1)]
    (results / "heuristics.json").write_text(json.dumps({"claims": claims}))
    regret = {"none": 70.0, "vision": 70.0 - value_vision, "comm": 66.0, "both": 50.0}
    learned = {
        "regret": regret,
        "value": {o: regret["none"] - regret[o] for o in OPTIONS},
        "value_ci": {o: [regret["none"] - regret[o] - 1, regret["none"] - regret[o] + 1] for o in OPTIONS[1:]},
    }
    eval_ = {"resource_value": {"price": PRICE, "rows": {"learned": learned}}, "train_s": 500.0, "torch_threads": 2}
    (workers / "tier1_eval.json").write_text(json.dumps(eval_))
    return results, workers


PASS7 = ["pass"] * 7


@pytest.mark.parametrize(
    ("seeds", "robust"),
    [
        # 7/7 at 2 of 3, every claim at >= 2 of 3: robust
        ([PASS7, PASS7, ["pass"] * 6 + ["not decidable"]], True),
        # 7/7 at 1 of 3 and claim 3 fails twice: not robust
        ([PASS7, ["pass", "pass", "fail"] + ["pass"] * 4, ["pass", "pass", "fail"] + ["pass"] * 4], False),
        # every claim at 2 of 3 but no seed at 7/7: not robust (not decidable is not a pass)
        (
            [
                ["not decidable"] + ["pass"] * 6,
                ["pass", "not decidable"] + ["pass"] * 5,
                ["pass", "pass", "not decidable"] + ["pass"] * 4,
            ],
            False,
        ),
    ],
)
def test_the_table_counts_each_seeds_own_verdicts(tmp_path, seeds, robust):
    studies = [(s, *_plant(tmp_path, f"quick_seed{s}", st, 10.0 + s)) for s, st in enumerate(seeds)]
    table, report = write_seeds(tmp_path / "quick_seeds", "quick", studies)
    frame = pd.read_csv(table)
    assert list(frame["seed"]) == [0, 1, 2]
    for s, statuses in enumerate(seeds):
        assert [frame.loc[s, f"claim_{i}"] for i in range(1, 8)] == statuses
        assert frame.loc[s, "claims_passed"] == statuses.count("pass")
        assert frame.loc[s, "value_vision"] == pytest.approx(10.0 + s)
        assert frame.loc[s, "value_vision_ci_low"] == pytest.approx(9.0 + s)
    text = report.read_text()
    full = sum(st == PASS7 for st in seeds)
    assert f"Seeds at 7/7: {full} of 3." in text
    assert ("** Robust by" if robust else "** Not robust by") in text
    assert "claim 3 numbers of quick_seed2" in text
    assert "seed 2: 500 s at 2 torch thread(s)" in text


def test_majority_is_more_than_half():
    assert [majority(n) for n in (1, 2, 3, 4, 5)] == [1, 2, 2, 3, 3]


def test_a_seed_without_its_report_is_named(tmp_path):
    results, workers = _plant(tmp_path, "quick", PASS7, 10.0)
    (results / "heuristics.json").unlink()
    with pytest.raises(ValueError, match="heuristics.json"):
        write_seeds(tmp_path / "out", "quick", [(0, results, workers)])
    assert not (tmp_path / "out").exists()


def test_render_states_the_rule(tmp_path):
    studies = [(0, *_plant(tmp_path, "a", PASS7, 10.0))]
    frame = pd.read_csv(write_seeds(tmp_path / "o", "quick", studies)[0])
    assert "7/7 at 1 of 1 seeds" in render("quick", frame, PRICE)


def test_the_price_row_is_the_studys_own_costs(tmp_path):
    """Workers trained at the paper's costs, studied at twice them: the table's price row is what
    the study's manager pays (20 for vision), not the workers' own (10)."""
    import dataclasses

    from rayso.env.config import EnvConfig

    results, workers = _plant(tmp_path, "quick_n6", PASS7, 10.0)
    _, report = write_seeds(tmp_path / "o", "quick_n6", [(0, results, workers)])
    assert "| price |  |  |  |  | 10.0 | 5.0 | 15.0 |" in report.read_text()
    env = dataclasses.asdict(EnvConfig(vision_cost=0.4, comm_cost=0.2))
    (results / "manifest.json").write_text(json.dumps({"env": env}))
    _, report = write_seeds(tmp_path / "o", "quick_n6", [(0, results, workers)])
    assert "| price |  |  |  |  | 20.0 | 10.0 | 30.0 |" in report.read_text()
