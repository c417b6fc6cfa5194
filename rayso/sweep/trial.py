"""One sweep trial, as a Tune function trainable, and the tidy rows it contributes.

``run_trial(config)``: Tier II training at the trial's setting over the shared Tier I checkpoint
(one ``tune.report`` per training iteration, no checkpoint: a trial cut off mid-training starts
again), then the learned and the random manager on the held-out games, then one final
``tune.report`` with the evaluation metrics and a ``tune.Checkpoint`` holding everything the
trial made::

    checkpoint_<k>/
      manager/             the Tier II checkpoint (rayso.tier2.train.load_manager reads it)
      games.csv steps.csv  per game / per step, learned and random (schema GAME/STEP_COLUMNS)
      summary.csv          this trial's rows of results/<profile>/summary.csv
      option_by_step.csv   this trial's rows of results/<profile>/option_by_step.csv
      trial.json           the point, the final metrics, iterations, wall time

A trial whose checkpoint already holds ``trial.json`` is finished: restarted (a driver killed
before Tune saved the trial as terminated), it re-reports its metrics, trains nothing and leaves
the checkpoint as it is (the driver finds it in the trial folder).
"""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.fs as pafs
import ray
import torch
from ray import tune

from rayso.common import stats
from rayso.common.config import deep_merge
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
from rayso.sweep.config import TrialPoint, workers_fingerprint
from rayso.tier2 import train as tier2
from rayso.tier2.evaluate import evaluate
from rayso.tier2.manager_env import resolve_workers
from rayso.tier2.managers import make_manager

TRIAL_FILE = "trial.json"
MANAGER_DIR = "manager"
TRIAL_MANAGERS = ("learned", "random")
TRIAL_KEYS = SUMMARY_COLUMNS[: SUMMARY_COLUMNS.index("manager")]  # grid, trial, w, costs, seed
OPTION_BY_STEP_COLUMNS = (*TRIAL_KEYS, "manager", "t", "option", "count")
ATTEMPTS_FILE = ".rayso_attempts"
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

# results/<profile>/trial_games.csv: every trial's learned manager on each held-out game, so two
# studies evaluated on the same games can be compared game by game at every setting.
TRIAL_GAMES_COLUMNS = ("grid", "trial", "game", "seed", "regret", "cost", "score")


def trial_games_rows(point: TrialPoint, games: pd.DataFrame) -> pd.DataFrame:
    """The learned manager's rows of a trial's games.csv, keyed by the trial."""
    learned = games[games["manager"] == "learned"]
    out = learned.assign(grid=point.grid, trial=point.trial)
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


@dataclasses.dataclass
class TrialFailure:
    trial: str
    error: str  # the exception's type and the last line of its message
    log: str | None  # the full traceback Tune kept (error.txt in the trial's folder)


# ---------------------------------------------------------------- Tier II glue


