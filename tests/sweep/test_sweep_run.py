"""A tiny sweep end to end through Tune, in a subprocess, killed and resumed.

One module-scoped run serves every test here (it is the expensive part):

1. ``rayso sweep`` on a tiny config: 3 trials over a random-init Tier I checkpoint, Tier II at a
   one-iteration budget, 40 evaluation games. ``weight_ratio_01`` raises on every attempt (it
   ends errored), ``costs_00`` (w = 2, costs (0.5, 0.1)) raises once (Tune retries it). Once
   Tune's saved state marks ``weight_ratio_00`` finished, the driver SIGKILLs itself
   (``rayso.common.faults``).
2. The same command again: it must resume both Tune experiments, keep ``weight_ratio_00``
   untouched, run the rest, and write the summary, the tables, Figs 3-8 and the report even
   though one trial stayed errored (exit status 1, one line naming it). While it runs, the
   dashboard is fetched on loopback.

Budget: about 3 minutes on 2 cores (two Ray start-ups with the dashboard, 3 short trials).
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import stat
import subprocess
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from support.sweep import (
    REPO,
    TINY_EVAL_GAMES,
    free_port,
    make_tiny_workers,
    sweep_command,
    sweep_env,
    write_tiny_config,
)

from analysis.figures import FIGURES
from rayso.common.faults import ENV_VAR as KILL_ENV
from rayso.common.schema import GAME_COLUMNS, OPTIONS, SUMMARY_COLUMNS
from rayso.sweep.trial import FINISHED_FILES, OPTION_BY_STEP_COLUMNS, TRIAL_FILE, option_names

FINISHED = ("weight_ratio_00", "costs_00")
ALWAYS_FAILS = "weight_ratio_01"
COSTS_W = 2.0  # costs_00 finishes at w != 1: a w that never reached the trial would show
RUN_TIMEOUT_S = 420


def _fetch(url: str, token: str | None = None) -> tuple[int, bytes]:
    request = urllib.request.Request(url, headers={"Authorization": f"Bearer {token}"} if token else {})
    try:
        with urllib.request.urlopen(request, timeout=3) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as err:
        return err.code, b""
    except (urllib.error.URLError, OSError):  # not listening yet
        return 0, b""


def _finished_checkpoint(storage: Path, trial: str) -> Path | None:
    for ckpt in sorted(storage.glob(f"*/{trial}_*/checkpoint_*")):
        if all((ckpt / name).exists() for name in FINISHED_FILES):
            return ckpt
    return None


def _snapshot(ckpt: Path) -> dict[str, float]:
    return {str(p.relative_to(ckpt)): p.stat().st_mtime_ns for p in sorted(ckpt.rglob("*")) if p.is_file()}


def _kill_tree(proc: subprocess.Popen) -> None:
    """SIGKILL whatever of the driver's session survived (the local Ray it started), so no
    orphan outlives the test."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait(timeout=30)


