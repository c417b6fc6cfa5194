"""The sweep as data: ``tune_configs/sweep.yaml`` plus one YAML per grid, expanded mechanically.

A grid file (``weight_ratio.yaml``, ``costs.yaml``; read by ``rayso.common.grids``) declares
three axes; its trials are their product w x cost_pairs x seeds, in that order. Each trial is one
``TrialPoint``. Everything is validated here, before Ray starts, so a bad
grid costs nothing: ``ValueError`` naming the file and the key (``costs.yaml: cost_pairs[2][0]
= -0.1 must be >= 0``).

The experiment name of a grid carries a hash of everything that changes what its trials compute
(the points, the Tier II settings, the evaluation, the Tier I checkpoint's path and contents), so a rerun with the
same config resumes the same Tune experiment and a changed config starts a new one instead of
silently mixing old and new trials.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from rayso.common.config import build, config_path, deep_merge, load_profile, require, require_held_out
from rayso.common.grids import GridConfig, load_grid
from rayso.common.schema import MANAGERS, WORKERS_MANIFEST
from rayso.common.seeding import EVAL_SEED_BASE, draw_seed
from rayso.joint.budget import JointBudget, joint_configs
from rayso.tier1.config import Tier1Config
from rayso.tier2.config import Tier2Config

SWEEP_FILE = "sweep.yaml"


# ---------------------------------------------------------------- the trials


@dataclass(frozen=True)
class TrialPoint:
    """One Tune trial: a setting of the environment and a Tier II training seed."""

    grid: str
    trial: str  # stable id, ``<grid>_<index>``: the ``trial`` column of summary.csv
    w: float
    vision_cost: float
    comm_cost: float
    seed: int

    @property
    def dirname(self) -> str:
        return f"{self.trial}_w={self.w:g}_cv={self.vision_cost:g}_cc={self.comm_cost:g}_seed={self.seed}"


def setting_overrides(point: TrialPoint, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A trial's setting (w, costs, Tier II seed) on top of the sweep's Tier II overrides."""
    setting = {
        "env": {"weight": point.w, "vision_cost": point.vision_cost, "comm_cost": point.comm_cost},
        "tier2": {"seed": point.seed},
    }
    return deep_merge(dict(overrides), setting)


@dataclass(frozen=True)
class TrialInputs:
    """What a grid's trials train and are evaluated with, decided once by the plan: each trial's
    Tier II config (its setting and seed applied), the Tier I checkpoint and its fingerprint, the
    held-out games. It travels to every Tune trial as one value (``to_config`` / ``from_config``)."""

    configs: Mapping[str, Tier2Config]  # trial id -> its Tier II config
    workers: str
    workers_fingerprint: str | None
    eval_games: int
    eval_seed: int | None
    # A joint study's (tier1.mode joint): each trial's manager was trained by the joint run, with
    # the workers, and is taken from the workers' folder instead of trained.
    joint: bool = False

    def to_config(self) -> dict[str, Any]:
        """Plain data for Tune's param space (it pickles and shows it)."""
        return {
            "configs": {t: c.to_dict() for t, c in self.configs.items()},
            "workers": self.workers,
            "workers_fingerprint": self.workers_fingerprint,
            "eval_games": self.eval_games,
            "eval_seed": self.eval_seed,
            "joint": self.joint,
        }

    @classmethod
    def from_config(cls, data: Mapping[str, Any]) -> TrialInputs:
        configs = {t: build(Tier2Config, c) for t, c in data["configs"].items()}
        return cls(
            configs, data["workers"], data["workers_fingerprint"], int(data["eval_games"]), data["eval_seed"],
            bool(data.get("joint", False)),
        )  # fmt: skip

    def only(self, trials) -> TrialInputs:
        """The same inputs for the trials named (a Tune trial's members)."""
        return dataclasses.replace(self, configs={t: self.configs[t] for t in trials})


def expand(name: str, grid: GridConfig) -> list[TrialPoint]:
    """The trials of a grid: the product w x cost_pairs x seeds, in that nesting order."""
    points = []
    for w in grid.weights:
        for cv, cc in grid.pairs:
            for seed in grid.seeds:
                i = len(points)
                points.append(TrialPoint(name, f"{name}_{i:02d}", float(w), float(cv), float(cc), int(seed)))
    return points


