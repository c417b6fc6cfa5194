"""The manager's world: B SoS worlds with the frozen Tier I workers inside, as a Gymnasium env.

The manager (Tier II) sees every worker's unmasked observation, concatenated (Box(N * D),
42 dims for N = L = 3), picks one of four resource options for all workers (Discrete(4):
none, vision, comm, both), and is paid ``-(sum_i regret_i + w * c(option))`` per step
(design.md §1). One manager step is one world step, in the order of design.md §1.8:

    option a_t from the full state -> workers' observation under a_t -> workers act (one
    batched forward over all B worlds) -> world steps -> regret and cost are booked.

``ManagerWorlds`` is that step over a batch; ``ManagerVectorEnv`` (a ``gymnasium.vector.VectorEnv``,
what RLlib's single-agent EnvRunner samples through ``vector_entry_point``) and ``ManagerEnv``
(one world, a ``gymnasium.Env``) are thin shells around it, so both run the same code.

Workers come in through the env config (``workers``): a Tier I run folder (``workers.json``),
or ``"random_init"`` (untrained actors seeded by ``workers_seed``; tests and smoke runs).

Seeds. ``reset(seed=s)`` seeds a generator from which every episode of that env (or sub-env)
draws its world seed in ``[0, TRAIN_SEED_LIMIT)``; evaluation plays worlds from
``EVAL_SEED_BASE`` (10**9) up, so training never sees an evaluation game. A vector env seeded
with one int ``s`` (a run seed) gives sub-env i the generator ``SeedSequence(s).spawn(B)[i]``
(``rayso.common.seeding``): no two runs or sub-envs share a stream. Seeded with a list
``[s_0, ..., s_{B-1}]`` it plays exactly like single envs seeded with ``s_0, ..., s_{B-1}``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from ray.tune.registry import register_env

from rayso.algorithms.ddpg.torch.default_ddpg_torch_rl_module import ACTIVATION_FUNCTIONS
from rayso.algorithms.ddpg.torch.default_ddpg_torch_rl_module import ACTIVATIONS as DDPG_ACTIVATIONS
from rayso.algorithms.dqn.members import PLAN_KEY
from rayso.common.schema import OPTIONS
from rayso.common.seeding import TRAIN_SEED_LIMIT, spawn_generators
from rayso.env.config import EnvConfig
from rayso.env.vector import SoSVectorEnv
from rayso.tier1.scripted import SCRIPTED, CoordinatedWorkers, GreedyWorkers, scripted_workers
from rayso.tier1.workers import FrozenWorkers, load_workers
from rayso.tier2.teams import Team

ENV_NAME = "rayso_manager"  # Tune/RLlib registry name
GYM_ID = "rayso/Manager-v0"  # gymnasium registry id (make / make_vec)
RANDOM_INIT = "random_init"
# Keys of the env config that are not EnvConfig fields.
_EXTRA_KEYS = ("workers", "workers_seed", "num_envs", "members", "team", PLAN_KEY)


def split_env_config(env_config: Mapping[str, Any] | None) -> tuple[EnvConfig, Any, int]:
    """``env_config`` -> (EnvConfig, workers spec, workers seed). ``w`` is accepted for ``weight``."""
    data = dict(env_config or {})
    workers = data.pop("workers", RANDOM_INIT)
    seed = int(data.pop("workers_seed", 0))
    for key in _EXTRA_KEYS[2:]:
        data.pop(key, None)
    if "w" in data:
        data["weight"] = data.pop("w")
    return EnvConfig.from_dict(data), workers, seed


def resolve_workers(spec: Any, env: EnvConfig, seed: int = 0):
    """A ``FrozenWorkers`` from a spec: an instance, ``"random_init"``, or a Tier I run folder.

    The workers' world (agents, landmarks, vision, reward) must be the manager's world; only the
    costs and the weight ratio may differ (they are Tier II's knobs)."""
    if isinstance(spec, (FrozenWorkers, GreedyWorkers, CoordinatedWorkers, StackedWorkers)):
        workers = spec
    elif spec == RANDOM_INIT:
        return FrozenWorkers.random_init(env, seed=seed)
    elif spec in SCRIPTED:
        return scripted_workers(spec, env)
    else:
        workers = load_workers(Path(spec).resolve())  # RLlib restores modules from absolute paths only
    differ = env.world_differences(workers.env)
    if differ:
        key = differ[0]
        raise ValueError(
            f"`env.{key}` = {getattr(env, key)!r} differs from the Tier I workers' {getattr(workers.env, key)!r}"
        )
    return workers


def single_thread_torch() -> None:
    """One intra-op thread for torch in this process.

    The worker and Q networks are tiny (batches of 64-3000 rows through 256x128 layers): on a
    shared 2-core machine torch's default thread pool spins against the other processes and a
    14x256 linear on 64 rows takes ~6 ms instead of ~12 us. One thread is never slower here."""
    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)


