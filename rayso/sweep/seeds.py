"""``rayso sweep --seeds N``: the study at N Tier I training seeds, and their table.

Seed k of the Tier I profile's ``tier1.seed`` s is the study ``<profile>_seed<s+k>`` (its own
workers, Tune experiments and results folder); the profile's own seed s is the profile's study
itself, so a finished ``make sweep`` is seed s of ``--seeds``. The table of all seeds
(``analysis.seeds``) goes to ``<results>/<profile>_seeds/``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from analysis.seeds import write_seeds
from rayso.sweep.config import SweepPlan


def seed_plans(args: argparse.Namespace, make: Callable[[int | None], SweepPlan]) -> list[SweepPlan]:
    """One plan per Tier I training seed: ``--seeds`` over the config's ``tier1.seeds``."""
    base = make(None)
    n = getattr(args, "seeds", None)
    if n is not None and n < 1:
        raise ValueError(f"`--seeds` = {n} must be >= 1")
    n = n or base.config.tier1.seeds
    if n == 1:
        return [base]
    first = base.tier1_config().tier1.seed
    return [make(first + k) for k in range(n)]


def write_table(plans: list[SweepPlan]) -> None:
    """The seeds table of ``plans`` (their studies have run) under ``<results>/<profile>_seeds/``."""
    out = plans[0].results.parent / f"{plans[0].profile}_seeds"
    studies = [(p.tier1_config().tier1.seed, p.results, p.workers) for p in plans]
    table, report = write_seeds(out, plans[0].profile, studies)
    print(f"seeds: {len(plans)} studies -> {report}, {table}", flush=True)
