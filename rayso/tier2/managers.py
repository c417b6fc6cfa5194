"""Managers: anything that maps the omniscient view to one resource option per world.

Protocol: ``manager(full_obs (B, N*D) float32, t (B,) int) -> options (B,) int64`` with options
indexing ``rayso.common.schema.OPTIONS``. A manager may have ``reset()``; the evaluator calls it before
each batch of games so that a stochastic manager replays the same draws every run.

    learned        the Tier II DQN, greedy (``LearnedManager``, from a Tier II checkpoint)
    always_<opt>   a static scheme: the same option at every step (``StaticManager``)
    random         a uniformly random option per world per step, seeded (``RandomManager``)
    tree           the distilled rule tree of ``rayso.heuristics`` (a pickled ``TreeManager``)
"""

from __future__ import annotations

import json
import pickle
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModule
from ray.rllib.core.rl_module.rl_module import RLModule

from rayso.common.config import build
from rayso.common.schema import MANAGERS, OPTIONS, STATIC_MANAGERS
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import single_thread_torch
from rayso.tier2.teams import Team, module_ids

MODULE_DIR = "manager"  # the RLModule checkpoint inside a Tier II run folder
RUN_INFO = "tier2.json"  # beside it: the config it was trained with, its workers, its curve


class Manager(Protocol):
    def __call__(self, full_obs: np.ndarray, t: np.ndarray) -> np.ndarray: ...


class StaticManager:
    """Always the same option."""

    def __init__(self, option: int):
        if not 0 <= option < len(OPTIONS):
            raise ValueError(f"option must lie in 0..{len(OPTIONS) - 1}, got {option}")
        self.option = int(option)

    def __call__(self, full_obs: np.ndarray, t: np.ndarray) -> np.ndarray:
        return np.full(len(full_obs), self.option, dtype=np.int64)


class RandomManager:
    """A uniform option per world per step from a generator seeded by ``seed``."""

    def __init__(self, seed: int = 0):
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def __call__(self, full_obs: np.ndarray, t: np.ndarray) -> np.ndarray:
        return self._rng.integers(0, len(OPTIONS), size=len(full_obs), dtype=np.int64)


class LearnedManager:
    """The DQN's greedy option: argmax over the Q values of the restored RLModule."""

    def __init__(self, module, path: Path | None = None):
        self.module = module
        self.path = path
        module.eval()

    def q_values(self, full_obs: np.ndarray) -> np.ndarray:
        """(B, N*D) -> (B, 4) Q values."""
        single_thread_torch()
        with torch.no_grad():
            obs = torch.from_numpy(np.ascontiguousarray(full_obs, dtype=np.float32))
            return self.module.compute_q_values({"obs": obs})["qf_preds"].numpy()

    def __call__(self, full_obs: np.ndarray, t: np.ndarray) -> np.ndarray:
        return self.q_values(full_obs).argmax(axis=1).astype(np.int64)


class TeamManager:
    """Several learned managers (``rayso.tier2.teams``): the full view (B, N*D) -> (B, M), unit
    m's greedy option from its own view, for its own group."""

    def __init__(self, modules: Sequence, team: Team, path: Path | None = None):
        self.modules, self.team, self.path = list(modules), team, path
        for module in self.modules:
            module.eval()

    def q_values(self, full_obs: np.ndarray) -> np.ndarray:
        """(B, N*D) -> (B, M, 4) each unit's Q values."""
        single_thread_torch()
        team = self.team
        x = torch.from_numpy(team.unit_obs(np.asarray(full_obs, dtype=np.float32)))  # (B, M, W)
        widths = [team.obs_dim] * team.units if team.sharing == "shared" else team.view_dims
        with torch.no_grad():
            return np.stack(
                [
                    module.compute_q_values({"obs": x[:, m, :width].contiguous()})["qf_preds"].numpy()
                    for m, (module, width) in enumerate(zip(self.modules, widths))
                ],
                axis=1,
            )

    def __call__(self, full_obs: np.ndarray, t: np.ndarray) -> np.ndarray:
        return self.q_values(full_obs).argmax(axis=2).astype(np.int64)


