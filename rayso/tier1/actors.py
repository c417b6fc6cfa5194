"""Inference-only workers on disk: each worker's actor as an ``.npz`` of plain arrays.

A Tier I run folder holds RLlib's whole algorithm checkpoint (critics, optimizers, the replay:
hundreds of MB). What the manager needs is the actors, a few hundred KB, which is what a study
publishes beside its results (``rayso results``)::

    <folder>/workers.json       {"format": "inference", "env": ..., "policy_mapping": ..., "training": ...,
                                 "modules": {"worker_0": {"file": "actors/worker_0.npz",
                                                          "sha256": "...", "actor_hiddens": [...]}, ...}}
                                (a set encoder's entry also has "encoder": "set", "entity_hiddens")
    <folder>/actors/<id>.npz    the actor's Linear layers in forward order: w0, b0, w1, b1, ...

Reading checks every file against its recorded SHA-256 and shape before building anything, so a
truncated, altered or foreign file is refused with a one-line ``ValueError`` naming it; ``.npz``
files are read without pickle.
"""

from __future__ import annotations

import hashlib
import io
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from rayso.algorithms.ddpg.torch.entity_net import EntityNet
from rayso.common.io import atomic_write
from rayso.env.config import EnvConfig
from rayso.tier1.modules import worker_module_spec

FORMAT = "inference"
ACTORS_DIR = "actors"


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def actor_layers(module) -> list[torch.nn.Linear]:
    """The actor's Linear layers in forward order (a set encoder's per-entity layers first)."""
    return [m for m in module.pi.modules() if isinstance(m, torch.nn.Linear)]


def _architecture(module) -> dict:
    """What rebuilds the actor: its hidden sizes, and a set encoder's per-entity sizes."""
    pi = module.pi
    if isinstance(pi, EntityNet):
        sizes = [m.out_features for m in pi.rho if isinstance(m, torch.nn.Linear)][:-1]
        return {"actor_hiddens": sizes, "encoder": "set", "entity_pool": pi.layout.pool,
                "entity_features": pi.layout.features,
                "entity_hiddens": [m.out_features for m in pi.phi if isinstance(m, torch.nn.Linear)]}  # fmt: skip
    return {"actor_hiddens": [layer.out_features for layer in actor_layers(module)[:-1]]}


def save_actor(module, path: Path) -> dict:
    """Write ``module``'s actor to ``path``; its manifest entry (file set by the caller)."""
    arrays = {}
    for i, layer in enumerate(actor_layers(module)):
        arrays[f"w{i}"] = layer.weight.detach().numpy()
        arrays[f"b{i}"] = layer.bias.detach().numpy()
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    data = buf.getvalue()

    def _write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            f.write(data)

    atomic_write(path, _write)
    return {"sha256": hashlib.sha256(data).hexdigest(), **_architecture(module)}


def load_actors(folder: Path, env: EnvConfig, modules: Mapping[str, Mapping]) -> dict:
    """The actor-only RLModules of an inference folder (``ValueError`` naming a bad file)."""
    folder = Path(folder)
    listed = {Path(str(entry.get("file", ""))).name for entry in modules.values()}
    extra = sorted(p.name for p in (folder / ACTORS_DIR).glob("*") if p.name not in listed)
    if extra:
        raise ValueError(f"Tier I workers `{folder}`: `{ACTORS_DIR}/{extra[0]}` is not listed in workers.json")
    out = {}
    for mid, entry in modules.items():
        path = folder / str(entry.get("file", ""))
        if not path.is_file():
            raise ValueError(f"Tier I workers `{folder}`: `{entry.get('file')}` of module `{mid}` is missing")
        if sha256(path) != entry.get("sha256"):
            raise ValueError(f"Tier I workers `{folder}`: `{entry['file']}` does not match its checksum (workers.json)")
        module = worker_module_spec(
            env,
            actor_hiddens=entry["actor_hiddens"],
            encoder=entry.get("encoder", "mlp"),
            entity_hiddens=entry.get("entity_hiddens"),
            entity_pool=entry.get("entity_pool", "mean"),  # a record from before the key: the mean
            entity_features=entry.get("entity_features", "position"),  # ... and positions only
            inference_only=True,
        ).build()
        try:
            with np.load(path, allow_pickle=False) as arrays:
                layers = actor_layers(module)
                with torch.no_grad():
                    for i, layer in enumerate(layers):
                        layer.weight.copy_(torch.from_numpy(arrays[f"w{i}"]))
                        layer.bias.copy_(torch.from_numpy(arrays[f"b{i}"]))
        except (KeyError, ValueError, RuntimeError, OSError) as err:
            raise ValueError(
                f"Tier I workers `{folder}`: `{entry['file']}` does not fit env (obs_dim {env.obs_dim}) and actor "
                f"{entry['actor_hiddens']}: {type(err).__name__}"
            ) from None
        out[mid] = module
    return out
