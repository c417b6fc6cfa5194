"""One sweep trial, as a Tune function trainable, and the tidy rows it contributes.

``run_trial(config)`` is the trainable of every trial: one grid setting, or a bundle of K of them
(``tune.bundle_size`` > 1). Its settings train as one Tier II run over the shared Tier I
checkpoint (``rayso.tier2.train.train_members``; one ``tune.report`` per training iteration),
then their learned managers and the random one play the held-out games as one batch, and each
setting leaves the same files, ``trial.json`` built in one place (``trial_record``)::

    checkpoint_<k>/                 (a bundle's: bundle.json, its members and attempts, and one
      manager/                       <trial id>/ folder per member holding these)
      games.csv steps.csv  per game / per step, learned and random (schema GAME/STEP_COLUMNS)
      summary.csv          this trial's rows of results/<profile>/summary.csv
      option_by_step.csv   this trial's rows of results/<profile>/option_by_step.csv
      trial.json           the point, the final metrics, iterations, wall time
      manager/failed.json  instead of the above, a member that was stopped, and why

Two checkpoints are reported: after training (every member's manager) and after evaluation. A
trial restarted from one (a retry, or a driver killed and resumed) trains only the members that
have no manager, or were stopped, and evaluates only those without ``trial.json``; one whose
every member is finished re-reports its metrics, trains nothing and leaves the checkpoint as it
is (the driver finds it in the trial folder). A trial with a stopped member reports its finished
members, then raises ``MembersFailed`` naming each stopped one, so Tune marks it errored and a
rerun of the sweep trains just those members (Tune's own retries, ``tune.max_failures``, do the
same). ``tune.kill_attempts`` (tests only) makes the first n attempts of a trial SIGKILL their own
process right after saving the trained managers: the retry must resume from that checkpoint.

While it trains, a trial also reports, every ``tune.checkpoint_every_s`` (at an iteration's end),
a checkpoint holding the run's whole state (``run_state.pkl``, ``rayso.tier2.train``); a trial
restarted from it continues training from that iteration, as the run never stopped would have
(``tune.kill_in_training``, tests only, SIGKILLs a trial right after its first such checkpoint).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import socket
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.fs as pafs
import ray
import torch
from ray import tune

from rayso.common import stats
from rayso.common.io import write_csv, write_json
from rayso.common.schema import (
    EVAL_COST,
    EVAL_REGRET,
    EVAL_SCORE,
    EVAL_SHARE,
    OPTIONS,
    RANDOM_SCORE,
    SUMMARY_COLUMNS,
    UNIT_COLUMNS,
)
from rayso.joint.train import JOINT_MANAGER
from rayso.sweep.config import TrialInputs, TrialPoint, workers_fingerprint
from rayso.tier2 import train as tier2
from rayso.tier2.evaluate import evaluate_bundle
from rayso.tier2.manager_env import resolve_workers
from rayso.tier2.managers import RUN_INFO, load_learned, make_manager
from rayso.tier2.train import FAILED_FILE

TRIAL_FILE = "trial.json"
MANAGER_DIR = "manager"
TRIAL_MANAGERS = ("learned", "random")
TRIAL_KEYS = SUMMARY_COLUMNS[: SUMMARY_COLUMNS.index("manager")]  # grid, trial, w, costs, seed
OPTION_BY_STEP_COLUMNS = (*TRIAL_KEYS, "manager", "t", "option", "count")
ATTEMPTS_FILE = ".rayso_attempts"
KILL_MARKER = ".rayso_kills"  # attempts of tune.kill_attempts, in the trial's folder
TRAINING_KILL_MARKER = ".rayso_training_kills"  # attempts of tune.kill_in_training
RUN_STATE_FILE = "run_state.pkl"  # a training run's state, in a trial's checkpoints while it trains
BUNDLE_FILE = "bundle.json"  # a bundle's members and its attempts, in its checkpoint
TABLES = ("games.csv", "steps.csv", "summary.csv", "option_by_step.csv")
# trial.json is written last, but Tune may persist the folder's files in any order.
FINISHED_FILES = (TRIAL_FILE, *TABLES, MANAGER_DIR)


class InjectedFailure(RuntimeError):
    """Raised by a trial named in ``tune.fail_attempts`` (tests of Tune's retries)."""


# ---------------------------------------------------------------- tidy rows


def option_names(options: pd.Series) -> pd.Series:
    """Options as names (``none``...), whether the evaluator wrote indices or names."""
    if pd.api.types.is_numeric_dtype(options):
        return options.map(dict(enumerate(OPTIONS)))
    return options


def summary_rows(point: TrialPoint, games: pd.DataFrame, steps: pd.DataFrame, iterations: int) -> pd.DataFrame:
    """One row per manager: mean score / regret / cost over games, sd and 95% bootstrap CI of the
    score over games, the paired score difference to the random manager on the shared game
    seeds with its CI (``rayso.common.stats``; NaN on random's own row or without random), the share of
    steps spent on each option."""
    keys = {k: getattr(point, k) for k in TRIAL_KEYS}
    options = option_names(steps["option"])
    rows = []
    for manager in dict.fromkeys(games["manager"]):
        g = games[games["manager"] == manager]
        opts = options[steps["manager"] == manager]
        shares = opts.value_counts(normalize=True)
        score = stats.bootstrap_ci(g["score"])
        diff = (
            stats.paired_diff(games, manager, "random")
            if manager != "random" and (games["manager"] == "random").any()
            else None
        )
        rows.append(
            {
                **keys,
                "manager": manager,
                "score": float(g["score"].mean()),
                "score_sd": float(g["score"].std(ddof=1)) if len(g) > 1 else 0.0,
                "score_ci_low": score.low,
                "score_ci_high": score.high,
                "diff_random": diff.mean if diff else np.nan,
                "diff_random_ci_low": diff.low if diff else np.nan,
                "diff_random_ci_high": diff.high if diff else np.nan,
                "regret": float(g["regret"].mean()),
                "cost": float(g["cost"].mean()),
                **{f"share_{o}": float(shares.get(o, 0.0)) for o in OPTIONS},
                "iterations": int(iterations),
            }
        )
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def option_by_step_rows(point: TrialPoint, steps: pd.DataFrame) -> pd.DataFrame:
    """Per manager, step and option: how many games chose it (every option listed, 0 included)."""
    frame = steps.assign(option=option_names(steps["option"]))
    counts = frame.groupby(["manager", "t", "option"]).size()
    managers = list(dict.fromkeys(frame["manager"]))
    full = pd.MultiIndex.from_product(
        [managers, sorted(frame["t"].unique()), list(OPTIONS)], names=["manager", "t", "option"]
    )
    counts = counts.reindex(full, fill_value=0).rename("count").reset_index()
    for k in reversed(TRIAL_KEYS):
        counts.insert(0, k, getattr(point, k))
    return counts[list(OPTION_BY_STEP_COLUMNS)]


def trial_metrics(summary: pd.DataFrame) -> dict[str, float]:
    """The Tune metrics of a finished trial (schema names), from its summary rows."""
    learned = summary[summary["manager"] == "learned"].iloc[0]
    metrics = {
        EVAL_SCORE: learned["score"],
        EVAL_REGRET: learned["regret"],
        EVAL_COST: learned["cost"],
        **{EVAL_SHARE.format(o): learned[f"share_{o}"] for o in OPTIONS},
    }
    random = summary[summary["manager"] == "random"]
    if len(random):
        metrics[RANDOM_SCORE] = random["score"].iloc[0]
    return {k: float(v) for k, v in metrics.items()}


UNITS_FILE = "units.csv"  # a trial's, and results/<profile>/'s, rows of UNIT_COLUMNS

# results/<profile>/curves.csv: each trial's training curve (its manager's tier2.json), one row per
# iteration: the games its manager had trained on, the mean training-game return, and the games
# its workers trained on before it (Tier I's; 0 for a joint run, whose workers learn alongside).
CURVES_FILE = "curves.csv"
CURVE_COLUMNS = ("grid", "trial", "games", "episode_return_mean", "worker_return_mean", "workers_games_before")


def curve_rows(point: TrialPoint, run: Mapping[str, Any], workers_games: float) -> pd.DataFrame:
    """A trial's training curve (``tier2.json``'s ``curve``) as ``CURVE_COLUMNS`` rows;
    ``workers_games``: the games its workers trained on before its manager started."""
    rows = [
        {
            "grid": point.grid,
            "trial": point.trial,
            "games": int(r["games"]),
            "episode_return_mean": float(r["episode_return_mean"]),
            "worker_return_mean": float(r.get("worker_return_mean", np.nan)),
            "workers_games_before": 0.0 if "joint" in run else workers_games,
        }
        for r in run.get("curve", [])
    ]
    return pd.DataFrame(rows, columns=list(CURVE_COLUMNS))


# results/<profile>/trial_games.csv: every trial's learned manager on each held-out game, so two
# studies evaluated on the same games can be compared game by game at every setting.
TRIAL_GAMES_COLUMNS = ("grid", "trial", "manager", "game", "seed", "regret", "cost", "score")
# The managers a claim reads at every setting (claim 5: learned against random), kept per game.
TRIAL_GAMES_MANAGERS = ("learned", "random")


def trial_games_rows(point: TrialPoint, games: pd.DataFrame) -> pd.DataFrame:
    """The per-game rows of a trial's games.csv of the managers the claims read at every setting
    (``TRIAL_GAMES_MANAGERS``), keyed by the trial."""
    kept = games[games["manager"].isin(TRIAL_GAMES_MANAGERS)]
    out = kept.assign(grid=point.grid, trial=point.trial)
    return out[list(TRIAL_GAMES_COLUMNS)].reset_index(drop=True)


def unit_summary_rows(point: TrialPoint, games: pd.DataFrame, steps: pd.DataFrame, iterations: int) -> pd.DataFrame:
    """With several managers (steps.csv's ``unit``): ``summary_rows`` per unit, each unit booked
    with its group's regret and its share of the cost (``UNIT_COLUMNS``; empty without units)."""
    if "unit" not in steps.columns:
        return pd.DataFrame(columns=list(UNIT_COLUMNS))
    seeds = games.drop_duplicates("game").set_index("game")["seed"]
    frames = []
    for (unit, group), rows in steps.groupby(["unit", "group"], sort=True):
        per_game = rows.groupby(["manager", "game"], sort=False)[["regret", "cost"]].sum().reset_index()
        per_game = per_game.assign(
            seed=per_game["game"].map(seeds), score=per_game["regret"] + point.w * per_game["cost"]
        )
        frames.append(summary_rows(point, per_game, rows, iterations).assign(unit=unit, group=str(group)))
    return pd.concat(frames, ignore_index=True)[list(UNIT_COLUMNS)]


def write_tables(
    point: TrialPoint, games: pd.DataFrame, steps: pd.DataFrame, iterations: int, out: Path
) -> pd.DataFrame:
    """A finished trial's tables (``TABLES``, and ``units.csv`` with several managers) into
    ``out``; its summary rows."""
    summary = summary_rows(point, games, steps, iterations)
    write_csv(out / "games.csv", games)
    write_csv(out / "steps.csv", steps)
    write_csv(out / "summary.csv", summary)
    write_csv(out / "option_by_step.csv", option_by_step_rows(point, steps))
    if "unit" in steps.columns:
        write_csv(out / UNITS_FILE, unit_summary_rows(point, games, steps, iterations))
    return summary


@dataclasses.dataclass
class TrialOutput:
    """A finished trial (or bundle member) as the driver collects it."""

    point: TrialPoint
    checkpoint: Any  # tune.Checkpoint of the folder holding its manager/ and tables
    summary: pd.DataFrame
    option_by_step: pd.DataFrame
    info: dict[str, Any] = dataclasses.field(default_factory=dict)  # its trial.json
    path: str | None = None  # the Tune trial's folder in Tune's storage
    games: pd.DataFrame | None = None  # its learned manager's held-out games (TRIAL_GAMES_COLUMNS)
    units: pd.DataFrame | None = None  # with several managers, its summary per unit (UNIT_COLUMNS)
    curve: pd.DataFrame | None = None  # its manager's training curve (CURVE_COLUMNS)


@dataclasses.dataclass
class TrialFailure:
    trial: str
    error: str  # the exception's type and the last line of its message
    log: str | None  # the full traceback Tune kept (error.txt in the trial's folder)


# ---------------------------------------------------------------- Tier II glue


def check_workers(workers_path: str, fingerprint: str | None) -> None:
    """``ValueError`` if the Tier I checkpoint is no longer the one the sweep started with (it
    was retrained under a running sweep: its trials would mix two sets of workers)."""
    if fingerprint is not None and workers_fingerprint(workers_path) != fingerprint:
        raise ValueError(
            f"Tier I checkpoint `{workers_path}` changed while the sweep ran "
            f"(fingerprint {fingerprint} -> {workers_fingerprint(workers_path)}); rerun the sweep"
        )


class MembersFailed(RuntimeError):
    """Members of a trial that were stopped; the others' results are in its checkpoint."""


def member_state(folder: Path) -> str:
    """``finished`` (every file a finished trial writes), ``trained`` (a manager, no evaluation),
    ``failed`` (stopped: ``manager/failed.json``) or ``missing``."""
    if all((folder / name).exists() for name in FINISHED_FILES):
        return "finished"
    if (folder / MANAGER_DIR / FAILED_FILE).is_file():
        return "failed"
    if (folder / MANAGER_DIR / RUN_INFO).is_file():
        return "trained"
    return "missing"


def failure_reason(folder: Path) -> str:
    """A stopped member's one-line reason, with its setting (``manager/failed.json``)."""
    info = json.loads((folder / MANAGER_DIR / FAILED_FILE).read_text())
    return (
        f"stopped in its run (w={info['w']:g}, c_v={info['vision_cost']:g}, c_c={info['comm_cost']:g}, "
        f"seed {info['seed']}): {info['reason']}"
    )


def trial_record(
    point: TrialPoint,
    summary: pd.DataFrame,
    run: Mapping[str, Any],
    eval_s: float,
    games: int,
    seed: int,
    workers_path: str,
    workers_fingerprint: str | None,
    node: dict[str, Any] | None,
    bundle: Sequence[str] | None,
) -> dict[str, Any]:
    """The contents of a finished trial's (or member's) ``trial.json``; ``run`` is its manager's
    ``tier2.json`` (the training run it came from, shared by the run's K members) and ``eval_s``
    its share of the evaluation."""
    iterations = len(run.get("curve", []))
    members = run.get("members", {}).get("members", 1)
    return {
        "point": point.__dict__,
        "metrics": trial_metrics(summary),
        "iterations": iterations,
        # A member's share of its run's time: each of the K members paid 1/K of the batch.
        "train_s": round(float(run.get("wall_s", 0.0)) / members, 2),
        "wall_s": round(float(run.get("wall_s", 0.0)) / members + eval_s, 2),
        "eval_games": games,
        "eval_seed": seed,
        "manager": MANAGER_DIR,
        "workers": str(workers_path),
        "workers_fingerprint": workers_fingerprint,
        # Its bundle's members, and how many trained together with it (a retry trains fewer).
        **({"bundle": {"members": list(bundle), "trained_with": members}} if bundle else {}),
        "pid": os.getpid(),
        "finished_at": time.time(),
        **({"node": node} if node else {}),
    }


def train_and_evaluate_members(
    points: Sequence[TrialPoint],
    inputs: TrialInputs,
    folders: Mapping[str, Path],
    on_result=None,
    on_trained=None,
    workers_fingerprint: str | None = None,
    node: dict[str, Any] | None = None,
    record: Path | None = None,
    run_state: Path | None = None,
) -> dict[str, str]:
    """Bring every member of ``points`` to ``finished`` or ``failed`` in its ``folders[trial]``,
    starting from what the folders already hold: the members without a manager (or stopped) train
    as one Tier II run (``rayso.tier2.train.train_members``), those without ``trial.json`` are
    evaluated as one batch (learned and random, on the held-out games); each member's state at the
    end. ``on_result(iteration, row, trained)`` gets each training iteration, ``on_trained()`` is
    called once the managers are saved; ``record`` (a bundle's ``bundle.json``) lists each
    attempt's trained and evaluated members. With ``workers_fingerprint`` the Tier I checkpoint is
    checked before training and before evaluation; ``node`` (where it runs) is recorded in each
    ``trial.json``. ``run_state``: where the caller saves the training run's state
    (``rayso.tier2.train.save_run_state``, with the ``trials`` it trains); a state found there,
    of the members now to train, is continued (its games are recorded in the attempt) and the
    file is removed once they are trained. Runs outside Tune too."""
    t0 = time.time()
    attempts = json.loads(record.read_text())["attempts"] if record is not None and record.is_file() else []
    attempt = {"trained": [], "evaluated": [], "failed": []}
    attempts.append(attempt)
    bundle = [pt.trial for pt in points] if record is not None else None

    def save_record(**extra: Any) -> None:
        if record is not None:
            write_json(record, {"members": bundle, "attempts": attempts, **extra})

    state = {pt.trial: member_state(folders[pt.trial]) for pt in points}
    cfgs, workers_path, workers_fingerprint = inputs.configs, inputs.workers, inputs.workers_fingerprint
    games, eval_seed = inputs.eval_games, inputs.eval_seed
    check_workers(workers_path, workers_fingerprint)
    to_train = [pt for pt in points if state[pt.trial] in ("missing", "failed")]
    if to_train:
        for pt in to_train:  # a member stopped in an earlier attempt trains again from scratch
            shutil.rmtree(folders[pt.trial] / MANAGER_DIR, ignore_errors=True)
        trained_ids = [pt.trial for pt in to_train]

        def progress(row: dict) -> None:
            if on_result is not None:
                on_result(row["training_iteration"], row, trained_ids)

        if inputs.joint:  # trained by the joint run, with the workers: taken from their folder
            for t in trained_ids:
                shutil.copytree(Path(workers_path) / JOINT_MANAGER, folders[t] / MANAGER_DIR)
            failed = {}
        else:
            resume, members = None, [cfgs[t] for t in trained_ids]
            if run_state is not None and run_state.is_file():
                saved = tier2.load_run_state(run_state)
                # Another run's state (other members, config or workers): these start afresh.
                if saved.get("trials") == trained_ids and tier2.state_fits(saved, members, workers_path):
                    resume = saved
                    attempt["resumed_at_games"] = int(saved["curve"][-1]["games"])
            outcome = tier2.train_members(
                members, workers_path, [folders[t] / MANAGER_DIR for t in trained_ids], on_result=progress,
                resume=resume,
            )  # fmt: skip
            failed = outcome.failed
            if run_state is not None:
                run_state.unlink(missing_ok=True)  # trained: the state is not carried further
        for k, t in enumerate(trained_ids):
            state[t] = "failed" if k in failed else "trained"
        attempt["trained"] = trained_ids
        attempt["failed"] = [t for k, t in enumerate(trained_ids) if k in failed]
        save_record()
        if on_trained is not None:
            on_trained()
    to_eval = [pt for pt in points if state[pt.trial] == "trained"]
    if to_eval:
        check_workers(workers_path, workers_fingerprint)
        t1 = time.time()
        envs = [cfgs[pt.trial].env for pt in to_eval]
        seed = eval_seed if eval_seed is not None else cfgs[to_eval[0].trial].eval.seed
        workers = resolve_workers(str(workers_path), envs[0])
        learned = [load_learned(folders[pt.trial] / MANAGER_DIR) for pt in to_eval]
        # The random manager draws from the evaluation seed, like `rayso evaluate`'s.
        tables = evaluate_bundle(
            learned, envs, workers, games, seed, shared={"random": make_manager("random", seed=seed)}
        )
        eval_s = (time.time() - t1) / len(to_eval)
        for pt, (games_df, steps_df) in zip(to_eval, tables):
            folder = folders[pt.trial]
            run = json.loads((folder / MANAGER_DIR / RUN_INFO).read_text())
            summary = write_tables(pt, games_df, steps_df, len(run.get("curve", [])), folder)
            info = trial_record(pt, summary, run, eval_s, games, seed, workers_path, workers_fingerprint, node, bundle)
            write_json(folder / TRIAL_FILE, info)
            state[pt.trial] = "finished"
        attempt["evaluated"] = [pt.trial for pt in to_eval]
    attempt.update(wall_s=round(time.time() - t0, 2))
    save_record(state=state)
    return state


def train_and_evaluate(
    point: TrialPoint, inputs: TrialInputs, out: Path, on_result=None, node: dict[str, Any] | None = None
) -> dict[str, Any]:
    """``train_and_evaluate_members`` of one setting into ``out`` (``out/manager``, the tables,
    ``trial.json``); the contents of ``trial.json``, or ``MembersFailed`` if it was stopped."""
    state = train_and_evaluate_members([point], inputs, {point.trial: out}, on_result=on_result, node=node)
    if state[point.trial] == "failed":
        raise MembersFailed(f"trial `{point.trial}` {failure_reason(out)}")
    return json.loads((out / TRIAL_FILE).read_text())


# ---------------------------------------------------------------- the trainable


def saved_checkpoints() -> list:
    """The trial's checkpoints, newest first: Tune's own, then (when the driver died before Tune
    recorded the newest) every ``checkpoint_*`` folder in the trial's storage."""
    ckpt = tune.get_checkpoint()
    candidates = [ckpt] if ckpt is not None else []
    storage = tune.get_context().get_storage()
    if storage is not None:
        fs = storage.storage_filesystem
        try:
            infos = fs.get_file_info(pafs.FileSelector(storage.trial_fs_path, allow_not_found=True))
        except OSError:
            infos = []
        dirs = sorted(
            (
                i.path
                for i in infos
                if i.type == pafs.FileType.Directory and Path(i.path).name.startswith("checkpoint_")
            ),
            reverse=True,
        )
        candidates += [tune.Checkpoint(path, filesystem=fs) for path in dirs]
    return candidates


def is_finished(checkpoint, member: str | None = None) -> bool:
    """Whether a checkpoint holds every file a finished trial writes (in ``member``'s folder, for a
    bundle's); a driver killed while Tune was persisting it leaves a partial one: that trial is
    not finished and runs again."""
    fs, path = checkpoint.filesystem, checkpoint.path if member is None else f"{checkpoint.path}/{member}"
    infos = fs.get_file_info([f"{path}/{name}" for name in FINISHED_FILES])
    return all(i.type != pafs.FileType.NotFound for i in infos)


def is_bundle_checkpoint(checkpoint) -> bool:
    """Whether a (Tune) checkpoint is a bundle's: it holds ``bundle.json``."""
    info = checkpoint.filesystem.get_file_info(f"{checkpoint.path}/{BUNDLE_FILE}")
    return info.type != pafs.FileType.NotFound


def count_attempt(marker: str = ATTEMPTS_FILE) -> int:
    """This attempt's number (1, 2, ...) of the running trial, counted in a ``marker`` file of the
    trial's own storage folder, which survives Tune's retries."""
    path = Path(tune.get_context().get_trial_dir()) / marker
    done = int(path.read_text()) if path.is_file() else 0
    path.write_text(str(done + 1))
    return done + 1


def maybe_fail(trial: str, fail_attempts: Mapping[str, int]) -> None:
    """Fault injection: the first ``fail_attempts[trial]`` attempts of a trial (or bundle) raise."""
    n = int(fail_attempts.get(trial, 0))
    if n <= 0:
        return
    attempt = count_attempt()
    if attempt <= n:
        raise InjectedFailure(f"injected failure of trial `{trial}` (attempt {attempt} of {n} that fail)")


def trial_members(config: Mapping[str, Any]) -> tuple[list[TrialPoint], bool]:
    """The settings a Tune trial trains (one, or a bundle's members) and whether it is a bundle."""
    bundled = "bundles" in config
    ids = list(config["bundles"][config["trial"]]) if bundled else [config["trial"]]
    return [TrialPoint(**config["points"][m]) for m in ids], bundled


def member_folders(out: Path, points: Sequence[TrialPoint], bundled: bool) -> dict[str, Path]:
    """Where each member's files go in a trial's checkpoint: its own ``<trial id>/`` in a bundle's,
    the checkpoint itself in a one-setting trial's."""
    return {pt.trial: (out / pt.trial if bundled else out) for pt in points}


def trial_report(folders: Mapping[str, Path], bundled: bool) -> dict[str, float]:
    """A trial's Tune metrics: a one-setting trial's evaluation metrics and iterations; a bundle's,
    each finished member's metrics under its trial id (``weight_ratio_03/eval/score``...) and how
    many members finished and failed."""
    states = {m: member_state(f) for m, f in folders.items()}
    infos = {m: json.loads((f / TRIAL_FILE).read_text()) for m, f in folders.items() if states[m] == "finished"}
    if not bundled:
        (info,) = infos.values() or [{"metrics": {}, "iterations": 0}]
        return {**info["metrics"], "train/iterations": info["iterations"]}
    metrics = {f"{m}/{k}": float(v) for m, info in infos.items() for k, v in info["metrics"].items()}
    metrics["members_finished"] = float(sum(s == "finished" for s in states.values()))
    metrics["members_failed"] = float(sum(s == "failed" for s in states.values()))
    return metrics


def _restore(out: Path, members: Sequence[str], bundled: bool) -> None:
    """Copy the trial's saved checkpoint (if any) into ``out``: one where every member is finished,
    else the newest (a resumed trial trains and evaluates only what it lacks)."""
    candidates = saved_checkpoints()
    done = [c for c in candidates if all(is_finished(c, m if bundled else None) for m in members)]
    chosen = next(iter(done or candidates), None)
    if chosen is not None:
        with chosen.as_directory() as d:
            shutil.copytree(d, out, dirs_exist_ok=True)


def run_trial(config: dict[str, Any]) -> None:
    """The Tune function trainable of every sweep trial, of one setting or a bundle (module docstring)."""
    trial = config["trial"]
    points, bundled = trial_members(config)
    members = [pt.trial for pt in points]
    with tempfile.TemporaryDirectory(prefix="rayso_trial_") as tmp:
        out = Path(tmp)
        _restore(out, members, bundled)
        folders = member_folders(out, points, bundled)
        if all(member_state(f) == "finished" for f in folders.values()):
            # No checkpoint in this report: Tune would copy the folder anew and drop the original.
            tune.report({**trial_report(folders, bundled), "resumed_finished": 1})
            return
        maybe_fail(trial, config.get("fail_attempts") or {})
        torch.set_num_threads(max(1, int(config.get("cpus", 1))))

        inputs = TrialInputs.from_config(config["inputs"]).only(members)
        budget = inputs.configs[members[0]].tier2.games  # a run's members share it
        every = config.get("checkpoint_every_s")
        saved = {"at": time.monotonic(), "saves": 0}

        def on_result(iteration: int, row: Mapping[str, Any], trained: Sequence[str]) -> None:
            returns = dict(zip(trained, row["episode_return_mean"]))
            numbers = {f"train/{m}/episode_return_mean": float(r) for m, r in returns.items()} if bundled else {}
            numbers["train/episode_return_mean"] = float(np.mean(list(returns.values())))
            numbers.update({f"train/{k}": float(row[k]) for k in ("games", "env_steps", "time_s")})
            numbers["train/iterations"] = iteration
            due = every is not None and row["games"] < budget and time.monotonic() - saved["at"] >= every
            if not due:
                tune.report(numbers)
                return
            # The run's state in a checkpoint: a restart continues from this iteration.
            tier2.save_run_state(out / RUN_STATE_FILE, {**row["run_state"](), "trials": list(trained)})
            tune.report({**numbers, "train/state_saved": 1}, checkpoint=tune.Checkpoint.from_directory(str(out)))
            saved["at"], saved["saves"] = time.monotonic(), saved["saves"] + 1
            if saved["saves"] == 1:
                kills = int((config.get("kill_in_training") or {}).get(trial, 0))
                if count_attempt(TRAINING_KILL_MARKER) <= kills:
                    os.kill(os.getpid(), signal.SIGKILL)  # fault injection: a crash mid-training

        def on_trained() -> None:
            tune.report({"train/saved": 1}, checkpoint=tune.Checkpoint.from_directory(str(out)))
            if count_attempt(KILL_MARKER) <= int((config.get("kill_attempts") or {}).get(trial, 0)):
                os.kill(os.getpid(), signal.SIGKILL)  # fault injection: a crash right after saving

        # Where it runs (node): the sweep's trial records (sweep.json) and a multi-node test read it.
        train_and_evaluate_members(
            points, inputs, folders, on_result=on_result, on_trained=on_trained, node=node_info(),
            record=out / BUNDLE_FILE if bundled else None, run_state=out / RUN_STATE_FILE,
        )  # fmt: skip
        tune.report(
            {**trial_report(folders, bundled), "resumed_finished": 0},
            checkpoint=tune.Checkpoint.from_directory(str(out)),
        )
        failed = [m for m in members if member_state(folders[m]) == "failed"]
        if failed:
            raise MembersFailed("; ".join(f"member `{m}` {failure_reason(folders[m])}" for m in failed))


def node_info() -> dict[str, Any]:
    """The Ray node this process runs on (id, IP, hostname)."""
    return {
        "node_id": ray.get_runtime_context().get_node_id(),
        "node_ip": ray.util.get_node_ip_address(),
        "hostname": socket.gethostname(),
    }
