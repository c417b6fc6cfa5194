"""A tiny sweep whose Tier II trials are bundles (``tune.bundle_size: 2``), end to end, run twice.

1. ``rayso sweep`` on a tiny config (Tier II at a one-iteration budget, 40 evaluation games, a
   random-init Tier I): the w grid (1, 1e300, 10, 100) is two bundles of two settings; w = 1e300
   overflows the rewards, so that member is stopped at its first update while its bundle-mate
   finishes. ``weight_ratio_bundle_01`` SIGKILLs its own process right after saving its trained
   managers (``tune.kill_attempts``); Tune's retry must evaluate them without training again.
   The costs grid is one bundle of one setting.
   It trains two iterations with a checkpoint of its run's state after each
   (``tune.checkpoint_every_s: 0``), and its first attempt SIGKILLs its process right after the
   first (``tune.kill_in_training``): the retry must continue from that iteration.
2. The same command again: it must train only the stopped member, and keep every finished one.

Budget: about 2 minutes on 2 cores.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest
import torch
from ray.rllib.core.rl_module.rl_module import RLModule
from support.sweep import TINY_EVAL_GAMES, make_tiny_workers, run_sweep, write_tiny_config

from rayso.common.config import build
from rayso.common.io import write_csv
from rayso.env.config import EnvConfig
from rayso.sweep.trial import FINISHED_FILES, RUN_STATE_FILE, TRIAL_FILE
from rayso.tier2.config import Tier2Config
from rayso.tier2.evaluate import evaluate
from rayso.tier2.manager_env import resolve_workers
from rayso.tier2.managers import MODULE_DIR, load_learned, make_manager
from rayso.tier2.train import read_run_info, train_members

WEIGHTS = (1.0, 1e300, 10.0, 100.0)
STOPPED = "weight_ratio_01"
FINISHED = ("weight_ratio_00", "weight_ratio_02", "weight_ratio_03", "costs_00")
KILLED = "weight_ratio_bundle_01"
KILLED_IN_TRAINING = "costs_bundle_00"


def _bundle_dir(storage: Path, bundle: str) -> Path:
    (folder,) = storage.glob(f"*/{bundle}")
    (ckpt,) = folder.glob("checkpoint_*")  # Tune keeps one: the newest
    return ckpt


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("bundles")
    workers = make_tiny_workers(root / "tier1")
    config = write_tiny_config(
        root, workers, weights=WEIGHTS, costs_w=2.0, bundle_size=2, kill_attempts={KILLED: 1}, max_failures=1,
        kill_in_training={KILLED_IN_TRAINING: 1}, checkpoint_every_s=0, grid_tier2={"costs": {"tier2": {"games": 400}}},
    )  # fmt: skip
    storage = root / "checkpoints" / "tiny" / "sweep"
    first = run_sweep(config)
    member_files = {
        m: (_bundle_dir(storage, b) / m / TRIAL_FILE).read_bytes()
        for b, members in (("weight_ratio_bundle_00", ["weight_ratio_00"]), (KILLED, ["weight_ratio_02"]))
        for m in members
    }
    summary = pd.read_csv(root / "results" / "tiny" / "summary.csv")
    trials = json.loads((root / "results" / "tiny" / "trials.json").read_text())["trials"]
    second = run_sweep(config)
    return SimpleNamespace(
        root=root, storage=storage, first=first, second=second, summary=summary, trials=trials, before=member_files
    )


def test_the_plan_and_the_stopped_member_are_named(sweep):
    out, err = sweep.first.stdout, sweep.first.stderr
    assert sweep.first.returncode == 1, err[-3000:]
    assert "Tier II: 3 bundles of 1-2 settings trained together (tune.bundle_size 2)" in out
    assert "weight_ratio: 4 trials in 2 bundles" in out
    lines = [line for line in err.splitlines() if line.startswith("rayso sweep: error:")]
    assert len(lines) == 1, err[-3000:]
    assert f"trial `{STOPPED}` failed: stopped in its run (w=1e+300, c_v=0.2, c_c=0.1, seed 0)" in lines[0]
    assert "not finite" in lines[0]
    status = {t["trial"]: t for t in sweep.trials}
    assert status[STOPPED]["status"] == "errored" and "not finite" in status[STOPPED]["error"]
    assert all(status[m]["status"] == "finished" for m in FINISHED)


def test_every_finished_member_writes_the_rows_a_trial_writes(sweep):
    summary = sweep.summary
    assert sorted(set(summary["trial"])) == sorted(FINISHED)
    assert len(summary) == 2 * len(FINISHED) and set(summary["manager"]) == {"learned", "random"}
    for bundle, member in (("weight_ratio_bundle_00", "weight_ratio_00"), (KILLED, "weight_ratio_03")):
        folder = _bundle_dir(sweep.storage, bundle) / member
        assert all((folder / name).exists() for name in FINISHED_FILES)
        own = pd.read_csv(folder / "summary.csv")
        pd.testing.assert_frame_equal(
            own.reset_index(drop=True), summary[summary["trial"] == member].reset_index(drop=True)
        )
        info = json.loads((folder / TRIAL_FILE).read_text())
        members = json.loads((folder.parent / "bundle.json").read_text())["members"]
        assert info["eval_games"] == TINY_EVAL_GAMES and info["bundle"]["members"] == members and member in members
        assert info["metrics"]["eval/score"] == pytest.approx(
            own.loc[own["manager"] == "learned", "score"].iloc[0], rel=1e-5
        )  # summary.csv holds 6 significant digits


def test_a_members_batched_evaluation_is_its_evaluation_alone(sweep, tmp_path):
    """The member's learned manager, replayed alone on the same held-out games at its own
    setting, gives exactly the games.csv the bundle's batched evaluation wrote."""
    folder = _bundle_dir(sweep.storage, KILLED) / "weight_ratio_03"
    info = json.loads((folder / TRIAL_FILE).read_text())
    env = EnvConfig.from_dict(read_run_info(folder / "manager")["config"]["env"])
    assert env.weight == 100.0
    workers = resolve_workers(info["workers"], env)
    managers = {
        "learned": load_learned(folder / "manager"),
        "random": make_manager("random", seed=info["eval_seed"]),
    }
    games, steps = evaluate(managers, workers, env, info["eval_games"], info["eval_seed"])
    write_csv(tmp_path / "games.csv", games)
    write_csv(tmp_path / "steps.csv", steps)
    for name in ("games.csv", "steps.csv"):
        assert (tmp_path / name).read_bytes() == (folder / name).read_bytes(), name


