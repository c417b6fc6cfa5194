"""The sweep's console: progress lines with an ETA, Tier I quiet by default, and TensorBoard
curves that really exist.

The Tier I test trains a tiny DDPG run (4 games, one iteration) through ``rayso.tier1.train``
with the sweep's progress callback at Tune verbosity 0: the games line is printed, RLlib's config
is not, and the Tune folder holds an event file with the learning curves' scalars. The Tier II
trials' event files are checked by tests/sweep/test_sweep_cluster.py.
"""

from __future__ import annotations

import dataclasses
import io

import pytest
from support.tensorboard import scalar_tags
from support.tier1 import tiny_tier1

from rayso.common.console import Progress


def test_progress_prints_a_line_per_step_with_an_eta():
    out = io.StringIO()  # not a terminal: plain lines, no bar
    now = [0.0]
    p = Progress("weight_ratio", 5, "trials", initial=1, file=out, clock=lambda: now[0])
    p.update(1, "1 running")
    now[0] = 20.0  # one trial in 20 s: 3 left, 60 s
    p.update(2, "1 running")
    p.update(2, "0 running")  # same count: no new line
    now[0] = 35.0
    p.update(5)
    lines = out.getvalue().splitlines()
    assert lines == [
        "weight_ratio: 1/5 trials [00:00<?], 1 running",
        "weight_ratio: 2/5 trials [00:20<01:00], 1 running",
        "weight_ratio: 5/5 trials [00:35<00:00]",
    ]


def test_progress_every_n_units():
    out = io.StringIO()
    p = Progress("Tier I", 100, "games", every=25, file=out)
    for g in range(0, 101, 10):
        p.update(g)
    assert [line.split(": ")[1].split(" ")[0] for line in out.getvalue().splitlines()] == [
        "0/100",
        "30/100",
        "60/100",
        "90/100",
        "100/100",
    ]


# ~15 s of CPU (one RLlib DDPG build and iteration, export, 8 held-out games), more on a busy box.
def test_tier1_progress_is_quiet_and_writes_tensorboard_curves(ray_local, tmp_path, capsys):
    from rayso.common.console import GamesProgress
    from rayso.tier1.train import train

    cfg = tiny_tier1(eval_games=8)
    out = tmp_path / "tier1"
    train(cfg, out, verbose=0, callbacks=[GamesProgress(cfg.tier1.games, cfg.env.max_steps)])
    printed = capsys.readouterr().out
    assert "Tier I: 4/4 games [" in printed, printed[-2000:]
    assert "started with configuration" not in printed and "replay_buffer_config" not in printed
    assert (out / "workers.json").is_file()
    events = sorted((tmp_path / "tune").glob("tier1_*/*/events.out.tfevents.*"))
    assert len(events) == 1, sorted(p.name for p in (tmp_path / "tune").rglob("*"))[:20]
    tags = scalar_tags(events[0])
    assert "ray/tune/num_env_steps_sampled_lifetime" in tags, sorted(tags)[:30]
    assert any(t.startswith("ray/tune/learners/") for t in tags), sorted(tags)[:30]


def test_a_trial_without_any_result_is_a_named_failure_not_a_traceback(tmp_path):
    """After Ctrl-C mid-grid Tune returns results without a config for trials that never
    reported; collect() names them as failures (the sweep then ends with exit 1, not a
    TypeError traceback)."""
    import rayso.sweep.run as sweep

    result = type(
        "R",
        (),
        {
            "config": None,
            "checkpoint": None,
            "error": None,
            "path": str(tmp_path / "weight_ratio_01_w=0.0251189_cv=0.2_cc=0.1_seed=0"),
        },
    )()
    done, failed = sweep.collect([result])
    assert done == [] and len(failed) == 1
    assert failed[0].trial == "weight_ratio_01_w=0.0251189_cv=0.2_cc=0.1_seed=0"
    assert "rerun to resume" in failed[0].error


def test_failed_trials_end_the_output_with_name_error_and_log(monkeypatch, capsys, tmp_path):
    """A trial that failed for good: collect() keeps the error's last line and Tune's error.txt,
    and the sweep's last stderr lines name each such trial; exit code 1."""
    import rayso.sweep.run as sweep
    from rayso.cli import main as cli
    from rayso.sweep.config import TrialPoint

    point = TrialPoint("costs", "costs_03", 1.0, 0.5, 0.1, 0)
    error = RuntimeError("Traceback (most recent call last):\n  File x\nValueError: the replay buffer is empty")
    result = type(
        "R",
        (),
        {
            "config": {"trial": "costs_03", "points": {"costs_03": dataclasses.asdict(point)}},
            "checkpoint": None,
            "path": str(tmp_path / "costs_03_w=1"),
            "error": error,
            "filesystem": None,
        },
    )()
    from rayso.sweep import collect

    monkeypatch.setattr(collect, "_trial_checkpoint", lambda r: None)
    done, failed = collect.collect([result])
    assert done == [] and len(failed) == 1
    assert failed[0].error == "RuntimeError: ValueError: the replay buffer is empty"
    assert failed[0].log == f"{tmp_path}/costs_03_w=1/error.txt"

    def fake_run(p, address, source, verbose=False, ray_up=False, dashboard=None):
        print("sweep done in 1 s")
        raise sweep.SweepError(failed + [sweep.TrialFailure("weight_ratio_01", "InjectedFailure: boom", None)])

    for var in ("RAY_AIR_NEW_OUTPUT", "TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S"):
        monkeypatch.setenv(var, "")  # recorded, so main()'s setdefault is undone afterwards
        monkeypatch.delenv(var)
    monkeypatch.setattr(sweep, "validate", lambda p: None)
    monkeypatch.setattr(sweep, "run", fake_run)
    with pytest.raises(SystemExit) as exit_:
        cli(["sweep", "--profile", "quick", "--draws", "1"])
    assert exit_.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-2:] == [
        f"rayso sweep: error: trial `costs_03` failed: RuntimeError: ValueError: the replay buffer is empty "
        f"(full log: {tmp_path}/costs_03_w=1/error.txt)",
        "rayso sweep: error: trial `weight_ratio_01` failed: InjectedFailure: boom",
    ]


# ~15 s of CPU, as above.
def test_tier1_verbose_brings_back_rllibs_config(ray_local, tmp_path, capsys, monkeypatch):
    """`rayso train-workers --verbose`: Tune's console (and with it the trial's RLlib config) is
    printed again, through the same entry point the command line uses."""
    import argparse

    import rayso.tier1.train as tier1

    cfg = tiny_tier1(eval_games=8)
    monkeypatch.setattr(tier1.Tier1Config, "load", classmethod(lambda cls, profile, path=None: cfg))
    monkeypatch.delenv("RAY_AIR_NEW_OUTPUT", raising=False)
    tier1.main(argparse.Namespace(profile="quick", config=None, out=str(tmp_path / "tier1"), verbose=True))
    printed = capsys.readouterr().out
    assert "Tier I: 4/4 games [" in printed, printed[-2000:]
    assert "replay_buffer_config" in printed, printed[-3000:]
