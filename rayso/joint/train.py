"""The joint run's RLlib config and export: Tier I's Tune run of draws, another kind of it.

``train_draws(j1s, j2, budget, outs)`` trains one joint run per draw (the joint configs of
``rayso.joint.budget.joint_configs``, from the two-tier study's Tier I config per draw, with
``tier1.mode: joint``, and its Tier II config at the manager's setting) as Tier I trains its
draws (``rayso.tier1.train.train_draws``: concurrent Tune trials, resumed from their
checkpoints). Each draw's folder gets what Tier I writes (the
workers, ``workers.json``, ``tier1_eval.json``, last) and the manager as a Tier II checkpoint
under ``joint_manager/`` (``manager/`` and ``tier2.json``: the joint config, the budget, the
counts and the training curve), which a study's trial at the joint setting evaluates as its
learned manager.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from rayso.common.io import write_json
from rayso.joint.algorithm import MANAGER_ID, JointConfig, JointDDPG
from rayso.joint.budget import JointBudget
from rayso.joint.env_runner import JointEnvRunner, manager_seed
from rayso.tier1.config import Tier1Config
from rayso.tier1.train import RunKind, build_ddpg_config
from rayso.tier1.train import train_draws as tier1_train_draws
from rayso.tier2.config import Tier2Config
from rayso.tier2.managers import RUN_INFO
from rayso.tier2.train import _save_module, member_module, run_info

JOINT_MANAGER = "joint_manager"  # in a joint run's workers folder: its manager, a Tier II checkpoint


def build_joint_config(j1: Tier1Config, j2: Tier2Config, budget: JointBudget) -> JointConfig:
    """The joint run's RLlib config: Tier I's for the workers (``j1``, the joint budget applied),
    ``JointEnvRunner``, the manager's Tier II config ``j2`` and the ``budget``."""
    config = build_ddpg_config(j1, base=JointConfig(), runner=JointEnvRunner)
    config.joint_manager = j2.to_dict()
    config.joint_budget = budget.record()
    return config


def joint_kind(j2: Tier2Config, budget: JointBudget) -> RunKind:
    """Tier I's Tune run as the joint run: ``JointDDPG``, and the manager exported beside the workers."""

    def extra(algo: JointDDPG, cfg: Tier1Config, out: Path, metrics: dict) -> None:
        export_manager(algo, j2, budget, out, float(metrics.get("time_total_s", 0.0)))

    return RunKind(algo=JointDDPG, build=lambda j1: build_joint_config(j1, j2, budget), extra=extra)


def export_manager(algo: JointDDPG, j2: Tier2Config, budget: JointBudget, out: Path, train_s: float) -> Path:
    """The joint manager as a Tier II checkpoint: ``out/joint_manager/{manager/, tier2.json}``;
    ``train_s``: the run's training time (both learners: the workers' and the manager's)."""
    folder = Path(out) / JOINT_MANAGER
    folder.mkdir(parents=True, exist_ok=True)
    _save_module(member_module(j2, [algo.manager.module[MANAGER_ID]]), folder)
    seed = manager_seed(algo.config.seed or 0)
    cfg = dataclasses.replace(j2, tier2=dataclasses.replace(j2.tier2, seed=seed))
    curve = algo.curve
    info = run_info(
        cfg, out, curve[-1]["games"] if curve else 0, train_s, {}, curve,
        joint={"budget": budget.record(), "rounds": algo.counts["rounds"], "worker_updates": algo.updates_made,
               "manager_updates": algo.counts["manager_updates"]},
    )  # fmt: skip
    write_json(folder / RUN_INFO, info)
    return folder


def train_draws(
    j1s: Sequence[Tier1Config],
    j2: Tier2Config,
    budget: JointBudget,
    outs: Sequence[str | Path],
    storage_path: str | Path | None = None,
    verbose: int = 1,
    callbacks: list | None = None,
    name: str | None = None,
) -> list[Path]:
    """One joint run per draw (module docstring): ``j1s`` the draws' joint Tier I configs and
    ``j2`` the manager's, with their ``budget`` (``rayso.joint.budget.joint_configs``)."""
    return tier1_train_draws(list(j1s), outs, storage_path, verbose, callbacks, name, kind=joint_kind(j2, budget))
