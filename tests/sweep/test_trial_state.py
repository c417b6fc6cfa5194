"""A sweep trial outside Tune (``train_and_evaluate_members``) over a run state it finds that is
another run's: it trains afresh, records no resume, and leaves no state behind.

Budget: ~10 s (Tier II runs of one 200-game iteration on 8 worlds over scripted workers, 20
evaluation games)."""

from __future__ import annotations

import json

import pytest

from rayso.sweep.config import TrialInputs, TrialPoint
from rayso.sweep.trial import MANAGER_DIR, train_and_evaluate_members
from rayso.tier2.config import Tier2Config
from rayso.tier2.train import read_run_info, save_run_state, train_members

TINY = {
    "tier2": {"games": 200, "num_envs": 8},
    "dqn": {"hiddens": [32, 32], "learning_starts": 500, "batch_size": 32, "buffer_size": 5000,
            "training_intensity": 1.0, "epsilon_games": 30, "target_update_steps": 500},
}  # fmt: skip


class _Stop(Exception):
    pass


def _config(seed: int) -> Tier2Config:
    return Tier2Config.load("quick", overrides={**TINY, "w": 1.0, "vision_cost": 0.2, "comm_cost": 0.1, "seed": seed})


def test_a_state_of_another_run_is_not_continued(tmp_path):
    state = tmp_path / "trial" / "run_state.pkl"

    def stop(row):  # seed 1's run, stopped at its iteration's end
        save_run_state(state, {**row["run_state"](), "trials": ["costs_00"]})
        raise _Stop

    with pytest.raises(_Stop):
        train_members([_config(1)], "greedy", [tmp_path / "other"], on_result=stop)
    assert state.is_file()
    point = TrialPoint("costs", "costs_00", 1.0, 0.2, 0.1, 0)
    inputs = TrialInputs({"costs_00": _config(0)}, "greedy", None, 20, 7)
    folder, record = tmp_path / "trial" / "costs_00", tmp_path / "trial" / "bundle.json"
    states = train_and_evaluate_members([point], inputs, {"costs_00": folder}, record=record, run_state=state)
    assert states == {"costs_00": "finished"} and not state.exists()
    (attempt,) = json.loads(record.read_text())["attempts"]
    assert attempt["trained"] == ["costs_00"] and "resumed_at_games" not in attempt
    assert len(read_run_info(folder / MANAGER_DIR)["curve"]) == 1  # trained here from its first game
