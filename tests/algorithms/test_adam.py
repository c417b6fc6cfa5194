"""rayso's fused Adam does torch's Adam loop's arithmetic, and the learners use it."""

from __future__ import annotations

import torch

from rayso.algorithms.adam import adam


def _run(fused: bool, steps: int = 30) -> list[torch.Tensor]:
    gen = torch.Generator().manual_seed(0)
    params = [
        torch.randn(64, 42, generator=gen, requires_grad=True),
        torch.randn(64, generator=gen, requires_grad=True),
    ]
    opt = adam(params, lr=1e-2) if fused else torch.optim.Adam(params, lr=1e-2, foreach=False)
    for k in range(steps):
        g = torch.Generator().manual_seed(100 + k)
        for p in params:
            p.grad = torch.randn(p.shape, generator=g) * (1.0 + k)
        opt.step()
    return [p.detach() for p in params]


def test_fused_adam_takes_the_loops_steps():
    start = _run(True, steps=0)
    fused, loop = _run(True), _run(False)
    for f, l, s in zip(fused, loop, start):
        assert not torch.equal(l, s)  # the steps moved the parameters
        torch.testing.assert_close(f, l, rtol=1e-5, atol=1e-6)


def test_adam_is_fused_on_cpu_floats_and_the_loop_otherwise():
    assert adam([torch.zeros(3, requires_grad=True)]).param_groups[0]["fused"] is True
    assert not adam([torch.zeros(3, dtype=torch.complex64, requires_grad=True)]).param_groups[0]["fused"]


def test_tier2_learner_steps_with_fused_adam():
    from rayso.tier2.config import Tier2Config
    from rayso.tier2.train import build_dqn_config

    learner = build_dqn_config(Tier2Config.load("quick"), "random_init").build_learner()
    assert learner.optimizer.param_groups and all(g["fused"] for g in learner.optimizer.param_groups)
