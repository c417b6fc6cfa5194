"""The report's section on a team of managers (``tier2.groups``, design.md §3.2): each manager alone.

With several managers steps.csv carries one row per step and manager (``unit``, ``group``),
units.csv the sweep's summary per manager, and decisions.npz one option per manager. Per
manager this section gives its option shares, its phases, its distilled rule tree, and the
verdicts of the claims that are about a manager's behaviour:

* claim 3 (resources early, then less: its steps in the Figs 3-4 evaluation),
* claim 4 (it spends less as w grows: units.csv, the w grid),
* claim 6 (it picks the cheap resource: units.csv, the costs grid),

judged exactly as the team's are (``analysis.claims``). Claims 1, 2, 5 and 7 judge the team's
score and cost and the workers' resource values: they apply to the team only, and the main table
judges them there. A manager's own score is not judged against the paper: with the team reward
it does not optimise it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from analysis import claims as claims_mod
from rayso.common.schema import OPTIONS
from rayso.heuristics import phases as phases_mod
from rayso.heuristics.tree import fit_rule_tree, state_features

BEHAVIOUR_CLAIMS = (3, 4, 6)  # judged per manager; the others judge the team


def units_section(tables: dict[str, pd.DataFrame], decisions: dict | None, seed: int = 0) -> dict | None:
    """Per manager of a team: shares, phases, rule tree, claims 3/4/6; None for one manager."""
    steps = tables.get("steps")
    if steps is None or "unit" not in steps.columns:
        return None
    learned = steps[steps["manager"] == "learned"]
    units = tables.get("units")
    out = []
    for (unit, group), rows in learned.groupby(["unit", "group"], sort=True):
        shares = rows["option"].value_counts(normalize=True)
        own = units[units["unit"] == unit] if units is not None else None
        summary = own if own is not None and len(own) else None
        verdicts = [
            *claims_mod.check_claims({"steps": rows}, ids=(3,)),
            *claims_mod.check_claims({"summary": summary} if summary is not None else {}, ids=(4, 6)),
        ]
        split = phases_mod.segment_phases(phases_mod.counts_from_steps(rows))
        out.append(
            {
                "unit": int(unit),
                "group": str(group),
                "shares": {o: float(shares.get(o, 0.0)) for o in OPTIONS},
                "phases": split.to_dict(),
                "claims": [c.to_dict() for c in verdicts],
                "tree": _unit_tree(decisions, int(unit), seed),
            }
        )
    return {"managers": out, "team_claims": [c for c in range(1, 8) if c not in BEHAVIOUR_CLAIMS]}


def _unit_tree(decisions: dict | None, unit: int, seed: int) -> dict[str, Any]:
    """The rule tree distilled from one manager's decisions (features of the full state)."""
    if decisions is None or np.ndim(decisions["option"]) != 2:
        return {"skipped": "no per-manager decisions (decisions.npz)"}
    features = state_features(
        decisions["full_obs"], decisions["t"], decisions["num_agents"], decisions["num_landmarks"],
        decisions["base_vision"],
    )  # fmt: skip
    fit = fit_rule_tree(features, decisions["option"][:, unit], games=decisions["game"], seed=seed)
    return fit.to_dict()


def render_units(section: dict | None, fmt, figure: str | None = None) -> list[str]:
    """The markdown of ``units_section`` (nothing for one manager); ``figure``: the path of Fig 4
    per manager."""
    if section is None:
        return []
    team = ", ".join(map(str, section["team_claims"]))
    out = [
        "## Several managers: each one alone",
        "",
        f"Claims {', '.join(map(str, BEHAVIOUR_CLAIMS))} are about how a manager grants resources and "
        f"are judged per manager below, as the team's are; claims {team} judge the team's score and "
        "cost and the workers' resource values, and apply to the team (the table above). Features of "
        "the rule trees are of the full state, which a manager that sees its group only does not see: "
        "a tree describes what a manager does, not what it reads.",
        "",
        "| manager | workers | none | vision | comm | both | phases | claim 3 | claim 4 | claim 6 "
        "| tree depth | fidelity |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in section["managers"]:
        verdicts = [c["status"] for c in m["claims"]]
        tree = m["tree"]
        depth, fidelity = (
            ("—", "—") if "skipped" in tree else (tree["depth"], fmt(tree["fidelity_by_depth"][str(tree["depth"])]))
        )
        out.append(
            f"| {m['unit']} | {m['group'].replace('+', ', ')} | "
            + " | ".join(fmt(m["shares"][o]) for o in OPTIONS)
            + f" | {m['phases']['rule']} | {' | '.join(verdicts)} | {depth} | {fidelity} |"
        )
    out.append("")
    if figure:
        out += [f"![Fig 4 per manager: each manager's option ratio at each step]({figure})", ""]
    for m in section["managers"]:
        out += [f"### Manager {m['unit']} (workers {m['group'].replace('+', ', ')})", ""]
        out += [f"- claim {c['id']}, **{c['status']}**: {c['numbers']}" for c in m["claims"]]
        if "rules" in m["tree"]:
            out += ["", "```", m["tree"]["rules"].rstrip(), "```"]
        out.append("")
    return out
