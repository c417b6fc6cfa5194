"""A search YAML -> ``SearchConfig``, validated before Ray starts.

The space maps a dotted key of the stage's config (``ddpg.actor_lr``, ``tier1.resources``) to one
of ``{grid: [...]}``, ``{choice: [...]}``, ``{uniform: [lo, hi]}``, ``{loguniform: [lo, hi]}``.
Every listed value (and both ends of each range) is built into the stage's typed config, so an
unknown key, a wrong type or an out-of-range value is refused here in one line naming it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ray import tune

from rayso.common.config import build, config_path, deep_merge, load_profile, load_yaml, require
from rayso.tier1.config import Tier1Config
from rayso.tier2.config import Tier2Config

KINDS = ("grid", "choice", "uniform", "loguniform")
STAGES = ("tier1", "tier2")
METRICS = {  # what a trial reports (lower is better for all regrets/scores)
    "tier1": (
        "mean_regret",
        "calibration",
        "regret_none",
        "regret_vision",
        "regret_comm",
        "regret_both",
        "value_vision",
        "value_comm",
        "value_both",
    ),
    "tier2": ("score", "regret", "cost", "random_score"),
}


@dataclass(frozen=True)
class Dimension:
    key: str  # dotted key of the stage config
    kind: Literal["grid", "choice", "uniform", "loguniform"]
    values: tuple  # listed values (grid/choice) or (lo, hi)

    def candidates(self) -> tuple:
        """Values to validate against the stage config: every listed value, or both ends."""
        return self.values

    def tune(self):
        # List values (network sizes) travel as JSON strings: Optuna's categoricals take scalars.
        values = [json.dumps(list(v)) if isinstance(v, tuple) else v for v in self.values]
        if self.kind == "grid":
            return tune.grid_search(values)
        if self.kind == "choice":
            return tune.choice(values)
        if self.kind == "uniform":
            return tune.uniform(*self.values)
        return tune.loguniform(*self.values)

    @property
    def log(self) -> bool:
        if self.kind == "loguniform":
            return True
        nums = [v for v in self.values if isinstance(v, (int, float)) and not isinstance(v, bool)]
        return len(nums) == len(self.values) and min(nums) > 0 and max(nums) / min(nums) >= 30


@dataclass(frozen=True)
class Scheduler:
    type: Literal["asha", "none"] = "asha"
    grace_period: int = 2  # reports before a trial can be stopped
    reduction_factor: int = 3

    def __post_init__(self) -> None:
        require(self.grace_period >= 1, "scheduler.grace_period", f"must be >= 1, got {self.grace_period}")
        require(self.reduction_factor >= 2, "scheduler.reduction_factor", f"must be >= 2, got {self.reduction_factor}")


@dataclass(frozen=True)
class SearchSettings:
    stage: Literal["tier1", "tier2"] = "tier1"
    profile: str = "quick"  # base profile of tune_configs/<stage>.yaml
    overrides: dict = field(default_factory=dict)  # fixed dotted keys for every trial
    space: dict = field(default_factory=dict)
    metric: str = "mean_regret"
    mode: Literal["min", "max"] = "min"
    num_samples: int = 8
    concurrency: int = 1
    report_every: int = 200  # games between two held-out reports (ASHA's time unit)
    eval_games: int = 1000  # held-out games per option at each report
    scheduler: Scheduler = field(default_factory=Scheduler)
    search_alg: Literal["optuna", "random"] = "random"  # `random`: Tune's own random/grid
    workers: str = "coordinated"  # tier2 only: a Tier I folder or a scripted name
    points_to_evaluate: tuple = ()  # dotted-key mappings tried first (every searched key given)
    seed: int = 0  # seed of the search algorithm
    time_budget_s: float = 0.0  # > 0: stop the search (not the trial underway) after this wall time
    storage_path: str = "checkpoints/search"
    results: str = "results/search"

    def __post_init__(self) -> None:
        require(self.num_samples >= 1, "num_samples", f"must be >= 1, got {self.num_samples}")
        require(self.concurrency >= 1, "concurrency", f"must be >= 1, got {self.concurrency}")
        require(self.report_every >= 1, "report_every", f"must be >= 1, got {self.report_every}")
        require(self.eval_games >= 1, "eval_games", f"must be >= 1, got {self.eval_games}")
        require(self.time_budget_s >= 0, "time_budget_s", f"must be >= 0, got {self.time_budget_s}")
        require(
            self.metric in METRICS[self.stage],
            "metric",
            f"= {self.metric!r} is not reported by a {self.stage} trial (one of {', '.join(METRICS[self.stage])})",
        )
        require(bool(self.space), "space", "must name at least one key to search")


@dataclass(frozen=True)
class SearchConfig:
    name: str
    settings: SearchSettings
    dims: tuple[Dimension, ...]

    @property
    def experiment_path(self) -> str:
        return f"{Path(self.settings.storage_path).resolve()}/search_{self.name}"

    @property
    def results_dir(self) -> Path:
        return Path(self.settings.results) / self.name

    def trial_config(self, sampled: Mapping[str, Any]):
        """The stage's typed config with the fixed overrides and ``sampled`` dotted values."""
        return stage_config(self.settings.stage, self.settings.profile, {**self.settings.overrides, **sampled})

    @property
    def budget_games(self) -> int:
        """Training games of one full trial (the stage profile's, after the fixed overrides)."""
        cfg = self.trial_config({})
        return cfg.tier1.games if self.settings.stage == "tier1" else cfg.tier2.games


