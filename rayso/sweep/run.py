"""The whole study on Ray Tune: ``rayso sweep`` / ``make sweep``.

    plan (tune_configs/sweep.yaml + one YAML per grid, validated; trial count printed)
      -> Ray: a local one with the dashboard on 127.0.0.1 (URL printed), or the cluster named by
         --address / RAY_ADDRESS (checked for reachability first)
      -> Tier I, once, if its checkpoint is missing
      -> one Tune experiment per grid: ``rayso.sweep.trial.run_trial`` per point, or, at
         ``tune.bundle_size`` > 1, per bundle of points (one Tier II run of its K settings);
         a rerun of the same config restores it (``Tuner.can_restore`` / ``Tuner.restore``):
         finished trials are kept, unfinished and errored ones run again
      -> ``rayso.sweep.collect``: every finished trial's (or member's) tables, every other named
      -> Figs 3-4: all six managers at the default setting, reusing that setting's trial
      -> results/<profile>/summary.csv, option_by_step.csv (+ games.csv, steps.csv, decisions.npz)
      -> analysis.figures (Figs 3-8) -> rayso.heuristics report

Every input is validated before Ray starts; every table is written atomically and only after
all trials of all grids were collected, deduplicated on (grid, trial, manager).

On a multi-node cluster: every node needs rayso installed (the same venv or image), the Tier I
checkpoint (``tier1.workers``) on a path every node can read, and ``storage_path`` on a shared
filesystem or a URI; each trial asks for ``tune.cpus_per_trial`` CPUs, so Tune spreads them
over the nodes. Ray 2.60 clusters use token authentication: set ``RAY_AUTH_MODE=token`` and the
cluster's token (``RAY_AUTH_TOKEN`` or ``~/.ray/auth_token``) before connecting.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd
import ray
from ray import tune

from analysis.draws import DRAW
from analysis.figures import draw_figures
from analysis.report import write_report
from rayso.common.console import GamesProgress, TrialsProgress, rerun_config
from rayso.common.faults import kill_switch
from rayso.common.io import read_json, write_csv, write_json
from rayso.common.schema import (
    DECISIONS_FILE,
    MANIFEST_FILE,
    SUMMARY_COLUMNS,
    TIMINGS_FILE,
    TRIALS_FILE,
    UNIT_COLUMNS,
    WORKERS_MANIFEST,
)
from rayso.heuristics import tree as tree_mod
from rayso.joint import train as joint
from rayso.sweep.collect import collect, curves_in_storage, trial_point, trial_records
from rayso.sweep.config import SweepPlan, TrialPoint, describe, plan, workers_fingerprint
from rayso.sweep.draws import (
    BackgroundWorkers,
    combine,
    draw_plans,
    finished,
    missing_workers,
    published_draw,
)
from rayso.sweep.ray_cluster import address_source, check_reachable, start_ray
from rayso.sweep.trial import (
    CURVE_COLUMNS,
    CURVES_FILE,
    MANAGER_DIR,
    OPTION_BY_STEP_COLUMNS,
    TRIAL_FILE,
    TRIAL_GAMES_COLUMNS,
    UNITS_FILE,
    TrialFailure,
    TrialOutput,
    check_workers,
    run_trial,
    train_and_evaluate,
)
from rayso.tier1 import train as tier1
from rayso.tier1.config import Tier1Config, record_differences
from rayso.tier1.workers import training_record, workers_env
from rayso.tier2.config import Tier2Config
from rayso.tier2.evaluate import build_manifest, decision_scalars, evaluate, summarize, write_results
from rayso.tier2.manager_env import resolve_workers
from rayso.tier2.managers import make_manager
from rayso.tier2.train import check_members

DEFAULT_TRIAL_DIR = "default_trial"  # <checkpoints>/<profile>/ when no grid trial is reusable


class SweepError(RuntimeError):
    """Trials that stayed errored after Tune's retries (the summary of the others is written)."""

    def __init__(self, failures: list[TrialFailure]) -> None:
        super().__init__("; ".join(f"trial `{f.trial}` failed" for f in failures))
        self.failures = failures

    def lines(self) -> list[str]:
        """One line per failed trial: its name, its error's last line, its full log."""
        return [
            f"trial `{f.trial}` failed: {f.error}" + (f" (full log: {f.log})" if f.log else "") for f in self.failures
        ]


# ---------------------------------------------------------------- validation and Tier I


def validate(p: SweepPlan) -> None:
    """Every Tier II config a trial will build (and that a bundle's members differ only in their
    setting and seed), and the Tier I config if it must be trained."""
    cfgs_by_grid = p.tier2_configs  # every trial's config, loaded (and each key checked) once
    for grid, cfgs in cfgs_by_grid.items():
        if p.config.tune.bundle_size > 1:
            for members in p.bundles(grid).values():
                check_members([cfgs[m.trial] for m in members])
    if p.joint:
        check_joint_points(p)
    tier1_cfg = p.tier1_config()
    if (p.workers / WORKERS_MANIFEST).is_file() and not p.workers_named:
        check_fresh_workers(p, tier1_cfg)
    check_world(p, tier1_cfg, cfgs_by_grid)


