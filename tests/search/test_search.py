"""rayso search: the search YAML is validated before Ray starts; a tiny real search end to end
(ASHA stops the planted absurd learning rate, which is never reported best) and its resume."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from support.sweep import REPO

from rayso.cli import main as cli

BASE = {
    "stage": "tier1",
    "profile": "quick",
    "space": {"ddpg.actor_lr": {"loguniform": [1.0e-4, 1.0e-2]}},
    "metric": "mean_regret",
    "mode": "min",
}


def _write(tmp_path: Path, data: dict, name: str = "s") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    "change,culprit",
    [
        ({"space": {"ddpg.actor_lrr": {"uniform": [0.1, 0.2]}}}, "ddpg.actor_lrr"),
        ({"space": {"ddpg.actor_lr": {"loguniform": [0.0, 0.1]}}}, "space.ddpg.actor_lr"),
        ({"space": {"ddpg.gamma": {"uniform": [0.99, 0.9]}}}, "space.ddpg.gamma"),
        ({"space": {"ddpg.gamma": {"normal": [0.9, 0.1]}}}, "normal"),
        ({"space": {"tier1.resources": {"choice": ["both", "sometimes"]}}}, "tier1.resources"),
        ({"space": {"ddpg.batch_size": {"choice": [256, 0]}}}, "ddpg.batch_size"),
        ({"space": {"ddpg.gamma": {"grid": [0.9, 0.95]}}, "search_alg": "optuna"}, "space.ddpg.gamma"),
        ({"metric": "score"}, "metric"),
        ({"overrides": {"tier1.gamez": 10}}, "tier1.gamez"),
        ({"num_samples": 0}, "num_samples"),
        ({"concurrency_": 2}, "concurrency_"),
        ({"profile": "huge"}, "huge"),
        ({"points_to_evaluate": [{"ddpg.actor_lr": 1.0}]}, "points_to_evaluate[0].ddpg.actor_lr"),
        ({"points_to_evaluate": [{"ddpg.gamma": 0.9}]}, "points_to_evaluate[0]"),
    ],
)
def test_bad_search_yaml_is_refused_in_one_line_before_ray(tmp_path, capsys, change, culprit):
    import ray

    path = _write(tmp_path, {**BASE, **change, "results": str(tmp_path / "res"), "storage_path": str(tmp_path / "st")})
    assert cli(["search", "--config", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and culprit in err, err
    assert not ray.is_initialized()
    assert not (tmp_path / "res").exists() and not (tmp_path / "st").exists()


def test_list_choices_travel_as_json_and_dotted_keys_nest(tmp_path):
    from rayso.search.config import load_search, nest, sampled_value

    data = {
        **BASE,
        "space": {"ddpg.critic_hiddens": {"choice": [[64, 64], [32]]}, "ddpg.batch_size": {"uniform": [64, 128]}},
    }
    search = load_search(_write(tmp_path, data))
    values = next(d for d in search.dims if d.key == "ddpg.critic_hiddens").tune().categories
    assert values == ["[64, 64]", "[32]"]
    assert sampled_value(search, "ddpg.critic_hiddens", values[1]) == [32]
    assert sampled_value(search, "ddpg.batch_size", 100.4) == 100  # an int key: uniform is rounded
    cfg = search.trial_config({"ddpg.critic_hiddens": [32], "ddpg.batch_size": 100})
    assert cfg.ddpg.critic_hiddens == (32,) and cfg.ddpg.batch_size == 100
    assert nest({"a.b": 1, "a.c": 2, "d.e": 3}) == {"a": {"b": 1, "c": 2}, "d": {"e": 3}}


# Two real Tier I trials, one after the other (concurrency 1, grid order): a sane actor learning
# rate, then an absurd one (1e4: the actor saturates at once). Budget 40 games, reports every 20
# (2 worlds per runner: 20 games per iteration), 50 held-out games per option, networks of 16.
TINY = {
    "stage": "tier1",
    "profile": "quick",
    "overrides": {
        "tier1.games": 40,
        "tier1.num_envs": 2,
        "ddpg.actor_hiddens": [16],
        "ddpg.critic_hiddens": [16],
        "ddpg.learning_starts": 200,
        "ddpg.initial_random_steps": 200,
        "ddpg.updates_per_step": 0.1,
        "ddpg.batch_size": 32,
    },
    "space": {"ddpg.actor_lr": {"grid": [1.0e-3, 1.0e4]}},
    "metric": "mean_regret",
    "mode": "min",
    "num_samples": 1,
    "concurrency": 1,
    "report_every": 20,
    "eval_games": 50,
    "scheduler": {"type": "asha", "grace_period": 1, "reduction_factor": 2},
    "search_alg": "random",
}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    import ray

    root = tmp_path_factory.mktemp("search")
    path = _write(root, {**TINY, "storage_path": str(root / "st"), "results": str(root / "res")}, "tiny")
    assert cli(["search", "--config", str(path)]) == 0
    ray.shutdown()
    return path, root / "res" / "tiny", root / "st" / "search_tiny"


@pytest.mark.slow  # ~60 s: starts Ray and trains two (tiny) DDPG trials through Tune
def test_tiny_search_end_to_end_never_reports_the_absurd_rate(tiny, capsys):
    _, res, _ = tiny
    trials = pd.read_csv(res / "trials.csv")
    assert len(trials) == 2
    for col in (
        "ddpg.actor_lr",
        "mean_regret",
        "value_vision",
        "value_both",
        "games_trained",
        "wall_s",
        "stopped_early",
    ):
        assert col in trials.columns
    best = yaml.safe_load((res / "best.yaml").read_text())
    assert best["search_tiny"]["ddpg"]["actor_lr"] == pytest.approx(1e-3)
    absurd = trials[trials["ddpg.actor_lr"] > 1].iloc[0]
    sane = trials[trials["ddpg.actor_lr"] < 1].iloc[0]
    assert sane["mean_regret"] < absurd["mean_regret"]
    assert (res / "metric_by_key.png").stat().st_size > 0
    # ASHA stopped the absurd trial at its first rung (20 games); the sane one trained its budget.
    assert bool(absurd["stopped_early"]) and absurd["games_trained"] < 40
    assert not bool(sane["stopped_early"]) and sane["games_trained"] >= 40


@pytest.mark.slow  # the rerun restores the experiment (Ray start, no training)
def test_rerun_resumes_and_reruns_no_finished_trial(tiny, capsys):
    import ray

    path, res, exp = tiny
    reports = {p.parent.name: len(p.read_text().splitlines()) for p in exp.glob("*/result.json")}
    assert len(reports) == 2
    assert cli(["search", "--config", str(path)]) == 0
    ray.shutdown()
    out = capsys.readouterr().out
    assert "resuming" in out and "best config" in out
    assert {p.parent.name: len(p.read_text().splitlines()) for p in exp.glob("*/result.json")} == reports
    assert len(pd.read_csv(res / "trials.csv")) == 2


def _trial_statuses(state: Path) -> dict[str, str]:
    """{trial folder: status} from a Tune experiment_state JSON (empty while it is being written)."""
    try:
        data = json.loads(state.read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return {meta["relative_logdir"]: meta["status"] for meta in (json.loads(t[0]) for t in data["trial_data"])}


@pytest.mark.slow  # ~2 min: a driver killed with SIGKILL while its second trial runs, then rerun
def test_search_killed_with_sigkill_resumes_without_rerunning_its_finished_trial(tmp_path):
    import os
    import signal
    import subprocess
    import sys

    from rayso.common.faults import ENV_VAR as KILL_ENV

    repo = REPO
    # No early stopping and 200 games (10 reports) per trial: the second trial runs long enough
    # for Tune to save a state in which it has reported and not yet finished.
    killed = {**TINY, "overrides": {**TINY["overrides"], "tier1.games": 200}, "scheduler": {"type": "none"}}
    path = _write(
        tmp_path, {**killed, "storage_path": str(tmp_path / "st"), "results": str(tmp_path / "res")}, "killed"
    )
    exp = tmp_path / "st" / "search_killed"
    cmd = [sys.executable, "-m", "rayso.cli", "search", "--config", str(path)]
    env = {**{k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}, "TUNE_GLOBAL_CHECKPOINT_S": "1"}
    # The driver kills itself (SIGKILL) once Tune's saved state marks the first trial TERMINATED
    # and the second one has reported (its folder is then named in the state: a trial killed
    # before that restarts under a new name). Tune saves its experiment state, then (a separate
    # file) the grid searcher's: a kill between the two leaves a searcher that has not yet handed
    # out trial 2, which a rerun would start again; so the searcher must have handed out both.
    log = tmp_path / "run1.log"
    with log.open("w") as f:
        proc = subprocess.Popen(
            cmd,
            cwd=repo,
            env={**env, KILL_ENV: "finished>=1, reported>=2, handed_out>=2"},
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        first_exit = proc.wait(timeout=300)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the driver and the Ray it started
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait(timeout=30)
    assert first_exit == -signal.SIGKILL, f"the first run was not killed ({first_exit}):\n{log.read_text()[-3000:]}"
    status = _trial_statuses(sorted(exp.glob("experiment_state-*.json"))[-1])
    done = [name for name, st in status.items() if st == "TERMINATED"]
    finished = {p.parent.name: len(p.read_text().splitlines()) for p in exp.glob("*/result.json")}
    assert not (tmp_path / "res" / "killed" / "trials.csv").exists()

    run2 = subprocess.run(cmd, cwd=repo, env=env, capture_output=True, text=True, timeout=300)
    assert run2.returncode == 0, run2.stdout[-3000:] + run2.stderr[-3000:]
    assert "resuming" in run2.stdout
    after = {p.parent.name: len(p.read_text().splitlines()) for p in exp.glob("*/result.json")}
    assert after.keys() == finished.keys()  # no trial added, none started over under a new name
    assert done and all(after[name] == finished[name] for name in done)  # the finished trial reported nothing more
    assert len(pd.read_csv(tmp_path / "res" / "killed" / "trials.csv")) == 2
