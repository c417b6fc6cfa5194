"""Every module and test path that a docstring, a comment, a doc or a published report names
exists, and every package docstring that lists its modules lists exactly the modules it holds
(the scanner: ``tests/support/paths.py``)."""

from __future__ import annotations

from pathlib import Path

from support.paths import listing_problems, names_in, resolves, unresolved
from support.sweep import REPO

# A planted repository: a package, a module with a class, a test file.
PLANTED = {
    "rayso/__init__.py": '"""The package."""\n',
    "rayso/common/__init__.py": '"""Shared.\n\n    stats.py   the CIs\n"""\n',
    "rayso/common/stats.py": "import math\n\nZ = 1.96\n\n\nclass Interval:\n    low = 0.0\n\n    def text(self):\n"
    "        return ''\n\n\ndef t_ci():\n    pass\n",
    "tests/common/test_stats.py": "def test_it():\n    pass\n",
}


def plant(root: Path) -> Path:
    for name, text in PLANTED.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_the_scanner_reads_paths_and_dotted_names_and_skips_placeholders():
    text = (
        "See rayso/common/stats.py (``rayso.common.stats.t_ci``), tests/common/test_stats.py and "
        "rayso.common. Not read: tests/<stage>/test_<module>.py, rayso/*.py, workers.json, "
        "rayso.egg.json, myrayso.common, docs/results/quick/report.md."
    )
    assert [name for _, name in names_in(text)] == [
        "rayso/common/stats.py",
        "rayso.common.stats.t_ci",
        "tests/common/test_stats.py",
        "rayso.common",
    ]


def test_the_scanner_resolves_what_exists_and_flags_a_planted_bad_name(tmp_path):
    root = plant(tmp_path)
    good = [
        "rayso/common/stats.py",
        "tests/common/test_stats.py",
        "rayso.common",
        "rayso.common.stats",
        "rayso.common.stats.Z",
        "rayso.common.stats.math",
        "rayso.common.stats.t_ci",
        "rayso.common.stats.Interval.text",
        "rayso.common.stats.Interval.low",
    ]
    bad = [
        "rayso/heuristics/claims.py",  # a module that moved
        "tests/test_stats.py",  # a test that moved
        "rayso.stats",  # a module that moved
        "rayso.common.stats.bootstrap_ci",  # a function that is not there
        "rayso.common.stats.Interval.width",  # nor is this attribute
    ]
    assert [n for n in good if not resolves(n, root)] == []
    assert [n for n in bad if resolves(n, root)] == []

    (root / "rayso/common/io.py").write_text('"""Writes: see ``rayso.common.stats.t_ci``."""\n\n# rayso/io.py once\n')
    (root / "README.md").write_text("Tests mirror the package: tests/common/test_stats.py, tests/test_io.py.\n")
    assert unresolved(root) == ["rayso/common/io.py:3: rayso/io.py", "README.md:1: tests/test_io.py"]


def test_a_package_docstring_lists_exactly_its_modules(tmp_path):
    root = plant(tmp_path)
    assert listing_problems(root) == []
    (root / "rayso/common/io.py").write_text('"""Writes."""\n')
    assert listing_problems(root) == ["rayso/common/__init__.py: does not list io.py"]
    (root / "rayso/common/stats.py").unlink()
    assert listing_problems(root) == [
        "rayso/common/__init__.py: lists stats.py, which does not exist",
        "rayso/common/__init__.py: does not list io.py",
    ]


def test_every_named_module_and_test_path_exists():
    assert unresolved(REPO) == []


def test_every_package_docstring_lists_its_modules():
    assert listing_problems(REPO) == []