def check_joint_points(p: SweepPlan) -> None:
    """``ValueError`` naming the first trial of a joint study (``tier1.mode: joint``) that is not
    at the setting its manager learned (the Tier II profile's w and costs): each draw's one joint
    run trains one manager, which every trial evaluates."""
    base = p.base_tier2.env
    for grid, points in p.points.items():
        for pt in points:
            if (pt.w, pt.vision_cost, pt.comm_cost) != (base.weight, base.vision_cost, base.comm_cost):
                raise ValueError(
                    f"grid `{grid}` (trial {pt.trial}: w = {pt.w:g}, c_v = {pt.vision_cost:g}, c_c = "
                    f"{pt.comm_cost:g}) is not at the joint manager's setting (w = {base.weight:g}, c_v = "
                    f"{base.vision_cost:g}, c_c = {base.comm_cost:g}): a joint study's grids hold only that setting"
                )


def check_world(p: SweepPlan, tier1_cfg: Tier1Config, cfgs_by_grid: dict[str, dict[str, Tier2Config]]) -> None:
    """``ValueError`` before Ray starts if a trial's world (N, L, horizon, vision, regret) is not
    the one its workers were trained in: the checkpoint's (``workers.json``), or the Tier I
    profile's when the sweep is to train it."""
    manifest = p.workers / WORKERS_MANIFEST
    if manifest.is_file():
        env, source = workers_env(p.workers), f"the Tier I workers' (`{manifest}`)"
    else:
        env, source = tier1_cfg.env, f"tier1.yaml's profile `{p.config.tier1.profile}`"
    for grid, cfgs in cfgs_by_grid.items():
        for trial, cfg in cfgs.items():
            differ = cfg.env.world_differences(env)
            if differ:
                key = differ[0]
                raise ValueError(
                    f"`env.{key}` = {getattr(cfg.env, key)!r} of grid `{grid}` (trial {trial}) differs from "
                    f"{source} {getattr(env, key)!r}: a manager runs its workers in the world they learned"
                )


def check_fresh_workers(p: SweepPlan, cfg: Tier1Config) -> None:
    """``ValueError`` if the Tier I checkpoint in the default folder was not trained by the
    configured Tier I profile as it reads now (or records no training config at all): the
    sweep would silently build on old workers. A checkpoint named with ``--workers`` or
    ``tier1.workers`` is used as it is."""
    training = training_record(p.workers)
    fix = f"delete `{p.workers}` to retrain it, or pass it with `--workers {p.workers}` to use it anyway"
    profile = f"tier1.yaml's profile `{p.config.tier1.profile}`"
    if training is None or "config" not in training:
        raise ValueError(
            f"Tier I checkpoint `{p.workers}` records no training config, so it cannot be matched to {profile}: {fix}"
        )
    differ = record_differences(training["config"], cfg.training_record())
    if differ:
        shown = ", ".join(f"`{k}`" for k in differ[:6]) + (f" and {len(differ) - 6} more" if len(differ) > 6 else "")
        raise ValueError(
            f"Tier I checkpoint `{p.workers}` was trained with another config than {profile} "
            f"(it differs in {shown}): {fix}"
        )


def ensure_tier1(p: SweepPlan, verbose: bool = False) -> Path:
    """The shared Tier I checkpoint, trained once if it is missing (progress in games; Tune's
    status table and RLlib's config only with ``verbose``)."""
    if (p.workers / WORKERS_MANIFEST).is_file():
        print(f"Tier I: reusing {p.workers}", flush=True)
        return p.workers

    cfg = p.tier1_config()
    print(
        f"Tier I: no checkpoint at {p.workers}; training it (tier1 profile `{p.config.tier1.profile}`, "
        f"seed {cfg.tier1.seed})",
        flush=True,
    )

    t0 = time.time()
    shown, progress = 1 if verbose else 0, [GamesProgress(cfg.tier1.games, cfg.env.max_steps)]
    if p.joint:  # the workers learn with the manager: the joint run
        (out,) = joint.train_draws([cfg], *p.joint_manager(), [p.workers], verbose=shown, callbacks=progress)
    else:
        out = tier1.train(cfg, p.workers, verbose=shown, callbacks=progress)
    print(f"Tier I: trained in {time.time() - t0:.0f} s -> {out}", flush=True)
    return Path(out)


# ---------------------------------------------------------------- Tune


def trial_dirname(trial) -> str:
    if "bundles" in trial.config:
        return trial.config["trial"]
    return trial_point(trial.config).dirname