def bundle_points(grid: str, points: list[TrialPoint], size: int) -> dict[str, list[TrialPoint]]:
    """``points`` in order, cut into the fewest bundles of at most ``size`` members, as even as
    they come (11 points at size 8: 6 + 5, so two bundles at once finish together)."""
    n = -(-len(points) // size)  # bundles
    cuts = [round(i * len(points) / n) for i in range(n + 1)]
    return {f"{grid}_bundle_{i:02d}": points[cuts[i] : cuts[i + 1]] for i in range(n)}


# ---------------------------------------------------------------- the sweep


@dataclass(frozen=True)
class SweepTier1Settings:
    profile: str = "quick"
    workers: str | None = None
    # Another sweep profile whose workers this study plays over, draw by draw (its checkpoints,
    # trained there when missing): studies of other managers over the same training draws.
    workers_of: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    draws: int = 1

    def __post_init__(self) -> None:
        require(bool(self.profile), "tier1.profile", "must not be empty")
        require(
            isinstance(self.draws, int) and self.draws >= 1, "tier1.draws", f"= {self.draws!r} must be an integer >= 1"
        )

    def config(self, seed: int | None = None) -> Tier1Config:
        """tier1.yaml's profile with the overrides (and at ``seed`` over its ``tier1.seed``)."""
        cfg = build(Tier1Config, deep_merge(load_profile(config_path("tier1.yaml"), self.profile), self.overrides))
        if seed is None:
            return cfg
        return dataclasses.replace(cfg, tier1=dataclasses.replace(cfg.tier1, seed=seed))


@dataclass(frozen=True)
class SweepTier2Settings:
    profile: str = "quick"
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SweepEvalSettings:
    games: int = 1000
    seed: int | None = None
    managers: tuple[str, ...] = ("learned", "always_none", "always_vision", "always_comm", "always_both", "random")
    default_grid: str = "weight_ratio"

    def __post_init__(self) -> None:
        require_held_out(self.games, self.seed, EVAL_SEED_BASE)  # seed None: the Tier II profile's
        for i, m in enumerate(self.managers):
            require(m in MANAGERS, f"eval.managers[{i}]", f"= {m!r} is not one of {', '.join(MANAGERS)}")


@dataclass(frozen=True)
class RaySettings:
    num_cpus: int | None = 2
    dashboard_host: str = "127.0.0.1"
    dashboard_port: int = 8265
    connect_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        require(self.num_cpus is None or self.num_cpus >= 1, "ray.num_cpus", f"= {self.num_cpus} must be >= 1")
        require(0 < self.dashboard_port < 65536, "ray.dashboard_port", f"= {self.dashboard_port} is not a port")
        require(self.connect_timeout_s > 0, "ray.connect_timeout_s", "must be > 0")


@dataclass(frozen=True)
class TuneSettings:
    storage_path: str | None = None
    name: str | None = None
    cpus_per_trial: float = 1.0
    max_concurrent_trials: int | None = 1
    max_failures: int = 2
    verbose: int = 1
    fail_attempts: dict[str, int] = field(default_factory=dict)
    kill_attempts: dict[str, int] = field(default_factory=dict)
    kill_in_training: dict[str, int] = field(default_factory=dict)
    bundle_size: int = 1
    checkpoint_every_s: float | None = None

    def __post_init__(self) -> None:
        require(self.cpus_per_trial > 0, "tune.cpus_per_trial", f"= {self.cpus_per_trial} must be > 0")
        require(
            self.max_concurrent_trials is None or self.max_concurrent_trials >= 1,
            "tune.max_concurrent_trials",
            f"= {self.max_concurrent_trials} must be >= 1",
        )
        require(self.max_failures >= -1, "tune.max_failures", f"= {self.max_failures} must be >= -1")
        require(
            isinstance(self.bundle_size, int) and self.bundle_size >= 1,
            "tune.bundle_size",
            f"= {self.bundle_size!r} must be an integer >= 1",
        )
        require(
            self.checkpoint_every_s is None or self.checkpoint_every_s >= 0,
            "tune.checkpoint_every_s",
            f"= {self.checkpoint_every_s!r} must be >= 0 seconds, or null",
        )
        for key in ("fail_attempts", "kill_attempts", "kill_in_training"):
            for trial, n in getattr(self, key).items():
                require(isinstance(n, int) and n >= 0, f"tune.{key}.{trial}", f"= {n!r} must be an integer >= 0")


@dataclass(frozen=True)
class SweepConfig:
    grids: tuple[str, ...] = ("weight_ratio", "costs")
    results: str = "results"
    checkpoints: str = "checkpoints"
    tier1: SweepTier1Settings = field(default_factory=SweepTier1Settings)
    tier2: SweepTier2Settings = field(default_factory=SweepTier2Settings)
    eval: SweepEvalSettings = field(default_factory=SweepEvalSettings)
    ray: RaySettings = field(default_factory=RaySettings)
    tune: TuneSettings = field(default_factory=TuneSettings)

    def __post_init__(self) -> None:
        require(len(self.grids) >= 1, "grids", "must name at least one grid")
        require(len(set(self.grids)) == len(self.grids), "grids", f"= {list(self.grids)} has duplicates")


@dataclass(frozen=True)
class SweepPlan:
    """Everything the sweep will do, resolved and validated before Ray starts."""

    profile: str
    config: SweepConfig
    config_dir: Path
    grids: dict[str, GridConfig]
    points: dict[str, list[TrialPoint]]
    results: Path
    storage_path: str
    workers: Path
    # Whether the user named the Tier I checkpoint (``tier1.workers`` or ``--workers``): a named
    # one is used as it is; the default folder must match the configured Tier I profile.
    workers_named: bool = False
    # Tier I training seed over the Tier I profile's ``tier1.seed`` (draw k > 0 of ``--draws``).
    tier1_seed: int | None = None
    # The training draw this plan is (``--draws``): its Tier I seed is the profile's + draw, its
    # Tier II seeds ``draw_seed(seed, draw)``; draw 0 is the profile's own study.
    draw: int = 0

    def tier1_config(self) -> Tier1Config:
        """The Tier I config the sweep trains when its checkpoint is missing (and checks a
        checkpoint in the default folder against); with ``tier1.mode: joint``, the joint run's
        (the two-tier budget stretched over one run, ``rayso.joint.budget``)."""
        cfg = self.config.tier1.config(self.tier1_seed)
        return joint_configs(cfg, self.base_tier2)[0] if self.joint else cfg

    @property
    def joint(self) -> bool:
        """Whether the study's workers and manager learn together (``tier1.mode: joint``)."""
        return self.config.tier1.config(self.tier1_seed).tier1.mode == "joint"

    def joint_manager(self) -> tuple[Tier2Config, JointBudget]:
        """The joint run's manager config (the Tier II profile at its own setting, the budget
        applied) and the budget."""
        _, j2, budget = joint_configs(self.config.tier1.config(self.tier1_seed), self.base_tier2)
        return j2, budget

    @property
    def num_trials(self) -> int:
        return sum(len(p) for p in self.points.values())

    def bundles(self, grid: str) -> dict[str, list[TrialPoint]]:
        """The grid's Tune trials at ``tune.bundle_size`` > 1: bundle id -> its members."""
        return bundle_points(grid, self.points[grid], self.config.tune.bundle_size)

    def tier2_overrides(self, grid: str) -> dict[str, Any]:
        return deep_merge(self.config.tier2.overrides, self.grids[grid].tier2)

    @cached_property
    def base_tier2(self) -> Tier2Config:
        """The sweep's Tier II config at its own setting (the Figs 3-4 default), loaded once."""
        return Tier2Config.load(self.config.tier2.profile, overrides=self.config.tier2.overrides)

    @cached_property
    def tier2_configs(self) -> dict[str, dict[str, Tier2Config]]:
        """grid -> trial id -> the trial's Tier II config, loaded from the YAML once per plan (each
        failure names its key)."""
        return {
            grid: {
                pt.trial: Tier2Config.load(
                    self.config.tier2.profile, overrides=setting_overrides(pt, self.tier2_overrides(grid))
                )
                for pt in points
            }
            for grid, points in self.points.items()
        }

    def trial_inputs(self, grid: str, configs: Mapping[str, Tier2Config] | None = None) -> TrialInputs:
        """The inputs of ``grid``'s trials (or of ``configs``' trials: a dedicated default run)."""
        return TrialInputs(
            dict(configs if configs is not None else self.tier2_configs[grid]),
            str(self.workers),
            workers_fingerprint(self.workers),
            self.config.eval.games,
            self.config.eval.seed,
            self.joint,
        )

    def _trials_key(self, grid: str) -> dict[str, Any]:
        """What the grid's trials compute, apart from the workers they play over."""
        key = {
            "points": [dataclasses.asdict(p) for p in self.points[grid]],
            "tier2": {"profile": self.config.tier2.profile, "overrides": self.tier2_overrides(grid)},
            "eval": {"games": self.config.eval.games, "seed": self.config.eval.seed},
        }
        if self.config.tune.bundle_size > 1:  # bundles are other Tune trials; size 1 keeps its names
            key["bundle_size"] = self.config.tune.bundle_size
        return key

    def experiment_name(self, grid: str) -> str:
        """``<name or profile>_<grid>_<hash>``: resuming is keyed on what the trials compute."""
        key = {
            **self._trials_key(grid),
            "workers": str(self.workers),
            # Resume only over the same Tier I: a retrained checkpoint starts new experiments.
            "workers_fingerprint": workers_fingerprint(self.workers),
        }
        return f"{self.config.tune.name or self.profile}_{grid}_{_digest(key)}"

    def study_key(self, grid: str) -> str:
        """A hash of the grid's trials without their workers' folder, the same on any machine:
        a published draw (``rayso.sweep.draws.published_draw``) is matched by it, and its workers
        by their training record."""
        return _digest(self._trials_key(grid))


def _digest(key: dict[str, Any]) -> str:
    return hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:8]


