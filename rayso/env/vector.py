"""B lockstep SoS worlds behind a Gymnasium-like reset/step, with the resource option per world.

Order within one step (design.md §1): the option for step t is decided first, the workers'
observation for step t is built under it, the workers act, the world steps, regret and cost are
booked. So the observation that ``reset``/``step`` return is already built under the option of
the NEXT step, ``next_options``. Who decides that option:

* by default the config's ``resource``: a fixed option, or ``random`` (uniform per world per
  step, a pure function of the world's reset seed and the step, so that a batch of worlds
  plays exactly like the same worlds one at a time);
* a manager (Tier II): it reads ``full_obs()`` (or ``manager_obs()``), picks options and calls
  ``set_options(options)``, which rebuilds the observation under them; the workers then act on
  that observation and ``step`` books the cost of those options.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from rayso.common.schema import OPTIONS
from rayso.env.config import EnvConfig
from rayso.env.core import SoSCore, WorldState

# SplitMix64 constants: the "random" resource is a hash of (reset seed, step).
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_STREAM = np.uint64(0x5EED0F7E5011CE5)  # keeps the option stream apart from the reset draws


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64's output mix of uint64 array ``x`` (wrapping arithmetic, no warnings)."""
    z = x ^ (x >> np.uint64(30))
    z = z * _MIX1
    z ^= z >> np.uint64(27)
    z *= _MIX2
    z ^= z >> np.uint64(31)
    return z


def agent_name(i: int) -> str:
    return f"agent_{i}"


