"""Adam as one fused kernel per step, for every learner of rayso.

``torch.optim.Adam`` on the CPU defaults to a Python loop of ~10 tensor ops per parameter.
For Tier II's 256x128 Q network that loop was a quarter of a DQN update (1.1 of 5 ms, torch
profiler); ``fused=True`` does the same arithmetic (same moments, same bias correction, same
update, up to float rounding) in one kernel per step, about 0.3 ms. ``tests/algorithms/test_adam.py``
checks the steps against the loop.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch


def adam(params: Iterable[torch.Tensor], **kwargs) -> torch.optim.Adam:
    """``torch.optim.Adam(params, fused=True, **kwargs)``; the loop where the fused kernel
    does not take the parameters (not float tensors on the CPU or CUDA)."""
    params = list(params)
    fusable = all(p.is_floating_point() and p.device.type in ("cpu", "cuda") for p in params)
    return torch.optim.Adam(params, fused=fusable or None, **kwargs)
