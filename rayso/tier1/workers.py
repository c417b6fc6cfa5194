"""Frozen Tier I workers: the trained DDPG actors as one batched, numpy-in numpy-out policy.

A Tier I run writes ``<out>/workers.json`` beside RLlib's own algorithm checkpoint (an inference
folder of published actors, ``actors.py``, has the same manifest with ``"format": "inference"``)::

    {"env": {...EnvConfig...}, "policy_mapping": {"agent_0": "worker_0", ...},
     "modules": {"worker_0": "<path of the RLModule checkpoint, relative to <out>>", ...}}

``load_workers(out)`` restores each module alone with ``RLModule.from_checkpoint`` (actor
only, no critic) and maps agents to modules by the same policy mapping as in Tier I. The
workers are then part of the manager's environment: one forward per module per step over
all B worlds, never trained again. A folder of scripted workers (``tier1.mode: coordinated``)
names its script (``"script"``) and holds no modules; ``load_workers`` returns the script.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
from ray.rllib.core.rl_module.rl_module import RLModule

from rayso.common.config import to_dict
from rayso.common.io import write_json
from rayso.common.schema import WORKERS_MANIFEST as MANIFEST  # the checkpoint's manifest
from rayso.env.config import EnvConfig
from rayso.tier1.actors import ACTORS_DIR, FORMAT, load_actors, save_actor
from rayso.tier1.modules import module_ids, policy_mapping, worker_module_spec
from rayso.tier1.scripted import CoordinatedWorkers, GreedyWorkers, scripted_workers

# Rows per actor forward. Tier II plays K x 64 worlds of N workers in one step: at N = 24 and
# K = 6 one forward over all 9,216 views spills the caches (a set worker expands each view into
# its entities); in chunks of 512 rows the same actions (the published set workers': bit for
# bit) come 3x faster (Tier II's sampling at N = 24, K = 6: 42 -> 29 ms a game per setting).
FORWARD_ROWS = 512


class FrozenWorkers:
    """``workers(obs)``: obs (B, N, D) -> greedy actions (B, N, 2) in [-1, 1]."""

    def __init__(self, modules: Mapping[str, torch.nn.Module], policy_mapping: Mapping[str, str], env: EnvConfig):
        self.env = env
        self.modules = dict(modules)
        self.policy_mapping = dict(policy_mapping)
        agents = [f"agent_{i}" for i in range(env.num_agents)]
        missing = [a for a in agents if self.policy_mapping.get(a) not in self.modules]
        if missing:
            raise ValueError(f"no worker module for `{missing[0]}` in the policy mapping")
        # Agents that share a module are stacked into one forward pass.
        self._groups: list[tuple[object, list[int]]] = []
        for mid, module in self.modules.items():
            idx = [i for i, a in enumerate(agents) if self.policy_mapping[a] == mid]
            if idx:
                module.eval()
                self._groups.append((module, idx))

    @torch.no_grad()
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        B, N, D = obs.shape
        actions = np.empty((B, N, 2), dtype=np.float32)
        x = torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32))
        for module, idx in self._groups:
            # (B, k, D) -> (B*k, D) -> actor, FORWARD_ROWS rows at a time -> (B, k, 2)
            rows = x[:, idx].reshape(-1, D).split(FORWARD_ROWS)
            a = torch.cat([module.actor(chunk) for chunk in rows])
            actions[:, idx] = a.reshape(B, len(idx), -1).numpy()
        return actions

    @classmethod
    def random_init(cls, env: EnvConfig, seed: int = 0, shared: bool = False) -> FrozenWorkers:
        """Untrained actors with DDPG's default architecture, the paper's (for tests and smoke runs)."""
        torch.manual_seed(seed)
        modules = {mid: worker_module_spec(env).build() for mid in module_ids(env, shared)}
        return cls(modules, policy_mapping(env, shared), env)


def write_manifest(
    out: Path,
    env: EnvConfig,
    policy_mapping: Mapping[str, str],
    modules: Mapping[str, Path],
    training: Mapping | None = None,
    script: str | None = None,
) -> Path:
    """``workers.json``: the env, which module plays which agent, where each module lies and, for
    a trained checkpoint, ``training``: the record of the config that trained it and its
    fingerprint (``{"config": ..., "fingerprint": ...}``). ``script``: the workers are that
    scripted policy (``rayso.tier1.scripted``), with no modules."""
    out = Path(out)
    manifest = {
        "env": to_dict(env),
        **({"script": script} if script else {}),
        "policy_mapping": dict(policy_mapping),
        "modules": {mid: str(Path(p).resolve().relative_to(out.resolve())) for mid, p in modules.items()},
    }
    if training is not None:
        manifest["training"] = dict(training)
    return write_json(out / MANIFEST, manifest)


def workers_env(path: str | Path) -> EnvConfig:
    """The world a Tier I checkpoint's workers were trained in (its ``workers.json``);
    ``ValueError`` naming the file if it is unreadable."""
    manifest = Path(path) / MANIFEST
    try:
        return EnvConfig.from_dict(json.loads(manifest.read_text())["env"])
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"`{manifest}` holds no readable `env` ({type(err).__name__}: {err})") from None


def training_record(path: str | Path) -> dict | None:
    """The ``training`` entry of a Tier I checkpoint's ``workers.json`` (None if it has none)."""
    try:
        return json.loads((Path(path) / MANIFEST).read_text()).get("training")
    except (OSError, json.JSONDecodeError, AttributeError):
        return None


