"""Tune's results -> the finished trials' tables: ``collect`` reads every trial (or bundle member)
of a grid's ``ResultGrid`` from its finished checkpoint, and names every one that did not finish.

A one-setting trial is finished when its checkpoint holds ``trial.json`` and its tables
(``rayso.sweep.trial.is_finished``); Tune's own checkpoint is used, else the trial folder's newest
(a trial re-reported after a driver crash carries none). A bundle's checkpoint holds one such
folder per member (``rayso.sweep.trial``): finished members are read like trials, stopped
ones named with their setting and reason, and unreached ones with the bundle's error.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow.fs as pafs
from ray import tune

from rayso.sweep.config import TrialPoint
from rayso.sweep.trial import (
    MANAGER_DIR,
    TRIAL_FILE,
    UNITS_FILE,
    TrialFailure,
    TrialOutput,
    curve_rows,
    failure_reason,
    is_bundle_checkpoint,
    is_finished,
    member_state,
    trial_games_rows,
)
from rayso.tier1.resource_value import TIER1_EVAL
from rayso.tier2.managers import RUN_INFO


def trial_point(config: dict[str, Any]) -> TrialPoint:
    return TrialPoint(**config["points"][config["trial"]])


def _trial_checkpoint(result, finished=is_finished):
    """The finished checkpoint of a result: Tune's, or the trial folder's newest one that holds
    ``trial.json`` (a trial that was re-reported after a driver crash carries no checkpoint);
    ``finished`` says which checkpoint counts."""
    fs = result.filesystem if hasattr(result, "filesystem") else result._storage_filesystem
    candidates = [result.checkpoint] if result.checkpoint is not None else []
    if result.path:
        infos = fs.get_file_info(pafs.FileSelector(result.path, allow_not_found=True))
        candidates += [
            tune.Checkpoint(i.path, filesystem=fs)
            for i in sorted(infos, key=lambda i: i.path, reverse=True)
            if i.type == pafs.FileType.Directory and Path(i.path).name.startswith("checkpoint_")
        ]
    for c in candidates:
        if finished(c):
            return c
    return None


def workers_games(workers: str | None) -> float:
    """The games a Tier I checkpoint's workers trained on (its ``tier1_eval.json``), or NaN."""
    path = Path(workers or "") / TIER1_EVAL
    try:
        return float(json.loads(path.read_text())["games_trained"])
    except (OSError, ValueError, KeyError, TypeError):
        return float("nan")


def _read_output(point: TrialPoint, ckpt, path: str | None) -> TrialOutput:
    with ckpt.as_directory() as d:
        info = json.loads((Path(d) / TRIAL_FILE).read_text())
        run_file = Path(d) / MANAGER_DIR / RUN_INFO
        run = json.loads(run_file.read_text()) if run_file.is_file() else {}
        return TrialOutput(
            point,
            ckpt,
            pd.read_csv(Path(d) / "summary.csv"),
            pd.read_csv(Path(d) / "option_by_step.csv"),
            info,
            path,
            trial_games_rows(point, pd.read_csv(Path(d) / "games.csv")),
            pd.read_csv(Path(d) / UNITS_FILE) if (Path(d) / UNITS_FILE).is_file() else None,
            curve_rows(point, run, workers_games(info.get("workers"))),
        )


def curves_in_storage(experiments: list[Path]) -> pd.DataFrame:
    """Every finished trial's training curve found in the Tune experiment folders ``experiments``
    (each checkpoint's ``trial.json`` beside its ``manager/tier2.json``, a bundle's per member),
    newest checkpoint first: for a study that finished before its results kept curves."""
    frames, seen = [], set()
    for folder in experiments:
        for info_file in sorted(Path(folder).glob("*/checkpoint_*/**/" + TRIAL_FILE), reverse=True):
            info = json.loads(info_file.read_text())
            point = TrialPoint(**info["point"])
            run_file = info_file.parent / MANAGER_DIR / RUN_INFO
            if point.trial in seen or not run_file.is_file():
                continue
            seen.add(point.trial)
            frames.append(curve_rows(point, json.loads(run_file.read_text()), workers_games(info.get("workers"))))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def collect_bundle(result) -> tuple[list[TrialOutput], list[TrialFailure]]:
    """A bundle's finished members, and one failure per member that is not finished: stopped
    (named with its setting and reason) or never reached (the bundle's error)."""
    members = result.config["bundles"][result.config["trial"]]
    points = [TrialPoint(**result.config["points"][m]) for m in members]
    log = f"{result.path.rstrip('/')}/error.txt" if result.path and result.error else None
    ckpt = _trial_checkpoint(result, finished=is_bundle_checkpoint)
    done, errors = [], []
    with ckpt.as_directory() if ckpt is not None else contextlib.nullcontext() as d:
        for pt in points:
            state = member_state(Path(d) / pt.trial) if d else "missing"
            if state == "finished":
                member = tune.Checkpoint(f"{ckpt.path}/{pt.trial}", filesystem=ckpt.filesystem)
                done.append(_read_output(pt, member, result.path))
            elif state == "failed":
                errors.append(TrialFailure(pt.trial, failure_reason(Path(d) / pt.trial), log))
            else:
                errors.append(
                    TrialFailure(pt.trial, f"in bundle `{result.config['trial']}`: {_error_line(result.error)}", log)
                )
    return done, errors


def _error_line(err: BaseException | None) -> str:
    if err is None:
        return "no finished checkpoint"
    lines = [line for line in str(err).strip().splitlines() if line.strip()]
    return f"{type(err).__name__}: {lines[-1].strip() if lines else ''}".rstrip(": ")


def collect(results) -> tuple[list[TrialOutput], list[TrialFailure]]:
    """Finished trials' tables, and the failures of those without a finished checkpoint."""
    done, errors = [], []
    for result in results:
        if result.config is None:  # a trial Tune holds no result for (a sweep stopped by Ctrl-C)
            name = Path(result.path).name if result.path else "a trial"
            errors.append(
                TrialFailure(
                    name,
                    _error_line(result.error)
                    if result.error
                    else "no result: stopped before its first report (rerun to resume it)",
                    None,
                )
            )
            continue
        if "bundles" in result.config:
            members, failures = collect_bundle(result)
            done += members
            errors += failures
            continue
        point = trial_point(result.config)
        ckpt = _trial_checkpoint(result)
        if ckpt is None:
            log = f"{result.path.rstrip('/')}/error.txt" if result.path else None
            errors.append(TrialFailure(point.trial, _error_line(result.error), log))
            continue
        done.append(_read_output(point, ckpt, result.path))
    return done, errors


def trial_records(outputs: list[TrialOutput]) -> list[dict[str, Any]]:
    """One record per finished trial Tune returned (where it ran, where it is kept), sorted;
    not deduplicated, so a trial Tune reported twice would show twice."""
    records = []
    for o in sorted(outputs, key=lambda o: (o.point.grid, o.point.trial)):
        node = o.info.get("node") or {}
        records.append(
            {
                "grid": o.point.grid,
                "trial": o.point.trial,
                "node_id": node.get("node_id"),
                "node_ip": node.get("node_ip"),
                "hostname": node.get("hostname"),
                "path": o.path,
            }
        )
    return records
