"""Tier I's config: ``tune_configs/tier1.yaml`` -> a typed, frozen ``Tier1Config``."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from rayso.common.config import build, config_path, load_profile, require, require_held_out, to_dict
from rayso.common.precision import resolve
from rayso.common.seeding import TIER1_EVAL_SEED_BASE
from rayso.env.config import EnvConfig

# What a Tier I checkpoint's training record covers: the sections that decide what the workers
# learn, less the keys that only say how the run was carried out.
TRAINING_SECTIONS = ("env", "tier1", "ddpg")
# `ddpg.bf16_validated` only steers `auto`: the record holds the precision it resolved to, so
# workers trained at another precision are told apart as any other change of recipe is.
RUN_ONLY_KEYS = {("tier1", "torch_threads"), ("tier1", "checkpoint_games"), ("ddpg", "bf16_validated")}
# Keys added after workers were first trained, with the value every record without them had: such
# a record still matches a config at that value (workers trained before `env.arena` existed
# started in MPE's arena).
ADDED_KEYS = {
    ("env", "arena"): 1.0,
    ("ddpg", "precision"): "fp32",
    ("ddpg", "encoder"): "mlp",
    ("ddpg", "entity_hiddens"): [64],
    ("ddpg", "entity_pool"): "mean",
    ("ddpg", "entity_features"): "position",
    ("tier1", "mode"): "two_tier",
}


@dataclass(frozen=True)
class Tier1RunSettings:
    # `two_tier` (paper): the workers train alone, then a manager learns over them frozen;
    # `joint`: the workers and a learning manager train together in one run (rayso.joint);
    # `coordinated` or `greedy`: nothing trains, the workers are that script (rayso.tier1.scripted).
    mode: Literal["two_tier", "joint", "coordinated", "greedy"] = "two_tier"
    resources: Literal["both", "random"] = "both"
    shared: bool = False
    games: int = 30_000
    num_envs: int = 8
    num_env_runners: int = 0
    fast_runner: bool = True
    torch_threads: int = 0
    checkpoint_games: int = 2_000
    seed: int = 0

    def __post_init__(self) -> None:
        require(self.games >= 1, "tier1.games", f"must be >= 1, got {self.games}")
        require(self.torch_threads >= 0, "tier1.torch_threads", f"must be >= 0 (0: auto), got {self.torch_threads}")
        require(self.checkpoint_games >= 1, "tier1.checkpoint_games", f"must be >= 1, got {self.checkpoint_games}")
        require(self.num_envs >= 1, "tier1.num_envs", f"must be >= 1, got {self.num_envs}")
        require(self.num_env_runners >= 0, "tier1.num_env_runners", f"must be >= 0, got {self.num_env_runners}")
        joint = self.mode == "joint"
        require(not joint or self.num_env_runners == 0, "tier1.num_env_runners", "must be 0 with tier1.mode joint")
        require(not joint or self.fast_runner, "tier1.fast_runner", "must be true with tier1.mode joint")


# One home for the study's DDPG values: `ddpg:` of tune_configs/tier1.yaml (its `defaults` and
# profiles). These fields take no defaults, so a key missing there is refused by name instead of
# silently taking a second copy of the value. `DDPGConfig.__init__` keeps the algorithm's own
# defaults for standalone use, as every RLlib config does; Tier I sets each key below on it.
@dataclass(frozen=True)
class DDPGSettings:
    actor_hiddens: tuple[int, ...]
    critic_hiddens: tuple[int, ...]
    encoder: Literal["mlp", "set"]
    entity_hiddens: tuple[int, ...]
    entity_pool: Literal["mean", "mean_max"]
    entity_features: Literal["position", "relational"]
    actor_lr: float
    critic_lr: float
    gamma: float
    tau: float
    batch_size: int
    buffer_size: int
    updates_per_step: float
    learning_starts: int
    initial_random_steps: int
    noise_type: Literal["gaussian", "ou"]
    exploration_noise: float
    final_exploration_noise: float
    exploration_noise_steps: int
    fast_path: bool
    centralised_critic: bool
    precision: Literal["fp32", "bf16", "auto"]
    bf16_validated: bool

    def __post_init__(self) -> None:
        require(
            self.resolved_precision()[0] == "fp32" or self.fast_path,
            "ddpg.precision",
            "bf16 needs ddpg.fast_path: true (the stacked update runs it)",
        )
        require(
            not self.centralised_critic or self.fast_path,
            "ddpg.centralised_critic",
            "needs ddpg.fast_path: true (the critic trains on joint replay rows of all workers)",
        )
        require(
            self.encoder == "mlp" or not self.centralised_critic,
            "ddpg.encoder",
            "= set is decentralised: drop ddpg.centralised_critic",
        )
        require(
            len(self.entity_hiddens) >= 1 and all(h >= 1 for h in self.entity_hiddens),
            "ddpg.entity_hiddens",
            f"must be a non-empty list of positive sizes, got {list(self.entity_hiddens)}",
        )
        require(self.batch_size >= 1, "ddpg.batch_size", f"must be >= 1, got {self.batch_size}")
        require(self.buffer_size >= self.batch_size, "ddpg.buffer_size", "must be >= ddpg.batch_size")
        require(self.updates_per_step > 0, "ddpg.updates_per_step", f"must be > 0, got {self.updates_per_step}")
        require(self.learning_starts >= 0, "ddpg.learning_starts", f"must be >= 0, got {self.learning_starts}")

    def resolved_precision(self) -> tuple[str, str]:
        """``(fp32 | bf16, why)``: what ``precision`` runs at on this machine (``auto`` resolved)."""
        return resolve(self.precision, self.bf16_validated)


@dataclass(frozen=True)
class Tier1EvalSettings:
    games: int = 1000
    seed: int = TIER1_EVAL_SEED_BASE

    def __post_init__(self) -> None:
        require_held_out(self.games, self.seed, TIER1_EVAL_SEED_BASE)


@dataclass(frozen=True)
class Tier1Config:
    env: EnvConfig
    tier1: Tier1RunSettings
    ddpg: DDPGSettings  # no defaults (see DDPGSettings): every section comes from tier1.yaml
    eval: Tier1EvalSettings

    @classmethod
    def load(cls, profile: str = "quick", path: str | Path | None = None) -> Tier1Config:
        return build(cls, load_profile(path or config_path("tier1.yaml"), profile))

    def __post_init__(self) -> None:
        require(
            not (self.ddpg.centralised_critic and self.tier1.shared),
            "ddpg.centralised_critic",
            "needs tier1.shared: false (one critic per worker, each reading all workers)",
        )
        require(
            self.tier1.mode != "joint" or self.ddpg.fast_path,
            "ddpg.fast_path",
            "must be true with tier1.mode joint (its manager learns beside the flat replay)",
        )

    def training_record(self) -> dict:
        """The config sections that decide what the workers learn (``TRAINING_SECTIONS`` less
        ``RUN_ONLY_KEYS``), as plain JSON values."""
        out = {}
        for section in TRAINING_SECTIONS:
            values = to_dict(getattr(self, section))
            out[section] = {k: v for k, v in values.items() if (section, k) not in RUN_ONLY_KEYS}
        out["ddpg"]["precision"] = self.ddpg.resolved_precision()[0]  # what the workers trained at
        return out

    @property
    def train_env(self) -> EnvConfig:
        """The env the workers train in: free resources (design.md §2), `both` or `random`."""
        return dataclasses.replace(self.env, resource=self.tier1.resources)


def record_fingerprint(record: dict) -> str:
    """A short hash of a training record (``Tier1Config.training_record``)."""
    return hashlib.sha1(json.dumps(record, sort_keys=True).encode()).hexdigest()[:12]


def record_differences(trained: dict, configured: dict) -> list[str]:
    """The dotted keys in which two training records differ, sorted."""
    keys = set()
    for section in set(trained) | set(configured):
        a, b = trained.get(section, {}), configured.get(section, {})
        for k in set(a) | set(b):
            added = ADDED_KEYS.get((section, k))  # what a record without the key was trained at
            if a.get(k, added) != b.get(k, added):
                keys.add(f"{section}.{k}")
    return sorted(keys)
