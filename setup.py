"""Ships tune_configs/ inside the installed package as rayso/tune_configs/."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPy(build_py):
    def run(self):
        super().run()
        target = Path(self.build_lib) / "rayso" / "tune_configs"
        shutil.rmtree(target, ignore_errors=True)
        shutil.copytree(Path(__file__).parent / "tune_configs", target)


setup(cmdclass={"build_py": BuildPy})
