"""Physics and scenario of the SoS world, written once over a batch of B worlds.

This is MPE's ``simple_spread`` (``mpe2/_mpe_utils/core.py`` and
``mpe2/simple_spread/simple_spread.py``) with the paper's partial observability, resource
options and per-agent regret, in pure NumPy float64 with no per-entity Python loops. The
single PettingZoo env is B = 1 of the same code.

Layout. Public arrays are batch-first, e.g. ``WorldState.pos`` is (B, N, 2). Internally every
array is batch-LAST, (entity, xy, B): with only 2-6 entities and 2 coordinates per world, a
batch-first layout makes NumPy's inner loops 2 long, which costs ~10x on broadcasts and
reductions; batch-last gives inner loops of length B. The public arrays the core makes are
transposed views of batch-last buffers, so converting back and forth is free.

The core trusts its inputs (no per-step validation): ``SoSVectorEnv`` and ``SoSParallelEnv``
check them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from rayso.common.schema import OPTIONS
from rayso.env.config import EnvConfig

# MPE's constants (design.md §1; mpe2 World / simple_spread.Scenario defaults).
DT = 0.1
DAMPING = 0.25
MASS = 1.0
SENSITIVITY = 5.0  # action -> force
AGENT_SIZE = 0.15
LANDMARK_SIZE = 0.05  # landmarks do not collide; kept for renderers
CONTACT_FORCE = 1e2
CONTACT_MARGIN = 1e-3
COLLISION_DIST = AGENT_SIZE + AGENT_SIZE  # contact distance and regret's collision test
_MIN_DIST = 1e-12  # contact-force guard: coincident agents push each other with zero force

# Which options grant communication (by name, so a reordering of OPTIONS cannot break it).
HAS_COMM = np.array([name in ("comm", "both") for name in OPTIONS])


@dataclasses.dataclass(eq=False)
class WorldState:
    """B worlds at one instant. Immutable: its arrays are made read-only.

    pos (B, N, 2), vel (B, N, 2), landmarks (B, L, 2) float64; t (B,) int64 steps taken.
    To change a state build a new one (``dataclasses.replace(state, pos=...)``): the core
    caches each state's geometry (relative positions, distances, full observation), so an
    in-place edit would leave that cache stale.
    """

    pos: np.ndarray
    vel: np.ndarray
    landmarks: np.ndarray
    t: np.ndarray
    _cache: dict[str, Any] = dataclasses.field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("pos", "vel", "landmarks"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        t = np.asarray(self.t, dtype=np.int64)
        t.flags.writeable = False
        self.t = t

    @property
    def num_worlds(self) -> int:
        return self.pos.shape[0]


def _batch_last(arr: np.ndarray) -> np.ndarray:
    """(B, E, 2) -> (E, 2, B), contiguous: a free view for arrays the core made."""
    return np.ascontiguousarray(arr.transpose(1, 2, 0))


class SoSCore:
    """The world's physics and scenario, vectorised over a batch of worlds."""

    def __init__(self, config: EnvConfig) -> None:
        self.config = config
        n, l = config.num_agents, config.num_landmarks
        self.num_agents, self.num_landmarks = n, l
        # Entity axis of the geometry, per agent i: L landmarks, then all N agents (self
        # included, at L + i). Observation slots drop self: K = L + N - 1 entities.
        self._k = l + n - 1
        # _obs_index[i * K + m] = flat (i, entity) index of agent i's m-th observed entity:
        # landmarks in order, then the other agents j != i in index order.
        self._obs_index = np.array(
            [i * (l + n) + e for i in range(n) for e in range(l + n) if e != l + i],
            dtype=np.intp,
        )
        # Contact forces are symmetric: evaluate the softplus once per pair i < j, then spread
        # it over the (N, N) matrix (diagonal 0) for one batched sum over j.
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        self._pair_index = np.array([i * (l + n) + l + j for i, j in pairs], dtype=np.intp)
        slot = {p: 1 + q for q, p in enumerate(pairs)}
        self._pair_to_matrix = np.array(
            [slot.get((min(i, j), max(i, j)), 0) for i in range(n) for j in range(n)],
            dtype=np.intp,
        )
        self._cost_table = config.cost_table
        self._vision_table = config.vision_table
        self._coverage = config.reward == "coverage"
        self._arena = float(config.arena)

    # --- reset / step ---------------------------------------------------------------

    def reset(self, seeds: Sequence[int] | np.ndarray) -> WorldState:
        """One world per seed, drawn as MPE does: agents, then landmarks, uniform in [-a, a]^2
        (``arena`` a, MPE's 1)."""
        n, l = self.num_agents, self.num_landmarks
        seeds = np.atleast_1d(np.asarray(seeds))
        draws = np.empty((len(seeds), n + l, 2))  # (B, N + L, 2)
        for b, seed in enumerate(seeds):  # one generator per world: batches equal single envs
            draws[b] = np.random.default_rng(int(seed)).uniform(-self._arena, self._arena, size=(n + l, 2))
        bl = draws.transpose(1, 2, 0).copy()  # (N + L, 2, B)
        return self._state(bl[:n], np.zeros_like(bl[:n]), bl[n:], np.zeros(len(seeds), np.int64))

    def step(self, state: WorldState, actions: np.ndarray) -> WorldState:
        """Advance every world by dt. ``actions`` (B, N, 2), clipped to [-1, 1]."""
        l = self.num_landmarks
        rel, dist = self._geometry(state)
        pos, vel = _batch_last(state.pos), _batch_last(state.vel)  # (N, 2, B)
        force = _batch_last(np.clip(actions, -1.0, 1.0))
        force *= SENSITIVITY
        # MPE's soft contact between agents i and j (landmarks do not collide):
        # f_i = contact_force * (p_i - p_j) / d * k * log(1 + exp(-(d - d_min) / k)).
        n, b = self.num_agents, dist.shape[-1]
        d = dist.reshape(n * (l + n), b).take(self._pair_index, axis=0)  # (P, B), i < j
        pen = np.empty((len(self._pair_index) + 1, b))  # row 0: the diagonal, no force
        pen[0] = 0.0
        np.logaddexp(0.0, (COLLISION_DIST - d) / CONTACT_MARGIN, out=pen[1:])
        pen[1:] *= CONTACT_FORCE * CONTACT_MARGIN
        pen[1:] /= np.maximum(d, _MIN_DIST)
        coef = pen.take(self._pair_to_matrix, axis=0).reshape(n, n, b)  # (N, N, B)
        # rel[:, l:] = p_j - p_i, so the push on i is minus the sum over j.
        force -= np.einsum("ijb,ijcb->icb", coef, rel[:, l:])
        # mpe2 World.integrate_state: position with the old velocity, then damp, then force.
        new_pos = pos + vel * DT
        new_vel = vel * (1.0 - DAMPING)
        new_vel += (force / MASS) * DT
        return self._state(new_pos, new_vel, _batch_last(state.landmarks), state.t + 1)

    # --- observation ------------------------------------------------------------------

    def full_observation(self, state: WorldState) -> np.ndarray:
        """(B, N, D) unmasked: vel, pos, landmark_k - pos, other_j - pos (j != i in order)."""
        out = state._cache.get("full_out")
        if out is None:
            full = self._full_slots(state)
            out, slots = self._public_buffer(full.shape)
            slots[...] = full
            out.flags.writeable = False  # cached and shared: callers copy to edit
            state._cache["full_out"] = out
        return out

    def observe(self, state: WorldState, options: np.ndarray) -> np.ndarray:
        """(B, N, D) observation under ``options``: (B,) ints, one option per world, or (B, N),
        one per worker (several managers, each granting its own group). Out-of-range entities
        are zeros.

        An entity at distance d from agent i is visible iff d <= i's vision range. With
        communication, i also gets each entity that a neighbour j it sees sees directly (one
        hop, with j's own vision range), at its true relative position, which is j's relative
        position + (p_j - p_i). Communication is a right to receive: j need not hold it.
        """
        l = self.num_landmarks
        options = np.asarray(options)
        _, dist = self._geometry(state)
        if options.ndim == 2:  # (B, N): worker i's range and comm right from its own option
            per_worker = options.T  # (N, B)
            vis = dist <= self._vision_table[per_worker][:, None, :]  # (N, L + N, B)
            comm = HAS_COMM[per_worker][:, None, :]  # (N, 1, B)
        else:
            vis = dist <= self._vision_table[options]  # (N, L + N, B)
            comm = HAS_COMM[options]  # (B,)
        if comm.any():
            # relay[i, e] = OR_j vis[i, j] & vis[j, e]; j = i is included (vis[i, i] holds),
            # so relay already contains i's own view.
            relay = (vis[:, l:, None, :] & vis[None, :, :, :]).any(axis=1)
            vis = np.where(comm, relay, vis)
        n, k = self.num_agents, self._k
        seen = vis.reshape(n * (l + n), -1).take(self._obs_index, axis=0)  # (N * K, B)
        full = self._full_slots(state)  # (N, K + 2, 2, B)
        out, slots = self._public_buffer(full.shape)
        slots[:, :2] = full[:, :2]
        np.multiply(full[:, 2:], seen.reshape(n, k, 1, -1), out=slots[:, 2:])
        return out

    # --- regret and cost ----------------------------------------------------------------

    def regret(self, state: WorldState) -> np.ndarray:
        """(B, N) worker regret >= 0 of the state (booked after the world steps).

        ``nearest``: distance to the agent's nearest landmark + 1 per agent it collides with.
        ``coverage``: MPE's sum over landmarks of the nearest agent's distance (the same for
        every agent) + the agent's own collisions.
        """
        l = self.num_landmarks
        _, dist = self._geometry(state)
        # Self-distance is exactly 0 < COLLISION_DIST, hence the - 1.
        collisions = (dist[:, l:] < COLLISION_DIST).sum(axis=1) - 1  # (N, B)
        if self._coverage:
            regret = dist[:, :l].min(axis=0).sum(axis=0) + collisions  # (N, B)
        else:
            regret = dist[:, :l].min(axis=1) + collisions
        return np.ascontiguousarray(regret.T)

    def collisions(self, state: WorldState) -> np.ndarray:
        """(B, N) number of other agents each agent overlaps."""
        _, dist = self._geometry(state)
        return np.ascontiguousarray(((dist[:, self.num_landmarks :] < COLLISION_DIST).sum(axis=1) - 1).T)

    def cost(self, options: np.ndarray) -> np.ndarray:
        """(B,) resource cost of one step under ``options`` (B,), or (B, N) per worker: each
        worker pays 1/N of its option's price (design.md §3.2), so a team of one option pays it."""
        options = np.asarray(options)
        if options.ndim == 2:
            return self._cost_table[options].mean(axis=1)
        return self._cost_table[options]

    # --- internals ----------------------------------------------------------------------

    def _state(self, pos, vel, landmarks, t) -> WorldState:
        """A WorldState whose public arrays are (B, E, 2) views of batch-last buffers."""
        return WorldState(
            pos=pos.transpose(2, 0, 1),
            vel=vel.transpose(2, 0, 1),
            landmarks=landmarks.transpose(2, 0, 1),
            t=t,
        )

    def _geometry(self, state: WorldState) -> tuple[np.ndarray, np.ndarray]:
        """rel (N, L + N, 2, B) = entity - own position; dist (N, L + N, B). Cached per state."""
        geo = state._cache.get("geometry")
        if geo is None:
            pos = _batch_last(state.pos)  # (N, 2, B)
            entities = np.concatenate([_batch_last(state.landmarks), pos], axis=0)
            rel = entities[None] - pos[:, None]  # (N, L + N, 2, B)
            sq = rel * rel
            dist = np.sqrt(sq[:, :, 0] + sq[:, :, 1])  # (N, L + N, B)
            geo = state._cache["geometry"] = (rel, dist)
        return geo

    def _full_slots(self, state: WorldState) -> np.ndarray:
        """(N, K + 2, 2, B) observation slots: vel, pos, then the K observed entities."""
        full = state._cache.get("full")
        if full is None:
            n, l, k = self.num_agents, self.num_landmarks, self._k
            rel, _ = self._geometry(state)
            b = rel.shape[-1]
            full = np.empty((n, k + 2, 2, b))
            full[:, 0] = _batch_last(state.vel)
            full[:, 1] = _batch_last(state.pos)
            full[:, 2:] = rel.reshape(n * (l + n), 2, b).take(self._obs_index, axis=0).reshape(n, k, 2, b)
            state._cache["full"] = full
        return full

    @staticmethod
    def _public_buffer(shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """A fresh contiguous (B, N, D) array and its (N, K + 2, 2, B) slot view, D = 2 (K + 2)."""
        n, s, _, b = shape
        out = np.empty((b, n, 2 * s))
        return out, out.reshape(b, n, s, 2).transpose(1, 2, 3, 0)
