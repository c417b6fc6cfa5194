"""Shared fixtures. `ray_local`: one small local Ray for the whole session (2 CPUs, no
dashboard), started only by the tests that need it."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("RAY_DISABLE_USAGE_STATS", "1")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


def pytest_configure(config):
    # Tiny networks and batches: one intra-op thread is faster than two fighting over 2 cores.
    import torch

    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def ray_local():
    import ray

    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield ray
    ray.shutdown()
