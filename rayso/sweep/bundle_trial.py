"""A sweep trial that trains a bundle of grid settings at once (``tune.bundle_size`` > 1).

``run_bundle(config)`` is the Tune function trainable of a bundle: its members' managers trained
as one stacked population (``rayso.tier2.bundle.train_bundle``), then evaluated as one batch
(``rayso.tier2.evaluate.evaluate_bundle``: learned and random, on the held-out games). Each member
leaves exactly what a one-setting trial (``rayso.sweep.trial``) leaves, in its own folder::

    checkpoint_<k>/
      bundle.json          the bundle's id, members and wall times
      <trial id>/          one per member, as a one-setting trial's checkpoint: manager/, games.csv,
                           steps.csv, summary.csv, option_by_step.csv, trial.json
      <trial id>/manager/failed.json   instead, a member that was stopped, and why

Two checkpoints are reported: after training (every member's manager) and after evaluation. A
bundle restarted from one (a retry, or a driver killed and resumed) trains only the members that
have no manager, or were stopped, and evaluates only those without ``trial.json``; ``bundle.json``
lists each attempt's trained and evaluated members. A bundle with a stopped member reports its
finished members, then raises ``MembersFailed`` naming each stopped one, so Tune marks it errored
and a rerun of the sweep trains just those members (Tune's own retries, ``tune.max_failures``,
do the same).

``tune.kill_attempts`` (tests only) makes the first n attempts of a bundle SIGKILL their own
process right after saving the trained managers: the retry must resume from that checkpoint.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.fs as pafs
import torch
from ray import tune

from rayso.common.io import write_json
from rayso.sweep.config import TrialPoint
from rayso.sweep.trial import (
    FINISHED_FILES,
    MANAGER_DIR,
    TRIAL_FILE,
    check_workers,
    count_attempt,
    maybe_fail,
    node_info,
    saved_checkpoints,
    tier2_overrides,
    trial_inputs,
    trial_metrics,
    write_tables,
)
from rayso.tier2.bundle import FAILED_FILE, train_bundle
from rayso.tier2.config import Tier2Config
from rayso.tier2.evaluate import evaluate_bundle
from rayso.tier2.manager_env import resolve_workers
from rayso.tier2.managers import load_learned, make_manager
from rayso.tier2.train import RUN_INFO

BUNDLE_FILE = "bundle.json"
KILL_MARKER = ".rayso_kills"  # attempts of tune.kill_attempts, in the trial's folder


class MembersFailed(RuntimeError):
    """Members of a bundle that were stopped; the others' results are in its checkpoint."""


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
        f"stopped in its bundle (w={info['w']:g}, c_v={info['vision_cost']:g}, c_c={info['comm_cost']:g}, "
        f"seed {info['seed']}): {info['reason']}"
    )


def _member_cfgs(points: Sequence[TrialPoint], profile: str, overrides: Mapping[str, Any]) -> list[Tier2Config]:
    return [Tier2Config.load(profile, overrides=tier2_overrides(pt, overrides)) for pt in points]


def train_and_evaluate_bundle(
    points: Sequence[TrialPoint],
    tier2_profile: str,
    overrides: Mapping[str, Any],
    workers_path: str,
    games: int,
    eval_seed: int | None,
    out: Path,
    on_result=None,
    on_trained=None,
    workers_fingerprint: str | None = None,
    node: dict[str, Any] | None = None,
) -> dict[str, str]:
    """Bring every member of ``points`` to ``finished`` or ``failed`` in ``out/<trial id>/``,
    starting from what ``out`` already holds; each member's state at the end. ``on_result(iteration,
    row)`` gets each training iteration, ``on_trained()`` is called once the managers are saved;
    ``node`` (where it runs) is recorded in the ``trial.json`` of each member it evaluates.
    Runs outside Tune too."""
    t0 = time.time()
    attempts = json.loads((out / BUNDLE_FILE).read_text())["attempts"] if (out / BUNDLE_FILE).is_file() else []
    attempt = {"trained": [], "evaluated": [], "failed": []}
    attempts.append(attempt)

    def record(**extra: Any) -> None:
        write_json(out / BUNDLE_FILE, {"members": [pt.trial for pt in points], "attempts": attempts, **extra})

    folders = {pt.trial: out / pt.trial for pt in points}
    state = {pt.trial: member_state(folders[pt.trial]) for pt in points}
    to_train = [pt for pt in points if state[pt.trial] in ("missing", "failed")]
    cfgs = dict(zip([pt.trial for pt in points], _member_cfgs(points, tier2_profile, overrides)))
    check_workers(workers_path, workers_fingerprint)
    if to_train:
        for pt in to_train:  # a member stopped in an earlier attempt trains again from scratch
            shutil.rmtree(folders[pt.trial], ignore_errors=True)
        iteration = 0

        def progress(row: dict) -> None:
            nonlocal iteration
            iteration += 1
            if on_result is not None:
                on_result(iteration, row, [pt.trial for pt in to_train])

        outcome = train_bundle(
            [cfgs[pt.trial] for pt in to_train],
            workers_path,
            [folders[pt.trial] / MANAGER_DIR for pt in to_train],
            progress=progress,
        )
        for k, pt in enumerate(to_train):
            state[pt.trial] = "failed" if k in outcome.failed else "trained"
        attempt["trained"] = [pt.trial for pt in to_train]
        attempt["failed"] = [pt.trial for k, pt in enumerate(to_train) if k in outcome.failed]
        record()
        if on_trained is not None:
            on_trained()
    train_s = time.time() - t0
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
        eval_s = time.time() - t1
        for pt, (games_df, steps_df) in zip(to_eval, tables):
            folder = folders[pt.trial]
            run = json.loads((folder / MANAGER_DIR / RUN_INFO).read_text())
            iterations = len(run.get("curve", []))
            summary = write_tables(pt, games_df, steps_df, iterations, folder)
            info = {
                "point": pt.__dict__,
                "metrics": trial_metrics(summary),
                "iterations": iterations,
                # A member's share of its bundle's time: each member paid 1/K of the batch.
                "train_s": round(float(run.get("wall_s", 0.0)) / run.get("bundle", {}).get("members", 1), 2),
                "wall_s": round((float(run.get("wall_s", 0.0)) + eval_s) / max(1, len(to_eval)), 2),
                "eval_games": games,
                "eval_seed": seed,
                "manager": MANAGER_DIR,
                "workers": str(workers_path),
                "workers_fingerprint": workers_fingerprint,
                # Its bundle's members, and how many trained together with it (a retry trains fewer).
                "bundle": {
                    "members": [p.trial for p in points],
                    "trained_with": run.get("bundle", {}).get("members", 1),
                },
                "pid": os.getpid(),
                "finished_at": time.time(),
                **({"node": node} if node else {}),
            }
            write_json(folder / TRIAL_FILE, info)
            state[pt.trial] = "finished"
        attempt["evaluated"] = [pt.trial for pt in to_eval]
    attempt.update(train_s=round(train_s, 2), wall_s=round(time.time() - t0, 2))
    record(state=state)
    return state