class SoSVectorEnv:
    """``num_worlds`` SoS worlds stepped together; every world resets at the same time.

    Arrays are batch-first: obs (B, N, D), actions (B, N, 2), rewards (B, N), options (B,).
    Episodes last ``max_steps`` steps with no early termination; step again after the last
    step only after ``reset``.
    """

    def __init__(self, config: EnvConfig | Mapping[str, Any] | None = None, num_worlds: int = 1):
        self.config = config if isinstance(config, EnvConfig) else EnvConfig.from_dict(config)
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)):
            raise ValueError(f"`num_worlds` must be an integer, got {num_worlds!r}")
        if num_worlds < 1:
            raise ValueError(f"`num_worlds` must be >= 1, got {num_worlds}")
        self.num_worlds = int(num_worlds)
        self.core = SoSCore(self.config)
        n = self.config.num_agents
        self.agents = tuple(agent_name(i) for i in range(n))
        self._action_shape = (self.num_worlds, n, 2)
        resource = self.config.resource
        self._fixed = None
        if resource != "random":
            self._fixed = np.full(self.num_worlds, OPTIONS.index(resource), dtype=np.int64)
            self._fixed.flags.writeable = False  # handed out as next_options / info["option"]
        self._state: WorldState | None = None
        self._seed_keys: np.ndarray | None = None
        self.next_options: np.ndarray | None = None
        self._obs: np.ndarray | None = None

    # --- the loop ---------------------------------------------------------------------

    def reset(self, seeds: Sequence[int] | np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """New worlds, world b from ``seeds[b]``. Returns obs under the first step's options."""
        seeds = self._check_seeds(seeds)
        self._seed_keys = seeds.astype(np.uint64) ^ _STREAM  # (B,) keys of the option hash
        self._state = self.core.reset(seeds)
        self._decide_options()
        return self._obs, {"full_obs": self.full_obs(), "next_option": self.next_options}

    def step(
        self, actions: np.ndarray, options: np.ndarray | Sequence[int] | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Apply ``actions`` (B, N, 2); returns obs, rewards, terminated, truncated, info.

        ``options`` (B,), if given, states the options of THIS step; they must be the ones the
        current observation was built under (``next_options``): to change them, call
        ``set_options`` before the workers act. ``None`` books ``next_options``.
        """
        state = self._require_running()
        actions = self._check_actions(actions)
        used = self.next_options
        if options is not None and not np.array_equal(self._check_options(options), used):
            raise ValueError(
                "`options` differ from `next_options`, the options the workers' observation was "
                "built under; call set_options(options) before the workers act"
            )
        core = self.core
        self._state = state = core.step(state, actions)
        regret = core.regret(state)
        cost = core.cost(used)
        truncated = state.t >= self.config.max_steps
        self._decide_options()
        info = {
            "regret": regret,
            "cost": cost,
            "option": used,
            "next_option": self.next_options,
            "full_obs": core.full_observation(state),
        }
        return self._obs, -regret, np.zeros(self.num_worlds, dtype=bool), truncated, info

    def set_options(self, options: np.ndarray | Sequence[int] | int) -> np.ndarray:
        """Use ``options`` (B,) (or one int for all worlds, or (B, N) one per worker) for the
        coming step; returns the observation rebuilt under them."""
        self._require_running()
        self.next_options = self._check_options(options)
        self._obs = self.core.observe(self._state, self.next_options)
        return self._obs

    # --- views of the current state -----------------------------------------------------

    @property
    def state(self) -> WorldState:
        if self._state is None:
            raise ValueError("call reset() first")
        return self._state

    @property
    def obs(self) -> np.ndarray:
        """(B, N, D) the workers' current observation (under ``next_options``)."""
        if self._obs is None:
            raise ValueError("call reset() first")
        return self._obs

    def full_obs(self) -> np.ndarray:
        """(B, N, D) the unmasked observations of the current state (read-only)."""
        return self.core.full_observation(self.state)

    def manager_obs(self) -> np.ndarray:
        """(B, N * D) the manager's omniscient view: every worker's unmasked observation."""
        full = self.full_obs()
        return full.reshape(full.shape[0], -1)  # (B, N, D) -> (B, N * D), a view

    @property
    def done(self) -> bool:
        return self._state is not None and int(self._state.t[0]) >= self.config.max_steps

    # --- internals ------------------------------------------------------------------------

    def _decide_options(self) -> None:
        """Options for the coming step and the observation under them."""
        if self._fixed is not None:
            options = self._fixed
        else:
            counter = (self._state.t.astype(np.uint64) + np.uint64(1)) * _GOLDEN
            options = (_splitmix64(self._seed_keys + counter) >> np.uint64(62)).astype(np.int64)
            options.flags.writeable = False
        self.next_options = options
        self._obs = self.core.observe(self._state, options)

    def _require_running(self) -> WorldState:
        if self._state is None:
            raise ValueError("call reset() before step()")
        if int(self._state.t[0]) >= self.config.max_steps:
            raise ValueError(f"the episode ended after `max_steps` = {self.config.max_steps} steps; call reset()")
        return self._state

    def _check_seeds(self, seeds: Sequence[int] | np.ndarray) -> np.ndarray:
        arr = np.atleast_1d(np.asarray(seeds))
        if arr.shape != (self.num_worlds,):
            raise ValueError(f"`seeds` must hold {self.num_worlds} seeds, got shape {arr.shape}")
        if arr.dtype.kind not in "iu" or (arr < 0).any():
            raise ValueError(f"`seeds` must be non-negative integers, got {arr.tolist()}")
        return arr

    def _check_options(self, options: np.ndarray | Sequence[int] | int) -> np.ndarray:
        arr = np.asarray(options)
        if arr.ndim == 0:
            arr = np.full(self.num_worlds, arr)
        per_worker = (self.num_worlds, self.config.num_agents)
        if arr.shape not in ((self.num_worlds,), per_worker) or arr.dtype.kind not in "iu":
            raise ValueError(
                f"`options` must be {self.num_worlds} integer option ids (or {per_worker}, one per worker), "
                f"got {arr.dtype} array of shape {arr.shape}"
            )
        if ((arr < 0) | (arr >= len(OPTIONS))).any():
            raise ValueError(f"`options` must lie in 0..{len(OPTIONS) - 1} ({', '.join(OPTIONS)})")
        arr = arr.astype(np.int64)  # a copy: the caller's array stays theirs
        arr.flags.writeable = False
        return arr

    def _check_actions(self, actions: np.ndarray) -> np.ndarray:
        arr = np.asarray(actions, dtype=np.float64)
        if arr.shape != self._action_shape:
            raise ValueError(
                f"`actions` must have shape (num_worlds, num_agents, 2) = {self._action_shape}, got {arr.shape}"
            )
        finite = np.isfinite(arr)
        if not finite.all():
            b, i = np.argwhere(~finite.all(axis=2))[0]
            bad = "NaN" if np.isnan(arr[b, i]).any() else "inf"
            where = f" (world {b})" if self.num_worlds > 1 else ""
            raise ValueError(f"action for `{agent_name(int(i))}` contains {bad}{where}")
        return arr  # finite values outside [-1, 1] are clipped by the core