def workers_fingerprint(path: str | os.PathLike) -> str | None:
    """A hash of what the trials read from a Tier I checkpoint (``workers.json`` and the module
    folders it names), or None while it does not exist. A retrained Tier I changes it."""
    path = Path(path)
    manifest = path / WORKERS_MANIFEST
    if not manifest.is_file():
        return None
    h = hashlib.sha1(manifest.read_bytes())
    try:
        modules = json.loads(manifest.read_text()).get("modules", {})
    except (json.JSONDecodeError, AttributeError):
        modules = {}
    for mid in sorted(modules):
        root = path / str(modules[mid])
        for f in sorted(root.rglob("*")) if root.is_dir() else ():
            if f.is_file():
                h.update(str(f.relative_to(path)).encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:12]


def _is_uri(path: str) -> bool:
    return "://" in path


def plan(
    profile: str,
    config: str | os.PathLike | None = None,
    grids: str | None = None,
    storage_path: str | None = None,
    workers: str | os.PathLike | None = None,
    draw: int = 0,
) -> SweepPlan:
    """Load ``sweep.yaml`` (or ``config``) at ``profile`` and every grid it names at the same
    profile (grid files live beside the sweep file); ``grids`` is a comma-separated subset;
    ``workers`` (``--workers``) names the Tier I checkpoint over ``tier1.workers``.

    ``draw`` k > 0 is training draw k of the study (``--draws``): workers trained at the Tier I
    profile's seed + k, every trial's Tier II seed ``draw_seed(seed, k)``; that study is
    ``<profile>_draw<k>``, with its own checkpoints, Tune storage and results beside the
    profile's (draw 0 is the profile's study itself)."""
    path = Path(config) if config else config_path(SWEEP_FILE)
    cfg = build(SweepConfig, load_profile(path, profile))
    names = list(cfg.grids)
    if grids:
        wanted = [g.strip() for g in grids.split(",") if g.strip()]
        unknown = [g for g in wanted if g not in names]
        if unknown:
            raise ValueError(f"unknown grid `{unknown[0]}` in --grids (this profile has: {', '.join(names)})")
        names = wanted
    config_dir = path.parent
    label, tier1_seed = draw_label(profile, draw), None
    if draw:
        require(
            workers is None and cfg.tier1.workers is None,
            "--draws",
            "trains each draw's own workers: drop --workers / tier1.workers",
        )
        tier1_seed = cfg.tier1.config().tier1.seed + draw
    loaded = {name: load_grid(name, profile, config_dir) for name in names}
    points = {
        name: [dataclasses.replace(p, seed=draw_seed(p.seed, draw)) for p in expand(name, g)]
        for name, g in loaded.items()
    }
    storage = storage_path or cfg.tune.storage_path or str(Path(cfg.checkpoints) / label / "sweep")
    if not _is_uri(storage):
        storage = str(Path(storage).resolve())  # Tune wants an absolute local path
    named = workers or cfg.tier1.workers
    folder = Path(named or Path(cfg.checkpoints) / label / "tier1").resolve()
    if cfg.tier1.workers_of:
        folder = _workers_of(cfg, path, named, draw)
    results = Path(cfg.results).resolve() / label
    return SweepPlan(
        label,
        cfg,
        config_dir,
        loaded,
        points,
        results,
        storage,
        folder,
        workers_named=bool(named),
        tier1_seed=tier1_seed,
        draw=draw,
    )


