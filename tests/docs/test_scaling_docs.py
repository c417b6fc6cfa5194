"""docs/scaling.md quotes ``analysis.scaling``: the command written on the page, run over the
published studies it names, prints the page's tables line for line. A hand edit of a number, or
a study republished without its page, fails.

Budget: ~1 s per study (its tables read; its claims are its report's, which
``test_results_docs`` checks against the study's CSVs).
"""

from __future__ import annotations

import shlex

from support.sweep import REPO

from analysis import scaling

PAGE = REPO / "docs" / "scaling.md"
COMMAND = "python -m analysis.scaling "


def _command_studies(text: str) -> list[str]:
    lines = [x for x in text.splitlines() if x.startswith(COMMAND)]
    assert len(lines) == 1, f"{PAGE.name} must write the command `{COMMAND.strip()} ...` once"
    return shlex.split(lines[0])[3:]


def test_the_page_quotes_the_command_it_names():
    text = PAGE.read_text()
    studies = _command_studies(text)
    assert studies and all((REPO / s / "manifest.json").is_file() for s in studies), studies
    printed = scaling.render([scaling.study(REPO / s) for s in studies])
    for table in printed.strip().split("\n\n"):
        assert table in text, table.splitlines()[0]
