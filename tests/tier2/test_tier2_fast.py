"""Tier II's fast paths do what RLlib's own paths do: the lean sampling loop (ManagerEnvRunner)
plays the episodes RLlib's runner plays, and DQNStep takes the gradient step DQN's Learner takes."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rayso.tier2.config import Tier2Config
from rayso.tier2.train import build_dqn_config

GAMES = {"games": 10, "num_envs": 8}


def _config(epsilon: float):
    cfg = Tier2Config.load("quick", overrides={"tier2": GAMES})
    return build_dqn_config(cfg, "random_init").training(epsilon=[(0, epsilon), (1, epsilon)])


def _runners(epsilon: float):
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

    from rayso.tier2.runner import ManagerEnvRunner

    config = _config(epsilon)
    lean, rllib = ManagerEnvRunner(config=config), SingleAgentEnvRunner(config=config)
    rllib.module.set_state(lean.module.get_state())
    return lean, rllib


def _stream(episodes):
    return [
        (
            e.t_started,
            len(e),
            e.is_truncated,
            np.asarray(e.get_observations()),
            np.asarray(e.get_actions()),
            np.asarray(e.get_rewards()),
        )
        for e in episodes
    ]


def _values(metrics):
    return {k: (v.peek() if hasattr(v, "peek") else v) for k, v in metrics.items()}


def test_lean_runner_plays_rllib_runners_episodes():
    """Greedy (epsilon 0), 8 worlds: 30 steps (games cut), 30 more (end, autoreset, 10 of the next
    games), then a whole game: the same chunks, observations, actions and rewards as RLlib's loop,
    and the same step and episode counts."""
    lean, rllib = _runners(0.0)
    try:
        for steps in (240, 240, 400):
            a, b = lean.sample(num_timesteps=steps, explore=True), rllib.sample(num_timesteps=steps, explore=True)
            assert len(a) == len(b)
            for x, y in zip(_stream(a), _stream(b)):
                assert x[:3] == y[:3]
                for u, v in zip(x[3:], y[3:]):
                    np.testing.assert_allclose(u, v, rtol=1e-6, atol=1e-6)
        ma, mb = _values(lean.get_metrics()), _values(rllib.get_metrics())
        for key in ("num_env_steps_sampled_lifetime", "num_episodes_lifetime", "episode_len_mean"):
            assert ma[key] == mb[key], key
        assert ma["episode_return_mean"] == pytest.approx(mb["episode_return_mean"], rel=1e-6)
        assert ma["num_env_steps_sampled_lifetime"] == 880 and ma["num_episodes_lifetime"] == 16
    finally:
        lean.stop()
        rllib.stop()


def test_lean_runner_explores_with_the_modules_epsilon():
    """epsilon 1: actions uniform over the 4 options (each share within 0.05 of 1/4 over 3,200
    steps); epsilon 0: every action is the Q module's argmax."""
    from rayso.tier2.runner import ManagerEnvRunner

    for epsilon in (1.0, 0.0):
        runner = ManagerEnvRunner(config=_config(epsilon))
        episodes = runner.sample(num_timesteps=3200, explore=True)
        actions = np.concatenate([e.get_actions() for e in episodes])
        if epsilon == 1.0:
            shares = np.bincount(actions, minlength=4) / len(actions)
            assert np.all(np.abs(shares - 0.25) < 0.05), shares
        else:
            obs = np.concatenate([np.asarray(e.get_observations())[:-1] for e in episodes]).astype(np.float32)
            with torch.no_grad():
                q = runner.module.compute_q_values({"obs": torch.from_numpy(obs)})["qf_preds"]
            np.testing.assert_array_equal(actions, q.argmax(-1).numpy())
        runner.stop()