def trial_name(trial) -> str:
    return trial.config["trial"]


def param_space(p: SweepPlan, grid: str) -> dict[str, Any]:
    """Tune searches over the trial ids only (so its status table reads ``weight_ratio_03``);
    each id's setting is looked up in ``points``. With bundles, over the bundle ids
    (``weight_ratio_bundle_00``), each naming its members' trial ids in ``bundles``."""
    bundled = p.config.tune.bundle_size > 1
    ids = list(p.bundles(grid)) if bundled else [pt.trial for pt in p.points[grid]]
    space = {"bundles": {b: [m.trial for m in ms] for b, ms in p.bundles(grid).items()}} if bundled else {}
    return {
        **space,
        "trial": tune.grid_search(ids),
        "points": {pt.trial: dataclasses.asdict(pt) for pt in p.points[grid]},
        "inputs": p.trial_inputs(grid).to_config(),  # each trial's Tier II config, the workers, the games
        "fail_attempts": dict(p.config.tune.fail_attempts),
        "kill_attempts": dict(p.config.tune.kill_attempts),
        "kill_in_training": dict(p.config.tune.kill_in_training),
        "checkpoint_every_s": p.config.tune.checkpoint_every_s,
        "cpus": p.config.tune.cpus_per_trial,
    }


def run_grid(p: SweepPlan, grid: str, verbose: bool = False):
    """Fit (or resume) the grid's Tune experiment; its ``ResultGrid``. Progress is one line per
    finished trial with an ETA; Tune's own table (``tune.verbose``) is raised to 1 by ``verbose``."""
    t = p.config.tune
    tune_verbose = max(t.verbose, 1) if verbose else t.verbose
    name = p.experiment_name(grid)
    path = f"{p.storage_path.rstrip('/')}/{name}"
    bundled = t.bundle_size > 1
    tune_trials = len(p.bundles(grid)) if bundled else len(p.points[grid])
    progress = TrialsProgress(grid, tune_trials, unit="bundles" if bundled else "trials")
    callbacks = [progress, *kill_switch(path)]
    trainable = tune.with_resources(run_trial, {"cpu": t.cpus_per_trial})
    if tune.Tuner.can_restore(path):
        print(f"{grid}: resuming the Tune experiment {path} (finished trials are kept)", flush=True)
        tuner = tune.Tuner.restore(path, trainable=trainable, resume_unfinished=True, resume_errored=True)
        rerun_config(tuner, callbacks, tune_verbose)
    else:
        print(
            f"{grid}: {len(p.points[grid])} trials" + (f" in {tune_trials} bundles" if bundled else "") + f" -> {path}",
            flush=True,
        )
        tuner = tune.Tuner(
            trainable,
            param_space=param_space(p, grid),
            tune_config=tune.TuneConfig(
                max_concurrent_trials=t.max_concurrent_trials,
                trial_name_creator=trial_name,
                trial_dirname_creator=trial_dirname,
            ),
            run_config=tune.RunConfig(
                name=name,
                storage_path=p.storage_path,
                verbose=tune_verbose,
                callbacks=callbacks,
                failure_config=tune.FailureConfig(max_failures=t.max_failures),
                checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
            ),
        )
    return stop_if_interrupted(grid, tuner.fit())


def stop_if_interrupted(grid: str, results):
    """``results`` (Tune's ``ResultGrid``), or ``KeyboardInterrupt`` if a trial neither finished
    nor failed: Tune took the Ctrl-C, saved the experiment and returned. The study stops there,
    before any later grid or draw and before its tables and report are rewritten, so that the
    same command resumes it."""
    if results.num_terminated + results.num_errors < len(results):
        print(f"{grid}: interrupted; run the same command again to resume it", flush=True)
        raise KeyboardInterrupt
    return results


def tensorboard_command(p: SweepPlan) -> str:
    """The TensorBoard command over the learning curves: Tier I's Tune run (when it lies beside
    the checkpoint) and every Tier II trial (``train/*``), one ``--logdir`` when they share a
    local folder."""
    tier1 = p.workers.parent / "tune"
    dirs = {"sweep": p.storage_path}
    if tier1.is_dir():
        dirs = {"tier1": str(tier1), **dirs}
    if len(dirs) == 2 and "://" not in p.storage_path:
        common = os.path.commonpath(list(dirs.values()))
        if common not in ("/", ""):
            return f"tensorboard --logdir {common}"
    if len(dirs) == 1:
        return f"tensorboard --logdir {p.storage_path}"
    return "tensorboard --logdir_spec " + ",".join(f"{k}:{v}" for k, v in dirs.items())


# ---------------------------------------------------------------- aggregation


