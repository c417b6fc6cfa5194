"""One search trial: train the stage at the sampled config and report a held-out metric every K games.

``config`` (from Tune) holds the sampled dotted values; ``search_data`` the search YAML's mapping.
Every ``report_every`` games the trial plays ``eval_games`` held-out games and calls
``tune.report`` with ``games`` (ASHA's time unit), ``env_steps``, ``wall_s`` and the metrics:

* tier1: the learned workers' regret under each static option, their mean (``mean_regret``, the
  objective: a worker the manager switches must be good under every option) and the resource
  values ``value_<o> = regret_none - regret_<o>`` and ``calibration``, the smallest value/price
  ratio over vision and both (``rayso.tier1.resource_value``);
* tier2: the learned manager's ``score`` (regret + w cost), ``regret``, ``cost`` and the
  random manager's score on the same games.

Trials keep no checkpoint: a trial cut by a driver crash restarts from scratch on resume, a
finished (or ASHA-stopped) one is kept.
"""

from __future__ import annotations

import copy
import tempfile
import time
from collections.abc import Mapping
from typing import Any

import torch
from ray import tune

from rayso.common.schema import OPTIONS
from rayso.search.config import SearchConfig, from_data, sampled_value
from rayso.tier1.modules import module_ids, policy_mapping
from rayso.tier1.resource_value import calibration, mean_regret, resource_table
from rayso.tier1.train import build_ddpg_config, run_counters
from rayso.tier1.workers import FrozenWorkers
from rayso.tier2.evaluate import play
from rayso.tier2.manager_env import resolve_workers, single_thread_torch
from rayso.tier2.managers import LearnedManager, RandomManager
from rayso.tier2.train import train_members, workers_spec


def sampled(search: SearchConfig, config: Mapping[str, Any]) -> dict[str, Any]:
    return {d.key: sampled_value(search, d.key, config[d.key]) for d in search.dims}


def _learner_modules(algo, mids):
    """Copies of the learner's current modules (the env runner's may lag one sync behind)."""
    learner = getattr(algo.learner_group, "_learner", None)
    out = {}
    for mid in mids:
        module = learner.module[mid] if learner is not None else algo.get_module(mid)
        out[mid] = copy.deepcopy(module)
    return out


def tier1_report(algo, cfg, games: int, seed: int) -> dict[str, float]:

    mids = module_ids(cfg.env, cfg.tier1.shared)
    workers = FrozenWorkers(_learner_modules(algo, mids), policy_mapping(cfg.env, cfg.tier1.shared), cfg.env)
    table = resource_table(workers, cfg.env, games, seed, references=False, cis=False)
    row = table["rows"]["learned"]
    out = {"mean_regret": mean_regret(row), "calibration": calibration(row, table["price"])}
    out.update({f"regret_{o}": row["regret"][o] for o in OPTIONS})
    out.update({f"value_{o}": row["value"][o] for o in OPTIONS[1:]})
    return out


def run_tier1(search: SearchConfig, values: Mapping[str, Any]) -> None:

    s = search.settings
    cfg = search.trial_config(values)
    algo = build_ddpg_config(cfg).build_algo()
    t0, budget, next_report = time.time(), cfg.tier1.games, s.report_every
    try:
        while True:
            games, steps = run_counters(algo.train())
            if games >= next_report or games >= budget:
                metrics = tier1_report(algo, cfg, s.eval_games, cfg.eval.seed)
                tune.report({"games": games, "env_steps": steps, "wall_s": round(time.time() - t0, 1), **metrics})
                next_report = (games // s.report_every + 1) * s.report_every
            if games >= budget:
                break
    finally:
        algo.stop()


def run_tier2(search: SearchConfig, values: Mapping[str, Any]) -> None:
    """A Tier II trial of the search: the Tier II run (``rayso.tier2.train.train_members``, one
    member), its learned manager scored on held-out games every ``report_every`` games."""
    s = search.settings
    cfg = search.trial_config(values)
    spec = workers_spec(s.workers)
    workers = resolve_workers(spec, cfg.env, cfg.tier2.workers_seed)
    single_thread_torch()
    w = cfg.env.weight

    def score(manager) -> tuple[float, float, float]:
        _, regret, cost, _ = play(manager, workers, cfg.env, s.eval_games, cfg.eval.seed)
        r, c = regret.sum(axis=0), cost.sum(axis=0)
        return float((r + w * c).mean()), float(r.mean()), float(c.mean())

    random_score = score(RandomManager(cfg.eval.seed))[0]
    t0, budget, next_report = time.time(), cfg.tier2.games, [s.report_every]

    def on_result(row: Mapping[str, Any]) -> None:
        games = row["games"]
        if games >= next_report[0] or games >= budget:
            sc, r, c = score(LearnedManager(row["manager"](0)))
            tune.report({"games": games, "env_steps": row["env_steps"], "wall_s": round(time.time() - t0, 1),
                         "score": sc, "regret": r, "cost": c, "random_score": random_score})  # fmt: skip
            next_report[0] = (games // s.report_every + 1) * s.report_every

    with tempfile.TemporaryDirectory(prefix="rayso_search_") as tmp:  # the search keeps no manager
        train_members([cfg], spec, [tmp], on_result=on_result)


def trial(config: dict[str, Any], search_data: Mapping[str, Any]) -> None:
    """The Tune function trainable (``search_data``: the search's name and YAML mapping)."""
    torch.set_num_threads(1)  # one CPU per trial; torch's pool would spin against the others
    search = from_data(search_data["name"], search_data["data"])
    values = sampled(search, config)
    (run_tier1 if search.settings.stage == "tier1" else run_tier2)(search, values)
