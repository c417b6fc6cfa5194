"""The sweep grids as data: one YAML per grid in ``tune_configs/`` (``weight_ratio.yaml``,
``costs.yaml``), each a product of three axes::

    w            weight ratios (or ``w_logspace: [start, stop, num]``, log-spaced, inclusive)
    cost_pairs   (c_v, c_c) pairs (times ``cost_scale``, 1 unless a larger team pays more)
    seeds        Tier II training seeds

This is the one home of the grids: the sweep expands them into trials, the figures order their
settings, and the claims read the paper's grids (profile ``paper``) from here.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rayso.common.config import build, config_path, load_profile, require
from rayso.common.schema import COSTS_GRID, WEIGHT_GRID
from rayso.common.seeding import EVAL_SEED_BASE

PAPER = "paper"  # the profile of each grid file that holds the paper's grid


@dataclass(frozen=True)
class GridConfig:
    """One grid file, after its profile is merged over its defaults."""

    w: tuple[float, ...] | None = None
    # Fixed-length entries are checked in __post_init__ (typed as variadic tuples on purpose).
    w_logspace: tuple[float, ...] | None = None
    cost_pairs: tuple[tuple[float, ...], ...] = ((0.2, 0.1),)
    cost_scale: float = 1.0
    seeds: tuple[int, ...] = (0,)
    tier2: dict[str, Any] = field(default_factory=dict)
    note: str = ""

    def __post_init__(self) -> None:
        require(
            (self.w is None) != (self.w_logspace is None),
            "w",
            "or `w_logspace` must be given, not both and not neither",
        )
        if self.w_logspace is not None:
            require(len(self.w_logspace) == 3, "w_logspace", f"= {list(self.w_logspace)} must be [start, stop, num]")
            start, stop, num = self.w_logspace
            require(float(num).is_integer(), "w_logspace[2]", f"= {num} must be an integer")
            require(start > 0, "w_logspace[0]", f"= {start} must be > 0")
            require(stop >= start, "w_logspace[1]", f"= {stop} must be >= w_logspace[0] ({start})")
            require(num >= 1, "w_logspace[2]", f"= {num} must be >= 1")
        for i, w in enumerate(self.w or ()):
            require(math.isfinite(w) and w > 0, f"w[{i}]", f"= {w} must be > 0 and finite")
        require(len(self.weights) >= 1, "w", "must hold at least one value")
        require(len(self.cost_pairs) >= 1, "cost_pairs", "must hold at least one pair")
        for i, pair in enumerate(self.cost_pairs):
            require(len(pair) == 2, f"cost_pairs[{i}]", f"= {list(pair)} must be a pair [c_v, c_c]")
            for j, c in enumerate(pair):
                require(math.isfinite(c) and c >= 0, f"cost_pairs[{i}][{j}]", f"= {c} must be >= 0 and finite")
        require(
            math.isfinite(self.cost_scale) and self.cost_scale > 0, "cost_scale", f"= {self.cost_scale} must be > 0"
        )
        require(len(self.seeds) >= 1, "seeds", "must hold at least one seed")
        for i, s in enumerate(self.seeds):
            require(
                0 <= s < EVAL_SEED_BASE, f"seeds[{i}]", f"= {s} must lie in [0, {EVAL_SEED_BASE}) (as `tier2.seed`)"
            )
        require(len(set(self.seeds)) == len(self.seeds), "seeds", f"= {list(self.seeds)} has duplicates")

    @property
    def exact_weights(self) -> tuple[float, ...]:
        """The weight ratios, log-spaced ones unrounded."""
        if self.w is not None:
            return tuple(self.w)
        start, stop, num = self.w_logspace
        num = int(num)
        if num == 1:
            return (float(start),)
        lo, hi = math.log10(start), math.log10(stop)
        return tuple(10 ** (lo + (hi - lo) * k / (num - 1)) for k in range(num))

    @property
    def weights(self) -> tuple[float, ...]:
        """The trials' weight ratios: log-spaced ones rounded to 6 significant digits, so that 10**0
        is exactly 1.0 (the default setting) and trial names are stable."""
        if self.w is not None:
            return tuple(self.w)
        return tuple(float(f"{w:.6g}") for w in self.exact_weights)

    @property
    def pairs(self) -> tuple[tuple[float, float], ...]:
        """The trials' cost pairs: ``cost_pairs`` times ``cost_scale``, rounded to 6 significant
        digits (design.md §1.9: a larger team pays for more workers)."""
        return scale_pairs(self.cost_pairs, self.cost_scale)


def scale_pairs(pairs, scale: float) -> tuple[tuple[float, float], ...]:
    """Cost pairs times ``scale``, rounded to 6 significant digits (the trials' and the claims' pairs)."""
    return tuple((float(f"{cv * scale:.6g}"), float(f"{cc * scale:.6g}")) for cv, cc in pairs)


def load_grid(name: str, profile: str, config_dir: str | os.PathLike | None = None) -> GridConfig:
    path = Path(config_dir) / f"{name}.yaml" if config_dir else config_path(f"{name}.yaml")
    if not path.is_file():
        raise ValueError(f"unknown grid `{name}`: no `{path}`")
    data = load_profile(path, profile)  # its errors name the file already
    try:
        return build(GridConfig, data)
    except ValueError as err:
        raise ValueError(f"{path.name}: {err}") from None


def paper_weights() -> tuple[float, ...]:
    """The paper's 11 weight ratios (``weight_ratio.yaml``, profile ``paper``), unrounded: the
    trials' settings (``GridConfig.weights``) round them to 6 significant digits, and the claims
    match a trial's w to these within a relative 1e-4."""
    return load_grid(WEIGHT_GRID, PAPER).exact_weights


def paper_cost_pairs() -> tuple[tuple[float, float], ...]:
    """The paper's 11 cost pairs (``costs.yaml``, profile ``paper``), in the order of Fig 7."""
    return load_grid(COSTS_GRID, PAPER).pairs


def paper_default_pair() -> tuple[float, float]:
    """The paper's default cost pair (c_v, c_c): the one pair of its w grid (``weight_ratio.yaml``)."""
    return load_grid(WEIGHT_GRID, PAPER).pairs[0]
