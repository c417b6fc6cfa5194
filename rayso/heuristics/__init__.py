"""Interpretation of the learned manager (paper §3.4, SPEC §5-6), read from the results CSVs.

    static.py   option shares per sweep setting (static heuristics)
    phases.py   the mission split into phases with their dominant options (dynamic heuristics)
    tree.py     interpretable state features, a shallow rule tree and its fidelity, TreeManager
    claims.py   the paper's seven claims (SPEC §6) as pass / fail / not decidable checks on paired CIs
    report.py   report.md + heuristics.json (+ tree_manager.pkl)

``main`` is the ``rayso heuristics`` subcommand.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rayso.heuristics.claims import ClaimResult, check_claims
from rayso.heuristics.phases import (Phase, PhaseSplit, counts_from_option_by_step, counts_from_steps,
                                     phases_per_setting, segment_phases)
from rayso.heuristics.report import build_report, load_decisions, write_report
from rayso.heuristics.static import shares_by_manager, shares_by_setting
from rayso.heuristics.tree import (RuleTreeFit, TreeManager, fit_rule_tree, state_features,
                                   tree_rules_text)

__all__ = [
    "ClaimResult", "Phase", "PhaseSplit", "RuleTreeFit", "TreeManager", "build_report",
    "check_claims", "counts_from_option_by_step", "counts_from_steps", "fit_rule_tree",
    "load_decisions", "main", "phases_per_setting", "segment_phases", "shares_by_manager",
    "shares_by_setting", "state_features", "tree_rules_text", "write_report",
]


def main(args: argparse.Namespace) -> tuple[Path, Path]:
    """``rayso heuristics``: build the report from whatever ``args.results`` (default
    ``results/<profile>``) holds; draws the figures it links to."""
    results = Path(args.results) if getattr(args, "results", None) else Path("results") / args.profile
    report, data = write_report(results)
    print(report)
    print(data)
    return report, data
