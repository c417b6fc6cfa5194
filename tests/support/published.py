"""The published results follow from their own CSVs, and a page that quotes them quotes them
verbatim: the checks of tests/docs/test_results_docs.py (whose docstring states the rules).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from analysis import figures as figs
from analysis.budget import budget_section, render
from analysis.claims import judge_claims
from analysis.draws import split
from analysis.report import _clean, _managers_table, claims_table, load_trials, managers_table
from analysis.tier1_section import across_draws, render_across, tier1_workers_name
from rayso.tier1.resource_value import format_table, repriced

GUARDED = {"claim": "claims", "manager": "Fig 3", "workers": "resource-value"}  # first header cells


LINK = re.compile(r"docs/results/([A-Za-z0-9_.-]+)/")


def _tables(lines: list[str]) -> list[list[str]]:
    """Runs of consecutive table lines ("|" first)."""
    out, cur = [], []
    for line in [*lines, ""]:
        if line.startswith("|"):
            cur.append(line.rstrip())
        elif cur:
            out.append(cur)
            cur = []
    return out


_RECOMPUTED: dict[tuple, dict[str, list[str]]] = {}


def recomputed_tables(folder: Path) -> dict[str, list[str]]:
    """The claims, Fig 3, resource-value and budget tables (several draws: also the workers across
    them) as report.md must show them, from the folder's CSVs and JSONs; keyed by the table's header line.
    Cached on the folder's inputs (name, size, mtime): a README quotes several tables of one
    report (each ~5 s to recompute)."""
    inputs = tuple(
        sorted(
            (p.name, p.stat().st_size, p.stat().st_mtime_ns)
            for p in Path(folder).iterdir()
            if p.is_file() and p.name != "report.md"
        )
    )
    key = (str(Path(folder).resolve()), inputs)
    if key not in _RECOMPUTED:
        _RECOMPUTED[key] = _recompute(Path(folder))
    return _RECOMPUTED[key]


def _recompute(folder: Path) -> dict[str, list[str]]:
    tables = figs.load_results(folder)
    tables["trials"] = load_trials(folder / "trials.json")
    # steps.csv is not published: claim 3 reads the default setting's option_by_step.csv rows
    # As the report reads a study of several draws: its claims judged across them, the Fig 3
    # table of draw 0 (one draw: the study's own tables).
    per_draw = split(tables)
    claims = [c.to_dict() for c in judge_claims(per_draw)]
    out = [claims_table(_clean(claims)), managers_table(_clean(_managers_table(per_draw[0]["games"])))]
    evaluation = json.loads((folder / "tier1_eval.json").read_text())
    tier1 = evaluation.get("resource_value")
    if tier1 and "rows" in tier1:
        env = json.loads((folder / "manifest.json").read_text()).get("env")
        out.append(format_table(repriced(tier1, env), markdown=True, workers=tier1_workers_name(evaluation)))
        across = [line for line in render_across(across_draws(folder, repriced(tier1, env))) if line.startswith("|")]
        if across:  # a study of several draws: its workers across the draws
            out.append("\n".join(across))
    budget = [line for line in render(budget_section(per_draw)) if line.startswith("|")]
    if budget:  # a study with curves.csv: whether its Tier II budget is enough
        out.append("\n".join(budget))
    return {t.splitlines()[0]: t.splitlines() for t in out}


def check_report(folder: Path) -> list[str]:
    """Problems: each recomputed table that report.md does not show exactly."""
    shown = {t[0]: t for t in _tables(Path(folder, "report.md").read_text().splitlines())}
    problems = []
    for header, lines in recomputed_tables(folder).items():
        if shown.get(header) != lines:
            diff = sorted(set(lines) ^ set(shown.get(header, [])))[:4]
            problems.append(f"{folder}/report.md: table `{header[:40]}` differs from the CSVs: {diff}")
    return problems


def check_readme(readme: Path, docs: Path, heading: str | None = "## Results") -> list[str]:
    """Problems: table rows of the page's ``heading`` section (the whole page if None) that are
    not rows of the named profile's report.md (whose tables must themselves be recomputable:
    see ``check_report``)."""
    text = readme.read_text().splitlines()
    if heading is None:
        section = text
    else:
        try:
            start = next(i for i, x in enumerate(text) if x.strip() == heading)
        except StopIteration:
            return []
        end = next((i for i in range(start + 1, len(text)) if text[i].startswith("## ")), len(text))
        section = text[start:end]
    problems, profile, block = [], None, []
    checked_headers: set[str] = set()
    for line in [*section, ""]:
        if line.startswith("|"):
            block.append(line.rstrip())
            continue
        if block:
            problems += _check_block(block, profile, docs, checked_headers)
            block = []
        links = LINK.findall(line)
        if links:
            profile = links[-1]
    return problems


def _check_block(block: list[str], profile: str | None, docs: Path, headers: set[str]) -> list[str]:
    folder = docs / profile if profile else None
    if folder is None or not (folder / "report.md").is_file():
        known = {t[0] for p in docs.glob("*/report.md") for t in _tables(p.read_text().splitlines())}
        if block[0] in known or profile is not None:
            return [
                f"README table `{block[0][:40]}` names no published profile (link docs/results/<profile>/ "
                f"before it; got {profile!r})"
            ]
        return []
    recomputed = recomputed_tables(folder)
    if block[0] not in recomputed:
        first = block[0].strip("|").split("|")[0].strip()
        if first in GUARDED:
            return [
                f"README table `{block[0][:60]}` starts like report.md's {GUARDED[first]} table but its "
                "header differs: copy the table verbatim from report.md, or start it with another column"
            ]
        return []
    problems = check_report(folder)
    report = {t[0]: t for t in _tables((folder / "report.md").read_text().splitlines())}.get(block[0], [])
    problems += [f"README row not in {folder}/report.md: {row}" for row in block if row not in report]
    return problems
