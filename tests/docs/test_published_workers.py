"""Every published study's workers (docs/results/<profile>/workers/, inference only) are the
workers its report rests on: replayed on the same held-out games, they give its Tier I
resource-value table (tier1_eval.json) to float rounding."""

from __future__ import annotations

import json

import pytest
from support.sweep import REPO

from rayso.env.config import EnvConfig
from rayso.tier1.resource_value import resource_table
from rayso.tier1.workers import load_workers

DOCS = REPO / "docs" / "results"
# the studies whose workers are published
PUBLISHED = (
    *("paper", "paper_rerun", "paper_maddpg", "quick", "quick_n6", "quick_n6_shared", "quick_n12"),
    *("quick_n6_set_draws3", "quick_n6_relational_draws3"),  # draw 0's workers of a study of three draws
    *("quick_draws5", "quick_maddpg_draws5", "joint_quick_draws5"),  # draw 0's workers of a study of five
    "quick_n12_relational",  # draw 0's study alone (the study of three draws publishes the same files)
    # published before their studies (`rayso results --workers-only`); N = 24's replay takes minutes
    "paper_n6",
    pytest.param("quick_n24_relational", marks=pytest.mark.slow),
    pytest.param("quick_n24_relational_draw1", marks=pytest.mark.slow),
    pytest.param("quick_n24_relational_draw2", marks=pytest.mark.slow),
    # the scripted coordinating worker (a folder that names its script); its replay takes a minute
    pytest.param("quick_n6_coordinated_10k", marks=pytest.mark.slow),
)


# studies of several draws that publish the same draw 0 as a one-draw study above: (study, draw 0's)
SAME_WORKERS = (
    ("quick_n12_relational_draws3", "quick_n12_relational"),
    ("quick_n24_relational_draws3", "quick_n24_relational"),
    ("quick_n6_coordinated_10k_draws3", "quick_n6_coordinated_10k"),
    ("paper_draws3", "paper"),
    *(("quick_draws10", "quick_draws5"), ("quick_m3_draws5", "quick_draws5")),
    ("quick_maddpg_draws10", "quick_maddpg_draws5"),
)


def test_every_published_folder_of_workers_is_checked():
    """A study published with its workers is replayed above or matched to one that is."""
    named = {p.values[0] if hasattr(p, "values") else p for p in PUBLISHED} | {s for s, _ in SAME_WORKERS}
    published = {f.parent.parent.name for f in DOCS.glob("*/workers/workers.json")}
    assert published - named == set()


@pytest.mark.parametrize("profile", PUBLISHED)
def test_published_workers_reproduce_their_resource_value_table(profile):
    folder = DOCS / profile
    workers = load_workers(folder / "workers")
    table = json.loads((folder / "tier1_eval.json").read_text())["resource_value"]
    env = EnvConfig.from_dict(json.loads((folder / "workers" / "workers.json").read_text())["env"])
    assert env == workers.env
    again = resource_table(workers, env, table["games"], table["seed"], references=False, cis=False)
    for option, regret in table["rows"]["learned"]["regret"].items():
        assert again["rows"]["learned"]["regret"][option] == pytest.approx(regret, rel=1e-6), option
    manifest = json.loads((folder / "workers" / "workers.json").read_text())
    assert manifest["format"] == "inference" and manifest["training"]["fingerprint"]
    assert sum(f.stat().st_size for f in (folder / "workers").rglob("*") if f.is_file()) <= 3 * 2**20


@pytest.mark.parametrize(("profile", "replayed"), SAME_WORKERS)
def test_a_study_of_draws_publishes_the_replayed_workers_of_its_draw_0(profile, replayed):
    """Its workers and their resource-value table are, byte for byte and key for key, those of a
    folder whose replay is tested above."""
    folder, other = DOCS / profile, DOCS / replayed
    files = sorted(p.relative_to(folder) for p in (folder / "workers").rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(other) for p in (other / "workers").rglob("*") if p.is_file())
    for f in files:
        assert (folder / f).read_bytes() == (other / f).read_bytes(), f
    tables = [json.loads((f / "tier1_eval.json").read_text())["resource_value"] for f in (folder, other)]
    assert tables[0] == tables[1]
