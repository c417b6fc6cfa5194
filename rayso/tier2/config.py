"""Tier II's config: ``tune_configs/tier2.yaml`` -> a typed, frozen ``Tier2Config``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from rayso.common.config import build, config_path, deep_merge, load_profile, require, require_held_out, to_dict
from rayso.common.precision import resolve
from rayso.common.seeding import EVAL_SEED_BASE
from rayso.env.config import EnvConfig
from rayso.tier2.teams import Team, check_groups

# Flat override shortcuts (what a sweep varies) -> their place in the config.
SHORTCUTS = {
    "w": ("env", "weight"),
    "weight": ("env", "weight"),
    "vision_cost": ("env", "vision_cost"),
    "comm_cost": ("env", "comm_cost"),
    "seed": ("tier2", "seed"),
    "games": ("tier2", "games"),
}


@dataclass(frozen=True)
class Tier2RunSettings:
    games: int = 30_000
    num_envs: int = 64
    seed: int = 0
    workers_seed: int = 0
    # Several managers (rayso.tier2.teams, design.md §3.2): a partition of the workers, one
    # manager per group (None: one manager of all workers), what each sees, how each is paid,
    # and whether they share one Q-network.
    groups: tuple[tuple[int, ...], ...] | None = None
    observe: Literal["group", "all"] = "group"
    manager_reward: Literal["team", "group"] = "team"
    manager_sharing: Literal["independent", "shared"] = "independent"

    def __post_init__(self) -> None:
        require(self.games >= 1, "tier2.games", f"must be >= 1, got {self.games}")
        require(self.num_envs >= 1, "tier2.num_envs", f"must be >= 1, got {self.num_envs}")
        require(0 <= self.seed < EVAL_SEED_BASE, "tier2.seed", f"must lie in [0, {EVAL_SEED_BASE}), got {self.seed}")


@dataclass(frozen=True)
class DQNSettings:
    hiddens: tuple[int, ...] = (256, 128)
    encoder: Literal["mlp", "set"] = "mlp"
    pool: Literal["mean", "mean_max"] = "mean"
    head_hiddens: tuple[int, ...] = ()
    reward_scale: Literal["team", "per_worker"] = "team"
    lr: float = 1e-4
    gamma: float = 0.95
    epsilon_start: float = 1.0
    epsilon_floor: float = 0.02
    epsilon_games: int = 10_000
    target_update_steps: int = 2_000
    tau: float = 1.0
    buffer_size: int = 100_000
    batch_size: int = 256
    learning_starts: int = 3_200
    training_intensity: float = 8.0
    double_q: bool = True
    dueling: bool = False
    n_step: int = 1
    grad_clip: float = 10.0
    precision: Literal["fp32", "bf16", "auto"] = "fp32"
    bf16_validated: bool = False

    def __post_init__(self) -> None:
        require(
            len(self.hiddens) >= 1 and all(h >= 1 for h in self.hiddens),
            "dqn.hiddens",
            f"must be a non-empty list of positive sizes, got {list(self.hiddens)}",
        )
        require(
            all(h >= 1 for h in self.head_hiddens),
            "dqn.head_hiddens",
            f"must be a list of positive sizes, got {list(self.head_hiddens)}",
        )
        require(self.lr > 0, "dqn.lr", f"must be > 0, got {self.lr}")
        require(0 < self.gamma <= 1, "dqn.gamma", f"must lie in (0, 1], got {self.gamma}")
        for key in ("epsilon_start", "epsilon_floor"):
            v = getattr(self, key)
            require(0 <= v <= 1, f"dqn.{key}", f"must lie in [0, 1], got {v}")
        require(self.epsilon_floor <= self.epsilon_start, "dqn.epsilon_floor", "must be <= `dqn.epsilon_start`")
        require(self.epsilon_games >= 1, "dqn.epsilon_games", f"must be >= 1, got {self.epsilon_games}")
        require(
            self.target_update_steps >= 1, "dqn.target_update_steps", f"must be >= 1, got {self.target_update_steps}"
        )
        require(0 < self.tau <= 1, "dqn.tau", f"must lie in (0, 1], got {self.tau}")
        require(self.batch_size >= 1, "dqn.batch_size", f"must be >= 1, got {self.batch_size}")
        require(self.buffer_size >= self.batch_size, "dqn.buffer_size", "must be >= `dqn.batch_size`")
        require(self.learning_starts >= 0, "dqn.learning_starts", f"must be >= 0, got {self.learning_starts}")
        require(self.training_intensity > 0, "dqn.training_intensity", f"must be > 0, got {self.training_intensity}")
        require(self.n_step >= 1, "dqn.n_step", f"must be >= 1, got {self.n_step}")
        require(self.grad_clip > 0, "dqn.grad_clip", f"must be > 0, got {self.grad_clip}")

    def resolved_precision(self) -> tuple[str, str]:
        """``(fp32 | bf16, why)``: what ``precision`` runs at on this machine (``auto`` resolved)."""
        return resolve(self.precision, self.bf16_validated)


@dataclass(frozen=True)
class Tier2EvalSettings:
    games: int = 1_000
    seed: int = EVAL_SEED_BASE

    def __post_init__(self) -> None:
        require_held_out(self.games, self.seed, EVAL_SEED_BASE)


@dataclass(frozen=True)
class Tier2Config:
    env: EnvConfig = field(default_factory=EnvConfig)
    tier2: Tier2RunSettings = field(default_factory=Tier2RunSettings)
    dqn: DQNSettings = field(default_factory=DQNSettings)
    eval: Tier2EvalSettings = field(default_factory=Tier2EvalSettings)

    def __post_init__(self) -> None:
        check_groups(self.tier2.groups, self.env.num_agents)
        require(
            self.team.single or not self.dqn.dueling,
            "dqn.dueling",
            "is not supported with several managers (`tier2.groups`): their Q-networks are plain MLPs",
        )
        require(
            self.team.single or self.dqn.encoder == "mlp",
            "dqn.encoder",
            "= set reads all the workers as one set: it takes one manager (drop `tier2.groups`)",
        )
        set_encoder = self.dqn.encoder == "set"
        require(not (self.dqn.dueling and set_encoder), "dqn.dueling", "is not supported with a set encoder")
        require(
            set_encoder or self.dqn.pool == "mean",
            "dqn.pool",
            "pools the workers of a set encoder (`dqn.encoder: set`)",
        )

    @property
    def team(self) -> Team:
        """The managers and their groups (one of all workers unless ``tier2.groups`` is set)."""
        return Team.of(self.env, self.tier2)

    @classmethod
    def load(
        cls, profile: str = "quick", path: str | Path | None = None, overrides: Mapping[str, Any] | None = None
    ) -> Tier2Config:
        """A profile of tier2.yaml with ``overrides`` merged over it.

        ``overrides`` is nested like the YAML (``{"env": {"weight": 10}}``) or uses the flat
        shortcuts ``w``, ``vision_cost``, ``comm_cost``, ``seed``, ``games``."""
        data = load_profile(path or config_path("tier2.yaml"), profile)
        return build(cls, deep_merge(data, expand_overrides(overrides)))

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)

    @property
    def env_steps(self) -> int:
        return self.tier2.games * self.env.max_steps


def expand_overrides(overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    nested: dict[str, Any] = {}
    for key, value in (overrides or {}).items():
        if key in SHORTCUTS:
            section, name = SHORTCUTS[key]
            nested = deep_merge(nested, {section: {name: value}})
        elif isinstance(value, Mapping):
            nested = deep_merge(nested, {key: dict(value)})
        else:
            raise ValueError(f"unknown override `{key}` (use a section mapping or one of {', '.join(SHORTCUTS)})")
    return nested
