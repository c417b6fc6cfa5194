"""``rayso sweep --draws K``: the study at K training draws, judged across them.

Draw k of a profile is the plan ``plan(..., draw=k)``: its workers trained at the Tier I
profile's seed + k, its trials' Tier II seeds ``draw_seed(seed, k)``; draw 0 is the profile's
own study, so ``--draws 1`` is the study itself and a finished ``make sweep`` is draw 0 of any
``--draws``. Every draw plays the same held-out games.

The run: every draw's missing workers are trained at once (``tier1.train.train_draws``: the
concurrent trials of one Tune experiment, on a thread of the driver, ``BackgroundWorkers``), and
each draw's study runs as a one-draw study does (its grids, its Figs 3-4 evaluation, its report)
as soon as its workers are exported, while later draws still train, skipping a draw whose study
has finished (``finished``). Last, ``combine`` writes the study of all draws, ``<results>/<profile>_draws<K>/``:
every table of the draws with its ``draw`` column (``analysis.draws``), and the report and
figures across draws. A rerun after a SIGKILL anywhere resumes: the Tier I experiment from its
saved state, each draw's study as a study resumes, and the combined study is rebuilt from the
draws' tables.
"""

from __future__ import annotations

import dataclasses
import shutil
import threading
from collections.abc import Callable
from pathlib import Path
from time import perf_counter
from typing import Any

import pandas as pd

from analysis.draws import DRAW, tag
from analysis.figures import TABLES
from rayso.common.console import GamesProgress
from rayso.common.io import atomic_write, read_json, write_csv, write_json
from rayso.common.schema import (
    DECISIONS_FILE,
    MANIFEST_FILE,
    TIER1_DRAWS_FILE,
    TIMINGS_FILE,
    TREE_FILE,
    TREE_FIT_FILE,
    TRIALS_FILE,
    WORKERS_MANIFEST,
)
from rayso.joint import train as joint
from rayso.sweep.config import SweepPlan, workers_fingerprint
from rayso.tier1.resource_value import TIER1_EVAL, WORKERS_DIR, evaluation_file
from rayso.tier1.train import draws_experiment_name, train_draws

RECORD_FILE = "sweep.json"  # results/<draw's study>/: the run's record, written last
# Copied from draw 0 into the combined study: the report's sections before the claims describe it.
DRAW0_FILES = (TIER1_EVAL, DECISIONS_FILE, TREE_FILE, TREE_FIT_FILE)


def draw_plans(n: int | None, only: int | None, make: Callable[[int], SweepPlan]) -> list[SweepPlan]:
    """One plan per training draw: ``n`` (``--draws``, alias ``--seeds``) over the config's
    ``tier1.draws``; ``only`` (``--draw K``) alone: draw K's study by itself (``<profile>_draw<K>``),
    no study across draws."""
    if only is not None:
        if n is not None:
            raise ValueError(f"`--draw` {only} runs one draw's study alone: drop `--draws` {n}")
        if only < 0:
            raise ValueError(f"`--draw` = {only} must be >= 0")
        return [make(only)]
    base = make(0)
    if n is not None and n < 1:
        raise ValueError(f"`--draws` = {n} must be >= 1")
    n = n or base.config.tier1.draws
    return [base, *(make(k) for k in range(1, n))]


def published_draw(p: SweepPlan, folder: str | Path) -> tuple[SweepPlan, bool] | None:
    """Draw ``p`` as ``rayso results`` published it under ``folder`` (``--published``), so that a
    study of several draws outlives the machine that ran each: ``folder/<draw's study>/`` with its
    workers, inference only (checked against the draw's Tier I config as any default checkpoint is,
    ``run.check_fresh_workers``). Returns the plan over those workers and whether the draw's
    study is published too (then ``p.results`` is that folder, its tables read as they are;
    otherwise only its workers were, ``rayso results --workers-only``, and its study runs here).
    None when nothing of the draw is published there; ``ValueError`` naming the file when the
    published study is not ``p``'s (``published_mismatch``)."""
    pub = Path(folder).resolve() / p.results.name  # absolute, as the trials (in their own folders) read it
    if not (pub / WORKERS_DIR / WORKERS_MANIFEST).is_file():
        return None
    workers = pub / WORKERS_DIR
    if not (pub / TIMINGS_FILE).is_file():  # the workers alone
        return dataclasses.replace(p, workers=workers), False
    mismatch = published_mismatch(p, pub)
    if mismatch:
        raise ValueError(f"{mismatch}: not draw {p.draw}'s study; remove it from `{folder}` or drop `--published`")
    return dataclasses.replace(p, results=pub, workers=workers), True


