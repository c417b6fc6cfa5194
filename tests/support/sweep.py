"""Shared by the sweep tests: a tiny Tier I checkpoint and a tiny sweep config.

The Tier I checkpoint holds untrained actors with the Tier I architecture, saved exactly as
``rayso.tier1`` saves trained ones (one RLModule checkpoint per worker + ``workers.json``), so the
sweep restores them through the real ``load_workers`` path. The sweep config is a copy of
``tune_configs/`` with Tier II budgets of a few seconds and few evaluation games.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]

# Tier II at a budget of seconds: one RLlib iteration (200 games) on 16 worlds, tiny replay.
TINY_TIER2 = {
    "tier2": {"games": 200, "num_envs": 16},
    "dqn": {
        "hiddens": [32, 32],
        "learning_starts": 500,
        "batch_size": 32,
        "buffer_size": 5000,
        "training_intensity": 1.0,
        "epsilon_games": 100,
        "target_update_steps": 500,
    },
}
TINY_EVAL_GAMES = 40
# Tier I at a budget of seconds, for the sweeps that train their own workers (tiny nets, 4 games).
TINY_TIER1 = {
    "tier1": {"games": 4, "num_envs": 2, "checkpoint_games": 4, "torch_threads": 1},
    "ddpg": {
        "actor_hiddens": [16],
        "critic_hiddens": [16],
        "batch_size": 32,
        "learning_starts": 100,
        "initial_random_steps": 50,
        "updates_per_step": 0.05,
    },
    "eval": {"games": 20},
}


def make_tiny_workers(out: Path, seed: int = 0) -> Path:
    """An untrained Tier I checkpoint at ``out`` (default 3 agents, 3 landmarks)."""
    import torch

    from rayso.env.config import EnvConfig
    from rayso.tier1.modules import module_ids, policy_mapping, worker_module_spec
    from rayso.tier1.workers import write_manifest

    env = EnvConfig()
    torch.manual_seed(seed)
    modules = {}
    for mid in module_ids(env, False):
        path = out / "modules" / mid
        worker_module_spec(env).build().save_to_path(str(path))
        modules[mid] = path
    write_manifest(out, env, policy_mapping(env, False), modules)
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_tiny_config(
    root: Path,
    workers: Path,
    *,
    weights=(1.0,),
    cost_pairs=((0.5, 0.1),),
    costs_w=1.0,
    fail_attempts=None,
    max_failures=1,
    dashboard_port=None,
    profile="tiny",
    bundle_size=1,
    kill_attempts=None,
    kill_in_training=None,
    checkpoint_every_s=None,
    grid_tier2=None,
    tier1_overrides=None,
    tier1_profile="quick",
    grids=("weight_ratio", "costs"),
) -> Path:
    """``root/configs/sweep.yaml`` + grid YAMLs with one ``profile``; every output under ``root``.
    ``costs_w``: the w of the costs grid's trials. ``workers`` None: the sweep trains its own
    Tier I (``tier1_profile``, default quick, with ``tier1_overrides``) into the default folder;
    ``grids``: the grids the sweep runs; ``grid_tier2``: grid -> its Tier II overrides."""
    cfg_dir = root / "configs"
    cfg_dir.mkdir(parents=True, exist_ok=True)
    sweep = {
        "defaults": {
            "grids": list(grids),
            "results": str(root / "results"),
            "checkpoints": str(root / "checkpoints"),
            "tier1": {
                "profile": tier1_profile,
                "workers": None if workers is None else str(workers),
                "overrides": dict(tier1_overrides or {}),
            },
            "tier2": {"profile": "quick", "overrides": TINY_TIER2},
            "eval": {"games": TINY_EVAL_GAMES},
            "ray": {"num_cpus": 2, "dashboard_port": dashboard_port or free_port()},
            "tune": {
                "cpus_per_trial": 1,
                "max_concurrent_trials": 1,
                "max_failures": max_failures,
                "verbose": 0,
                "fail_attempts": dict(fail_attempts or {}),
                **({"bundle_size": bundle_size} if bundle_size != 1 else {}),
                **({"kill_attempts": dict(kill_attempts)} if kill_attempts else {}),
                **({"kill_in_training": dict(kill_in_training)} if kill_in_training else {}),
                "checkpoint_every_s": checkpoint_every_s,
            },
        },
        "profiles": {profile: {}},
    }
    (cfg_dir / "sweep.yaml").write_text(yaml.safe_dump(sweep))
    grids = {
        "weight_ratio": {"w": list(weights), "cost_pairs": [[0.2, 0.1]], "seeds": [0]},
        "costs": {"w": [costs_w], "cost_pairs": [list(p) for p in cost_pairs], "seeds": [0]},
    }
    for name, tier2 in (grid_tier2 or {}).items():
        grids[name]["tier2"] = tier2
    for name, grid in grids.items():
        (cfg_dir / f"{name}.yaml").write_text(yaml.safe_dump({"defaults": grid, "profiles": {profile: {}}}))
    return cfg_dir / "sweep.yaml"


def sweep_command(config: Path, profile: str = "tiny", *extra: str) -> list[str]:
    return [sys.executable, "-m", "rayso.cli", "sweep", "--profile", profile, "--config", str(config), *extra]


# Set by the process (a test that ran `rayso search` in-process sets Tune's new console on), not
# by the sweep under test: a sweep subprocess starts without them, as from a user's shell.
LEAKED_VARS = ("RAY_ADDRESS", "RAY_AIR_NEW_OUTPUT")


def sweep_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in LEAKED_VARS}
    env["PYTHONUNBUFFERED"] = "1"
    return env


def run_sweep(config: Path, profile: str = "tiny", *extra: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        sweep_command(config, profile, *extra),
        cwd=REPO,
        env=sweep_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
