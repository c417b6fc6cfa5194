"""The published results (docs/results/<profile>/) follow from their own CSVs, and the README
quotes them faithfully.

For every docs/results/<profile>/ folder (written by ``rayso results``), three tables are
recomputed with the project's own functions and must appear, line for line, in its report.md:

- the claims table: ``check_claims`` on games.csv, summary.csv, option_by_step.csv and
  trials.json. steps.csv is not published, so claim 3 (the only claim that reads it) is taken
  from the folder's heuristics.json, written by the same report run;
- the Fig 3 managers table: ``_managers_table`` on games.csv;
- the Tier I resource-value table: ``format_table`` on tier1_eval.json.

README format checked (the "## Results" section, up to the next "## " heading): a table is any
run of consecutive lines starting with "|". A table whose header line is that of one of the three
tables above belongs to the profile of the last ``docs/results/<profile>/`` link written before
it in the section; each of its rows must be a row of the same table in that profile's report.md
(copy the tables verbatim from report.md; dropping rows is allowed, editing a cell is not). Other
tables in the section are not checked, except that one whose first header cell is "claim",
"manager" or "workers" (those of the three tables) must carry the report's header exactly. A hand edit of a number, or a rerun that forgot to update
the README, fails.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from analysis import figures as figs
from analysis.report import write_report
from analysis.claims import check_claims
from analysis.report import _clean, _managers_table, claims_table, load_trials, managers_table
from rayso.common.io import write_json, write_text
from rayso.tier1.resource_value import format_table
from test_heuristics import _write_results

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "results"
PROFILES = sorted(p.name for p in DOCS.iterdir() if (p / "report.md").is_file()) if DOCS.is_dir() else []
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
    """The claims, Fig 3 and resource-value tables as report.md must show them, from the
    folder's CSVs and JSONs; keyed by the table's header line. Cached on the folder's inputs
    (name, size, mtime): a README quotes several tables of one report (each ~5 s to recompute)."""
    inputs = tuple(sorted((p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in Path(folder).iterdir()
                          if p.is_file() and p.name != "report.md"))
    key = (str(Path(folder).resolve()), inputs)
    if key not in _RECOMPUTED:
        _RECOMPUTED[key] = _recompute(Path(folder))
    return _RECOMPUTED[key]


def _recompute(folder: Path) -> dict[str, list[str]]:
    tables = figs.load_results(folder)
    tables["trials"] = load_trials(folder / "trials.json")
    claims = [c.to_dict() for c in check_claims(tables)]
    if "steps" not in tables:  # not published: claim 3 as the report run computed it
        saved = {c["id"]: c for c in json.loads((folder / "heuristics.json").read_text())["claims"]}
        claims = [saved[3] if c["id"] == 3 else c for c in claims]
    out = [claims_table(_clean(claims)), managers_table(_clean(_managers_table(tables["games"])))]
    tier1 = json.loads((folder / "tier1_eval.json").read_text()).get("resource_value")
    if tier1 and "rows" in tier1:
        out.append(format_table(tier1, markdown=True))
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


def check_readme(readme: Path, docs: Path) -> list[str]:
    """Problems: README "## Results" table rows that are not rows of the named profile's report.md
    (whose tables must themselves be recomputable: see ``check_report``)."""
    text = readme.read_text().splitlines()
    try:
        start = next(i for i, x in enumerate(text) if x.strip() == "## Results")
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
            return [f"README table `{block[0][:40]}` names no published profile (link docs/results/<profile>/ "
                    f"before it; got {profile!r})"]
        return []
    recomputed = recomputed_tables(folder)
    if block[0] not in recomputed:
        first = block[0].strip("|").split("|")[0].strip()
        if first in GUARDED:
            return [f"README table `{block[0][:60]}` starts like report.md's {GUARDED[first]} table but its "
                    "header differs: copy the table verbatim from report.md, or start it with another column"]
        return []
    problems = check_report(folder)
    report = {t[0]: t for t in _tables((folder / "report.md").read_text().splitlines())}.get(block[0], [])
    problems += [f"README row not in {folder}/report.md: {row}" for row in block if row not in report]
    return problems


# ---------------------------------------------------------------- the committed folders


@pytest.mark.skipif(not PROFILES, reason="docs/results/ holds no published profile yet "
                    "(run `rayso results --profile quick` after a finished sweep, then commit it)")
@pytest.mark.parametrize("profile", PROFILES or ["none"])
def test_committed_report_follows_from_its_csvs(profile):
    assert check_report(DOCS / profile) == []


@pytest.mark.skipif(not PROFILES, reason="docs/results/ holds no published profile yet")
def test_readme_results_quote_the_committed_reports():
    assert check_readme(ROOT / "README.md", DOCS) == []


# ---------------------------------------------------------------- the checks catch a hand edit


@pytest.fixture(scope="module")
def planted(tmp_path_factory) -> Path:
    """A planted published folder: report.md written from planted CSVs, as `rayso results` copies it."""
    folder = tmp_path_factory.mktemp("planted") / "planted"
    folder.mkdir()
    _write_results(folder, with_tree=False)
    write_json(folder / "trials.json", {"trials": []})
    write_json(folder / "tier1_eval.json", {"resource_value": None})
    write_report(folder, draw_figures=False)
    (folder / "steps.csv").unlink()  # steps.csv stays out of the published folder
    return folder


@pytest.fixture
def published(planted, tmp_path) -> Path:
    """A fresh copy of ``planted`` under tmp_path/docs/results/planted/ (tests edit it)."""
    return Path(shutil.copytree(planted, tmp_path / "docs" / "results" / "planted"))


def _readme(tmp_path: Path, folder: Path) -> Path:
    tables = _tables((folder / "report.md").read_text().splitlines())
    claims = next(t for t in tables if t[0].startswith("| claim |"))
    fig3 = next(t for t in tables if t[0].startswith("| manager | games |"))
    return write_text(tmp_path / "README.md", "\n".join([
        "# x", "", "## Results", "", "From [the quick profile](docs/results/planted/report.md):", "",
        *claims, "", "Fig 3:", "", *fig3[:2], *fig3[3:], "", "| other | table |", "|---|---|", "| 1 | 2 |",
        "", "## Next", "| not | checked |"]) + "\n")


def test_the_checks_pass_on_a_faithful_copy(published, tmp_path):
    folder = published
    assert set(recomputed_tables(folder)) == {claims_table([]).splitlines()[0],
                                              managers_table([]).splitlines()[0]}
    assert check_report(folder) == []
    assert check_readme(_readme(tmp_path, folder), folder.parent) == []


def _edit_number(text: str, row_start: str) -> str:
    """``text`` with the first decimal number of the row starting ``row_start`` changed."""
    lines = text.splitlines()
    i = next(i for i, x in enumerate(lines) if x.startswith(row_start))
    lines[i] = re.sub(r"\d+\.\d+", lambda m: f"{float(m.group()) + 0.5:.4g}", lines[i], count=1)
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("row", ["| 1 | pass |", "| learned |"])
def test_a_hand_edit_of_the_report_fails(published, tmp_path, row):
    folder = published
    report = folder / "report.md"
    report.write_text(_edit_number(report.read_text(), row))
    problems = check_report(folder)
    assert len(problems) == 1 and "differs from the CSVs" in problems[0]


def test_an_edited_csv_fails(published, tmp_path):
    folder = published
    games = (folder / "games.csv").read_text().splitlines()
    games[1] = ",".join(games[1].split(",")[:-1] + ["999"])  # one learned game's score
    (folder / "games.csv").write_text("\n".join(games) + "\n")
    assert any("| manager | games |" in p for p in check_report(folder))


def test_a_hand_edit_of_the_readme_fails(published, tmp_path):
    folder = published
    readme = _readme(tmp_path, folder)
    readme.write_text(_edit_number(readme.read_text(), "| always_vision |"))
    problems = check_readme(readme, folder.parent)
    assert len(problems) == 1 and problems[0].startswith("README row not in") and "always_vision" in problems[0]


def test_a_readme_table_without_its_profile_fails(published, tmp_path):
    folder = published
    readme = _readme(tmp_path, folder)
    readme.write_text(readme.read_text().replace("docs/results/planted/", "docs/results/paper/"))
    assert any("names no published profile" in p for p in check_readme(readme, folder.parent))


def test_a_readme_table_with_an_edited_header_fails(published, tmp_path):
    folder = published
    readme = _readme(tmp_path, folder)
    readme.write_text(readme.read_text().replace("| score CI |", "| CI |", 1))
    problems = check_readme(readme, folder.parent)
    assert len(problems) == 1 and "Fig 3 table but its header differs" in problems[0]