def aggregate(
    outputs: list[TrialOutput], previous: Path | None = None, grids: set[str] | None = None
) -> tuple[pd.DataFrame, ...]:
    """summary, option_by_step, trial_games, units and curves over all trials: one row per (grid,
    trial, manager), (…, step, option), (grid, trial, manager, game), (grid, trial, unit, manager)
    (empty but for several managers) and (grid, trial, games). Rows of other grids than ``grids``
    (those run this time; default: those in ``outputs``) are kept from ``previous`` (an earlier
    results folder), so ``--grids costs`` keeps the w sweep."""
    tables = {
        "summary": ([o.summary for o in outputs], SUMMARY_COLUMNS, ["grid", "trial", "manager"]),
        "option_by_step": (
            [o.option_by_step for o in outputs],
            OPTION_BY_STEP_COLUMNS,
            ["grid", "trial", "manager", "t", "option"],
        ),
        "trial_games": (
            [o.games for o in outputs if o.games is not None],
            TRIAL_GAMES_COLUMNS,
            ["grid", "trial", "manager", "game"],
        ),
        "units": (
            [o.units for o in outputs if o.units is not None],
            UNIT_COLUMNS,
            ["grid", "trial", "unit", "manager"],
        ),
        "curves": ([o.curve for o in outputs if o.curve is not None], CURVE_COLUMNS, ["grid", "trial", "games"]),
    }
    if grids is None:
        grids = {o.point.grid for o in outputs}
    out = []
    for name, (frames, columns, keys) in tables.items():
        frame = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=list(columns))
        old_path = previous / f"{name}.csv" if previous is not None else None
        if old_path is not None and old_path.is_file():
            old = pd.read_csv(old_path)
            old = old[~old["grid"].isin(grids)]
            frame = pd.concat([old, frame], ignore_index=True) if len(old) else frame
        frame = frame.drop_duplicates(keys, keep="last").sort_values(keys, kind="stable").reset_index(drop=True)
        # A previous table written before a column existed gets that column empty.
        out.append(frame.reindex(columns=list(columns)))
    return tuple(out)


def merge_timings(previous: dict[str, Any] | None, run: dict[str, Any], kept_fig3_4: bool = False) -> dict[str, Any]:
    """timings.json after ``run`` (this run's stage times) over the ``previous`` file: a study
    split over several runs (``--grids``, or a resume after a cut-off) keeps the time of every
    grid it did not rerun, and of the Figs 3-4 evaluation it kept; a grid it resumed (the same
    Tune experiment) adds this run's time to the earlier ones; ``runs`` lists each run's own
    times in order (a file from before ``runs`` becomes its first entry)."""
    previous = dict(previous or {})
    history = previous.pop("runs", None)
    if history is None:
        history = [previous] if previous else []
    # A grid whose Tune experiment this run resumed (same name) adds its time: a finished grid
    # resumed adds ~0 s, not replaces its training time; a changed grid is a new experiment.
    before, now = previous.get("experiments", {}), run.get("experiments", {})
    grids = dict(previous.get("grids_s", {}))
    for grid, seconds in run.get("grids_s", {}).items():
        resumed = grid in before and before.get(grid) == now.get(grid)
        grids[grid] = round(grids.get(grid, 0.0) + seconds, 1) if resumed else seconds
    keys = {**previous.get("study_keys", {}), **run.get("study_keys", {})}
    merged = {**run, "grids_s": grids, "experiments": {**before, **now}, **({"study_keys": keys} if keys else {})}
    if kept_fig3_4 and "eval_fig3_4_s" in previous:
        merged["eval_fig3_4_s"] = previous["eval_fig3_4_s"]
    return {**merged, "runs": [*history, run]}


def trial_status(
    p: SweepPlan, outputs: list[TrialOutput], errors: list[tuple[str, str]], previous: Path | None = None
) -> dict[str, Any]:
    """The content of ``trials.json``: each planned trial's point and ``status`` (``finished`` or
    ``errored``, with the error), so the claims can name a setting whose trial errored instead
    of silently missing it. Trials of grids not run this time are kept from ``previous``."""
    finished = {o.point.trial for o in outputs}
    failed = dict(errors)
    rows = []
    if previous is not None and (previous / TRIALS_FILE).is_file():
        try:
            old = read_json(previous / TRIALS_FILE)["trials"]
            rows = [r for r in old if r.get("grid") not in p.points]
        except (ValueError, KeyError, TypeError):
            rows = []
    for points in p.points.values():
        for point in points:
            status = "finished" if point.trial in finished else "errored"
            row = {**dataclasses.asdict(point), "status": status}
            if status == "errored":
                row["error"] = failed.get(point.trial, "no finished checkpoint")
            rows.append(row)
    return {"trials": rows}


# ---------------------------------------------------------------- Figs 3-4


