"""``rayso search --config tune_configs/search/<name>.yaml``: the Tune experiment and its report.

search YAML (validated: unknown key, bad range -> one line, exit 2, before Ray starts)
  -> local Ray (``concurrency`` CPUs) or the cluster of --address / RAY_ADDRESS
  -> Tune: one function trial per sample (rayso.search.trainable), ASHA on the held-out metric
     the trial reports every ``report_every`` games, Optuna or Tune's random/grid search
  -> rerun of the same search restores it (``Tuner.restore``): finished and ASHA-stopped trials
     are kept, the unfinished ones start again
  -> results/search/<name>/trials.csv, metric_by_key.png, best.yaml (printed)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path

import pandas as pd
import ray
from ray import tune
from ray.tune.schedulers import ASHAScheduler, FIFOScheduler
from ray.tune.search import BasicVariantGenerator, ConcurrencyLimiter
from ray.tune.search.optuna import OptunaSearch
from ray.tune.search.sample import Domain  # noqa: F401  (Tune imported before the trials)

from rayso.common.config import load_yaml, require
from rayso.common.faults import kill_switch
from rayso.search.config import SearchConfig, load_search
from rayso.search.report import write_report
from rayso.search.trainable import trial
from rayso.tier2.manager_env import RANDOM_INIT, SCRIPTED


def _data(search: SearchConfig, raw: dict) -> dict:
    """The YAML mapping a trial rebuilds its config from (a tier2 workers path made absolute:
    trials run in their own folders)."""
    data = dict(raw)
    w = data.get("workers")
    if w and w not in (*SCRIPTED, RANDOM_INIT):
        data["workers"] = str(Path(w).resolve())
    return data


def tuner_for(search: SearchConfig, data: dict):
    s = search.settings
    # The search's own mapping rides along as a constant parameter (not in the searched space).
    trainable = tune.with_resources(
        tune.with_parameters(trial, search_data={"name": search.name, "data": data}), {"cpu": 1}
    )
    path = search.experiment_path
    if tune.Tuner.can_restore(path):
        print(f"search `{search.name}`: resuming {path} (finished trials are kept)", flush=True)
        return tune.Tuner.restore(path, trainable=trainable, resume_unfinished=True, resume_errored=True)
    if s.scheduler.type == "asha":
        scheduler = ASHAScheduler(
            time_attr="games",
            max_t=search.budget_games,
            grace_period=s.scheduler.grace_period * s.report_every,
            reduction_factor=s.scheduler.reduction_factor,
        )
    else:
        scheduler = FIFOScheduler()

    # List values travel as JSON strings (Dimension.tune); Tune's points are flat dotted keys.
    points = [{k: json.dumps(v) if isinstance(v, list) else v for k, v in p.items()} for p in s.points_to_evaluate]
    search_alg = BasicVariantGenerator(points_to_evaluate=points) if points else None
    if s.search_alg == "optuna":
        search_alg = ConcurrencyLimiter(
            OptunaSearch(seed=s.seed, points_to_evaluate=points or None), max_concurrent=s.concurrency
        )
    space = {d.key: d.tune() for d in search.dims}
    print(
        f"search `{search.name}`: {s.num_samples} samples x {len(search.dims)} keys "
        f"({s.search_alg}, {s.scheduler.type}), {search.budget_games} games per full trial, "
        f"report every {s.report_every} games on {s.eval_games} held-out games -> {path}",
        flush=True,
    )
    return tune.Tuner(
        trainable,
        param_space=space,
        tune_config=tune.TuneConfig(
            metric=s.metric,
            mode=s.mode,
            num_samples=s.num_samples,
            scheduler=scheduler,
            search_alg=search_alg,
            max_concurrent_trials=s.concurrency,
            time_budget_s=s.time_budget_s or None,
        ),
        run_config=tune.RunConfig(
            name=Path(path).name,
            storage_path=str(Path(path).parent),
            verbose=1,
            failure_config=tune.FailureConfig(max_failures=0),
            callbacks=kill_switch(path),
        ),
    )


def run(search: SearchConfig, raw: dict, address: str | None = None, report_only: bool = False):
    """Fit (or resume) the search; writes the report and returns (frame, best block).
    ``report_only``: no trial runs; the report of the experiment as it stands."""
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "1")
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(
                address="local", num_cpus=search.settings.concurrency, include_dashboard=False, log_to_driver=False
            )
    if report_only:
        if not tune.Tuner.can_restore(search.experiment_path):
            raise ValueError(f"search `{search.name}` has no experiment at {search.experiment_path} to report")
        results = tuner_for(search, _data(search, raw)).get_results()
    else:
        results = tuner_for(search, _data(search, raw)).fit()
    return write_report(search, results)


def main(args: argparse.Namespace) -> None:

    search = load_search(args.config)  # ValueError -> one line, exit 2 (rayso.cli)
    raw = load_yaml(args.config)
    if args.time_budget_s is not None:
        require(args.time_budget_s >= 0, "--time-budget-s", f"must be >= 0, got {args.time_budget_s}")
        search = dataclasses.replace(
            search, settings=dataclasses.replace(search.settings, time_budget_s=args.time_budget_s)
        )
    frame, block = run(
        search,
        raw,
        address=args.address or os.environ.get("RAY_ADDRESS"),
        report_only=args.report_only,
    )
    s = search.settings
    out = search.results_dir
    shown = [c for c in frame.columns if c not in ("env_steps", "reports")]

    with pd.option_context("display.width", 200, "display.max_columns", 40, "display.precision", 4):
        print(frame[shown].to_string(index=False))
    print(
        f"{len(frame)} trials ({int(frame['stopped_early'].sum()) if len(frame) else 0} stopped early by ASHA) "
        f"-> {out / 'trials.csv'}, {out / 'metric_by_key.png'}"
    )
    if block:
        print(f"best config ({s.metric}, {s.mode}); paste under `profiles:` in tune_configs/{s.stage}.yaml:")
        print(block)
