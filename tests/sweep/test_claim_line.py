"""The console line of a claim judged across draws, as `rayso sweep --draws` prints it."""

import json
from pathlib import Path

from rayso.sweep.run import claim_line

PUBLISHED = Path(__file__).resolve().parents[2] / "docs" / "results" / "quick_draws5" / "heuristics.json"


def test_a_claim_line_gives_each_judged_condition_with_its_ci_and_survives_missing_numbers():
    claim = {
        "id": 2,
        "status": "not decidable",
        "details": {
            "conditions": {
                "a": {
                    "role": "judged",
                    "label": "gap",
                    "mean": -0.35,
                    "ci_low": -2.0,
                    "ci_high": 1.43,
                    "op": "<=",
                    "limit": 0.0,
                },  # fmt: skip
                "b": {"role": "shown", "label": "shown only", "mean": 1.0},
                "c": {"role": "judged", "name": "claim2.missing", "op": "<=", "limit": 0.0},  # no data: no numbers
            }
        },
    }
    line = claim_line(claim, 5)
    assert (
        line
        == "claim 2: not decidable across 5 draws: gap -0.35 [-2, 1.43] <= 0.0; claim2.missing nan [nan, nan] <= 0.0"
    )
    assert claim_line({"id": 5, "status": "fail", "details": None}, 3) == "claim 5: fail across 3 draws"


def test_every_published_claim_prints():
    for claim in json.loads(PUBLISHED.read_text())["claims"]:
        assert claim_line(claim, 5).startswith(f"claim {claim['id']}: {claim['status']} across 5 draws: ")