def default_manager(p: SweepPlan, outputs: list[TrialOutput]) -> tuple[Path, Any, str, str | None]:
    """(manager folder, env of the default setting, where it came from, its grid): the default-setting
    trial of ``eval.default_grid`` (then any grid), else a dedicated run trained once."""
    grid = p.config.eval.default_grid
    base = p.base_tier2
    env = base.env
    seed0 = base.tier2.seed

    def matches(o: TrialOutput) -> bool:
        pt = o.point
        return (pt.w, pt.vision_cost, pt.comm_cost) == (env.weight, env.vision_cost, env.comm_cost)

    ranked = sorted(
        (o for o in outputs if matches(o)),
        key=lambda o: (o.point.grid != grid, o.point.seed != seed0, o.point.seed, o.point.trial),
    )
    if ranked:
        o = ranked[0]
        local = Path(o.checkpoint.to_directory()) if "://" in str(o.checkpoint.path) else Path(o.checkpoint.path)
        return local / MANAGER_DIR, env, f"trial {o.point.trial} ({o.point.dirname})", o.point.grid
    out = Path(p.config.checkpoints).resolve() / p.profile / DEFAULT_TRIAL_DIR
    if not (out / TRIAL_FILE).is_file():
        point = TrialPoint("default", "default_00", env.weight, env.vision_cost, env.comm_cost, seed0)
        print(f"Figs 3-4: no trial at the default setting; training a manager for it -> {out}", flush=True)
        train_and_evaluate(point, p.trial_inputs(grid, {point.trial: base}), out)
    return out / MANAGER_DIR, env, f"dedicated run {out}", None


def _source_grid(p: SweepPlan, source: str) -> str | None:
    """The grid of a Figs 3-4 manager source ("trial weight_ratio_05 (...)"), None for a dedicated run;
    for manifests written before they recorded ``manager_grid``."""
    return next((g for g in p.config.grids if source.startswith(f"trial {g}_")), None)


def kept_default(p: SweepPlan) -> str | None:
    """The source of the previous Figs 3-4 evaluation in the results folder, when this run skips
    ``eval.default_grid`` and that evaluation played a manager of that grid with the same Tier I
    workers: it is kept, so Figs 3-4 do not depend on how a study was split over ``--grids`` runs
    (``--grids costs`` after the w grid would otherwise evaluate a costs-grid manager)."""
    grid = p.config.eval.default_grid
    files = [p.results / n for n in (MANIFEST_FILE, "games.csv", "steps.csv")]
    if grid in p.points or not all(f.is_file() for f in files):
        return None
    try:
        manifest = read_json(files[0])
    except ValueError:
        return None
    source = str(manifest.get("manager_source", ""))
    same_workers = Path(str(manifest.get("workers_checkpoint", ""))).resolve() == Path(p.workers).resolve()
    return source if same_workers and (manifest.get("manager_grid") or _source_grid(p, source)) == grid else None


def evaluate_default(p: SweepPlan, outputs: list[TrialOutput], fingerprint: str | None) -> pd.DataFrame:
    """All managers of ``eval.managers`` at the default setting -> games/steps/decisions."""
    manager_path, env, source, manager_grid = default_manager(p, outputs)
    check_workers(str(p.workers), fingerprint)
    cfg = p.base_tier2
    seed = p.config.eval.seed if p.config.eval.seed is not None else cfg.eval.seed
    workers = resolve_workers(str(p.workers), env)
    names = list(p.config.eval.managers)
    managers = {n: make_manager(n, checkpoint=manager_path, seed=seed) for n in names}
    t0 = time.time()
    games_df, steps_df = evaluate(managers, workers, env, p.config.eval.games, seed)
    decisions = games_df.attrs.get("decisions")
    # The rule tree, distilled from the learned manager's decisions once, then played on the
    # same held-out games as the others: games.csv and steps.csv are written once, with it.
    distilled = tree_mod.distil(
        None if decisions is None else {**vars(decisions), **decision_scalars(env)},
        missing=f"manager `learned` was not evaluated: {', '.join(names)}",
    )
    if distilled.manager is not None:
        tree_games, tree_steps = evaluate({"tree": distilled.manager}, workers, env, p.config.eval.games, seed)
        games_df = pd.concat([games_df, tree_games], ignore_index=True)
        steps_df = pd.concat([steps_df, tree_steps], ignore_index=True)
        names = [*names, "tree"]
    manifest = build_manifest(
        profile=p.profile,
        env=dataclasses.asdict(env),
        games=p.config.eval.games,
        seed=seed,
        managers=names,
        workers_checkpoint=str(p.workers),
        manager_checkpoint=str(manager_path),
        manager_source=source,
        manager_grid=manager_grid,
        wall_s=round(time.time() - t0, 2),
    )
    write_results(p.results, games_df, steps_df, manifest, decisions=decisions, env=env)
    tree_mod.save(p.results, distilled, p.results / DECISIONS_FILE)
    print(
        f"Figs 3-4: {len(names)} managers x {p.config.eval.games} games at w={env.weight:g}, "
        f"c_v={env.vision_cost:g}, c_c={env.comm_cost:g}; learned manager from {source}",
        flush=True,
    )
    return summarize(games_df)