def nest(dotted: Mapping[str, Any]) -> dict[str, Any]:
    """``{"ddpg.actor_lr": 1e-3}`` -> ``{"ddpg": {"actor_lr": 1e-3}}``."""
    out: dict[str, Any] = {}
    for key, value in dotted.items():
        node = {}
        parts = key.split(".")
        node = value
        for part in reversed(parts):
            node = {part: node}
        out = deep_merge(out, node)
    return out


def stage_config(stage: str, profile: str, dotted: Mapping[str, Any]):
    """``Tier1Config`` / ``Tier2Config`` of ``profile`` with dotted overrides (validated)."""
    cls = Tier1Config if stage == "tier1" else Tier2Config
    for key in dotted:
        require(
            bool(re.fullmatch(r"[a-z_][a-z0-9_]*(\.[a-z_][a-z0-9_]*)+", key)),
            key,
            "is not a dotted key of a config section (e.g. ddpg.actor_lr)",
        )
    data = load_profile(config_path(f"{stage}.yaml"), profile)
    return build(cls, deep_merge(data, nest(dotted)))


def _dimension(key: str, spec: Any) -> Dimension:
    where = f"space.{key}"
    if not isinstance(spec, Mapping) or len(spec) != 1:
        raise ValueError(f"`{where}` must be one mapping of {' / '.join(KINDS)} to its values")
    kind, values = next(iter(spec.items()))
    if kind not in KINDS:
        raise ValueError(f"`{where}` has an unknown kind `{kind}` (one of {', '.join(KINDS)})")
    if not isinstance(values, (list, tuple)) or not values:
        raise ValueError(f"`{where}.{kind}` must be a non-empty list")
    values = tuple(tuple(v) if isinstance(v, list) else v for v in values)
    if kind in ("uniform", "loguniform"):
        if len(values) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            raise ValueError(f"`{where}.{kind}` must be [low, high] numbers, got {list(values)}")
        lo, hi = values
        if not lo < hi:
            raise ValueError(f"`{where}.{kind}` = [{lo}, {hi}] must have low < high")
        if kind == "loguniform" and lo <= 0:
            raise ValueError(f"`{where}.loguniform` = [{lo}, {hi}] must have low > 0")
        values = (float(lo), float(hi))
    return Dimension(key, kind, values)


def from_data(name: str, data: Mapping[str, Any]) -> SearchConfig:
    """A ``SearchConfig`` from the YAML's mapping (types and kinds checked, not the stage keys)."""
    settings = build(SearchSettings, data)
    return SearchConfig(name, settings, tuple(_dimension(k, v) for k, v in settings.space.items()))


def load_search(path: str | Path) -> SearchConfig:
    """The search YAML at ``path``, validated (``ValueError`` naming the culprit)."""
    path = Path(path)
    data = load_yaml(path)
    cfg = from_data(path.stem, data)
    settings, dims = cfg.settings, cfg.dims
    if settings.search_alg == "optuna" and any(d.kind == "grid" for d in dims):
        key = next(d.key for d in dims if d.kind == "grid")
        raise ValueError(f"`space.{key}`: `grid` needs search_alg: random (Optuna samples; use `choice`)")
    # Every fixed override and every end of every dimension must build into the stage config.
    try:
        cfg.trial_config({})
    except ValueError as err:
        raise ValueError(f"search `{path}`: {err}") from None
    names = {d.key for d in dims}
    for i, point in enumerate(settings.points_to_evaluate):
        where = f"points_to_evaluate[{i}]"
        if not isinstance(point, Mapping) or set(point) != names:
            missing = sorted(names - set(point)) if isinstance(point, Mapping) else sorted(names)
            extra = sorted(set(point) - names) if isinstance(point, Mapping) else []
            raise ValueError(
                f"`{where}` must give every searched key and no other "
                f"({'missing ' + missing[0] if missing else 'unknown ' + extra[0]})"
            )
        for d in dims:
            v = point[d.key]
            allowed = [list(x) if isinstance(x, tuple) else x for x in d.values]
            if d.kind in ("grid", "choice") and v not in allowed:
                raise ValueError(f"`{where}.{d.key}` = {v!r} is not one of the space's values")
            if d.kind in ("uniform", "loguniform") and not d.values[0] <= v <= d.values[1]:
                raise ValueError(f"`{where}.{d.key}` = {v!r} is outside [{d.values[0]}, {d.values[1]}]")
        try:
            cfg.trial_config({k: sampled_value(cfg, k, v) for k, v in point.items()})
        except ValueError as err:
            raise ValueError(f"`{where}`: {err}") from None
    for d in dims:
        for value in d.candidates():
            try:
                cfg.trial_config({d.key: sampled_value(cfg, d.key, value)})
            except ValueError as err:
                raise ValueError(f"`space.{d.key}` = {value!r}: {err}") from None
    return cfg


def _is_int_key(cfg: SearchConfig, key: str) -> bool:
    """Whether the dotted key holds an int in the stage config (uniform over it is rounded)."""
    obj = cfg.trial_config({})
    for part in key.split("."):
        obj = getattr(obj, part, None)
    return isinstance(obj, int) and not isinstance(obj, bool)


def sampled_value(cfg: SearchConfig, key: str, value: Any) -> Any:
    """A sampled value as the stage config wants it (uniform over an int key is rounded; lists
    from YAML choices become lists)."""
    if isinstance(value, float) and _is_int_key(cfg, key):
        return int(round(value))
    if isinstance(value, str) and value.startswith("["):  # a list choice (see Dimension.tune)
        return json.loads(value)
    if isinstance(value, tuple):
        return list(value)
    return value
