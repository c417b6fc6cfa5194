"""The joint study (``tier1.mode: joint``, design.md §3.4) as a sweep: planned, refused, and run.

The fast tests plan the published profile. The slow one runs a tiny joint study at two draws end
to end: each draw's one joint run leaves its workers and, beside them, its manager as a Tier II
checkpoint; the study's one trial evaluates that manager as its learned one (it trains none);
a rerun finds every draw finished. Budget: about 3 minutes on 2 cores.
"""

from __future__ import annotations

import filecmp
import json
import subprocess

import pandas as pd
import pytest
from support.sweep import REPO, TINY_TIER1, sweep_command, sweep_env, write_tiny_config

from rayso.joint.train import JOINT_MANAGER
from rayso.sweep.config import plan
from rayso.sweep.run import check_joint_points
from rayso.tier2.managers import RUN_INFO


def test_the_joint_profile_plans_one_setting_and_the_joint_budget():
    p = plan("joint_quick")
    assert p.joint and list(p.points) == ["weight_ratio"] and len(p.points["weight_ratio"]) == 1
    check_joint_points(p)  # its one trial is at the manager's setting
    cfg = p.tier1_config()
    j2, budget = p.joint_manager()
    assert cfg.tier1.games == j2.tier2.games == budget.games == 15_120
    assert not plan("quick").joint


def test_a_joint_study_refuses_a_grid_off_its_managers_setting(tmp_path):
    config = write_tiny_config(tmp_path, None, tier1_overrides=TINY_TIER1, tier1_profile="joint_quick")
    with pytest.raises(ValueError, match=r"grid `costs` \(trial costs_00: w = 1, c_v = 0.5, c_c = 0.1\)"):
        check_joint_points(plan("tiny", config))


@pytest.mark.slow
def test_a_tiny_joint_study_runs_evaluates_its_manager_and_resumes(tmp_path):
    config = write_tiny_config(
        tmp_path, None, tier1_overrides=TINY_TIER1, tier1_profile="joint_quick", grids=("weight_ratio",)
    )

    def run():
        return subprocess.run(
            sweep_command(config, "tiny", "--draws", "2"), cwd=REPO, env=sweep_env(),
            capture_output=True, text=True, timeout=900,
        )  # fmt: skip

    first = run()
    assert first.returncode == 0, first.stderr[-3000:]
    for draw in ("tiny", "tiny_draw1"):
        workers = tmp_path / "checkpoints" / draw / "tier1"
        info = json.loads((workers / JOINT_MANAGER / RUN_INFO).read_text())
        joint = info["joint"]
        assert joint["worker_updates"] == joint["budget"]["tier1"]["updates"]
        assert joint["manager_updates"] == joint["budget"]["tier2"]["updates"]
        # The trial evaluated the joint run's manager, byte for byte, and trained none.
        (trial,) = (tmp_path / "checkpoints" / draw / "sweep").glob("*/weight_ratio_00*/checkpoint_*/manager")
        same = filecmp.dircmp(workers / JOINT_MANAGER / "manager", trial / "manager")
        assert not same.diff_files and not same.left_only and not same.right_only
    study = tmp_path / "results" / "tiny_draws2"
    report = (study / "report.md").read_text()
    assert "not in the study's grids" in report
    claims = {c["id"]: c for c in json.loads((study / "heuristics.json").read_text())["claims"]}
    assert claims[4]["status"] == claims[5]["status"] == "not decidable"
    curves = pd.read_csv(study / "curves.csv")
    assert sorted(curves["draw"].unique()) == [0, 1] and (curves["workers_games_before"] == 0).all()
    assert curves["worker_return_mean"].notna().all()  # a joint run's workers learn alongside
    again = run()
    assert again.returncode == 0 and "Tier I: training" not in again.stdout, again.stdout[-2000:]
