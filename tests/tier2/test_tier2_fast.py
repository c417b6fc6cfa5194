"""Tier II's runner and loss do what RLlib's own paths and the worlds do: the runner (ManagerEnvRunner)
plays each member's worlds as the member's own greedy Q module and seeds would, explores with the
module's RLlib epsilon, and ``dqn_losses`` is DQN's Learner's loss."""

from __future__ import annotations

import numpy as np
import torch
from ray.rllib.algorithms.dqn import DQNConfig
from ray.rllib.core import DEFAULT_MODULE_ID

from rayso.common.seeding import spawn_generators
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import ManagerWorlds, manager_spaces, resolve_workers
from rayso.tier2.runner import ManagerEnvRunner
from rayso.tier2.train import build_dqn_config, dqn_training, q_model_config

E = 4  # worlds per member


def _cfgs(epsilon: float, seeds=(0, 1)) -> list[Tier2Config]:
    dqn = {"epsilon_start": epsilon, "epsilon_floor": epsilon}
    return [
        Tier2Config.load("quick", overrides={"tier2": {"num_envs": E}, "dqn": dqn, "w": 1.0 + 9 * k, "seed": s})
        for k, s in enumerate(seeds)
    ]


def test_runner_plays_each_members_worlds_greedily_at_its_setting():
    """Greedy (epsilon 0), two members at w = 1 and 10, seeds 0 and 1: a sample is one whole game
    in each of the 2 x 4 worlds, and member k's block is exactly what its own module playing
    ManagerWorlds at its setting, on worlds drawn from SeedSequence(seed_k).spawn(E), plays."""
    cfgs = _cfgs(0.0)
    runner = ManagerEnvRunner(config=build_dqn_config(cfgs, "greedy"))
    try:
        (rollout,) = runner.sample()
        T = cfgs[0].env.max_steps
        assert rollout.obs.shape == (T + 1, 2 * E, 1, 42) and rollout.actions.shape == (T, 2 * E, 1)
        workers = resolve_workers("greedy", cfgs[0].env)
        for k, cfg in enumerate(cfgs):
            module = runner.module[runner.plan.member_modules(k)[0]]
            worlds = ManagerWorlds(cfg.env, workers, E)
            rngs = spawn_generators(cfg.tier2.seed, E)
            obs = worlds.reset(np.array([int(g.integers(0, 10**9)) for g in rngs]))
            block = slice(k * E, (k + 1) * E)
            for t in range(T):
                np.testing.assert_array_equal(rollout.obs[t, block, 0], obs)
                with torch.no_grad():
                    greedy = module.compute_q_values({"obs": torch.from_numpy(obs)})["qf_preds"].argmax(-1).numpy()
                np.testing.assert_array_equal(rollout.actions[t, block, 0], greedy)
                obs, reward, _, _, _ = worlds.step(greedy)
                np.testing.assert_allclose(rollout.rewards[t, block, 0], reward, rtol=1e-6)
        metrics = runner.get_metrics()
        assert metrics["num_env_steps_sampled_lifetime"].peek() == 2 * E * T
    finally:
        runner.stop()


def test_runner_explores_with_the_modules_epsilon():
    """epsilon 1: actions uniform over the 4 options (each share within 0.05 of 1/4 over 8 games of
    50 steps, 4 rounds); the two members' random streams differ."""
    runner = ManagerEnvRunner(config=build_dqn_config(_cfgs(1.0), "greedy"))
    try:
        actions = np.concatenate([r.actions.reshape(-1) for r in runner.sample(num_timesteps=4 * 2 * E * 50)])
        shares = np.bincount(actions, minlength=4) / len(actions)
        assert len(actions) == 4 * 2 * E * 50 and np.all(np.abs(shares - 0.25) < 0.05), shares
        (rollout,) = runner.sample()
        assert not np.array_equal(rollout.actions[:, :E], rollout.actions[:, E:])
    finally:
        runner.stop()


def _batch(seed: int, n: int = 256):
    rng = np.random.default_rng(seed)
    return {
        "obs": rng.normal(size=(n, 42)).astype(np.float32),
        "new_obs": rng.normal(size=(n, 42)).astype(np.float32),
        "actions": rng.integers(0, 4, n),
        "rewards": rng.normal(size=n).astype(np.float32),
        "terminateds": rng.random(n) < 0.2,
        "n_step": rng.integers(1, 3, n).astype(np.float32),
        "weights": np.ones(n, np.float32),
    }


def test_dqn_loss_is_rllibs_loss():
    """The batch mean of dqn_losses == DQNTorchLearner.compute_loss_for_module on one forward
    (double Q, Huber)."""
    from rayso.algorithms.dqn.torch.dqn_loss import dqn_losses

    cfg = Tier2Config.load("quick")
    config = (
        DQNConfig()
        .framework("torch")
        .rl_module(model_config=q_model_config(cfg))
        .training(replay_buffer_config={"type": "EpisodeReplayBuffer", "capacity": 1000}, **dqn_training(cfg))
    )
    learner = config.build_learner(spaces={DEFAULT_MODULE_ID: manager_spaces(cfg.env)})
    module = learner.module[DEFAULT_MODULE_ID]
    tb = {k: torch.from_numpy(np.asarray(v)) for k, v in _batch(7).items()}
    fwd = module.forward_train(tb)
    config = learner.config.get_config_for_module(DEFAULT_MODULE_ID)
    theirs = learner.compute_loss_for_module(module_id=DEFAULT_MODULE_ID, config=config, batch=tb, fwd_out=fwd)
    mine = dqn_losses(fwd["qf_preds"], fwd["qf_next_preds"], fwd["qf_target_next_preds"], tb, config.gamma, True).mean()
    assert float(theirs) > 0
    torch.testing.assert_close(mine, theirs)
