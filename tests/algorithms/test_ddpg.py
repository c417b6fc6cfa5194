"""DDPG as an RLlib algorithm: the learner's maths on a tiny fixed batch, the module's action
bounds and exploration, config validation, and module checkpoints.

The hand computations below read the networks' weights out of the state dict and redo every
layer in NumPy, so they do not share code with the module they check.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.rl_module import RLModule
from ray.rllib.utils.metrics import NUM_ENV_STEPS_SAMPLED_LIFETIME

from rayso.algorithms.ddpg import DDPGConfig
from rayso.algorithms.ddpg.ddpg_learner import Q_CURR, QF_PREDS, QF_TARGET_NEXT
from rayso.algorithms.ddpg.torch.ddpg_torch_learner import critic_target
from rayso.algorithms.ddpg.torch.default_ddpg_torch_rl_module import ACTIVATION_FUNCTIONS, ACTIVATIONS, activation_layer

OBS_SPACE = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
ACT_SPACE = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
GAMMA, TAU = 0.9, 0.25


def tiny_config(**training) -> DDPGConfig:
    kw = dict(
        actor_hiddens=[4],
        critic_hiddens=[5, 3],
        gamma=GAMMA,
        tau=TAU,
        initial_random_steps=10,
        exploration_noise=0.3,
        final_exploration_noise=0.05,
        exploration_noise_steps=1000,
    )
    kw.update(training)
    return DDPGConfig().environment(observation_space=OBS_SPACE, action_space=ACT_SPACE).training(**kw)


@pytest.fixture(scope="module")
def learner():
    torch.manual_seed(0)
    return tiny_config().build_learner(spaces={"default_policy": (OBS_SPACE, ACT_SPACE)})


def module_of(learner):
    return learner.module["default_policy"].unwrapped()


def np_mlp(state: dict, prefix: str, x: np.ndarray) -> np.ndarray:
    """The ReLU MLP stored under ``prefix`` in a state dict, in float64 NumPy."""
    layers = sorted({int(k.split(".")[1]) for k in state if k.startswith(prefix + ".")})
    for j, i in enumerate(layers):
        w = state[f"{prefix}.{i}.weight"].double().numpy()
        b = state[f"{prefix}.{i}.bias"].double().numpy()
        x = x @ w.T + b
        if j < len(layers) - 1:
            x = np.maximum(x, 0.0)
    return x


def fixed_batch() -> dict:
    rng = np.random.default_rng(7)
    n = 6
    return {
        Columns.OBS: torch.tensor(rng.normal(size=(n, 3)), dtype=torch.float32),
        Columns.ACTIONS: torch.tensor(rng.uniform(-1, 1, size=(n, 2)), dtype=torch.float32),
        Columns.REWARDS: torch.tensor(rng.normal(size=n), dtype=torch.float32),
        Columns.NEXT_OBS: torch.tensor(rng.normal(size=(n, 3)), dtype=torch.float32),
        Columns.TERMINATEDS: torch.tensor([0, 1, 0, 0, 1, 0], dtype=torch.bool),
        Columns.TRUNCATEDS: torch.zeros(n, dtype=torch.bool),
    }


def test_critic_target_formula():
    y = critic_target(
        torch.tensor([1.0, 2.0, -1.0]),
        torch.tensor([False, True, False]),
        torch.tensor([3.0, 4.0, 10.0]),
        0.9,
        torch.tensor([1.0, 1.0, 2.0]),
    )
    np.testing.assert_allclose(y.numpy(), [1.0 + 0.9 * 3.0, 2.0, -1.0 + 0.81 * 10.0], rtol=1e-6)


def test_losses_equal_hand_computed_values(learner):
    module = module_of(learner)
    batch = fixed_batch()
    fwd = module.forward_train(batch)
    loss = learner.compute_loss_for_module(
        module_id="default_policy",
        config=learner.config.get_config_for_module("default_policy"),
        batch=batch,
        fwd_out=fwd,
    )
    sd = {k: v.detach() for k, v in module.state_dict().items()}
    o, a = batch[Columns.OBS].double().numpy(), batch[Columns.ACTIONS].double().numpy()
    o2, r = batch[Columns.NEXT_OBS].double().numpy(), batch[Columns.REWARDS].double().numpy()
    done = batch[Columns.TERMINATEDS].double().numpy()

    q = np_mlp(sd, "qf", np.concatenate([o, a], 1))[:, 0]
    mu2 = np.tanh(np_mlp(sd, "target_pi", o2))
    q2 = np_mlp(sd, "target_qf", np.concatenate([o2, mu2], 1))[:, 0]
    y = r + GAMMA * (1 - done) * q2
    mu = np.tanh(np_mlp(sd, "pi", o))
    q_mu = np_mlp(sd, "qf", np.concatenate([o, mu], 1))[:, 0]
    critic_loss, actor_loss = np.mean((q - y) ** 2), -np.mean(q_mu)

    np.testing.assert_allclose(fwd[QF_PREDS].detach().numpy(), q, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(fwd[QF_TARGET_NEXT].numpy(), q2, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(fwd[Q_CURR].detach().numpy(), q_mu, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(loss.item(), critic_loss + actor_loss, rtol=1e-5, atol=1e-6)
    # The two losses are booked separately for their own optimizers.
    from ray.rllib.algorithms.sac.sac_learner import QF_LOSS_KEY
    from ray.rllib.core.learner.learner import POLICY_LOSS_KEY

    np.testing.assert_allclose(learner._temp_losses[("default_policy", QF_LOSS_KEY)].item(), critic_loss, rtol=1e-5)
    np.testing.assert_allclose(learner._temp_losses[("default_policy", POLICY_LOSS_KEY)].item(), actor_loss, rtol=1e-5)


def test_each_loss_moves_only_its_own_network(learner):
    module = module_of(learner)
    batch = fixed_batch()
    fwd = module.forward_train(batch)
    module.zero_grad(set_to_none=True)
    (-fwd[Q_CURR].mean()).backward(retain_graph=True)
    assert all(p.grad is None for p in module.qf.parameters()), "actor loss leaked into the critic"
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in module.pi.parameters())
    module.zero_grad(set_to_none=True)
    critic_target_next = fwd[QF_TARGET_NEXT]
    assert not critic_target_next.requires_grad, "the TD target must not carry gradients"
    ((fwd[QF_PREDS] - critic_target_next) ** 2).mean().backward()
    assert all(p.grad is None for p in module.pi.parameters()), "critic loss leaked into the actor"
    assert all(p.grad is None for p in module.target_qf.parameters())
    module.zero_grad(set_to_none=True)


def test_polyak_update_equals_hand_computed(learner):
    module = module_of(learner)
    before_target = {k: v.clone() for k, v in module.target_qf.state_dict().items()}
    before_target_pi = {k: v.clone() for k, v in module.target_pi.state_dict().items()}
    with torch.no_grad():  # move the main nets away from their targets first
        for p in list(module.qf.parameters()) + list(module.pi.parameters()):
            p.add_(1.0)
    main_q = {k: v.clone() for k, v in module.qf.state_dict().items()}
    main_pi = {k: v.clone() for k, v in module.pi.state_dict().items()}
    learner.after_gradient_based_update(timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**9})
    for k, v in module.target_qf.state_dict().items():
        torch.testing.assert_close(v, TAU * main_q[k] + (1 - TAU) * before_target[k])
    for k, v in module.target_pi.state_dict().items():
        torch.testing.assert_close(v, TAU * main_pi[k] + (1 - TAU) * before_target_pi[k])


def test_actions_stay_in_bounds_and_inference_is_greedy(learner):
    module = module_of(learner)
    obs = torch.tensor(np.random.default_rng(1).normal(scale=1e4, size=(256, 3)), dtype=torch.float32)
    greedy = module.forward_inference({Columns.OBS: obs})[Columns.ACTIONS]
    assert greedy.abs().max() <= 1.0
    assert torch.equal(greedy, module.forward_inference({Columns.OBS: obs})[Columns.ACTIONS])
    for t in (0, 50, 10**6):  # random warm-up, noisy, fully decayed
        a1 = module.forward_exploration({Columns.OBS: obs}, t=t)[Columns.ACTIONS]
        a2 = module.forward_exploration({Columns.OBS: obs}, t=t)[Columns.ACTIONS]
        assert a1.abs().max() <= 1.0
        assert not torch.equal(a1, a2), f"exploration at t={t} is deterministic"


def test_exploration_noise_decays_linearly():
    torch.manual_seed(0)
    cfg = tiny_config(initial_random_steps=0)
    learner = cfg.build_learner(spaces={"default_policy": (OBS_SPACE, ACT_SPACE)})
    module = module_of(learner)
    obs = torch.zeros(20_000, 3)
    mu = module.forward_inference({Columns.OBS: obs})[Columns.ACTIONS]
    assert mu.abs().max() < 0.8, "test needs an actor far from the clip bounds at o = 0"
    stds = []
    for t in (0, 500, 1000, 5000):
        noise = module.forward_exploration({Columns.OBS: obs}, t=t)[Columns.ACTIONS] - mu
        stds.append(noise.std().item())
    # 0.3 -> 0.175 (halfway) -> 0.05, then flat; clipping shaves a little off the widest.
    np.testing.assert_allclose(stds, [0.3, 0.175, 0.05, 0.05], rtol=0.06)


def test_ou_noise_is_correlated_in_time_gaussian_is_not():
    def lag1(noise_type: str) -> float:
        torch.manual_seed(0)
        learner = tiny_config(
            noise_type=noise_type, initial_random_steps=0, exploration_noise=0.05, final_exploration_noise=0.05
        ).build_learner(spaces={"default_policy": (OBS_SPACE, ACT_SPACE)})
        module = module_of(learner)
        obs = torch.zeros(64, 3)
        mu = module.forward_inference({Columns.OBS: obs})[Columns.ACTIONS]
        xs = torch.stack(
            [module.forward_exploration({Columns.OBS: obs}, t=100)[Columns.ACTIONS] - mu for _ in range(400)]
        )
        x = xs[50:].reshape(350, -1).detach()
        return float(np.corrcoef(x[:-1].flatten(), x[1:].flatten())[0, 1])

    assert lag1("ou") > 0.7
    assert abs(lag1("gaussian")) < 0.1


@pytest.mark.parametrize(
    "field, value",
    [
        ("tau", 0.0),
        ("gamma", 1.5),
        ("noise_type", "uniform"),
        ("updates_per_step", -1.0),
        ("actor_hiddens", []),
        ("critic_lr", 0.0),
        ("exploration_noise", -0.1),
        ("twin_q", True),
        ("activation", "gelu"),
    ],
)
def test_validate_names_the_bad_field(field, value):
    cfg = tiny_config(**{field: value})
    with pytest.raises(ValueError, match=f"`{field}`"):
        cfg.validate()


@pytest.mark.parametrize("name", sorted(ACTIVATIONS))
def test_stacked_activation_computes_the_modules_layer(name):
    """The function of each activation (what stacked nets run) and the RLModule's layer compute
    the activation itself, to the bit (ReLU's two run in place: each on its own copy)."""
    x = torch.linspace(-4.0, 4.0, 81)
    expected = ACTIVATIONS[name]()(x)
    torch.testing.assert_close(ACTIVATION_FUNCTIONS[name](x.clone()), expected, rtol=0, atol=0)
    torch.testing.assert_close(activation_layer(name)(x.clone()), expected, rtol=0, atol=0)
    tiny_config(activation=name).validate()


def test_updates_per_step_sets_the_training_intensity():
    cfg = tiny_config(updates_per_step=0.02, train_batch_size_per_learner=128)
    cfg.validate()
    assert cfg.training_intensity == pytest.approx(0.02 * 128)


def test_module_restores_alone_from_its_checkpoint(learner, tmp_path):
    module = module_of(learner)
    module.save_to_path(str(tmp_path / "m"))
    restored = RLModule.from_checkpoint(str(tmp_path / "m"))
    obs = torch.tensor(np.random.default_rng(3).normal(size=(32, 3)), dtype=torch.float32)
    a = module.forward_inference({Columns.OBS: obs})[Columns.ACTIONS]
    b = restored.forward_inference({Columns.OBS: obs})[Columns.ACTIONS]
    torch.testing.assert_close(a, b, rtol=0, atol=0)
