"""``rayso sweep --draws 3`` on a tiny config, end to end: killed, resumed, rerun, and against an
uninterrupted run.

Run 1 SIGKILLs itself once Tune's saved state of the Tier I draws experiment marks one draw
finished (a deterministic point: ``rayso.common.faults``). Run 2 resumes it: the finished draw is
not trained again, the other two are, and each draw's study and the study of all three are
written. Run 3 finds every draw finished and runs none again. An uninterrupted run elsewhere
gives the same tables, byte for byte.

Budget: about 8 minutes on 2 cores.
"""

from __future__ import annotations

import json
import signal
import subprocess

import pandas as pd
import pytest
from support.sweep import REPO, TINY_TIER1, sweep_command, sweep_env, write_tiny_config

from rayso.common.faults import ENV_VAR as KILL_ENV
from rayso.common.schema import OPTIONS, TIER1_DRAWS_FILE
from rayso.tier1.workers import training_record

DRAWS, TIMEOUT_S = 3, 900
TABLES = ("summary.csv", "games.csv", "option_by_step.csv", "trial_games.csv")

pytestmark = pytest.mark.slow


def _run(config, env=None, *extra):
    return subprocess.run(
        sweep_command(config, "tiny", "--draws", str(DRAWS), *extra),
        cwd=REPO,
        env={**sweep_env(), **(env or {})},
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        start_new_session=True,
    )


def _finished_tier1(root) -> dict[str, int]:
    """The Tier I draws experiment's finished trials: trial folder -> its newest file's mtime."""
    out = {}
    for state in (root / "checkpoints" / "tiny_draws" / "tune").glob("*/experiment_state-*.json"):
        for trial in json.loads(state.read_text())["trial_data"]:
            meta = json.loads(trial[0])
            if meta.get("status") == "TERMINATED":
                folder = state.parent / meta["relative_logdir"]
                out[folder.name] = max(f.stat().st_mtime_ns for f in folder.rglob("*") if f.is_file())
    return out


@pytest.fixture(scope="module")
def draws(tmp_path_factory):
    root = tmp_path_factory.mktemp("draws")
    config = write_tiny_config(root, None, tier1_overrides=TINY_TIER1)
    killed = _run(config, {KILL_ENV: "finished>=1"})
    finished_before = _finished_tier1(root)
    resumed = _run(config)
    finished_after = _finished_tier1(root)
    again = _run(config)
    clean_root = tmp_path_factory.mktemp("draws_clean")
    clean = _run(write_tiny_config(clean_root, None, tier1_overrides=TINY_TIER1))
    return root, clean_root, killed, resumed, again, clean, finished_before, finished_after


def test_the_kill_is_a_sigkill_after_one_draw_finished(draws):
    _, _, killed, *_, finished_before, _ = draws
    assert killed.returncode == -signal.SIGKILL, killed.stdout[-3000:] + killed.stderr[-3000:]
    assert "training 3 draws at once" in killed.stdout and len(finished_before) >= 1


def test_resume_trains_only_the_unfinished_draws_and_writes_every_study(draws):
    root, _, _, resumed, _, _, finished_before, finished_after = draws
    assert resumed.returncode == 0, resumed.stdout[-3000:] + resumed.stderr[-3000:]
    assert "resuming the Tune experiment" in resumed.stdout
    # a draw finished before the kill was not trained again: its trial folder is untouched
    assert {k: finished_after[k] for k in finished_before} == finished_before and len(finished_after) == DRAWS
    for k, study in enumerate(["tiny", "tiny_draw1", "tiny_draw2"]):
        assert training_record(root / "checkpoints" / study / "tier1")["config"]["tier1"]["seed"] == k
        assert (root / "results" / study / "report.md").is_file()
    combined = root / "results" / f"tiny_draws{DRAWS}"
    summary = pd.read_csv(combined / "summary.csv")
    assert sorted(summary["draw"].unique()) == [0, 1, 2]
    manifest = json.loads((combined / "manifest.json").read_text())
    for k, study in enumerate(["tiny", "tiny_draw1", "tiny_draw2"]):
        own = json.loads((root / "results" / study / "manifest.json").read_text())
        assert manifest["draws"][k]["git_commit"] == own["git_commit"]
    tier1 = pd.read_csv(combined / TIER1_DRAWS_FILE)  # each draw's own workers' Tier I table
    assert len(tier1) == DRAWS * len(OPTIONS) and tier1.groupby("draw")["regret"].mean().nunique() == DRAWS
    report = (combined / "report.md").read_text()
    assert f"**{DRAWS} training draws.**" in report and "| claim | across draws | draw 0 | draw 1 | draw 2 |" in report
    assert all(f"claim {i}:" in resumed.stdout for i in range(1, 8))