# ---------------------------------------------------------------- the command


def run(
    p: SweepPlan,
    address: str | None = None,
    source: str = "",
    verbose: bool = False,
    ray_up: bool = False,
    dashboard: str | None = None,
) -> dict[str, Any]:
    """Everything after planning; the run's record (also written to results/<profile>/sweep.json).
    ``ray_up``: Ray is up already (a study of several draws; ``dashboard`` its URL), and the run
    uses it and leaves it up; otherwise the run starts its own and shuts it down.

    The console: the dashboard URL, then one line per stage (Tier I, each grid, Figs 3-4, the
    figures, the report) with progress lines and an ETA for Tier I (games) and the grids
    (trials), the TensorBoard command, and last the trials that failed for good."""
    t0 = time.time()
    timings: dict[str, Any] = {}  # wall seconds of each stage -> results/<profile>/timings.json
    url = dashboard if ray_up else start_ray(p, address, source)
    try:
        ts = time.time()
        ensure_tier1(p, verbose)
        timings["tier1_s"] = round(time.time() - ts, 1)  # ~0 when the checkpoint is reused
        fingerprint = workers_fingerprint(p.workers)
        print(f"Tier I fingerprint: {fingerprint}", flush=True)
        outputs: list[TrialOutput] = []
        errors: list[TrialFailure] = []
        grid_wall = {}
        for grid in p.points:
            tg = time.time()
            done, failed = collect(run_grid(p, grid, verbose))
            grid_wall[grid] = round(time.time() - tg, 1)
            outputs += done
            errors += failed
            # Nodes of this cluster (alive or dead) only: a resumed grid's earlier trials ran on
            # the nodes of an earlier Ray session.
            known = {n["NodeID"] for n in ray.nodes()} if ray.is_initialized() else set()
            nodes = {(o.info.get("node") or {}).get("node_id") for o in done} & known
            print(
                f"{grid}: {len(done)} finished, {len(failed)} errored, {grid_wall[grid]:.0f} s"
                f"{f' on {len(nodes)} nodes' if len(nodes) > 1 else ''}",
                flush=True,
            )
        tables = aggregate(outputs, previous=p.results, grids=set(p.points))
        summary, option_by_step, trial_games, units, curves = tables
        write_csv(p.results / "summary.csv", summary)
        write_csv(p.results / "option_by_step.csv", option_by_step)
        write_csv(p.results / "trial_games.csv", trial_games)
        write_csv(p.results / CURVES_FILE, curves)
        if len(units):
            write_csv(p.results / UNITS_FILE, units)
        write_json(
            p.results / TRIALS_FILE, trial_status(p, outputs, [(f.trial, f.error) for f in errors], previous=p.results)
        )
        fig3 = None
        ts = time.time()
        kept = kept_default(p)
        if kept:
            print(
                f"Figs 3-4: kept from the previous run (learned manager from {kept}); the "
                f"{p.config.eval.default_grid} grid did not run this time",
                flush=True,
            )
            games = pd.read_csv(p.results / "games.csv")
            fig3 = summarize(games)
        elif outputs or p.config.eval.default_grid not in p.points:
            fig3 = evaluate_default(p, outputs, fingerprint)
        timings["eval_fig3_4_s"] = round(time.time() - ts, 1)
    finally:
        if not ray_up:
            ray.shutdown()

    # Every table is written: the figures once, then the report once.
    tf = time.time()
    figures = draw_figures(p.results)
    timings["figures_s"] = round(time.time() - tf, 1)
    print(f"figures: {len({Path(f).stem for f in figures})} figures (PNG + PDF) -> {p.results / 'figures'}", flush=True)
    ts = time.time()
    report, _ = write_report(p.results, draw_figures=False)
    timings["report_s"] = round(time.time() - ts, 1)
    print(f"report: {report}", flush=True)
    record = {
        "profile": p.profile,
        "trials": p.num_trials,
        "finished": len(outputs),
        "errored": [dataclasses.asdict(e) for e in errors],
        "grid_wall_s": grid_wall,
        "trial_nodes": trial_records(outputs),
        "wall_s": round(time.time() - t0, 1),
        "dashboard": url,
        "storage_path": p.storage_path,
        "experiments": {g: p.experiment_name(g) for g in p.points},
        "workers": str(p.workers),
        "workers_fingerprint": fingerprint,
        "figures": [str(f) for f in figures],
        "report": str(report),
    }
    record["tensorboard"] = tensorboard_command(p)
    write_json(p.results / "sweep.json", record)
    timings_path = p.results / TIMINGS_FILE
    write_json(
        timings_path,
        merge_timings(
            read_json(timings_path) if timings_path.is_file() else None,
            {
                **timings,
                "grids_s": grid_wall,
                "experiments": record["experiments"],
                "study_keys": {g: p.study_key(g) for g in p.points},
                "total_s": record["wall_s"],
            },
            kept_fig3_4=bool(kept),
        ),
    )
    if fig3 is not None:
        print(fig3.round(2).to_string())
    print(f"summary: {p.results / 'summary.csv'} ({len(summary)} rows)")
    print(f"learning curves: {record['tensorboard']}  (pip install tensorboard)")
    print(f"sweep done in {record['wall_s']:.0f} s", flush=True)
    if errors:
        raise SweepError(errors)
    return record