def run_team(path: Path) -> Team:
    """The team a Tier II run was trained as, from its ``tier2.json``."""
    info = path / RUN_INFO
    try:
        cfg = build(Tier2Config, json.loads(info.read_text())["config"])
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise ValueError(f"Tier II checkpoint `{path}` has no readable {RUN_INFO} for its managers: {err}") from None
    return cfg.team


def load_learned(path: str | Path) -> LearnedManager | TeamManager:
    """A Tier II run folder (holding ``manager/``) or the module folder itself -> manager: a
    ``LearnedManager``, or a ``TeamManager`` for a run of several managers (an RLlib
    ``MultiRLModule``, one module per unit or one shared).

    ``ValueError`` naming the path if it is missing or not a restorable RLModule."""
    path = Path(path)
    module_dir = path / MODULE_DIR if (path / MODULE_DIR).is_dir() else path
    if not path.exists():
        raise ValueError(f"Tier II checkpoint `{path}` does not exist")
    if not (module_dir / "module_state.pt").is_file() and not any(module_dir.glob("module_state*")):
        raise ValueError(f"Tier II checkpoint `{path}` holds no manager module (expected `{MODULE_DIR}/`)")
    try:
        module = RLModule.from_checkpoint(str(module_dir.resolve()))
    except Exception as err:  # torch/pickle/json errors all mean the same here
        raise ValueError(f"Tier II checkpoint `{path}` is corrupt: {type(err).__name__}: {err}") from None
    if isinstance(module, MultiRLModule):
        team = run_team(module_dir.parent)
        ids = module_ids(team)
        missing = [i for i in dict.fromkeys(ids) if i not in module]
        if missing:
            raise ValueError(f"Tier II checkpoint `{path}` holds no module `{missing[0]}` for its managers")
        return TeamManager([module[i] for i in ids], team, path)
    if not hasattr(module, "compute_q_values"):
        raise ValueError(f"Tier II checkpoint `{path}` is not a DQN module ({type(module).__name__})")
    return LearnedManager(module, path)


def load_tree(path: str | Path) -> Callable:
    """A pickled ``rayso.heuristics.tree.TreeManager`` (``tree_manager.pkl``)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"tree manager `{path}` does not exist")
    try:
        with path.open("rb") as f:
            manager = pickle.load(f)
    except Exception as err:
        raise ValueError(f"tree manager `{path}` is corrupt: {type(err).__name__}: {err}") from None
    if not callable(manager):
        raise ValueError(f"tree manager `{path}` does not hold a callable manager")
    return manager


def make_manager(
    name: str, *, checkpoint: str | Path | None = None, seed: int = 0, tree: str | Path | None = None
) -> Manager:
    """The manager called ``name`` (one of ``rayso.common.schema.MANAGERS``).

    ``checkpoint``: the Tier II run folder for ``learned``; ``tree``: the pickle for ``tree``;
    ``seed``: the random manager's seed."""
    if name not in MANAGERS:
        raise ValueError(f"unknown manager `{name}` (known: {', '.join(MANAGERS)})")
    if name in STATIC_MANAGERS:
        return StaticManager(STATIC_MANAGERS[name])
    if name == "random":
        return RandomManager(seed)
    if name == "learned":
        if checkpoint is None:
            raise ValueError("manager `learned` needs a Tier II checkpoint (--manager PATH)")
        return load_learned(checkpoint)
    if tree is None:
        raise ValueError("manager `tree` needs a tree_manager.pkl (rayso heuristics writes it)")
    return load_tree(tree)


def parse_names(text: str | None, default: tuple[str, ...]) -> list[str]:
    """``"a,b"`` -> ["a", "b"], each checked against ``MANAGERS`` (unknown -> ValueError)."""
    if text is None:
        return list(default)
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ValueError("`--managers` names no manager")
    for n in names:
        if n not in MANAGERS:
            raise ValueError(f"unknown manager `{n}` (known: {', '.join(MANAGERS)})")
    if len(set(names)) != len(names):
        raise ValueError(f"`--managers` names a manager twice: {text}")
    return names
