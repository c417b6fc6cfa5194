"""Atomic writes leave files with the mode open() would give them (0666 less the umask), so
collaborators on a shared filesystem can read results and checkpoints."""

from __future__ import annotations

import os
import stat

import pandas as pd
import pytest
from support.sweep import make_tiny_workers

from rayso.common.io import atomic_write, current_umask, write_csv, write_json, write_text


@pytest.fixture
def umask():
    """Set the process umask for one test, restore it after."""
    old = os.umask(0o022)
    os.umask(old)
    yield lambda mask: os.umask(mask)
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o077])
def test_written_files_follow_the_umask_like_open(tmp_path, umask, mask):
    umask(mask)
    assert current_umask() == mask
    with open(tmp_path / "plain.txt", "w") as f:
        f.write("x")
    want = _mode(tmp_path / "plain.txt")
    assert want == 0o666 & ~mask
    paths = [
        write_text(tmp_path / "a.txt", "x"),
        write_json(tmp_path / "b.json", {"a": 1}),
        write_csv(tmp_path / "c.csv", pd.DataFrame({"a": [1.0]})),
        atomic_write(tmp_path / "d.bin", lambda tmp: open(tmp, "wb").write(b"\0")),
    ]
    assert {p.name: _mode(p) for p in paths} == {p.name: want for p in paths}
    # No temporary file is left beside them.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.json", "c.csv", "d.bin", "plain.txt"]


def test_overwriting_a_private_file_gives_the_umask_mode(tmp_path, umask):
    umask(0o022)
    path = tmp_path / "r.json"
    path.write_text("{}")
    os.chmod(path, 0o600)
    write_json(path, {"a": 2})
    assert _mode(path) == 0o644


def test_checkpoint_files_are_group_and_world_readable(tmp_path, umask):
    """A Tier I checkpoint (manifest via atomic_write, modules via RLlib) under umask 022."""
    umask(0o022)
    out = make_tiny_workers(tmp_path / "tier1")
    files = [p for p in out.rglob("*") if p.is_file()]
    assert (out / "workers.json") in files
    unreadable = [str(p.relative_to(out)) for p in files if _mode(p) & 0o044 != 0o044]
    assert unreadable == []


def test_display_path_is_relative_under_the_working_directory(tmp_path, monkeypatch):
    from rayso.common.io import display_path

    monkeypatch.chdir(tmp_path)
    assert display_path(tmp_path / "results" / "quick") == "results/quick"
    assert display_path("results/quick") == "results/quick"
    outside = tmp_path.parent / "elsewhere"
    assert display_path(outside) == str(outside)
