"""`rayso results`: a planted finished sweep is published whole and checkable; an incomplete one
is refused with one line, exit 2 and nothing written."""

from __future__ import annotations

import json
import lzma
import os
import re
import shutil
from pathlib import Path

import pytest
from support.published import check_report
from support.sweep import make_tiny_workers
from support.synthetic import write_results

from analysis.figures import load_results
from analysis.report import write_report
from rayso.cli import main
from rayso.common.io import write_json
from rayso.sweep import publish as results_mod
from rayso.tier1.workers import export_inference, load_workers

PUBLISHED = {
    "report.md",
    "summary.csv",
    "games.csv",
    "option_by_step.csv",
    "heuristics.json",
    "manifest.json",
    "trials.json",
    "tier1_eval.json",
    "timings.json",
}
OPTS = ("none", "vision", "comm", "both")
TIER1_EVAL = {
    "wall_s": 77.7,
    "resource_value": {
        "games": 10,
        "seed": 1,
        "price": dict(zip(OPTS, (0.0, 10.0, 5.0, 15.0))),
        "rows": {
            "learned": {
                "regret": dict(zip(OPTS, (78.3, 72.0, 74.0, 63.6))),
                "value": dict(zip(OPTS, (0.0, 6.3, 4.3, 14.7))),
            }
        },
    },
}


@pytest.fixture(scope="module")
def planted(tmp_path_factory) -> Path:
    """repo/results/planted/ as a finished (pre-timings.json) sweep leaves it, with its Tier I
    checkpoint at repo/checkpoints/planted/tier1 named relatively in manifest.json."""
    repo = tmp_path_factory.mktemp("repo")
    res = repo / "results" / "planted"
    res.mkdir(parents=True)
    workers = repo / "checkpoints" / "planted" / "tier1"
    workers.mkdir(parents=True)
    write_json(workers / "tier1_eval.json", TIER1_EVAL)
    make_tiny_workers(workers)  # untrained actors, and a workers.json from before timings.json
    write_json(workers / "workers.json", {**json.loads((workers / "workers.json").read_text()), "wall_s": 123.4})
    write_results(res, with_tree=False)
    write_json(res / "trials.json", {"trials": []})
    write_json(
        res / "manifest.json",
        {
            "workers_checkpoint": "checkpoints/planted/tier1",
            "wall_s": 45.6,
            "git_commit": "abc123",
            "packages": {"ray": "2.60"},
        },
    )
    write_json(res / "sweep.json", {"grid_wall_s": {"weight_ratio": 10.0, "costs": 20.0}, "wall_s": 300.0})
    cwd = os.getcwd()
    os.chdir(repo)  # the sweep runs from the repository root: the report finds the Tier I table
    try:
        write_report(res, draw_figures=True)
    finally:
        os.chdir(cwd)
    assert "| learned |" in (res / "report.md").read_text().split("## Tier I")[1]
    return repo


@pytest.fixture
def repo(planted, tmp_path, monkeypatch) -> Path:
    """A fresh copy of ``planted``, the working directory of the test."""
    copy = Path(shutil.copytree(planted, tmp_path / "repo"))
    monkeypatch.chdir(copy)
    return copy


def _run(*extra: str) -> int:
    return main(["results", "--profile", "planted", *extra])


def test_publishes_the_folder_with_resolving_links_and_checkable_tables(repo, capsys):
    assert _run() == 0
    out = repo / "docs" / "results" / "planted"
    assert "-> docs/results/planted" in capsys.readouterr().out
    files = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()}
    pngs = {f for f in files if f.startswith("figures/")}
    tables = {f for f in files if f.startswith("tables/")}  # the report's CSV and LaTeX tables
    assert tables == {f"tables/{p.name}" for p in (repo / "results/planted/tables").glob("*.*")} and tables
    assert {Path(f).suffix for f in tables} == {".csv", ".tex"}
    actors = {f"workers/actors/worker_{i}.npz" for i in range(3)}
    assert files - pngs - tables == PUBLISHED | {"workers/workers.json"} | actors  # steps.csv and the PDFs stay out
    published = load_workers(out / "workers")  # the study's workers, inference only, readable as such
    assert published.policy_mapping == load_workers(repo / "checkpoints/planted/tier1").policy_mapping
    assert pngs == {f"figures/{p.name}" for p in (repo / "results/planted/figures").glob("*.png")} and pngs
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", (out / "report.md").read_text())
    assert links and all((out / link).is_file() for link in links)
    for name in ("games.csv", "summary.csv", "heuristics.json"):
        assert (out / name).read_bytes() == (repo / "results/planted" / name).read_bytes()
    assert json.loads((out / "tier1_eval.json").read_text()) == TIER1_EVAL
    assert json.loads((out / "manifest.json").read_text())["git_commit"] == "abc123"
    timings = json.loads((out / "timings.json").read_text())
    assert (timings["tier1_train_s"], timings["eval_fig3_4_s"], timings["total_s"]) == (123.4, 45.6, 300.0)
    assert timings["grids_s"] == {"weight_ratio": 10.0, "costs": 20.0} and timings["figures_s"] is None
    assert check_report(out) == []  # the published report follows from the published CSVs