def published_mismatch(p: SweepPlan, pub: Path) -> str | None:
    """How the published study ``pub`` differs from plan ``p``, or None: its trials (each point
    and seed, all finished), its held-out games and, where its timings.json records them (studies
    published since), each grid's ``study_key`` (the Tier II recipe too)."""
    planned = [dataclasses.asdict(pt) for g in p.points for pt in p.points[g]]
    trials = read_json(pub / TRIALS_FILE)["trials"]
    ran = [{k: t.get(k) for k in planned[0]} for t in trials] if planned else []
    if sorted(map(str, ran)) != sorted(map(str, planned)):
        return f"`{pub / TRIALS_FILE}` holds other trials (points or seeds) than the plan's"
    errored = [t["trial"] for t in trials if t.get("status") != "finished"]
    if errored:
        return f"`{pub / TRIALS_FILE}`: trial {errored[0]} did not finish"
    manifest = read_json(pub / MANIFEST_FILE)
    seed = p.config.eval.seed  # None: the Tier II profile's, which study_key covers
    if manifest.get("games") != p.config.eval.games or seed not in (None, manifest.get("seed")):
        return (
            f"`{pub / MANIFEST_FILE}` played {manifest.get('games')} games from seed {manifest.get('seed')}, not eval's"
        )
    recorded = read_json(pub / TIMINGS_FILE).get("study_keys")
    expected = {g: p.study_key(g) for g in p.points}
    if recorded is not None and recorded != expected:
        return f"`{pub / TIMINGS_FILE}` records the study keys {recorded}, not {expected} (another Tier II recipe)"
    return None


def missing_workers(plans: list[SweepPlan]) -> list[SweepPlan]:
    """The draws whose workers are not trained yet."""
    return [p for p in plans if not (p.workers / WORKERS_MANIFEST).is_file()]


def tier1_storage(plans: list[SweepPlan]) -> Path:
    """Where the Tier I experiment of the draws is stored: beside draw 0's checkpoint folder, so a
    profile over another's workers (``tier1.workers_of``) resumes that profile's experiment."""
    first = plans[0].workers.parent
    return first.parent / f"{first.name}_draws" / "tune"


def train_missing_workers(plans: list[SweepPlan], missing: list[SweepPlan], verbose: bool = False) -> None:
    """Train the workers of ``missing`` (``missing_workers`` of ``plans``) as one Tune experiment
    (Ray is up), stored beside draw 0's checkpoints, each draw exported as its trial completes.
    The experiment is named by all the study's draws, so a rerun after some were exported
    resumes it rather than starting the rest afresh."""
    cfgs = [p.tier1_config() for p in missing]
    print(
        f"Tier I: training {len(missing)} draws at once (seeds {', '.join(str(c.tier1.seed) for c in cfgs)})",
        flush=True,
    )
    storage = tier1_storage(plans)
    progress = GamesProgress(cfgs[0].tier1.games, cfgs[0].env.max_steps, runs=len(cfgs))
    name = draws_experiment_name([p.workers for p in plans])
    outs, shown = [p.workers for p in missing], 1 if verbose else 0
    if plans[0].joint:  # the workers learn with the manager: the joint run, one per draw
        joint.train_draws(cfgs, *plans[0].joint_manager(), outs, storage, shown, [progress], name=name)
    else:
        train_draws(cfgs, outs, storage, shown, [progress], name=name)


class BackgroundWorkers:
    """``train_missing_workers`` on a thread of the driver, so that each draw's study starts as
    soon as its workers are exported (``wait``) while the other draws still train: their Tier II
    trials take the cores the last Tier I trials leave idle. Ray is up and shared by both.
    ``wall_s``: the wall seconds of that training, once it has ended."""

    def __init__(self, plans: list[SweepPlan], missing: list[SweepPlan], verbose: bool = False) -> None:
        self.error: BaseException | None = None
        self.wall_s: float | None = None
        self.thread = threading.Thread(target=self._run, args=(plans, missing, verbose), daemon=True)
        self.thread.start()

    def _run(self, plans: list[SweepPlan], missing: list[SweepPlan], verbose: bool) -> None:
        start = perf_counter()
        try:
            train_missing_workers(plans, missing, verbose)
        except BaseException as err:  # re-raised in the driver's thread by ``wait``
            self.error = err
        finally:
            self.wall_s = round(perf_counter() - start, 1)

    def wait(self, p: SweepPlan, poll_s: float = 1.0) -> None:
        """Return once draw ``p``'s workers are exported (its Tier I table, written last, exists);
        re-raise the Tier I error if training ended without them."""
        while not (p.workers / TIER1_EVAL).is_file():
            if not self.thread.is_alive():
                if self.error is not None:
                    raise self.error
                if not (p.workers / TIER1_EVAL).is_file():
                    raise RuntimeError(f"Tier I ended without the workers of draw {p.draw} ({p.workers})")
            self.thread.join(poll_s)

    def join(self) -> None:
        self.thread.join()
        if self.error is not None:
            raise self.error