def _dashboard(port: int, token: str, attempts: int = 60) -> dict[str, object]:
    """The dashboard's /api/version with the token, and the status code without it. The URL is
    printed once Ray is up; its HTTP server, another process, may answer a moment later, and it
    has no event to wait on: up to ``attempts`` tries half a second apart."""
    for _ in range(attempts):
        status, body = _fetch(f"http://127.0.0.1:{port}/api/version", token)
        if status == 200:
            return {"version": json.loads(body), "without_token": _fetch(f"http://127.0.0.1:{port}/api/version")[0]}
        time.sleep(0.5)
    return {}


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    workers = make_tiny_workers(root / "tier1")
    port = free_port()
    config = write_tiny_config(
        root,
        workers,
        weights=(1.0, 10.0),
        cost_pairs=((0.5, 0.1),),
        costs_w=COSTS_W,
        fail_attempts={ALWAYS_FAILS: 99, "costs_00": 1},
        max_failures=1,
        dashboard_port=port,
    )
    # Ray 2.60 protects a local cluster's dashboard with a token; the test brings its own.
    token = secrets.token_hex(32)
    env = {**sweep_env(), "RAY_AUTH_TOKEN": token}
    storage = root / "checkpoints" / "tiny" / "sweep"

    # Run 1 kills itself (SIGKILL) once Tune's saved state marks weight_ratio_00 finished.
    log1 = root / "run1.log"
    with log1.open("w") as out:
        proc = subprocess.Popen(
            sweep_command(config),
            cwd=REPO,
            env={**env, KILL_ENV: "finished>=1"},
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            umask=0o022,
        )
    try:
        first_exit = proc.wait(timeout=RUN_TIMEOUT_S)
    finally:
        _kill_tree(proc)
    assert first_exit == -signal.SIGKILL, f"the first run was not killed ({first_exit}):\n{log1.read_text()[-3000:]}"
    finished = _finished_checkpoint(storage, "weight_ratio_00")
    assert finished is not None, f"weight_ratio_00 has no finished checkpoint:\n{log1.read_text()[-3000:]}"
    before = {"trial.json": (finished / TRIAL_FILE).read_text(), "files": _snapshot(finished), "path": finished}

    # Run 2 resumes; the dashboard is fetched once its URL is printed (the first lines of the run).
    # stdout is read through one file object only (iterating it buffers ahead: reading the pipe
    # by another route would lose what the buffer holds); stderr goes to a file, so neither pipe
    # can fill up while the other is read.
    err2 = root / "run2.err"
    with err2.open("w") as err:
        proc = subprocess.Popen(
            sweep_command(config),
            cwd=REPO,
            env=env,
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            start_new_session=True,
            umask=0o022,
        )
        # A hung run is killed after RUN_TIMEOUT_S, so the reads below end.
        watchdog = threading.Timer(RUN_TIMEOUT_S, os.killpg, (proc.pid, signal.SIGKILL))
        watchdog.start()
        try:
            lines = []
            for line in proc.stdout:
                lines.append(line)
                if line.startswith("Ray dashboard:"):
                    break
            dashboard = _dashboard(port, token)
            lines.append(proc.stdout.read())  # the rest, to the end of the run
            proc.wait(timeout=RUN_TIMEOUT_S)
        finally:
            watchdog.cancel()
            _kill_tree(proc)
    stdout, stderr = "".join(lines), err2.read_text()
    run2 = SimpleNamespace(returncode=proc.returncode, stdout=stdout, stderr=stderr)
    return SimpleNamespace(
        root=root,
        storage=storage,
        results=root / "results" / "tiny",
        port=port,
        dashboard=dashboard,
        log1=log1.read_text(),
        before=before,
        run2=run2,
    )


def test_trial_count_then_dashboard_url_come_first(sweep):
    lines = [line for line in sweep.log1.splitlines() if not line[:4].isdigit()]  # drop Ray's log lines
    assert lines[0] == "rayso sweep (tiny): 3 trials in 2 grid(s)"
    dash = next(i for i, line in enumerate(lines) if line.startswith("Ray dashboard:"))
    assert lines[dash] == f"Ray dashboard: http://127.0.0.1:{sweep.port}"
    assert dash < next(i for i, line in enumerate(lines) if line.startswith("Tier I"))


def test_dashboard_answers_on_loopback(sweep):
    import ray

    assert sweep.dashboard.get("version", {}).get("ray_version") == ray.__version__
    assert sweep.dashboard["without_token"] == 401  # loopback only, and still behind the token


def test_resume_keeps_finished_trial_and_completes(sweep):
    out = sweep.run2.stdout
    assert "weight_ratio: resuming the Tune experiment" in out, out[-3000:]
    ckpt = _finished_checkpoint(sweep.storage, "weight_ratio_00")
    assert ckpt == sweep.before["path"]
    # Not retrained: the checkpoint's files (manager, tables, trial.json) are the very same.
    assert (ckpt / TRIAL_FILE).read_text() == sweep.before["trial.json"]
    assert _snapshot(ckpt) == sweep.before["files"]
    assert len(list(ckpt.parent.glob("checkpoint_*"))) == 1
    summary = pd.read_csv(sweep.results / "summary.csv")
    assert not summary.duplicated(["grid", "trial", "manager"]).any()
    assert sorted(set(summary["trial"])) == sorted(FINISHED)
    info = json.loads(sweep.before["trial.json"])
    kept = summary[(summary.trial == "weight_ratio_00") & (summary.manager == "learned")].iloc[0]
    assert kept["score"] == pytest.approx(info["metrics"]["eval/score"], rel=1e-5)
    assert kept["iterations"] == info["iterations"]