def test_the_sweeps_timings_json_is_copied_and_stale_figures_go(repo):
    res = repo / "results" / "planted"
    write_json(
        res / "timings.json",
        {
            "tier1_s": 1.5,
            "grids_s": {"costs": 2.0},
            "figures_s": 3.0,
            "report_s": 4.0,
            "eval_fig3_4_s": 5.0,
            "total_s": 9.0,
        },
    )
    stale = repo / "docs/results/planted/figures/old_figure.png"
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"x")
    assert _run("--results", str(res), "--out", "docs/results/planted") == 0
    timings = json.loads((repo / "docs/results/planted/timings.json").read_text())
    assert timings["figures_s"] == 3.0 and timings["report_s"] == 4.0 and timings["source"].startswith("timings")
    # The sweep reused its Tier I (tier1_s ~0): the checkpoint's own training time comes along.
    assert timings["tier1_s"] == 1.5 and timings["tier1_train_s"] == TIER1_EVAL["wall_s"]
    assert not stale.exists()
    # A tier1_eval.json with train_s (Tune's training time over every resume) gives that instead.
    workers = repo / "checkpoints/planted/tier1/tier1_eval.json"
    write_json(workers, {**json.loads(workers.read_text()), "train_s": 4321.0})
    assert _run("--results", str(res), "--out", "docs/results/planted") == 0
    assert json.loads((repo / "docs/results/planted/timings.json").read_text())["tier1_train_s"] == 4321.0


def test_absolute_figure_links_are_rewritten(repo):
    report = repo / "results/planted/report.md"
    figures = (repo / "results/planted/figures").resolve()
    report.write_text(report.read_text().replace("](figures/", f"]({figures}/"))
    assert str(figures) in report.read_text()
    assert _run() == 0
    text = (repo / "docs/results/planted/report.md").read_text()
    assert str(figures) not in text and "](figures/fig3_scores.png)" in text


def _break_missing(repo, name):
    target = repo / "results/planted" / name
    shutil.rmtree(target) if target.is_dir() else target.unlink()


@pytest.mark.parametrize(
    "damage, culprit",
    [
        (lambda r: shutil.rmtree(r / "results/planted"), "does not exist"),
        (lambda r: _break_missing(r, "games.csv"), "incomplete: no games.csv"),
        (lambda r: _break_missing(r, "trials.json"), "incomplete: no trials.json"),
        (lambda r: _break_missing(r, "figures"), "incomplete: no figures/*.png"),
        (lambda r: _break_missing(r, "sweep.json"), "stage times are unknown"),
        (
            lambda r: write_json(
                r / "results/planted/manifest.json", {"workers_checkpoint": "checkpoints/planted/tier1"}
            ),
            "lacks git_commit, packages",
        ),
        (lambda r: (r / "checkpoints/planted/tier1/tier1_eval.json").unlink(), "holds no tier1_eval.json"),
        (lambda r: (r / "results/planted/heuristics.json").write_text("{"), "heuristics.json` is not readable JSON"),
    ],
)
def test_an_incomplete_folder_is_refused_and_nothing_written(repo, capsys, damage, culprit):
    damage(repo)
    assert _run() == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and culprit in err, err
    assert not (repo / "docs").exists()


