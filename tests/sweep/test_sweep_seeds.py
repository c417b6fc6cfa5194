"""``rayso sweep --seeds 2`` on a tiny config, end to end, run twice.

Each seed trains its own tiny Tier I (4 games, 16-unit nets) into its own folder and runs the
whole tiny study over it; the seeds table is built from the two reports. The second run reuses
both studies: no Tier I is trained again and the table is unchanged.

Budget: about 3 minutes on 2 cores.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from support.sweep import run_sweep, write_tiny_config

from rayso.tier1.workers import training_record

TINY_TIER1 = {
    "tier1": {"games": 4, "num_envs": 2, "checkpoint_games": 4, "torch_threads": 1},
    "ddpg": {
        "actor_hiddens": [16],
        "critic_hiddens": [16],
        "batch_size": 32,
        "learning_starts": 100,
        "initial_random_steps": 50,
        "updates_per_step": 0.05,
    },
    "eval": {"games": 20},
}

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    root = tmp_path_factory.mktemp("seeds")
    config = write_tiny_config(root, None, tier1_overrides=TINY_TIER1)
    first = run_sweep(config, "tiny", "--seeds", "2")
    table = (root / "results" / "tiny_seeds" / "seeds.csv").read_bytes()
    second = run_sweep(config, "tiny", "--seeds", "2")
    return root, first, second, table


def test_each_seed_trains_its_own_workers_and_study(seeds):
    root, first, _, _ = seeds
    assert first.returncode == 0, first.stderr[-3000:]
    assert first.stdout.count("training it (tier1 profile `quick`") == 2
    for study, seed in (("tiny", 0), ("tiny_seed1", 1)):
        workers = root / "checkpoints" / study / "tier1"
        assert training_record(workers)["config"]["tier1"]["seed"] == seed
        assert (root / "results" / study / "report.md").is_file()
    a = root / "checkpoints" / "tiny" / "tier1"
    b = root / "checkpoints" / "tiny_seed1" / "tier1"
    va = json.loads((a / "tier1_eval.json").read_text())["resource_value"]["rows"]["learned"]["regret"]
    vb = json.loads((b / "tier1_eval.json").read_text())["resource_value"]["rows"]["learned"]["regret"]
    assert not np.allclose(list(va.values()), list(vb.values()))  # other seeds, other workers


def test_the_table_is_the_two_reports(seeds):
    root, _, _, _ = seeds
    frame = pd.read_csv(root / "results" / "tiny_seeds" / "seeds.csv")
    assert list(frame["seed"]) == [0, 1] and list(frame["study"]) == ["tiny", "tiny_seed1"]
    for _, row in frame.iterrows():
        claims = json.loads((root / "results" / row["study"] / "heuristics.json").read_text())["claims"]
        assert [row[f"claim_{c['id']}"] for c in claims] == [c["status"] for c in claims]
        ev = json.loads((root / "checkpoints" / row["study"] / "tier1" / "tier1_eval.json").read_text())
        assert row["value_both"] == pytest.approx(ev["resource_value"]["rows"]["learned"]["value"]["both"], rel=1e-5)
    text = (root / "results" / "tiny_seeds" / "README.md").read_text()
    assert "over 2 Tier I training seeds" in text and "| seeds passing |" in text


def test_a_rerun_reuses_both_studies(seeds):
    root, _, second, table = seeds
    assert second.returncode == 0, second.stderr[-3000:]
    assert "training it" not in second.stdout
    assert second.stdout.count("Tier I: reusing") == 2
    assert (root / "results" / "tiny_seeds" / "seeds.csv").read_bytes() == table