def load_workers(path: str | Path) -> FrozenWorkers | GreedyWorkers | CoordinatedWorkers:
    """Restore the frozen workers of a Tier I run folder, or the script it names (or fail naming
    what is wrong)."""
    path = Path(path).resolve()  # RLlib restores modules from absolute paths only
    manifest = path / MANIFEST
    if not manifest.is_file():
        raise ValueError(f"Tier I checkpoint `{path}` has no {MANIFEST} (missing or not a Tier I run)")
    try:
        data = json.loads(manifest.read_text())
        env = EnvConfig.from_dict(data["env"])
        script = data.get("script")
        if script:
            modules = {}
        elif data.get("format") == FORMAT:  # published actors (actors.py): checked file by file
            modules = load_actors(path, env, data["modules"])
        else:
            modules = {mid: RLModule.from_checkpoint(str(path / rel)) for mid, rel in data["modules"].items()}
    except (KeyError, TypeError, json.JSONDecodeError, OSError, RuntimeError, EOFError) as err:
        raise ValueError(f"Tier I checkpoint `{path}` is corrupt: {type(err).__name__}: {err}") from None
    if script:
        try:
            return scripted_workers(script, env)
        except ValueError as err:
            raise ValueError(f"Tier I checkpoint `{path}`: {err}") from None
    return FrozenWorkers(modules, data["policy_mapping"], env)


def export_inference(src: str | Path, out: str | Path) -> Path:
    """The actors of the Tier I checkpoint ``src`` as an inference folder ``out`` (actors.py):
    one ``.npz`` per module with its checksum, ``workers.json`` with the env, the policy mapping
    and ``src``'s training record. ``out`` may not be ``src``."""
    src, out = Path(src).resolve(), Path(out).resolve()
    if out == src:
        raise ValueError(f"`{out}` is the Tier I checkpoint itself; export its actors to another folder")
    workers = load_workers(src)
    source = json.loads((src / MANIFEST).read_text())  # read by load_workers above: it parses
    script, training = source.get("script"), source.get("training")
    modules = {}
    for mid, module in getattr(workers, "modules", {}).items():
        rel = f"{ACTORS_DIR}/{mid}.npz"
        modules[mid] = {"file": rel, **save_actor(module, out / rel)}
    manifest = {
        "format": FORMAT,
        "env": to_dict(workers.env),
        **({"script": script} if script else {}),
        "policy_mapping": getattr(workers, "policy_mapping", {}),
        "modules": modules,
    }
    if training is not None:
        manifest["training"] = training
    return write_json(out / MANIFEST, manifest)