def finished(p: SweepPlan) -> bool:
    """Whether draw ``p``'s study has run to its end over these workers and grids with no error:
    its record names the same experiments (the same points, config and workers fingerprint)."""
    path = p.results / RECORD_FILE
    if not path.is_file() or not (p.workers / WORKERS_MANIFEST).is_file():
        return False
    record = read_json(path)
    return (
        not record.get("errored")
        and record.get("experiments") == {g: p.experiment_name(g) for g in p.points}
        and record.get("workers_fingerprint") == workers_fingerprint(p.workers)
    )


def study_name(profile: str, draws: int) -> str:
    """The name of a profile's study at ``draws`` training draws: its results folder and its
    published one (the profile itself at one draw)."""
    return profile if draws == 1 else f"{profile}_draws{draws}"


def combined_folder(plans: list[SweepPlan]) -> Path:
    """``<results>/<profile>_draws<K>/``, under the config's results folder also when draw 0's
    study is a published one (``published_draw``)."""
    return Path(plans[0].config.results).resolve() / study_name(plans[0].profile, len(plans))


def tier1_draws(plans: list[SweepPlan]) -> pd.DataFrame | None:
    """Each draw's Tier I table (its workers' ``tier1_eval.json``, on the held-out Tier I games):
    one row per draw and option, the learned workers' mean regret and the option's value (the
    regret it saves against none). None when a draw's evaluation is missing."""
    rows = []
    for p in plans:
        path = evaluation_file(p.workers)
        if path is None:
            return None
        report = read_json(path)
        learned = report["resource_value"]["rows"]["learned"]
        precision = report.get("precision", "fp32")  # a record from before the key was fp32
        for option, regret in learned["regret"].items():
            value = learned["value"].get(option, 0.0)
            rows.append({DRAW: p.draw, "option": option, "regret": regret, "value": value, "precision": precision})
    return pd.DataFrame(rows)


def combine(plans: list[SweepPlan]) -> Path:
    """The study of all draws under ``combined_folder``: each table of the draws' results with
    its ``draw`` column, trials.json with each trial's draw, manifest.json (draw 0's, with every
    draw's study, seed, workers and commit), each draw's Tier I table (``tier1_draws``) and draw 0's Tier I
    report and rule tree. Written from the draws' own results, so a rerun rebuilds it exactly."""
    out = combined_folder(plans)
    out.mkdir(parents=True, exist_ok=True)
    files = [file for file, _ in TABLES.values()]
    for file in files:
        frames = [tag(pd.read_csv(p.results / file), p.draw) for p in plans if (p.results / file).is_file()]
        if len(frames) == len(plans):
            write_csv(out / file, pd.concat(frames, ignore_index=True))
    tier1 = tier1_draws(plans)
    if tier1 is not None:
        write_csv(out / TIER1_DRAWS_FILE, tier1)
    trials = [{**t, DRAW: p.draw} for p in plans for t in read_json(p.results / TRIALS_FILE)["trials"]]
    write_json(out / TRIALS_FILE, {"trials": trials})
    manifest: dict[str, Any] = read_json(plans[0].results / MANIFEST_FILE)
    manifest["workers_checkpoint"] = str(plans[0].workers)  # also where a published draw 0 lies
    manifest["draws"] = [
        {
            DRAW: p.draw,
            "study": p.profile,
            "tier1_seed": p.tier1_config().tier1.seed,
            "workers_checkpoint": str(p.workers),
            "workers_fingerprint": workers_fingerprint(p.workers),
            # the commit each draw ran at: a draw kept from an earlier run may predate the others
            "git_commit": read_json(p.results / MANIFEST_FILE).get("git_commit"),
        }
        for p in plans
    ]
    write_json(out / MANIFEST_FILE, manifest)
    for name in DRAW0_FILES:
        source = plans[0].results / name
        if not source.is_file() and name == TIER1_EVAL:
            source = plans[0].workers / name
        if source.is_file():
            atomic_write(out / name, lambda tmp, source=source: shutil.copyfile(source, tmp))
    return out