def tier2_overrides(point: TrialPoint, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The trial's setting on top of the sweep's Tier II overrides."""
    setting = {
        "env": {"weight": point.w, "vision_cost": point.vision_cost, "comm_cost": point.comm_cost},
        "tier2": {"seed": point.seed},
    }
    return deep_merge(dict(overrides), setting)


def check_workers(workers_path: str, fingerprint: str | None) -> None:
    """``ValueError`` if the Tier I checkpoint is no longer the one the sweep started with (it
    was retrained under a running sweep: its trials would mix two sets of workers)."""
    if fingerprint is not None and workers_fingerprint(workers_path) != fingerprint:
        raise ValueError(
            f"Tier I checkpoint `{workers_path}` changed while the sweep ran "
            f"(fingerprint {fingerprint} -> {workers_fingerprint(workers_path)}); rerun the sweep"
        )


def train_and_evaluate(
    point: TrialPoint,
    tier2_profile: str,
    overrides: Mapping[str, Any],
    workers_path: str,
    games: int,
    eval_seed: int | None,
    out: Path,
    on_result=None,
    workers_fingerprint: str | None = None,
    node: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train a manager at ``point`` into ``out/manager``, evaluate learned + random, write the
    trial's tables into ``out``; the contents of ``trial.json``. Runs outside Tune too.
    With ``workers_fingerprint``, the Tier I checkpoint is checked before training and before
    evaluation; ``node`` (where it runs, ``node_info``) is recorded in ``trial.json``."""

    t0 = time.time()
    cfg = tier2.Tier2Config.load(tier2_profile, overrides=tier2_overrides(point, overrides))
    iterations = 0

    def _on_result(metrics: Mapping[str, Any]) -> None:
        nonlocal iterations
        iterations += 1
        if on_result is not None:
            on_result(iterations, metrics)

    check_workers(workers_path, workers_fingerprint)
    manager_path = tier2.train(cfg, workers_path, out / MANAGER_DIR, progress=False, on_result=_on_result)
    train_s = time.time() - t0
    check_workers(workers_path, workers_fingerprint)
    env = cfg.env
    workers = resolve_workers(str(workers_path), env)
    seed = eval_seed if eval_seed is not None else cfg.eval.seed
    # The random manager draws from the evaluation seed, like `rayso evaluate`'s.
    managers = {
        "learned": make_manager("learned", checkpoint=manager_path),
        "random": make_manager("random", seed=seed),
    }
    games_df, steps_df = evaluate(managers, workers, env, games, seed)
    summary = write_tables(point, games_df, steps_df, iterations, out)
    info = {
        "point": point.__dict__,
        "metrics": trial_metrics(summary),
        "iterations": iterations,
        "train_s": round(train_s, 2),
        "wall_s": round(time.time() - t0, 2),
        "eval_games": games,
        "eval_seed": seed,
        "manager": MANAGER_DIR,
        "workers": str(workers_path),
        "workers_fingerprint": workers_fingerprint,
        "pid": os.getpid(),
        "finished_at": time.time(),
        **({"node": node} if node else {}),
    }
    write_json(out / TRIAL_FILE, info)
    return info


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


def _finished_checkpoint():
    """The trial's checkpoint that holds ``trial.json``, if any (``saved_checkpoints``)."""
    return next((c for c in saved_checkpoints() if is_finished(c)), None)


def is_finished(checkpoint) -> bool:
    """Whether a checkpoint holds every file a finished trial writes (a driver killed while Tune
    was persisting it leaves a partial one: that trial is not finished and runs again)."""
    fs, path = checkpoint.filesystem, checkpoint.path
    infos = fs.get_file_info([f"{path}/{name}" for name in FINISHED_FILES])
    return all(i.type != pafs.FileType.NotFound for i in infos)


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


def trial_inputs(config: Mapping[str, Any]) -> tuple[str, dict, str, int, int | None, str | None]:
    """What a trainable's config says every trial trains and evaluates with: the Tier II profile
    and overrides, the Tier I checkpoint, the held-out games and seed, the workers' fingerprint."""
    return (
        config["tier2_profile"],
        dict(config.get("tier2_overrides") or {}),
        config["workers"],
        int(config["eval_games"]),
        config.get("eval_seed"),
        config.get("workers_fingerprint"),
    )


def run_trial(config: dict[str, Any]) -> None:
    """The Tune function trainable of every sweep trial (see the module docstring)."""
    point = TrialPoint(**config["points"][config["trial"]])
    finished = _finished_checkpoint()
    if finished is not None:
        with finished.as_directory() as d:
            info = json.loads((Path(d) / TRIAL_FILE).read_text())
        # No checkpoint in this report: Tune would copy the folder anew and drop the original.
        tune.report({**info["metrics"], "train/iterations": info["iterations"], "resumed_finished": 1})
        return
    maybe_fail(point.trial, config.get("fail_attempts") or {})

    torch.set_num_threads(max(1, int(config.get("cpus", 1))))

    def on_result(iteration: int, metrics: Mapping[str, Any]) -> None:
        numbers = {
            f"train/{k}": float(v)
            for k, v in _flat(metrics).items()
            if isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
        }
        tune.report({**numbers, "train/iterations": iteration})

    with tempfile.TemporaryDirectory(prefix="rayso_trial_") as tmp:
        out = Path(tmp)
        profile, overrides, workers, games, eval_seed, fingerprint = trial_inputs(config)
        # Where it runs (node): the sweep's trial records (sweep.json) and a multi-node test read it.
        info = train_and_evaluate(
            point, profile, overrides, workers, games, eval_seed, out,
            on_result=on_result, workers_fingerprint=fingerprint, node=node_info(),
        )  # fmt: skip
        tune.report(
            {**info["metrics"], "train/iterations": info["iterations"], "resumed_finished": 0},
            checkpoint=tune.Checkpoint.from_directory(str(out)),
        )


def node_info() -> dict[str, Any]:
    """The Ray node this process runs on (id, IP, hostname)."""
    return {
        "node_id": ray.get_runtime_context().get_node_id(),
        "node_ip": ray.util.get_node_ip_address(),
        "hostname": socket.gethostname(),
    }


def _flat(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{key}/"))
        else:
            out[key] = v
    return out