class StackedWorkers:
    """The frozen actors of all N agents as one stacked network: ``baddbmm`` per layer over
    (N, B, ·) instead of one small forward per module (18 torch calls -> 6 per step).

    Same function as ``FrozenWorkers.__call__`` (up to float32 rounding); built only when every
    actor is a plain ``Sequential`` of Linear layers and DDPG's activation layers, followed by
    DDPG's tanh."""

    # Each of DDPG's activation layers, by class name, and the function it computes.
    ACTIVATIONS = {layer.__name__: ACTIVATION_FUNCTIONS[name] for name, layer in DDPG_ACTIVATIONS.items()}

    def __init__(self, weights, biases, activations, env: EnvConfig):
        self.weights, self.biases, self.activations, self.env = weights, biases, activations, env

    @classmethod
    def from_frozen(cls, workers):
        """A ``StackedWorkers`` for ``workers``, or ``workers`` itself if its actors do not fit."""
        env = workers.env
        nets = []
        for i in range(env.num_agents):
            module = workers.modules[workers.policy_mapping[f"agent_{i}"]]
            net = getattr(module, "pi", None)
            if not isinstance(net, torch.nn.Sequential):
                return workers
            nets.append(list(net))
        layouts = {tuple(type(layer).__name__ for layer in net) for net in nets}
        if len(layouts) != 1:
            return workers
        layout = layouts.pop()
        if layout[0] != "Linear" or any(n not in ("Linear", *cls.ACTIVATIONS) for n in layout):
            return workers
        weights, biases, activations = [], [], []
        with torch.no_grad():
            for k, name in enumerate(layout):
                if name == "Linear":
                    # (N, in, out) and (N, 1, out): agent i's layer k, transposed for x @ W
                    weights.append(torch.stack([net[k].weight.T for net in nets]).contiguous().clone())
                    biases.append(torch.stack([net[k].bias[None] for net in nets]).contiguous().clone())
                    activations.append(None)
                else:
                    activations[-1] = cls.ACTIVATIONS[name]
        return cls(weights, biases, activations, env)

    def __call__(self, obs: np.ndarray) -> np.ndarray:

        with torch.no_grad():
            x = torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32)).transpose(0, 1)  # (B,N,D) -> (N,B,D)
            for w, b, act in zip(self.weights, self.biases, self.activations):
                x = torch.baddbmm(b, x, w)
                if act is not None:
                    x = act(x)
            return torch.tanh(x).transpose(0, 1).numpy()  # (N, B, 2) -> (B, N, 2), DDPG's squash