def draw_label(profile: str, draw: int) -> str:
    """The study of training draw ``draw`` of ``profile``: ``<profile>_draw<k>``, or the profile's
    own for draw 0."""
    return f"{profile}_draw{draw}" if draw else profile


def _workers_of(cfg: SweepConfig, path: Path, named: str | os.PathLike | None, draw: int) -> Path:
    """The Tier I folder of draw ``draw`` of the profile ``tier1.workers_of`` names, which must
    train the workers this profile would (its Tier I profile and overrides)."""
    source = cfg.tier1.workers_of
    drop = "drop --workers / tier1.workers"
    require(named is None, "tier1.workers_of", f"= {source} takes that profile's workers: {drop}")
    try:
        other = build(SweepConfig, load_profile(path, source))
    except ValueError as err:
        raise ValueError(f"tier1.workers_of = {source}: {err}") from None
    require(
        other.tier1.workers is None and other.tier1.workers_of is None,
        "tier1.workers_of",
        f"= {source} must train its own workers (it sets tier1.workers or tier1.workers_of)",
    )
    require(
        (other.tier1.profile, other.tier1.overrides) == (cfg.tier1.profile, cfg.tier1.overrides),
        "tier1.workers_of",
        f"= {source} trains other workers (its tier1.profile or tier1.overrides differ from this profile's)",
    )
    return (Path(other.checkpoints) / draw_label(source, draw) / "tier1").resolve()