def test_a_bundle_killed_after_saving_resumes_without_training_again(sweep):
    record = json.loads((_bundle_dir(sweep.storage, KILLED) / "bundle.json").read_text())
    attempts = [(a["trained"], a["evaluated"]) for a in record["attempts"]]
    assert attempts == [(["weight_ratio_02", "weight_ratio_03"], []), ([], ["weight_ratio_02", "weight_ratio_03"])]


def test_the_dashboard_sees_each_bundle_as_a_trial_with_per_member_metrics(sweep):
    (result,) = sweep.storage.glob(f"*/{KILLED}/result.json")
    rows = [json.loads(line) for line in result.read_text().splitlines() if line.strip()]
    assert any("train/weight_ratio_02/episode_return_mean" in r for r in rows)
    final = rows[-1]
    assert final["members_finished"] == 2 and final["members_failed"] == 0
    assert {"weight_ratio_02/eval/score", "weight_ratio_03/eval/score"} <= set(final)


def test_a_rerun_trains_only_the_stopped_member(sweep):
    assert sweep.second.returncode == 1, sweep.second.stderr[-3000:]
    record = json.loads((_bundle_dir(sweep.storage, "weight_ratio_bundle_00") / "bundle.json").read_text())
    # Run 1: both trained, then Tune's one retry trained the stopped member alone; run 2 (its
    # retries used up) trained it once more, alone.
    trained = [a["trained"] for a in record["attempts"]]
    assert trained == [["weight_ratio_00", STOPPED], [STOPPED], [STOPPED]]
    failed = json.loads(
        (_bundle_dir(sweep.storage, "weight_ratio_bundle_00") / STOPPED / "manager" / "failed.json").read_text()
    )
    assert failed["members"] == 1 and failed["w"] == 1e300
    for member, before in sweep.before.items():
        bundle = "weight_ratio_bundle_00" if member == "weight_ratio_00" else KILLED
        assert (_bundle_dir(sweep.storage, bundle) / member / TRIAL_FILE).read_bytes() == before
    assert f"trial `{STOPPED}` failed: stopped in its run" in sweep.second.stderr


def test_a_bundle_killed_mid_training_continues_from_its_last_iteration(sweep, tmp_path):
    """The retry continues the run from its first iteration's state: its record says so, the
    manager's curve holds both iterations, and its weights are, bit for bit, those of the same
    member trained here in one go."""
    ckpt = _bundle_dir(sweep.storage, KILLED_IN_TRAINING)
    (attempt,) = json.loads((ckpt / "bundle.json").read_text())["attempts"]  # the killed one recorded nothing
    assert not (ckpt / RUN_STATE_FILE).exists()  # a trained run does not carry its state on
    folder = ckpt / "costs_00"
    run = read_run_info(folder / "manager")
    info = json.loads((folder / TRIAL_FILE).read_text())
    outcome = train_members([build(Tier2Config, run["config"])], info["workers"], [tmp_path / "alone"])
    games = [row["games"] for row in read_run_info(outcome.trained[0])["curve"]]
    assert len(games) == 2 and [row["games"] for row in run["curve"]] == games  # 13 rounds of 16 worlds each
    assert attempt["resumed_at_games"] == games[0] and attempt["trained"] == ["costs_00"]
    runs = (folder / "manager", outcome.trained[0])  # each a run's folder: tier2.json and its module
    a, b = (RLModule.from_checkpoint(str(r / MODULE_DIR)).get_state() for r in runs)
    for key in a:
        assert torch.equal(torch.as_tensor(a[key]), torch.as_tensor(b[key])), key