def with_concurrency(p: SweepPlan, max_concurrent_trials: int | None) -> SweepPlan:
    """``p`` with ``--max-concurrent-trials`` over ``tune.max_concurrent_trials`` (0: no limit,
    as many trials as the cluster's CPUs hold; None: the config's value). Not part of the
    experiment names: a rerun with another value resumes the same experiments."""
    if max_concurrent_trials is None:
        return p
    if max_concurrent_trials < 0:
        raise ValueError(
            f"`--max-concurrent-trials` = {max_concurrent_trials} must be >= 0 (0: as many as the cluster's CPUs allow)"
        )
    tune_settings = dataclasses.replace(p.config.tune, max_concurrent_trials=max_concurrent_trials or None)
    return dataclasses.replace(p, config=dataclasses.replace(p.config, tune=tune_settings))


def with_bundle_size(p: SweepPlan, bundle_size: int | None) -> SweepPlan:
    """``p`` with ``--bundle-size`` over ``tune.bundle_size`` (None: the config's value). Bundles
    of another size are other Tune trials, so the experiments are new ones (a cluster with a CPU
    per setting runs them fastest at 1)."""
    if bundle_size is None:
        return p
    if bundle_size < 1:
        raise ValueError(f"`--bundle-size` = {bundle_size} must be >= 1 (1: one setting per trial)")
    tune_settings = dataclasses.replace(p.config.tune, bundle_size=bundle_size)
    return dataclasses.replace(p, config=dataclasses.replace(p.config, tune=tune_settings))


def keep_curves(p: SweepPlan) -> None:
    """A finished study without ``curves.csv`` (it finished before results kept the training
    curves) gets it from its trials' checkpoints in local Tune storage."""
    if (p.results / CURVES_FILE).is_file() or "://" in p.storage_path:
        return
    curves = curves_in_storage([Path(p.storage_path) / p.experiment_name(g) for g in p.points])
    if len(curves):
        keys = ["grid", "trial", "games"]
        write_csv(p.results / CURVES_FILE, curves.sort_values(keys).reset_index(drop=True)[list(CURVE_COLUMNS)])


def main(args: argparse.Namespace) -> dict[str, Any]:
    """``rayso sweep``: the study at each training draw (``--draws`` or ``tier1.draws``; 1: the
    profile's own study), every plan validated before anything runs; with more than one draw,
    their missing workers trained at once, each draw's unfinished study run, and the study of
    all draws written and judged across them (``rayso.sweep.draws``). The record of the last
    study run."""
    # Our trials checkpoint once each; Tune's warning about frequent experiment snapshots is noise.
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "0")
    if not args.verbose:
        # Tune's legacy console is silent at verbosity 0; its new one still prints a box per
        # experiment and a TensorBoard hint at a driver-side staging folder. rayso prints its own.
        os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    t0 = time.time()
    plans = draw_plans(args.draws, args.draw, lambda draw: make_plan(args, draw))
    published: list[int] = []  # draws whose studies were published elsewhere and are taken as they are
    if args.published:
        plans, published = take_published(plans, Path(args.published))
    for p in plans:
        print(describe(p, published=p.draw in published), flush=True)
    address, source = address_source(args.address)
    if address:
        check_reachable(address, source, plans[0].config.ray.connect_timeout_s)
    for p in plans:
        validate(p)
    errors: list[str] = []
    record: dict[str, Any] = {}
    verbose = args.verbose
    missing = missing_workers(plans) if len(plans) > 1 else []
    # Several missing draws train at once on one Ray, and each draw's study runs on it as soon as
    # its workers are out; one missing draw trains its own in its study, as a one-draw study does.
    background, url = None, None
    if len(missing) > 1:
        url = start_ray(plans[0], address, source)
        background = BackgroundWorkers(plans, missing, verbose)
    kept: list[int] = []  # draws whose finished studies this run took as they were
    try:
        for p in plans:
            if background is not None and p in missing:
                background.wait(p)
            if p.draw in published:
                print(f"draw {p.draw}: its study is published at {p.results}; kept", flush=True)
                kept.append(p.draw)
                continue
            if len(plans) > 1 and finished(p):
                print(f"draw {p.draw}: its study {p.results} has finished; kept", flush=True)
                kept.append(p.draw)
                keep_curves(p)
                continue
            try:
                record = run(p, address, source, verbose=verbose, ray_up=background is not None, dashboard=url)
            except SweepError as err:
                errors += err.lines()
        if background is not None:
            background.join()
    finally:
        if background is not None:
            ray.shutdown()
    if len(plans) > 1 and not errors:
        run_times = {"total_s": round(time.time() - t0, 1), "draws_trained": [p.draw for p in missing]}
        if background is not None:  # the draws' Tier I trained together: one time for all of them
            run_times["tier1_train_s"] = background.wall_s
        write_combined(plans, {**run_times, "draws_kept": kept, "draws_published": published})
    if errors:
        sys.stdout.flush()
        for line in errors:
            print(f"rayso sweep: error: {line}", file=sys.stderr, flush=True)
        raise SystemExit(1) from None
    return record