def describe(p: SweepPlan, published: bool = False) -> str:
    """The lines printed before anything starts; ``published``: the draw's study is taken as it
    was published (``--published``), so nothing of it runs on Tune."""
    lines = [f"rayso sweep ({p.profile}): {p.num_trials} trials in {len(p.points)} grid(s)"]
    for name, pts in p.points.items():
        g = p.grids[name]
        lines.append(
            f"  {name}: {len(g.weights)} w x {len(g.pairs)} cost pair(s) x {len(g.seeds)} seed(s) "
            f"= {len(pts)} trials{f'  ({g.note})' if g.note else ''}"
        )
    if p.config.tune.bundle_size > 1:
        sizes = [len(b) for g in p.points for b in p.bundles(g).values()]
        lines.append(
            f"  Tier II: {len(sizes)} bundles of {min(sizes)}-{max(sizes)} settings trained together "
            f"(tune.bundle_size {p.config.tune.bundle_size})"
        )
    lines.append(f"  Tier I checkpoint: {p.workers}")
    if published:
        lines.append(f"  results: {p.results}, as published (nothing runs)")
    else:
        lines.append(f"  Tune storage: {p.storage_path}")
        lines.append(f"  results: {p.results}")
    return "\n".join(lines)


__all__ = [
    "SweepConfig",
    "SweepPlan",
    "TrialPoint",
    "describe",
    "draw_label",
    "expand",
    "plan",
    "workers_fingerprint",
]