class ManagerWorlds:
    """B worlds with the workers inside: ``step(options (B,))`` plays one manager step.

    ``settings`` (optional, (B, 3)): each world's own (w, c_v, c_c), so that the worlds of
    several grid settings (a bundle) step together and share one worker forward; default, every
    world at ``env``'s weight and costs. The costs only enter the booking: the workers and the
    physics do not see them."""

    def __init__(
        self, env: EnvConfig, workers, num_worlds: int, settings: np.ndarray | None = None, team: Team | None = None
    ):
        single_thread_torch()
        # The vector env's own resource is irrelevant: every step's option comes from set_options.
        self.env = dataclasses.replace(env, resource="none")
        self.workers = StackedWorkers.from_frozen(workers) if hasattr(workers, "modules") else workers
        self.worlds = SoSVectorEnv(self.env, num_worlds)
        self.num_worlds = num_worlds
        if settings is None:
            settings = np.tile([env.weight, env.vision_cost, env.comm_cost], (num_worlds, 1))
        settings = np.asarray(settings, dtype=np.float64)
        if settings.shape != (num_worlds, 3):
            raise ValueError(f"`settings` must be (num_worlds, 3) = ({num_worlds}, 3) rows of (w, c_v, c_c), "
                             f"got {settings.shape}")  # fmt: skip
        w, cv, cc = settings.T  # (B,) each
        self._costs = np.stack([np.zeros_like(cv), cv, cc, cv + cc], axis=1)  # (B, 4) c(option), unweighted
        self._weighted = w[:, None] * self._costs  # (B, 4) w * c(option)
        self._rows = np.arange(num_worlds)
        self._w = w
        self.team = team

    def reset(self, world_seeds: np.ndarray) -> np.ndarray:
        self.worlds.reset(world_seeds)
        return self.observation()

    def observation(self) -> np.ndarray:
        """(B, N * D) float32: the manager's omniscient view; with a ``team``, (B, M, obs_dim):
        each unit's own view (``Team.unit_obs``)."""
        if self.team is not None:
            return self.team.unit_obs(self.worlds.manager_obs())
        return self.worlds.manager_obs().astype(np.float32)

    def step(self, options: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """options (B,) -> obs (B, N*D), reward (B,), truncated (B,), regret (B,), cost (B,).

        With a ``team``: options (B, M) -> obs (B, M, obs_dim), reward (B, M) (each unit's),
        truncated, and the team's regret and cost (B,)."""
        if self.team is not None:
            return self._team_step(np.asarray(options))
        obs = self.worlds.set_options(options)  # (B, N, D) the workers' view under the options
        actions = self.workers(obs)  # (B, N, 2), one batched forward
        _, _, _, truncated, info = self.worlds.step(actions)
        regret = info["regret"].sum(axis=1)  # (B, N) -> (B,)
        option = info["option"]  # (B,) the option each world played
        cost = self._costs[self._rows, option]  # (B,) unweighted
        reward = -(regret + self._weighted[self._rows, option])
        return self.observation(), reward, truncated, regret, cost

    def _team_step(self, options: np.ndarray):
        team = self.team
        obs = self.worlds.set_options(team.worker_options(options))  # (B, N, D) under each group's option
        actions = self.workers(obs)
        _, _, _, truncated, info = self.worlds.step(actions)
        costs = team.unit_costs(options, self._costs)  # (B, M)
        reward = team.unit_rewards(info["regret"], costs, self._w)
        return self.observation(), reward, truncated, info["regret"].sum(axis=1), costs.sum(axis=1)


@dataclasses.dataclass(frozen=True)
class _TeamKeys:
    """The ``tier2`` keys ``Team.of`` reads, as a vector env's ``team`` config carries them."""

    groups: Any = None
    observe: str = "group"
    manager_reward: str = "team"
    manager_sharing: str = "independent"


def manager_spaces(env: EnvConfig) -> tuple[gym.spaces.Box, gym.spaces.Discrete]:
    obs = gym.spaces.Box(-np.inf, np.inf, (env.manager_obs_dim,), np.float32)
    return obs, gym.spaces.Discrete(len(OPTIONS))


def _world_seed(rng: np.random.Generator) -> int:
    return int(rng.integers(0, TRAIN_SEED_LIMIT))


class ManagerEnv(gym.Env):
    """One world: the manager's gymnasium env (one episode = one 50-step game)."""

    metadata = {"render_modes": []}

    def __init__(self, config: Mapping[str, Any] | None = None, *, workers=None):
        env, spec, wseed = split_env_config(config)
        self.config = env
        self.workers = resolve_workers(workers if workers is not None else spec, env, wseed)
        self.observation_space, self.action_space = manager_spaces(env)
        self._worlds = ManagerWorlds(env, self.workers, 1)
        self._running = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)  # seeds self.np_random from `seed` (or fresh entropy)
        obs = self._worlds.reset(np.array([_world_seed(self.np_random)]))
        self._running = True
        return obs[0], {}

    def step(self, action):
        if not self._running:
            raise ValueError("call reset() before step(): the episode ended or never started")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        obs, reward, truncated, regret, cost = self._worlds.step(np.array([int(action)]))
        self._running = not bool(truncated[0])
        info = {"regret": float(regret[0]), "cost": float(cost[0]), "option": int(action)}
        return obs[0], float(reward[0]), False, bool(truncated[0]), info


