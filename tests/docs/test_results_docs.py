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
"manager" or "workers" (those of the three tables) must carry the report's header exactly. A
hand edit of a number, or a rerun that forgot to update the README, fails. docs/results.md is
checked the same way over the whole page.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from support.published import _tables, check_readme, check_report, recomputed_tables
from support.sweep import REPO
from support.synthetic import write_results

from analysis.report import claims_table, managers_table, write_report
from rayso.common.io import write_json, write_text

ROOT = REPO
DOCS = ROOT / "docs" / "results"
PROFILES = sorted(p.name for p in DOCS.iterdir() if (p / "report.md").is_file()) if DOCS.is_dir() else []


# ---------------------------------------------------------------- the committed folders


@pytest.mark.skipif(
    not PROFILES,
    reason="docs/results/ holds no published profile yet "
    "(run `rayso results --profile quick` after a finished sweep, then commit it)",
)
# A study of several draws takes ~20 s to recompute (its claims judged across draws, each with a
# stratified bootstrap over draws and games): checked by `make test-all`.
@pytest.mark.parametrize(
    "profile", [pytest.param(p, marks=pytest.mark.slow) if "_draws" in p else p for p in PROFILES] or ["none"]
)
def test_committed_report_follows_from_its_csvs(profile):
    assert check_report(DOCS / profile) == []


@pytest.mark.skipif(not PROFILES, reason="docs/results/ holds no published profile yet")
def test_readme_results_quote_the_committed_reports():
    assert check_readme(ROOT / "README.md", DOCS) == []


@pytest.mark.skipif(not PROFILES, reason="docs/results/ holds no published profile yet")
def test_results_page_quotes_the_committed_reports():
    page = ROOT / "docs" / "results.md"
    assert sum(line.startswith("| claim |") for line in page.read_text().splitlines()) >= 1  # it quotes some
    assert check_readme(page, DOCS, heading=None) == []


# ---------------------------------------------------------------- the checks catch a hand edit


@pytest.fixture(scope="module")
def planted(tmp_path_factory) -> Path:
    """A planted published folder: report.md written from planted CSVs, as `rayso results` copies it."""
    folder = tmp_path_factory.mktemp("planted") / "planted"
    folder.mkdir()
    write_results(folder, with_tree=False)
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
    return write_text(
        tmp_path / "README.md",
        "\n".join(
            [
                "# x",
                "",
                "## Results",
                "",
                "From [the quick profile](docs/results/planted/report.md):",
                "",
                *claims,
                "",
                "Fig 3:",
                "",
                *fig3[:2],
                *fig3[3:],
                "",
                "| other | table |",
                "|---|---|",
                "| 1 | 2 |",
                "",
                "## Next",
                "| not | checked |",
            ]
        )
        + "\n",
    )


def test_the_checks_pass_on_a_faithful_copy(published, tmp_path):
    folder = published
    assert set(recomputed_tables(folder)) == {claims_table([]).splitlines()[0], managers_table([]).splitlines()[0]}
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


def test_readme_timings_are_the_published_ones():
    """Every "<number> s" the README quotes is a stage time of the published study `make sweep`
    runs (docs/results/quick_draws<K>/ at the quick profile's draws: timings.json, its runs, or
    the Tier I training time of its tier1_eval.json)."""
    from rayso.sweep.draws import study_name
    from rayso.sweep.publish import profile_draws

    quick = DOCS / study_name("quick", profile_draws("quick"))
    timings = json.loads((quick / "timings.json").read_text())
    tier1 = json.loads((quick / "tier1_eval.json").read_text())
    runs = [r["total_s"] for r in timings.get("runs", [])]
    grids = (timings.get("grids_s") or {}).values()
    published = {timings["total_s"], *runs, *grids, tier1.get("train_s", tier1.get("wall_s"))}
    quoted = [
        float(x.replace(",", "")) for x in re.findall(r"\b(\d[\d,]*(?:\.\d+)?) s\b", (ROOT / "README.md").read_text())
    ]
    assert quoted, "the README quotes no stage time"
    assert set(quoted) <= published, set(quoted) - published