def _learners():
    from ray.rllib.core import DEFAULT_MODULE_ID

    from rayso.tier2.manager_env import manager_spaces

    cfg = Tier2Config.load("quick", overrides={"tier2": GAMES, "dqn": {"target_update_steps": 100}})
    config = build_dqn_config(cfg, "random_init")
    spaces = {DEFAULT_MODULE_ID: manager_spaces(cfg.env)}
    a, b = config.build_learner(spaces=spaces), config.build_learner(spaces=spaces)
    b.set_state(a.get_state())
    return a, b


def _batch(seed: int, n: int = 256, scale: float = 1.0):
    rng = np.random.default_rng(seed)
    return {
        "obs": rng.normal(size=(n, 42)).astype(np.float32),
        "new_obs": rng.normal(size=(n, 42)).astype(np.float32),
        "actions": rng.integers(0, 4, n),
        "rewards": (scale * rng.normal(size=n)).astype(np.float32),
        "terminateds": rng.random(n) < 0.2,
        "n_step": rng.integers(1, 3, n).astype(np.float32),
        "weights": np.ones(n, np.float32),
    }


def test_dqn_step_matches_the_learners_update():
    """Three steps (rewards x100, terminals, n-step 1-2) on the same batches from the same
    state: DQNStep's parameters equal LearnerGroup-free ``Learner.update``'s to 1e-5; the target
    network is copied when 100 sampled steps have passed (at 150, not at 50), as RLlib's rule says."""
    from ray.rllib.core import DEFAULT_MODULE_ID
    from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch

    from rayso.algorithms.dqn.torch.dqn_step import DQNStep

    rllib, mine = _learners()
    step = DQNStep(mine, DEFAULT_MODULE_ID)
    for k, t in enumerate((50, 150, 160)):
        batch = _batch(k, scale=100.0)
        timesteps = {"num_env_steps_sampled_lifetime": t}
        rllib.update(batch=MultiAgentBatch({DEFAULT_MODULE_ID: SampleBatch(batch)}, env_steps=256), timesteps=timesteps)
        step.step(batch, timesteps)
        pa = dict(rllib.module[DEFAULT_MODULE_ID].named_parameters())
        pb = dict(mine.module[DEFAULT_MODULE_ID].named_parameters())
        assert pa.keys() == pb.keys()
        for name in pa:
            torch.testing.assert_close(pa[name], pb[name], rtol=1e-5, atol=1e-5)
    target = [p for n, p in mine.module[DEFAULT_MODULE_ID].named_parameters() if "target" in n]
    online = [p for n, p in mine.module[DEFAULT_MODULE_ID].named_parameters() if "target" not in n]
    assert target and mine.last_update_ts_by_mid[DEFAULT_MODULE_ID] == 150
    assert rllib.last_update_ts_by_mid[DEFAULT_MODULE_ID] == 150
    assert not all(torch.equal(a, b) for a, b in zip(online, target))  # one step after the copy
    assert step.results()[DEFAULT_MODULE_ID]["qf_loss"] > 0


def test_dqn_loss_is_rllibs_loss():
    """dqn_loss == DQNTorchLearner.compute_loss_for_module on one forward (double Q, Huber)."""
    from ray.rllib.core import DEFAULT_MODULE_ID

    from rayso.algorithms.dqn.torch.dqn_step import DQNStep, dqn_loss

    learner, _ = _learners()
    module = learner.module[DEFAULT_MODULE_ID]
    tb = DQNStep(learner, DEFAULT_MODULE_ID).tensors(_batch(7))
    fwd = module.forward_train(tb)
    config = learner.config.get_config_for_module(DEFAULT_MODULE_ID)
    theirs = learner.compute_loss_for_module(module_id=DEFAULT_MODULE_ID, config=config, batch=tb, fwd_out=fwd)
    mine = dqn_loss(fwd["qf_preds"], fwd["qf_next_preds"], fwd["qf_target_next_preds"], tb, config.gamma, True)
    assert float(theirs) > 0
    torch.testing.assert_close(mine, theirs)
