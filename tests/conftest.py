"""Shared fixtures. `ray_local`: a small local Ray (2 CPUs, no dashboard) for the tests of one
module. Any Ray running when a module ends, `ray_local`'s or one the module's code started on its
own (``train_members`` starts one and keeps it for its next call), is shut down then: other
modules check that nothing started Ray, or start their own."""

from __future__ import annotations

import os
import sys

import pytest

os.environ.setdefault("RAY_DISABLE_USAGE_STATS", "1")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


def pytest_configure(config):
    # Tiny networks and batches: one intra-op thread is faster than two fighting over 2 cores.
    import torch

    torch.set_num_threads(1)


@pytest.fixture(scope="module", autouse=True)
def _ray_ends_with_its_module():
    yield
    ray = sys.modules.get("ray")  # a module that never imported Ray started none
    if ray is not None and ray.is_initialized():
        ray.shutdown()


@pytest.fixture(scope="module")
def ray_local():
    import ray

    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield ray  # shut down with its module (`_ray_ends_with_its_module`)