class ManagerVectorEnv(gym.vector.VectorEnv):
    """B worlds stepped together: one physics step and one batched worker forward per call.

    Every world plays 50-step games in lockstep, so all sub-envs end together; autoreset is
    gymnasium's NEXT_STEP mode (what RLlib's EnvRunner expects): the call after the last step
    ignores the actions and returns the first observation of new games, reward 0.

    A training run's worlds (``rayso.tier2.train``) add two config keys: ``members``, K rows of
    (w, c_v, c_c, seed), splits the B = K x E worlds into K member blocks of E, member-major,
    each world booked at its member's setting (``ManagerWorlds(settings=...)``) and, seeded with
    an int, drawing its worlds from its member's own seed streams (``SeedSequence(seed_k).spawn(E)``,
    so a member plays the worlds it plays alone); ``team`` (``Team.of``'s ``tier2`` keys) plays
    the team's units: options (B, M), observations (B, M, obs_dim), rewards (B, M).
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, config: Mapping[str, Any] | None = None, num_envs: int | None = None, *, workers=None):
        config = dict(config or {})
        num_envs = int(num_envs if num_envs is not None else config.get("num_envs", 1))
        env, spec, wseed = split_env_config(config)
        self.config = env
        self.num_envs = num_envs
        self.workers = resolve_workers(workers if workers is not None else spec, env, wseed)
        members = np.asarray(config.get("members") or [[env.weight, env.vision_cost, env.comm_cost, 0]], np.float64)
        if members.ndim != 2 or members.shape[1] != 4 or num_envs % len(members):
            raise ValueError(f"`members` must be K rows of (w, c_v, c_c, seed) with K dividing num_envs = "
                             f"{num_envs}, got shape {members.shape}")  # fmt: skip
        self.members = len(members)
        self._member_seeds = [int(s) for s in members[:, 3]] if config.get("members") else None
        settings = np.repeat(members[:, :3], num_envs // self.members, axis=0)  # (B, 3) member-major
        self.team = Team.of(env, _TeamKeys(**config["team"])) if config.get("team") else None
        self.single_observation_space, self.single_action_space = manager_spaces(env)
        if self.team is not None:
            units, width = self.team.units, self.team.obs_dim
            self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (units, width), np.float32)
            self.single_action_space = gym.spaces.MultiDiscrete([len(OPTIONS)] * units)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self._worlds = ManagerWorlds(env, self.workers, num_envs, settings=settings, team=self.team)
        self._rngs: list[np.random.Generator] | None = None
        self._needs_reset = True
        self._running = False

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        if isinstance(seed, (int, np.integer)):
            # A run seed (what RLlib's EnvRunner passes): sub-env i draws its worlds from its own
            # stream, SeedSequence(seed).spawn(B)[i], so runs seeded 0, 1, 2 share none.
            if self._member_seeds is not None:  # a training run: each member's own streams
                per = self.num_envs // self.members
                self._rngs = [g for s in self._member_seeds for g in spawn_generators(s, per)]
            else:
                self._rngs = spawn_generators(int(seed), self.num_envs)
            return self._new_games(), {}
        if seed is None:
            seeds = [None] * self.num_envs
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"`seed` must hold {self.num_envs} seeds, got {len(seeds)}")
        if self._rngs is None:
            self._rngs = [None] * self.num_envs  # type: ignore[list-item]
        for i, s in enumerate(seeds):
            # Same generator as gym.Env.reset(seed=s) makes, so sub-env i == ManagerEnv seeded s.
            if s is not None or self._rngs[i] is None:
                self._rngs[i], _ = gym.utils.seeding.np_random(s)
        return self._new_games(), {}

    def _new_games(self) -> np.ndarray:
        self.world_seeds = np.array([_world_seed(rng) for rng in self._rngs])  # (B,) this game's worlds
        self._running = True
        return self._worlds.reset(self.world_seeds)

    def get_state(self) -> dict[str, Any]:
        """Between games (where a Tier II round leaves the worlds, new games begun): each world's
        stream and the seeds of the games under way, from which ``set_state`` begins them again."""
        if not self._running or self._rngs is None:
            raise ValueError("the worlds' state is taken between games, once new games have begun")
        return {"rngs": [g.bit_generator.state for g in self._rngs], "world_seeds": self.world_seeds.copy()}

    def set_state(self, state: Mapping[str, Any]) -> np.ndarray:
        """Begin again the games ``get_state`` saw begin: their first observation."""
        rngs = []
        for saved in state["rngs"]:
            g = np.random.Generator(getattr(np.random, saved["bit_generator"])())
            g.bit_generator.state = saved
            rngs.append(g)
        if len(rngs) != self.num_envs:
            raise ValueError(f"the saved state holds {len(rngs)} worlds, this env {self.num_envs}")
        self._rngs, self.world_seeds = rngs, np.asarray(state["world_seeds"]).copy()
        self._running = True
        return self._worlds.reset(self.world_seeds)

    def step(self, actions):
        n = self.num_envs
        if self._rngs is None:
            raise ValueError("call reset() before step()")
        if not self._running:  # NEXT_STEP autoreset: this call starts new games
            obs = self._new_games()
            return obs, np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool), {}
        options = np.asarray(actions).reshape((n, self.team.units) if self.team is not None else n)
        obs, reward, truncated, regret, cost = self._worlds.step(options)
        self._running = not bool(truncated[0])  # lockstep: all worlds end together
        return obs, reward, np.zeros(n, dtype=bool), truncated.copy(), {}

    def close_extras(self, **kwargs) -> None:
        pass


def make_manager_env(env_config: Mapping[str, Any] | None = None):
    """Tune/RLlib env creator: the vector form when RLlib passes ``num_envs``, else one world."""
    if env_config is not None and "num_envs" in env_config:
        return ManagerVectorEnv(dict(env_config))
    return ManagerEnv(dict(env_config or {}))


def register_manager_env() -> None:
    """Register ``rayso_manager`` with Tune (RLlib's EnvRunner wraps it in ``gym.register(...,
    vector_entry_point=...)``) and ``rayso/Manager-v0`` with gymnasium."""
    register_env(ENV_NAME, make_manager_env)
    if GYM_ID not in gym.registry:
        gym.register(
            GYM_ID,
            entry_point=ManagerEnv,
            vector_entry_point=ManagerVectorEnv,
            max_episode_steps=None,
            disable_env_checker=True,
        )