def bundle_metrics(out: Path, members: Sequence[str]) -> dict[str, float]:
    """The bundle's Tune metrics: each finished member's evaluation metrics under its trial id
    (``weight_ratio_03/eval/score``...), and how many members finished and failed."""
    metrics: dict[str, float] = {}
    states = {m: member_state(out / m) for m in members}
    for m, s in states.items():
        if s == "finished":
            info = json.loads((out / m / TRIAL_FILE).read_text())
            metrics.update({f"{m}/{k}": float(v) for k, v in info["metrics"].items()})
    metrics["members_finished"] = float(sum(s == "finished" for s in states.values()))
    metrics["members_failed"] = float(sum(s == "failed" for s in states.values()))
    return metrics


def is_bundle_checkpoint(checkpoint) -> bool:
    """Whether a (Tune) checkpoint is a bundle's: it holds ``bundle.json``."""
    info = checkpoint.filesystem.get_file_info(f"{checkpoint.path}/{BUNDLE_FILE}")
    return info.type != pafs.FileType.NotFound


def _restore(out: Path) -> None:
    """Copy the bundle's newest saved checkpoint (if any) into ``out``."""
    candidate = next((c for c in saved_checkpoints() if is_bundle_checkpoint(c)), None)
    if candidate is not None:
        with candidate.as_directory() as d:
            shutil.copytree(d, out, dirs_exist_ok=True)


def run_bundle(config: dict[str, Any]) -> None:
    """The Tune function trainable of a bundle (see the module docstring)."""
    bundle = config["trial"]
    members = list(config["bundles"][bundle])
    points = [TrialPoint(**config["points"][m]) for m in members]
    with tempfile.TemporaryDirectory(prefix="rayso_bundle_") as tmp:
        out = Path(tmp)
        _restore(out)
        before = {m: member_state(out / m) for m in members}
        if all(s == "finished" for s in before.values()):
            # No checkpoint in this report: Tune would copy the folder anew and drop the original.
            tune.report({**bundle_metrics(out, members), "resumed_finished": 1})
            return
        maybe_fail(bundle, config.get("fail_attempts") or {})
        torch.set_num_threads(max(1, int(config.get("cpus", 1))))

        def on_result(iteration: int, row: Mapping[str, Any], trained: Sequence[str]) -> None:
            returns = dict(zip(trained, row["episode_return_mean"]))
            numbers = {f"train/{m}/episode_return_mean": float(r) for m, r in returns.items()}
            numbers["train/episode_return_mean"] = float(np.mean(list(returns.values())))
            tune.report({**numbers, "train/iterations": iteration, "train/games": row["games"]})

        def on_trained() -> None:
            tune.report({"train/saved": 1}, checkpoint=tune.Checkpoint.from_directory(str(out)))
            if count_attempt(KILL_MARKER) <= int((config.get("kill_attempts") or {}).get(bundle, 0)):
                os.kill(os.getpid(), signal.SIGKILL)  # fault injection: a crash right after saving

        profile, overrides, workers, games, eval_seed, fingerprint = trial_inputs(config)
        train_and_evaluate_bundle(
            points, profile, overrides, workers, games, eval_seed, out,
            on_result=on_result, on_trained=on_trained, workers_fingerprint=fingerprint, node=node_info(),
        )  # fmt: skip
        tune.report(
            {**bundle_metrics(out, members), "resumed_finished": 0},
            checkpoint=tune.Checkpoint.from_directory(str(out)),
        )
        failed = [m for m in members if member_state(out / m) == "failed"]
        if failed:
            raise MembersFailed("; ".join(f"member `{m}` {failure_reason(out / m)}" for m in failed))