def test_a_rerun_runs_no_finished_draw_again(draws):
    root, _, _, resumed, again, *_ = draws
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count("has finished; kept") == DRAWS
    assert "Tier I: training" not in again.stdout and "Tier I: no checkpoint" not in again.stdout
    # its timings say so: it trained no draw and kept all three, timed in their own timings.json
    last = json.loads((root / "results" / f"tiny_draws{DRAWS}" / "timings.json").read_text())["runs"][-1]
    assert last["draws_trained"] == [] and last["draws_kept"] == list(range(DRAWS))
    timings = json.loads((root / "results" / f"tiny_draws{DRAWS}" / "timings.json").read_text())
    for k, study in enumerate(["tiny", "tiny_draw1", "tiny_draw2"]):
        own = json.loads((root / "results" / study / "timings.json").read_text())
        entry = timings["draw_studies"][k]
        assert (entry["draw"], entry["study"], entry["total_s"]) == (k, study, own["total_s"])
        assert entry["grids_s"] == own["grids_s"] and entry["total_s"] > 0


def test_the_resumed_study_equals_an_uninterrupted_one(draws):
    root, clean_root, *_ = draws
    clean = draws[5]
    assert clean.returncode == 0, clean.stderr[-3000:]
    for name in TABLES:
        a = root / "results" / f"tiny_draws{DRAWS}" / name
        b = clean_root / "results" / f"tiny_draws{DRAWS}" / name
        assert a.read_bytes() == b.read_bytes(), name


def test_a_study_of_published_draws_equals_the_one_that_ran_them(draws, tmp_path):
    """Each draw published on its own (``rayso results --draw K``), then ``--draws 3 --published``
    on a machine that ran none of them: no draw is trained or run again, and the study of all
    three is the one the runs wrote, table for table, with the same verdicts."""
    root = draws[0]
    config = root / "configs" / "sweep.yaml"
    pub = tmp_path / "published"
    for k, study in enumerate(["tiny", "tiny_draw1", "tiny_draw2"]):
        args = ["results", "--profile", "tiny", "--config", str(config), "--draw", str(k)]
        args += ["--results", str(root / "results" / study), "--out", str(pub / study)]
        published = subprocess.run([*sweep_command(config)[:3], *args], cwd=REPO, capture_output=True, text=True)
        assert published.returncode == 0, published.stderr[-3000:]
    elsewhere = tmp_path / "elsewhere"
    run = _run(write_tiny_config(elsewhere, None, tier1_overrides=TINY_TIER1), None, "--published", str(pub))
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert run.stdout.count("its study is published at") == DRAWS
    assert "Tier I: training" not in run.stdout and not (elsewhere / "checkpoints").exists()
    assert sorted(p.name for p in pub.iterdir()) == ["tiny", "tiny_draw1", "tiny_draw2"]  # only read
    ours, theirs = elsewhere / "results" / f"tiny_draws{DRAWS}", root / "results" / f"tiny_draws{DRAWS}"
    for name in TABLES:
        assert (ours / name).read_bytes() == (theirs / name).read_bytes(), name
    verdicts = lambda folder: [c["status"] for c in json.loads((folder / "heuristics.json").read_text())["claims"]]  # noqa: E731
    assert verdicts(ours) == verdicts(theirs)
    assert json.loads((ours / "timings.json").read_text())["runs"][-1]["draws_published"] == list(range(DRAWS))