def test_failing_trials_are_retried_and_reported(sweep):
    run2 = sweep.run2
    assert run2.returncode == 1
    err = [line for line in run2.stderr.splitlines() if line.startswith("rayso sweep: error:")]
    assert len(err) == 1 and f"`{ALWAYS_FAILS}`" in err[0] and "InjectedFailure" in err[0]
    # The last line names the trial, its error's last line and the file with the full traceback.
    assert run2.stderr.strip().splitlines()[-1] == err[0]
    log = Path(err[0].split("(full log: ")[1].rstrip(")"))
    text = log.read_text()
    assert log.name == "error.txt" and ALWAYS_FAILS in str(log)
    assert "InjectedFailure" in text and "sweep/trial.py" in text  # the traceback, not one line
    record = json.loads((sweep.results / "sweep.json").read_text())
    assert [e["trial"] for e in record["errored"]] == [ALWAYS_FAILS]
    assert record["finished"] == 2
    timings = json.loads((sweep.results / "timings.json").read_text())  # the stage times, same run
    assert timings["grids_s"] == record["grid_wall_s"] and timings["total_s"] == record["wall_s"]
    assert {"tier1_s", "eval_fig3_4_s", "figures_s", "report_s"} <= set(timings)
    # costs_00 failed once, Tune retried it (FailureConfig.max_failures = 1) and it finished.
    trial_dir = next(sweep.storage.glob("*/costs_00_*"))
    assert (trial_dir / ".rayso_attempts").read_text() == "2"
    assert "InjectedFailure" in (trial_dir / "error.txt").read_text()
    assert _finished_checkpoint(sweep.storage, "costs_00") is not None
    # The trial that always fails got 1 + max_failures attempts per run, over two runs.
    always = next(sweep.storage.glob(f"*/{ALWAYS_FAILS}_*"))
    assert int((always / ".rayso_attempts").read_text()) >= 2


