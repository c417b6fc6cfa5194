"""rayso.common.faults: the kill switch's conditions and what it reads from a saved state."""

from __future__ import annotations

import json

import pytest

from rayso.common.faults import ENV_VAR, kill_switch, parse_conditions, saved_measures


def test_conditions_parse_and_bad_ones_name_the_variable():
    assert parse_conditions("finished>=1, trials >= 2") == {"finished": 1, "trials": 2}
    with pytest.raises(ValueError, match=ENV_VAR):
        parse_conditions("finished>1")
    with pytest.raises(ValueError, match="bogus"):
        parse_conditions("bogus>=1")


def _state(folder, trials):
    data = {
        "trial_data": [
            [json.dumps({"status": status}), json.dumps({"last_result": {"training_iteration": it}})]
            for status, it in trials
        ]
    }
    (folder / "experiment_state-2026-01-01_00-00-00.json").write_text(json.dumps(data))


def test_measures_come_from_the_saved_state(tmp_path):
    assert saved_measures(tmp_path) is None  # nothing saved yet
    _state(tmp_path, [("TERMINATED", 4), ("RUNNING", 7), ("PENDING", 0)])
    assert saved_measures(tmp_path) == {"trials": 3, "finished": 1, "reported": 2, "iteration": 7, "handed_out": 0}
    (tmp_path / "experiment_state-2026-01-01_00-00-01.json").write_text('{"trial_data": [[')  # being written
    assert saved_measures(tmp_path) is None


def test_the_switch_is_off_unless_asked_for(tmp_path, monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    monkeypatch.setenv("TUNE_GLOBAL_CHECKPOINT_S", "1")  # kill_switch sets it when unset
    assert kill_switch(tmp_path) == []
    monkeypatch.setenv(ENV_VAR, "finished>=1")
    (switch,) = kill_switch(tmp_path)
    _state(tmp_path, [("RUNNING", 3)])
    switch.on_step_end(0, [])  # not met: returns, the test goes on
    monkeypatch.delenv(ENV_VAR)
    _state(tmp_path, [("TERMINATED", 3)])
    switch.on_step_end(1, [])  # met, but a restored callback without the variable stays quiet
