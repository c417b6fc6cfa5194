"""A study of several draws outlives the machine that ran each draw: ``rayso sweep --draw K`` runs
one draw's study alone, ``rayso results --draw K`` (or ``--workers-only``) publishes it, and
``rayso sweep --draws K --published DIR`` takes each draw from there that has not finished here:
its study as it is when it is this draw's (its trials, held-out games and study keys), or its
workers alone. The end-to-end run is in test_sweep_draws.py (slow); these check the choices."""

from __future__ import annotations

import dataclasses
import json

import pytest
import yaml
from support.sweep import make_tiny_workers, write_tiny_config

from rayso.cli import main
from rayso.common.io import write_json
from rayso.sweep.config import describe, plan
from rayso.sweep.draws import draw_plans, published_draw
from rayso.tier1.workers import load_workers


@pytest.fixture
def plans(tmp_path):
    config = write_tiny_config(tmp_path, None)
    return config, [plan("tiny", config, draw=k) for k in range(2)]


def _publish(p, folder, study=True, **change):
    """``folder/<p's study>/`` as ``rayso results`` leaves it: the workers, and with ``study`` the
    records ``published_draw`` reads (``change`` edits one of them)."""
    pub = folder / p.results.name
    make_tiny_workers(pub / "workers")
    if not study:
        return pub
    trials = [{**dataclasses.asdict(pt), "status": "finished"} for g in p.points for pt in p.points[g]]
    trials = change.get("trials", lambda t: t)(trials)
    write_json(pub / "trials.json", {"trials": trials})
    write_json(pub / "manifest.json", {"games": change.get("games", p.config.eval.games), "seed": 123})
    keys = {g: p.study_key(g) for g in p.points}
    write_json(pub / "timings.json", {"study_keys": change.get("keys", keys)})
    return pub


def test_a_published_study_is_taken_whole_and_its_workers_with_it(plans, tmp_path):
    _, (p0, p1) = plans
    folder = tmp_path / "published"
    pub = _publish(p1, folder)
    q, study = published_draw(p1, folder)
    assert study and q.results == pub and q.workers == pub / "workers" and q.draw == 1
    shown = describe(q, published=True)  # what `rayso sweep` prints of it: no Tune storage it will not use
    assert f"results: {pub}, as published" in shown and "Tune storage" not in shown
    assert published_draw(p0, folder) is None  # draw 0 is not published: it runs here


def test_published_workers_alone_leave_the_study_to_run_here(plans, tmp_path):
    _, (_, p1) = plans
    pub = _publish(p1, tmp_path / "published", study=False)
    q, study = published_draw(p1, tmp_path / "published")
    assert not study and q.workers == pub / "workers" and q.results == p1.results


def test_published_workers_named_relative_to_here_are_found_from_any_folder(plans, tmp_path, monkeypatch):
    """Tune runs each trial in its own folder: a relative ``--published`` folder is resolved."""
    _, (_, p1) = plans
    pub = _publish(p1, tmp_path / "published", study=False)
    monkeypatch.chdir(tmp_path)
    q, _ = published_draw(p1, "published")
    assert q.workers.is_absolute() and q.workers == pub / "workers"


@pytest.mark.parametrize(
    ("change", "culprit"),
    [
        ({"trials": lambda t: [{**r, "seed": r["seed"] + 1} for r in t]}, "trials.json` holds other trials"),
        ({"trials": lambda t: [{**t[0], "status": "errored"}, *t[1:]]}, "did not finish"),
        ({"games": 7}, "manifest.json` played 7 games"),
        ({"keys": {"weight_ratio": "0", "costs": "0"}}, "another Tier II recipe"),
    ],
)
def test_a_published_study_of_other_trials_is_refused_naming_the_file(plans, tmp_path, change, culprit):
    _, (_, p1) = plans
    _publish(p1, tmp_path / "published", **change)
    with pytest.raises(ValueError, match=culprit) as err:
        published_draw(p1, tmp_path / "published")
    assert "not draw 1's study" in str(err.value) and "tiny_draw1" in str(err.value)


def test_draw_alone_is_that_draws_study_and_excludes_draws(plans):
    config, _ = plans
    make = lambda k: plan("tiny", config, draw=k)  # noqa: E731
    (only,) = draw_plans(None, 2, make)
    assert only.draw == 2 and only.results.name == "tiny_draw2"
    assert [p.draw for p in draw_plans(2, None, make)] == [0, 1]
    with pytest.raises(ValueError, match="`--draw` 1 runs one draw's study alone: drop `--draws` 2"):
        draw_plans(2, 1, make)


def test_the_study_key_ignores_where_the_workers_lie_and_the_experiment_name_does_not(plans, tmp_path):
    _, (p0, _) = plans
    moved = dataclasses.replace(p0, workers=make_tiny_workers(tmp_path / "elsewhere"))
    assert moved.study_key("costs") == p0.study_key("costs")
    assert moved.experiment_name("costs") != p0.experiment_name("costs")
    assert p0.study_key("costs") != p0.study_key("weight_ratio")


def test_workers_only_publishes_the_checkpoint_beside_a_study_without_touching_it(plans, tmp_path, monkeypatch):
    config, (p0, _) = plans
    make_tiny_workers(p0.workers)
    evaluation = {"resource_value": {"rows": {}}, "train_s": 5.0, "checkpoint": str(p0.workers)}
    write_json(p0.workers / "tier1_eval.json", evaluation)
    out = tmp_path / "docs" / "tiny"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "fig3_scores.png").write_bytes(b"png")  # a study published there before
    monkeypatch.chdir(tmp_path)
    argv = ["results", "--profile", "tiny", "--config", str(config), "--out", str(out), "--workers-only"]
    assert main(argv) == 0
    raw = yaml.safe_load(config.read_text())
    raw["defaults"]["tier1"]["draws"] = 3  # a profile of three draws: the workers are still draw 0's
    config.write_text(yaml.safe_dump(raw))
    assert main(["results", "--profile", "tiny", "--config", str(config), "--workers-only"]) == 0
    assert (tmp_path / "docs" / "results" / "tiny" / "workers" / "workers.json").is_file()
    assert (out / "figures" / "fig3_scores.png").read_bytes() == b"png"
    assert load_workers(out / "workers").env.num_agents == 3
    published = json.loads((out / "tier1_eval.json").read_text())
    assert published["train_s"] == 5.0 and not published["checkpoint"].startswith("/")  # made portable


def test_workers_only_without_an_evaluated_checkpoint_is_refused(plans, tmp_path, capsys):
    config, _ = plans
    argv = ["results", "--profile", "tiny", "--config", str(config), "--out", str(tmp_path / "o"), "--workers-only"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "is no evaluated Tier I checkpoint" in err and "tiny/tier1" in err
    assert not (tmp_path / "o").exists()