def test_summary_rows_and_columns(sweep):
    summary = pd.read_csv(sweep.results / "summary.csv")
    assert list(summary.columns) == list(SUMMARY_COLUMNS)
    assert len(summary) == 4  # 2 finished trials x (learned, random)
    assert set(map(tuple, summary[["trial", "manager"]].values)) == {
        (t, m) for t in FINISHED for m in ("learned", "random")
    }
    by_trial = summary.set_index(["trial", "manager"])
    assert by_trial.loc[("weight_ratio_00", "learned"), ["grid", "w", "vision_cost", "comm_cost"]].tolist() == [
        "weight_ratio",
        1.0,
        0.2,
        0.1,
    ]
    assert by_trial.loc[("costs_00", "random"), ["grid", "w", "vision_cost", "comm_cost"]].tolist() == [
        "costs",
        COSTS_W,
        0.5,
        0.1,
    ]
    obs = pd.read_csv(sweep.results / "option_by_step.csv")
    assert list(obs.columns) == list(OPTION_BY_STEP_COLUMNS)
    assert obs["t"].nunique() == 50
    for trial in FINISHED:
        ckpt = _finished_checkpoint(sweep.storage, trial)
        games, steps = pd.read_csv(ckpt / "games.csv"), pd.read_csv(ckpt / "steps.csv")
        steps["option"] = option_names(steps["option"])
        w, cv, cc = by_trial.loc[(trial, "learned"), ["w", "vision_cost", "comm_cost"]]
        # The trial's own w and costs reached its evaluation: every step costs c(option), every
        # game scores regret + w * cost (a w of 2 is not 1's).
        price = {"none": 0.0, "vision": cv, "comm": cc, "both": cv + cc}
        np.testing.assert_allclose(steps["cost"], steps["option"].map(price), rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(games["score"], games["regret"] + w * games["cost"], rtol=1e-4)
        for manager in ("learned", "random"):
            row = by_trial.loc[(trial, manager)]
            g, st = games[games.manager == manager], steps[steps.manager == manager]
            assert len(g) == TINY_EVAL_GAMES and len(st) == TINY_EVAL_GAMES * 50
            np.testing.assert_allclose(
                row[["score", "regret", "cost"]].astype(float), g[["score", "regret", "cost"]].mean(), rtol=1e-5
            )
            assert row["score_sd"] == pytest.approx(g["score"].std(ddof=1), rel=1e-5)
            shares = st["option"].value_counts(normalize=True)
            for o in OPTIONS:
                assert row[f"share_{o}"] == pytest.approx(shares.get(o, 0.0), abs=1e-6), (trial, manager, o)
            # option_by_step is the crosstab of the trial's steps (zeros included).
            want = pd.crosstab(st["t"], st["option"]).reindex(columns=list(OPTIONS), fill_value=0)
            got = obs[(obs.trial == trial) & (obs.manager == manager)].pivot(
                index="t", columns="option", values="count"
            )[list(OPTIONS)]
            np.testing.assert_array_equal(got.to_numpy(), want.to_numpy())
    # The random manager plays every option, so the (0.5, 0.1) trial's vision steps exist.
    costs = pd.read_csv(_finished_checkpoint(sweep.storage, "costs_00") / "steps.csv")
    costs["option"] = option_names(costs["option"])
    vision = costs[costs.option == "vision"]["cost"]
    assert len(vision) > 0 and np.allclose(vision, 0.5)


def test_trial_folders_hold_their_tables(sweep):
    for trial in FINISHED:
        ckpt = _finished_checkpoint(sweep.storage, trial)
        games = pd.read_csv(ckpt / "games.csv")
        assert list(games.columns) == list(GAME_COLUMNS)
        assert sorted(games["manager"].unique()) == ["learned", "random"]
        assert len(games) == 2 * TINY_EVAL_GAMES
        assert len(pd.read_csv(ckpt / "steps.csv")) == 2 * TINY_EVAL_GAMES * 50


def test_results_and_trial_checkpoints_are_readable_by_collaborators(sweep):
    """Both runs ran under umask 022: every file the sweep wrote (results, Tune's trial folders,
    the Tier II manager modules RLlib saved) is group- and world-readable, every folder enterable."""
    paths = [p for root in (sweep.results, sweep.storage) for p in root.rglob("*")]
    assert any(p.name == "manager" and p.is_dir() for p in paths), "no Tier II module in the storage"
    private = [
        str(p)
        for p in paths
        if not p.is_symlink()
        and stat.S_IMODE(p.stat().st_mode) & (0o055 if p.is_dir() else 0o044) != (0o055 if p.is_dir() else 0o044)
    ]
    assert private == []


def test_fig3_4_tables_cover_all_six_managers(sweep):
    games = pd.read_csv(sweep.results / "games.csv")
    # The six of Fig 3, plus the rule tree distilled from the learned manager's decisions.
    assert sorted(games["manager"].unique()) == sorted(
        ["learned", "always_none", "always_vision", "always_comm", "always_both", "random", "tree"]
    )
    assert (games.groupby("manager").size() == TINY_EVAL_GAMES).all()
    assert (sweep.results / "decisions.npz").is_file()
    manifest = json.loads((sweep.results / "manifest.json").read_text())
    assert "weight_ratio_00" in manifest["manager_source"]


def test_every_figure_is_a_readable_image_with_data(sweep):
    import matplotlib.image as mpimg

    assert [name[:4] for name in FIGURES] == [f"fig{k}" for k in range(3, 9)]  # the paper's Figs 3-8
    for name in FIGURES:
        png = sweep.results / "figures" / f"{name}.png"
        image = mpimg.imread(png)
        assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200, name
        # not a blank canvas: many distinct colours, a good share of non-white pixels
        rgb = image[..., :3].reshape(-1, 3)
        assert len(np.unique(rgb, axis=0)) > 20, name
        assert (rgb.min(axis=1) < 0.9).mean() > 0.02, name
        assert (sweep.results / "figures" / f"{name}.pdf").read_bytes()[:4] == b"%PDF"
    assert (sweep.results / "report.md").is_file()


def test_report_agrees_with_the_csvs_and_claims_follow_from_them(sweep):
    """On a tiny trained pipeline: the report's manager table is games.csv's means, the
    rule tree is scored by the same evaluator on the same games, and claim 1's verdict is the
    comparison of the numbers shown beside it."""
    content = json.loads((sweep.results / "heuristics.json").read_text())
    games = pd.read_csv(sweep.results / "games.csv")
    means = games.groupby("manager")[["regret", "cost", "score"]].mean()
    table = {row["manager"]: row for row in content["managers"]}
    assert set(table) == set(means.index)
    for manager, row in table.items():
        np.testing.assert_allclose([row["regret"], row["cost"], row["score"]], means.loc[manager], rtol=1e-5)
    tree_seeds = games[games["manager"] == "tree"]["seed"].to_numpy()
    np.testing.assert_array_equal(tree_seeds, games[games["manager"] == "learned"]["seed"].to_numpy())

    # Claim 1: the paired CI of learned - best baseline, recomputed from games.csv, decides it.
    from rayso.common import stats

    claim1 = next(c for c in content["claims"] if c["id"] == 1)
    baselines = content["thresholds"]["claims"]["CLAIM1_BASELINES"]
    best = str(means.loc[baselines, "score"].idxmin())
    diff = stats.paired_diff(games, "learned", best)
    assert claim1["status"] == stats.below(diff)
    assert claim1["passed"] == {"pass": True, "fail": False}.get(stats.below(diff))
    assert f"best ({best}, mean score {means.loc[best, 'score']:.4g})" in claim1["numbers"]
    assert diff.text() in claim1["numbers"]
    report = (sweep.results / "report.md").read_text()
    assert "row `tree`" in report and f"{means.loc['tree', 'score']:.4g}" in report
    # Claim 7's value table comes from the static managers' games of the same games.csv.
    values = {r["option"]: r for r in content["resource_values"]}
    regret = stats.paired(games, ["always_none", "always_vision"], "regret")
    assert values["vision"]["value"] == pytest.approx((regret["always_none"] - regret["always_vision"]).mean())
    assert values["vision"]["price"] == pytest.approx(means.loc["always_vision", "cost"])


def test_summary_ci_columns_follow_from_the_trial_games_and_the_errored_trial_fails_claim5(sweep):
    from rayso.common import stats

    summary = pd.read_csv(sweep.results / "summary.csv")
    # games.csv holds 6 significant digits; BCa's bias correction on the rounded scores can move
    # a CI end by ~1e-3 (seen at w = 2), against CI widths of a few units.
    tol = {"rtol": 1e-4, "atol": 1e-2}
    for trial in FINISHED:
        games = pd.read_csv(_finished_checkpoint(sweep.storage, trial) / "games.csv")
        row = summary[(summary["trial"] == trial) & (summary["manager"] == "learned")].iloc[0]
        diff = stats.paired_diff(games, "learned", "random")
        np.testing.assert_allclose(
            [row["diff_random"], row["diff_random_ci_low"], row["diff_random_ci_high"]],
            [diff.mean, diff.low, diff.high],
            **tol,
        )
        score = stats.bootstrap_ci(games[games["manager"] == "learned"]["score"])
        np.testing.assert_allclose([row["score_ci_low"], row["score_ci_high"]], [score.low, score.high], **tol)
        # trial_games.csv keeps every game of the managers claim 5 reads at each setting
        kept = pd.read_csv(sweep.results / "trial_games.csv")
        kept = kept[kept["trial"] == trial]
        assert sorted(kept["manager"].unique()) == ["learned", "random"]
        np.testing.assert_allclose(stats.paired_diff(kept, "learned", "random").mean, diff.mean, **tol)
    trials = json.loads((sweep.results / "trials.json").read_text())["trials"]
    assert {t["trial"]: t["status"] for t in trials} == {
        "weight_ratio_00": "finished",
        ALWAYS_FAILS: "errored",
        "costs_00": "finished",
    }
    claim5 = next(c for c in json.loads((sweep.results / "heuristics.json").read_text())["claims"] if c["id"] == 5)
    assert claim5["status"] == "fail" and f"trial {ALWAYS_FAILS} errored" in claim5["numbers"]
