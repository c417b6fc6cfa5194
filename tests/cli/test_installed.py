"""Configs travel with the package: a non-editable install of the checkout, run from an empty
directory outside it, finds its YAML profiles inside the installed package.

The wheel is built from the checkout (no dependencies: they are this venv's) and unpacked into a
folder that goes first on PYTHONPATH, so the installed copy, not the checkout, is imported.
Budget: about 20 s (a wheel build and 20 games of two scripted managers).
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import pandas as pd
from support.sweep import REPO


def test_an_installed_rayso_finds_its_configs_from_an_empty_directory(tmp_path):
    dist, site, empty = tmp_path / "dist", tmp_path / "site", tmp_path / "empty"
    empty.mkdir()
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist), str(REPO)],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = dist.glob("rayso-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {"rayso/tune_configs/tier2.yaml", "rayso/tune_configs/sweep.yaml"} <= set(names)
    zipfile.ZipFile(wheel).extractall(site)

    env = {**os.environ, "PYTHONPATH": str(site)}
    where = subprocess.run(
        [sys.executable, "-c", "import rayso.common.config as c; print(c.__file__); print(c.CONFIG_DIR)"],
        capture_output=True, text=True, cwd=empty, env=env,
    )  # fmt: skip
    module, config_dir = where.stdout.split()
    assert module.startswith(str(site)) and config_dir == str(site / "rayso" / "tune_configs")

    cmd = [sys.executable, "-m", "rayso.cli", "evaluate", "--profile", "quick", "--workers", "greedy",
           "--managers", "always_none,random", "--games", "20"]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=empty, env=env, timeout=300)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    games = pd.read_csv(empty / "results" / "quick" / "games.csv")
    assert sorted(set(games["manager"])) == ["always_none", "random"] and len(games) == 40
