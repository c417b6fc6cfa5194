"""A seed fixes a Tier I run: one config and seed, one thread, on one machine, train the same
workers bit for bit, whatever Python's hash randomisation in the processes Ray starts.

Each run is its own process, with its own ``PYTHONHASHSEED`` (0 and 2 order the set
{worker_0, worker_1, worker_2} differently; Ray's worker processes inherit it). Tier I once handed
RLlib its module ids as a set, so the modules were built, and drew their initial weights from
the seeded torch stream, in an order that changed from process to process.

Budget: two tiny Tier I runs (quick profile cut to 16-unit nets, 8 games on 2 worlds), ~20 s each,
side by side.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from support.sweep import REPO

RUN = """
import dataclasses, hashlib, sys
from pathlib import Path
import ray
from support.tier1 import tiny_tier1
from rayso.tier1 import train as tier1
from rayso.tier1.workers import load_workers
out = Path(sys.argv[1])
ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
cfg = tiny_tier1(games=8, torch_threads=1, eval_games=10)  # the weights, not their scores
cfg = dataclasses.replace(cfg, ddpg=dataclasses.replace(cfg.ddpg, precision=sys.argv[2]))
tier1.train(cfg, out, verbose=0)
ray.shutdown()
h = hashlib.sha256()
for mid, module in sorted(load_workers(out).modules.items()):
    for key, value in sorted(module.state_dict().items()):
        h.update(mid.encode() + key.encode() + value.numpy().tobytes())
print("WEIGHTS", h.hexdigest())
"""


def _weights(tmp_path, hash_seeds: tuple[int, ...], precision: str = "fp32") -> list[str]:
    """The trained weights' hash of one run per hash seed, the runs side by side (one CPU each;
    their output to files, so that neither waits on a full pipe)."""
    runs = []
    for hash_seed in hash_seeds:
        env = {**os.environ, "PYTHONHASHSEED": str(hash_seed), "PYTHONPATH": str(REPO / "tests")}
        env.pop("RAY_ADDRESS", None)
        out = tmp_path / f"run_{precision}_{hash_seed}"
        log = tmp_path / f"run_{precision}_{hash_seed}.log"
        with log.open("w") as f:
            cmd = [sys.executable, "-c", RUN, str(out), precision]
            runs.append((subprocess.Popen(cmd, cwd=REPO, env=env, stdout=f, stderr=subprocess.STDOUT), log))
    hashes = []
    for proc, log in runs:
        proc.wait(timeout=300)
        lines = [line for line in log.read_text().splitlines() if line.startswith("WEIGHTS ")]
        assert proc.returncode == 0 and lines, log.read_text()[-3000:]
        hashes.append(lines[0].split()[1])
    return hashes


def test_two_runs_of_one_config_and_seed_train_the_same_workers(tmp_path):
    first, second = _weights(tmp_path, (0, 2))
    assert first == second


@pytest.mark.slow  # two more Tier I processes (~70 s on 2 cores); bf16 is no profile's default yet
def test_two_bf16_runs_of_one_config_and_seed_train_the_same_workers(tmp_path):
    # bf16's hidden matmuls (design.md §2.6) are as deterministic as fp32's on one machine and
    # thread count (that Tier I hands bf16 to the learner: tests/tier1/test_tier1.py).
    first, second = _weights(tmp_path, (0, 2), "bf16")
    assert first == second