def take_published(plans: list[SweepPlan], folder: Path) -> tuple[list[SweepPlan], list[int]]:
    """``--published``: each draw whose study has not finished here, taken from ``folder`` where
    ``rayso results`` published it (``rayso.sweep.draws.published_draw``): its study as it is, or
    its workers alone, over which its study then runs. The plans, and the draws taken whole."""
    if not folder.is_dir():
        raise ValueError(f"`--published` folder `{folder}` does not exist")
    out, whole = [], []
    for p in plans:
        found = None if finished(p) else published_draw(p, folder)
        if found is None:
            out.append(p)
            continue
        q, study = found
        source = f"its study from {q.results}" if study else f"its workers from {q.workers}"
        print(f"draw {p.draw}: {source}", flush=True)
        out.append(q)
        if study:
            whole.append(p.draw)
    return out, whole


def claim_line(claim: dict, draws: int) -> str:
    """One console line of a claim judged across ``draws`` (heuristics.json's entry): its verdict
    and each judged condition's mean [CI] against its limit ("nan" where a condition has none)."""
    g = lambda x: f"{x:.3g}" if isinstance(x, (int, float)) else "nan"  # noqa: E731 (JSON null: no CI)
    judged = [k for k in (claim.get("details") or {}).get("conditions", {}).values() if k.get("role") == "judged"]
    numbers = "; ".join(
        f"{k.get('label', k.get('name'))} {g(k.get('mean'))} [{g(k.get('ci_low'))}, {g(k.get('ci_high'))}] "
        f"{k.get('op', '')} {k.get('limit', '')}".rstrip()
        for k in judged
    )
    return f"claim {claim['id']}: {claim['status']} across {draws} draws" + (f": {numbers}" if numbers else "")


# A draw's own timings.json, in the study's: tier1_s is its Tier I stage (the training, when the
# draw trained its workers in its own study), tier1_train_s its workers' training in a run of draws.
DRAW_STAGES = ("total_s", "tier1_s", "tier1_train_s", "grids_s", "eval_fig3_4_s")


def draw_timings(plans: list[SweepPlan]) -> list[dict[str, Any]]:
    """Each draw's own study, timed by its own timings.json (the runs that built it, its Tier I
    training and its grids), so the study of all draws says what each draw cost, also a draw that
    an earlier run finished and this one kept."""
    out = []
    for p in plans:
        path = p.results / TIMINGS_FILE
        own = read_json(path) if path.is_file() else {}
        out.append({DRAW: p.draw, "study": p.results.name, **{k: own[k] for k in DRAW_STAGES if k in own}})
    return out


def write_combined(plans: list[SweepPlan], run: dict[str, Any]) -> None:
    """The study of all draws (``rayso.sweep.draws.combine``), its figures, its report across
    draws and its timings.json: ``run`` (this invocation's wall seconds, the draws whose workers
    it trained and those whose finished studies it kept, each timed in its own timings.json)
    appended to the earlier runs that built it, with their total."""
    out = combine(plans)
    draw_figures(out)
    report, _ = write_report(out, draw_figures=False)
    path = out / TIMINGS_FILE
    runs = [*(read_json(path)["runs"] if path.is_file() else []), run]
    total = round(sum(r["total_s"] for r in runs), 1)
    write_json(path, {"runs": runs, "total_s": total, "draws": len(plans), "draw_studies": draw_timings(plans)})
    claims = read_json(out / "heuristics.json")["claims"]
    print(f"{len(plans)} draws -> {out}; report: {report}", flush=True)
    for c in claims:
        print(f"  {claim_line(c, len(plans))}", flush=True)


def make_plan(args: argparse.Namespace, draw: int = 0) -> SweepPlan:
    """The plan of ``args`` at training ``draw`` (0: the profile's own study)."""
    return with_bundle_size(
        with_concurrency(
            plan(
                args.profile,
                args.config,
                args.grids,
                args.storage_path,
                args.workers,
                draw=draw,
            ),
            args.max_concurrent_trials,
        ),
        args.bundle_size,
    )
