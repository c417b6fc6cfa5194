"""Tier I through Tune: a run killed (SIGKILL) after its first checkpoints resumes from its
latest checkpoint on the same command and does not start over; Tune experiments are per
``--out`` folder.

The driver kills itself at a point of Tune's saved experiment state (``rayso.common.faults``),
so the kill lands where a resume has checkpoints to restore, on a busy machine as on an idle one.
Budget: about a minute on 2 cores (two Ray start-ups, 40 tiny iterations in all).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from support.sweep import REPO

from rayso.common.faults import ENV_VAR as KILL_ENV
from rayso.common.faults import saved_measures
from rayso.tier1.train import experiment_name

TIMEOUT_S = 300
# 1 env x 10 games per iteration (500 env steps), 40 iterations, a checkpoint every 3 iterations.
EVERY = 3
# tier1.yaml (its defaults hold every key) with one more profile, `tiny`, appended to its
# `profiles` (the file's last section).
TINY = """
  tiny:
    tier1: {games: 400, num_envs: 1, checkpoint_games: 30, torch_threads: 1}
    ddpg: {actor_hiddens: [16], critic_hiddens: [16], batch_size: 32, learning_starts: 100,
           initial_random_steps: 50, updates_per_step: 0.05}
    eval: {games: 4}
"""


def test_experiment_name_is_per_out_folder(tmp_path):
    a, b = experiment_name(tmp_path / "runs" / "a"), experiment_name(tmp_path / "runs" / "b")
    assert a != b and a.startswith("tier1_runs_a_") and b.startswith("tier1_runs_b_")
    assert experiment_name(tmp_path / "runs" / "a") == a  # stable: a rerun finds its experiment
    # Same parent and leaf names elsewhere: still distinct.
    assert experiment_name(tmp_path / "x" / "runs" / "a") != a


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL whatever of the driver's session is left (the local Ray it started)."""
    if proc.poll() is None:
        proc.kill()
        proc.wait(timeout=30)
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _results(trial: Path) -> list[dict]:
    path = trial / "result.json"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []


@pytest.mark.slow
def test_killed_tier1_resumes_from_its_latest_checkpoint(tmp_path):
    config = tmp_path / "tier1.yaml"
    config.write_text((REPO / "tune_configs" / "tier1.yaml").read_text().rstrip() + "\n" + TINY)
    out = tmp_path / "runs" / "a"
    cmd = [
        sys.executable,
        "-m",
        "rayso.cli",
        "train-workers",
        "--profile",
        "tiny",
        "--config",
        str(config),
        "--out",
        str(out),
    ]
    env = {
        **{k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"},
        "PYTHONUNBUFFERED": "1",
        "TUNE_GLOBAL_CHECKPOINT_S": "1",
    }
    experiment = tmp_path / "runs" / "tune" / experiment_name(out)

    # The driver kills itself (SIGKILL) once Tune's saved experiment state has reached iteration
    # 7: the checkpoints of iterations 3 and 6 are then in the state a rerun restores from.
    log1 = tmp_path / "run1.log"
    with log1.open("w") as f:
        proc = subprocess.Popen(
            cmd,
            cwd=REPO,
            env={**env, KILL_ENV: f"iteration>={2 * EVERY + 1}"},
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        first_exit = proc.wait(timeout=TIMEOUT_S)
    finally:
        _kill_group(proc)
    assert first_exit == -signal.SIGKILL, f"the first run was not killed ({first_exit}):\n{log1.read_text()[-3000:]}"
    (trial,) = experiment.glob("DDPG_*")
    killed_at = saved_measures(experiment)["iteration"]
    before = _results(trial)
    assert not (out / "workers.json").exists()
    assert 2 * EVERY + 1 <= killed_at < 40

    run2 = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=TIMEOUT_S)
    assert run2.returncode == 0, run2.stdout[-3000:] + run2.stderr[-3000:]
    assert "resuming the Tune experiment" in run2.stdout
    assert list(experiment.parent.iterdir()) == [experiment], "the rerun started another experiment"
    after = _results(trial)
    resumed = after[len(before) :]
    assert resumed, "the rerun reported nothing into the same trial"
    # Continued from a checkpoint the saved state held (iteration 6 or later), not from scratch.
    first = resumed[0]
    assert 2 * EVERY + 1 <= first["training_iteration"] <= killed_at + 1
    assert first["env_runners"]["num_env_steps_sampled_lifetime"] == 500 * first["training_iteration"]
    # The learner's counters came back with the checkpoint: more trained than at the checkpoint.
    trained = {r["training_iteration"]: r["learners"]["worker_0"]["num_module_steps_trained_lifetime"] for r in before}
    assert (
        first["learners"]["worker_0"]["num_module_steps_trained_lifetime"]
        > trained[first["training_iteration"] - 1]
        > 0
    )
    # And it stopped at the budget: 400 games of 50 steps in 40 iterations in all.
    assert resumed[-1]["training_iteration"] == 40
    assert resumed[-1]["env_runners"]["num_env_steps_sampled_lifetime"] == 20000
    # tier1_eval.json's train_s is the trial's training time over both runs (Tune's time_total_s),
    # not the rerun's wall time alone.
    report = json.loads((out / "tier1_eval.json").read_text())
    at_checkpoint = {r["training_iteration"]: r["time_total_s"] for r in before}[first["training_iteration"] - 1]
    assert report["train_s"] == pytest.approx(resumed[-1]["time_total_s"], abs=0.1)
    assert report["train_s"] > at_checkpoint + (resumed[-1]["time_total_s"] - first["time_total_s"])
    assert (out / "workers.json").exists() and (out / "tier1_eval.json").exists()
