"""A config YAML that does not parse is refused by every command that reads it: exit 2, one line
naming the file, the line and the column, no traceback, nothing written.

Each of tier1.yaml, tier2.yaml, sweep.yaml, weight_ratio.yaml, costs.yaml and search/tier1.yaml is
copied with the `]` of its first flow sequence removed (an unclosed `[`), and every subcommand that
reads that file is run in-process on the copy (heavy work would start only after the configs are
loaded).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

import rayso.common.config
from rayso.cli import main as cli
from rayso.common.config import CONFIG_DIR, load_yaml


def _break(path: Path) -> int:
    """Drop the `]` of the first `key: [...]` line of ``path``; the 1-based line of that `[`."""
    lines = path.read_text().splitlines(keepends=True)
    for i, line in enumerate(lines):
        code = line.split("#", 1)[0]
        if re.search(r":\s*\[.*\]", code):
            j = code.rindex("]")
            lines[i] = line[:j] + line[j + 1 :]
            path.write_text("".join(lines))
            return i + 1
    raise AssertionError(f"no flow sequence in {path}")


@pytest.fixture
def configs(tmp_path, monkeypatch):
    """A copy of tune_configs/ that the commands read (tier1/tier2 defaults point there), and
    tmp_path as the working directory (so no Tier I checkpoint exists and nothing lands in the repo)."""
    copy = tmp_path / "tune_configs"
    shutil.copytree(CONFIG_DIR, copy)
    monkeypatch.setattr(rayso.common.config, "CONFIG_DIR", copy)  # every stage looks it up there
    monkeypatch.chdir(tmp_path)
    return copy


COMMANDS = {
    "tier1.yaml": [
        ["train-workers", "--config", "{cfg}/tier1.yaml"],
        ["sweep", "--config", "{cfg}/sweep.yaml"],
        ["search", "--config", "{cfg}/search/tier1.yaml"],
    ],
    "search/tier1.yaml": [["search", "--config", "{cfg}/search/tier1.yaml"]],
    "tier2.yaml": [
        ["train-manager", "--config", "{cfg}/tier2.yaml"],
        ["evaluate"],
        ["sweep", "--config", "{cfg}/sweep.yaml"],
    ],
    "weight_ratio.yaml": [["sweep", "--config", "{cfg}/sweep.yaml"]],
    "costs.yaml": [["sweep", "--config", "{cfg}/sweep.yaml"]],
    "sweep.yaml": [["sweep", "--config", "{cfg}/sweep.yaml"]],
}


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_unclosed_bracket_is_refused_with_file_line_and_column(configs, capsys, name):
    line = _break(configs / name)
    for argv in COMMANDS[name]:
        argv = [a.format(cfg=configs) for a in argv]
        before = sorted(p.relative_to(configs.parent) for p in configs.parent.rglob("*"))
        assert cli(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, (argv, err)
        assert err[0].startswith(f"rayso {argv[0]}: error: "), err[0]
        # (`rayso search` prefixes the search YAML it was reading when it names another file.)
        assert f"config file `{configs / name}` does not parse at line " in err[0], err[0]
        assert re.search(r"line \d+, column \d+", err[0]), err[0]
        # The line that opened the unclosed `[` is named.
        assert f"flow sequence at line {line}, column " in err[0], err[0]
        assert sorted(p.relative_to(configs.parent) for p in configs.parent.rglob("*")) == before


def test_load_yaml_names_the_position(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("defaults:\n  a: 1\n   b: 2\n")
    with pytest.raises(ValueError) as err:
        load_yaml(bad)
    message = str(err.value)
    assert message.startswith(f"config file `{bad}` does not parse at line 3, column ")
    assert "\n" not in message
