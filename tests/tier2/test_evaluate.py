"""Evaluation: tidy frames, paired seeds, byte-identical reruns, refusals via the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rayso.cli import main as cli
from rayso.common.schema import GAME_COLUMNS, OPTIONS, STEP_COLUMNS
from rayso.env.config import EnvConfig
from rayso.tier1.workers import FrozenWorkers, write_manifest
from rayso.tier2.evaluate import (
    DEFAULT_MANAGERS,
    build_manifest,
    evaluate,
    evaluate_with_decisions,
    summarize,
    write_results,
)
from rayso.tier2.managers import RandomManager, StaticManager, make_manager, parse_names

ENV = EnvConfig(weight=2.0)
GAMES, SEED = 40, 10**9


@pytest.fixture(scope="module")
def workers():
    return FrozenWorkers.random_init(ENV, seed=1)


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory, workers):
    """A Tier I folder (random actors saved as RLModules) and an untrained Tier II folder."""
    from rayso.common.io import write_json
    from rayso.tier2.config import Tier2Config
    from rayso.tier2.train import RUN_INFO, manager_module_spec

    root = tmp_path_factory.mktemp("ckpt")
    tier1 = root / "tier1"
    paths = {}
    for mid, module in workers.modules.items():
        paths[mid] = tier1 / "modules" / mid
        module.save_to_path(str(paths[mid]))
    write_manifest(tier1, ENV, workers.policy_mapping, paths)
    cfg = Tier2Config.load("quick", overrides={"w": 2.0})
    tier2 = root / "tier2"
    manager_module_spec(cfg).build().save_to_path(str(tier2 / "manager"))
    write_json(tier2 / RUN_INFO, {"config": cfg.to_dict(), "workers_checkpoint": str(tier1)})
    return tier1, tier2


def _managers(tier2=None):
    names = [n for n in DEFAULT_MANAGERS if tier2 is not None or n != "learned"]
    return {n: make_manager(n, checkpoint=tier2, seed=7) for n in names}


def test_frames_are_tidy_and_consistent(workers):
    games, steps = evaluate(_managers(), workers, ENV, GAMES, SEED)
    assert tuple(games.columns) == GAME_COLUMNS and tuple(steps.columns) == STEP_COLUMNS
    assert len(games) == 5 * GAMES and len(steps) == 5 * GAMES * 50
    assert (games["seed"].groupby(games["manager"]).apply(list).map(tuple).nunique()) == 1  # paired
    assert games["seed"].min() == SEED
    np.testing.assert_allclose(games["score"], games["regret"] + 2.0 * games["cost"])
    per_game = steps.groupby(["manager", "game"], sort=False)[["regret", "cost"]].sum().reset_index()
    merged = games.merge(per_game, on=["manager", "game"], suffixes=("", "_steps"))
    np.testing.assert_allclose(merged["regret"], merged["regret_steps"])
    np.testing.assert_allclose(merged["cost"], merged["cost_steps"])
    # Static schemes pay exactly 50 * c(option); they use only their option.
    cost = dict(zip(games["manager"], games["cost"]))
    for i, name in enumerate(OPTIONS):
        assert cost[f"always_{name}"] == pytest.approx(50 * ENV.cost_table[i])
        assert set(steps.loc[steps["manager"] == f"always_{name}", "option"]) == {name}
    assert set(steps.loc[steps["manager"] == "random", "option"]) == set(OPTIONS)
    table = summarize(games)
    assert list(table.index) == list(dict.fromkeys(games["manager"]))
    assert {"regret", "regret_sd", "cost", "cost_sd", "score", "score_sd"} <= set(table.columns)


def test_evaluation_is_byte_identical(tmp_path, workers, checkpoints):
    _, tier2 = checkpoints
    outs = []
    for run in ("a", "b"):
        games, steps, decisions = evaluate_with_decisions(_managers(tier2), workers, ENV, GAMES, SEED)
        write_results(tmp_path / run, games, steps, build_manifest(seed=SEED), decisions=decisions, env=ENV)
        outs.append(tmp_path / run)
    for name in ("games.csv", "steps.csv", "decisions.npz"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    # And a different seed gives different games (the identity above is not vacuous).
    other, _ = evaluate({"always_none": StaticManager(0)}, workers, ENV, GAMES, SEED + 1)
    first = pd.read_csv(outs[0] / "games.csv")
    assert not np.allclose(other["regret"], first.loc[first["manager"] == "always_none", "regret"])


def test_decisions_file_feeds_the_heuristics(tmp_path, workers, checkpoints):
    from analysis.report import load_decisions

    _, tier2 = checkpoints
    games, steps = evaluate(_managers(tier2), workers, ENV, GAMES, SEED)  # decisions ride in attrs
    pd.concat([games, games])  # attrs survive pandas operations without comparing arrays
    write_results(tmp_path, games, steps, {"seed": SEED}, env=ENV)
    d = load_decisions(tmp_path / "decisions.npz")
    assert d["full_obs"].shape == (GAMES * 50, 42)
    assert d["num_agents"] == 3 and d["base_vision"] == pytest.approx(0.8)
    learned = steps[steps["manager"] == "learned"]
    np.testing.assert_array_equal(np.asarray(OPTIONS)[d["option"]], learned["option"].to_numpy())
    np.testing.assert_array_equal(d["t"], learned["t"].to_numpy())


def test_random_manager_replays_after_reset():
    m = RandomManager(seed=3)
    x = np.zeros((100, 42), np.float32)
    a = m(x, np.zeros(100))
    m.reset()
    np.testing.assert_array_equal(a, m(x, np.zeros(100)))
    assert len(set(a)) == 4


def test_unknown_names_and_missing_inputs_are_named():
    with pytest.raises(ValueError, match="`bogus`"):
        make_manager("bogus")
    with pytest.raises(ValueError, match="`bogus`"):
        parse_names("always_none,bogus", DEFAULT_MANAGERS)
    with pytest.raises(ValueError, match="Tier II checkpoint"):
        make_manager("learned", checkpoint="/nonexistent/tier2")
    with pytest.raises(ValueError, match="games"):
        evaluate({"always_none": StaticManager(0)}, None, ENV, 0, SEED)


# --------------------------------------------------------------------------- the CLI, bad input
@pytest.fixture
def run_dir(tmp_path, monkeypatch, checkpoints):
    """cwd = tmp_path with a finished results/r1/ from a good run."""
    tier1, tier2 = checkpoints
    monkeypatch.chdir(tmp_path)
    rc = cli(["evaluate", "--workers", str(tier1), "--manager", str(tier2), "--games", "20", "--run", "r1"])
    assert rc == 0
    return tmp_path / "results" / "r1"


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_good_cli_run_writes_everything(run_dir):
    assert {"games.csv", "steps.csv", "manifest.json", "decisions.npz"} <= set(_snapshot(run_dir))
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["seed"] == 10**9 and manifest["games"] == 20
    assert manifest["packages"]["ray"].startswith("2.60")
    assert (run_dir / "figures" / "fig3_scores.png").is_file()
    assert set(pd.read_csv(run_dir / "games.csv")["manager"]) == set(DEFAULT_MANAGERS)


@pytest.mark.parametrize(
    "case",
    [
        "missing_workers",
        "corrupt_workers",
        "missing_manager",
        "corrupt_manager",
        "unknown_manager",
        "zero_games",
        "negative_games",
    ],
)
def test_bad_input_refused_with_one_line(case, run_dir, checkpoints, tmp_path, capsys):
    tier1, tier2 = checkpoints
    before = _snapshot(run_dir)
    args = {"--workers": str(tier1), "--manager": str(tier2), "--games": "20", "--run": "r1"}
    expect = None
    if case == "missing_workers":
        args["--workers"], expect = str(tmp_path / "nope"), "nope"
    elif case == "corrupt_workers":
        bad = tmp_path / "bad_tier1"
        bad.mkdir()
        (bad / "workers.json").write_text("{not json")
        args["--workers"], expect = str(bad), "corrupt"
    elif case == "missing_manager":
        args["--manager"], expect = str(tmp_path / "no_tier2"), "no_tier2"
    elif case == "corrupt_manager":
        bad = tmp_path / "bad_tier2"
        (bad / "manager").mkdir(parents=True)
        (bad / "tier2.json").write_text((tier2 / "tier2.json").read_text())
        (bad / "manager" / "module_state.pkl").write_bytes(b"garbage")
        args["--manager"], expect = str(bad), "corrupt"
    elif case == "unknown_manager":
        args["--managers"], expect = "always_none,oracle", "`oracle`"
    elif case == "zero_games":
        args["--games"], expect = "0", "--games"
    else:
        args["--games"], expect = "-5", "--games"
    capsys.readouterr()
    rc = cli(["evaluate", *[x for kv in args.items() for x in kv]])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and expect in err, err
    assert _snapshot(run_dir) == before  # earlier results untouched


def test_train_manager_refuses_missing_workers(tmp_path, capsys):
    rc = cli(["train-manager", "--workers", str(tmp_path / "absent"), "--out", str(tmp_path / "t2")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "absent" in err
    assert not (tmp_path / "t2").exists()


def test_a_bundles_managers_evaluated_together_score_as_each_alone(workers):
    """K learned managers at their own w and costs, in one batch of K x G worlds (one worker
    forward per step), give exactly the rows each gives evaluated alone; random is played once
    and booked at every member's setting."""
    import dataclasses

    import torch

    from rayso.tier2.config import Tier2Config
    from rayso.tier2.evaluate import evaluate_bundle
    from rayso.tier2.managers import LearnedManager
    from rayso.tier2.train import manager_module_spec

    settings = ((2.0, 0.2, 0.1), (0.1, 0.5, 0.1), (30.0, 0.1, 0.4))
    envs = [dataclasses.replace(ENV, weight=w, vision_cost=cv, comm_cost=cc) for w, cv, cc in settings]
    cfg = Tier2Config.load("quick")
    learned = []
    for k in range(len(settings)):  # three untrained Q-networks: three different policies
        torch.manual_seed(k)
        learned.append(LearnedManager(manager_module_spec(cfg).build()))
    together = evaluate_bundle(learned, envs, workers, GAMES, SEED, shared={"random": RandomManager(7)})
    options = set()
    for k, env in enumerate(envs):
        alone = evaluate({"learned": learned[k], "random": RandomManager(7)}, workers, env, GAMES, SEED)
        pd.testing.assert_frame_equal(together[k][0], alone[0])
        pd.testing.assert_frame_equal(together[k][1], alone[1])
        options.add(tuple(alone[1].loc[alone[1]["manager"] == "learned", "option"]))
    assert len(options) == 3  # the members really played different games
    with pytest.raises(ValueError, match="env.max_steps"):
        evaluate_bundle(learned[:2], [ENV, dataclasses.replace(ENV, max_steps=10)], workers, GAMES, SEED)
