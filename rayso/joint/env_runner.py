"""The joint run's EnvRunner: Tier I's batched runner, with the learning manager granting each
step's option.

Each step of the B lockstep worlds follows design.md §1.8, as in Tier II: the manager reads
every worker's unmasked observation and picks an option per world, epsilon-greedy on its own
RLlib epsilon schedule and its own random stream; the workers' observations are built under
that option (``SoSVectorEnv.set_options``) and the workers act on them, exploring as in Tier I.
The workers are paid their Tier I reward (their regret: resources are free to them), the
manager the Tier II reward ``-(sum_i regret_i + w * c(option))``. The workers' games are
booked into RLlib episodes as in Tier I (the option of step t + 1 is chosen before step t's
next observation is booked, so a worker's transition ends in what it will see); the manager's
are kept as one ``Rollout`` per round of games, which ``JointDDPG`` takes into its replay.
"""

from __future__ import annotations

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.utils.annotations import override

from rayso.algorithms.dqn.members import Rollout
from rayso.common.config import build
from rayso.tier1.env_runner import SoSEnvRunner
from rayso.tier2.config import Tier2Config
from rayso.tier2.train import manager_module_spec

MANAGER_STATE = "rayso_joint_manager"  # runner state key: the manager's step count and random stream


def manager_seed(seed: int) -> int:
    """The joint manager's seed (its initial weights, exploration and replay) from the run's:
    a stream of its own, apart from the worlds' (``[seed, runner index]``)."""
    return int(np.random.SeedSequence([int(seed), 0x301, 1]).generate_state(1)[0]) % 10**9


class JointEnvRunner(SoSEnvRunner):
    @override(SoSEnvRunner)
    def __init__(self, config, **kwargs):
        super().__init__(config=config, **kwargs)
        cfg = build(Tier2Config, config.joint_manager)
        self.manager = manager_module_spec(cfg, inference_only=True).build()
        self.manager.eval()
        self._epsilon = self.manager.epsilon_schedule
        seed = manager_seed(0 if config.seed is None else config.seed)
        self._explore = torch.Generator().manual_seed(seed)
        self._steps = 0  # env steps the manager has sampled (its epsilon's timestep)
        self._weight = float(cfg.env.weight)
        self.rollouts: list[tuple[Rollout, np.ndarray]] = []  # with each game's workers' return (B,)
        self._game: dict[str, list[np.ndarray]] = {}

    def set_manager_weights(self, state: dict) -> None:
        """The learner's manager weights, into the runner's copy."""
        self.manager.set_state(state)

    def take_rollouts(self) -> list[tuple[Rollout, np.ndarray]]:
        """The manager's games sampled since the last call, each round with its games' workers'
        return (B,): minus the team's regret."""
        out, self.rollouts = self.rollouts, []
        return out

    @override(SoSEnvRunner)
    def get_state(self, components=None, *, not_components=None, **kwargs):
        state = super().get_state(components, not_components=not_components, **kwargs)
        if components is None:
            state[MANAGER_STATE] = {"steps": self._steps, "explore": self._explore.get_state().tolist()}
        return state

    @override(SoSEnvRunner)
    def set_state(self, state) -> None:
        super().set_state(state)
        if MANAGER_STATE in state:
            self._steps = int(state[MANAGER_STATE]["steps"])
            self._explore.set_state(torch.tensor(state[MANAGER_STATE]["explore"], dtype=torch.uint8))

    @override(SoSEnvRunner)
    def _observe(self, obs: np.ndarray, t: int) -> np.ndarray:
        venv, B, T = self._venv, self.num_envs, self._world.max_steps
        if t == 0:
            self._game = {"obs": [], "actions": [], "rewards": [], "regret": []}
        x = venv.manager_obs().astype(np.float32)  # (B, N * D): every worker's unmasked view
        self._game["obs"].append(x)
        self._epsilon.update(self._steps + min(t, T - 1) * B)  # RLlib's timestep: env steps so far
        epsilon = self._epsilon.get_current_value()
        with torch.no_grad():
            greedy = self.manager._forward_inference({Columns.OBS: torch.from_numpy(x)})[Columns.ACTIONS]
        explore = torch.rand(B, generator=self._explore) < epsilon
        uniform = torch.randint(0, 4, (B,), generator=self._explore)
        options = torch.where(explore, uniform, greedy).numpy()
        if t == T:  # after the last step the option only builds the workers' last next observation
            return venv.core.observe(venv.state, options.astype(np.int64))
        self._game["actions"].append(options)
        return venv.set_options(options)

    @override(SoSEnvRunner)
    def _booked(self, t: int, info: dict) -> None:
        regret = info["regret"].sum(axis=1)  # (B,) the team's
        self._game["regret"].append(regret)
        self._game["rewards"].append(-(regret + self._weight * info["cost"]))

    @override(SoSEnvRunner)
    def _play(self, explore: bool, random_actions: bool):
        episodes = super()._play(explore, random_actions)
        g = self._game
        obs = np.stack(g["obs"])[:, :, None]  # (T+1, B, 1, N*D): one world per member, one unit
        rollout = Rollout(obs, np.stack(g["actions"])[:, :, None], np.stack(g["rewards"])[:, :, None])
        self.rollouts.append((rollout, -np.sum(g["regret"], axis=0)))
        self._steps += self.num_envs * self._world.max_steps
        return episodes