def test_an_output_over_the_size_limit_is_refused(repo, capsys, monkeypatch):
    monkeypatch.setattr(results_mod, "MAX_BYTES", 10_000)
    assert _run() == 2
    assert "over the limit of 10000 bytes" in capsys.readouterr().err
    assert not (repo / "docs").exists()


def test_one_draw_whose_plain_tables_would_not_fit_is_published_with_them_compressed(repo, monkeypatch):
    res, out = repo / "results" / "planted", repo / "docs" / "results" / "planted"
    rows = (f"weight_ratio,weight_ratio_00,{g},{1000000000 + g},55.0,5.0,60.0" for g in range(20_000))
    (res / "trial_games.csv").write_text("grid,trial,game,seed,regret,cost,score\n" + "\n".join(rows) + "\n")
    assert _run() == 0
    plain = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    assert (out / "trial_games.csv").is_file()
    monkeypatch.setattr(results_mod, "MAX_BYTES", plain - 1)  # the same study no longer fits plain
    assert _run() == 0
    for name in ("games.csv", "option_by_step.csv", "trial_games.csv"):
        assert not (out / name).exists()
        assert lzma.decompress((out / f"{name}.xz").read_bytes()) == (res / name).read_bytes()
    assert load_results(out)["games"].equals(load_results(res)["games"])


def test_a_study_over_workers_published_in_its_own_folder_keeps_them(repo):
    """`rayso results --workers-only`, then the study over those workers (`--published`): its
    publication into the same folder leaves the workers as they were."""
    out = repo / "docs" / "results" / "planted"
    export_inference(repo / "checkpoints" / "planted" / "tier1", out / "workers")
    shutil.copy(repo / "checkpoints" / "planted" / "tier1" / "tier1_eval.json", out / "tier1_eval.json")
    before = {f: f.read_bytes() for f in (out / "workers").rglob("*") if f.is_file()}
    manifest = repo / "results" / "planted" / "manifest.json"
    write_json(manifest, {**json.loads(manifest.read_text()), "workers_checkpoint": "docs/results/planted/workers"})
    assert _run() == 0
    assert {f: f.read_bytes() for f in (out / "workers").rglob("*") if f.is_file()} == before
    assert any("actors" in str(f) for f in before)


def test_results_names_the_study_at_the_profiles_draws(tmp_path):
    """`rayso results --profile P` publishes what `rayso sweep --profile P` wrote: the study of
    P's `tier1.draws` draws (results/P_draws<K>/ when K > 1)."""
    from rayso.sweep.draws import study_name
    from rayso.sweep.publish import profile_draws

    config = tmp_path / "sweep.yaml"
    config.write_text("defaults:\n  tier1: {draws: 1}\nprofiles:\n  one: {}\n  three:\n    tier1: {draws: 3}\n")
    assert [profile_draws(p, str(config)) for p in ("one", "three", "absent")] == [1, 3, 1]
    assert [study_name("three", k) for k in (1, 3)] == ["three", "three_draws3"]


def test_a_study_of_several_draws_is_published_with_its_tier1_table_and_its_per_game_csvs_compressed(repo):
    res = repo / "results" / "planted"
    assert _run() == 0  # first as one draw: plain CSVs
    out = repo / "docs" / "results" / "planted"
    assert (out / "games.csv").is_file()
    manifest = json.loads((res / "manifest.json").read_text())
    write_json(res / "manifest.json", {**manifest, "draws": [{"draw": 0}, {"draw": 1}]})
    (res / "trial_games.csv").write_text(
        "grid,trial,game,seed,regret,cost,score\nweight_ratio,weight_ratio_00,0,1000000000,55.0,5.0,60.0\n"
    )
    (res / "tier1_draws.csv").write_text("draw,option,regret,value,precision\n0,both,55.0,25.0,fp32\n")
    assert _run() == 0
    assert (out / "tier1_draws.csv").read_bytes() == (res / "tier1_draws.csv").read_bytes()
    for name in ("games.csv", "option_by_step.csv", "trial_games.csv"):
        assert not (out / name).exists()  # the plain copy of the first publication is gone
        assert lzma.decompress((out / f"{name}.xz").read_bytes()) == (res / name).read_bytes()
    assert load_results(out)["games"].equals(load_results(res)["games"])  # read as they are
