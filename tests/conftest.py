"""Shared fixtures. `ray_local`: a small local Ray (2 CPUs, no dashboard) for the tests of one
module, shut down after it: other modules check that nothing started Ray, or start their own."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("RAY_DISABLE_USAGE_STATS", "1")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


# The files whose tests keep both cores busy on their own (a local Ray running a tiny sweep, or
# two trainings side by side). With `--dist loadgroup` (`make test`) they form one group, run
# first and one after another by one worker, while the other works through the rest; every
# other file is its own group, so its module fixtures are built once. Two of them at once, one
# per worker, ran 2.5-3x slower each than alone.
BOTH_CORES = (
    "tests/sweep/test_sweep_bundles.py",
    "tests/sweep/test_sweep_run.py",
    "tests/tier1/test_train_draws.py",
    "tests/tier1/test_determinism.py",
)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    if config.getoption("dist", "no") != "loadgroup":
        return
    for item in items:
        path = item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group("both_cores" if path in BOTH_CORES else path))
    items.sort(key=lambda item: item.nodeid.split("::")[0] not in BOTH_CORES)  # stable: that group first


def pytest_configure(config):
    # Tiny networks and batches: one intra-op thread is faster than two fighting over 2 cores.
    import torch

    torch.set_num_threads(1)


@pytest.fixture(scope="module")
def ray_local():
    import ray

    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield ray
    ray.shutdown()
