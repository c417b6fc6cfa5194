"""A test hook: SIGKILL this driver at a deterministic point of a Tune run.

The kill-and-resume tests must interrupt a run where a resumed run has something to resume
from, and nowhere else. Timing cannot find that point on a busy machine; Tune's saved
experiment state can: it is the file a resumed run restores from. ``RAYSO_KILL_WHEN`` holds
conditions on that saved state, joined by commas, each ``<measure> >= <n>``:

    iteration   the largest ``training_iteration`` that a trial of the saved state reached
    finished    how many trials the saved state marks TERMINATED
    trials      how many trials the saved state holds
    reported    how many of them have reported a result (their folder and name are fixed)
    handed_out  how many trials the saved grid/random searcher has handed out

After every step of the Tune loop the callback reads the saved state; once every condition holds
it kills its own process with SIGKILL (no cleanup, as a crash). Unset, which it always is outside
the tests, ``kill_switch`` adds nothing.
"""

from __future__ import annotations

import json
import os
import re
import signal
from pathlib import Path
from typing import Any

import cloudpickle
from ray import tune

ENV_VAR = "RAYSO_KILL_WHEN"
MEASURES = ("iteration", "finished", "trials", "reported", "handed_out")
_CONDITION = re.compile(r"\s*([a-z_]+)\s*>=\s*(\d+)\s*")


def parse_conditions(text: str) -> dict[str, int]:
    """``"finished>=1, trials>=2"`` -> ``{"finished": 1, "trials": 2}``; ValueError naming the part."""
    out = {}
    for part in text.split(","):
        m = _CONDITION.fullmatch(part)
        if m is None or m.group(1) not in MEASURES:
            raise ValueError(
                f"`{ENV_VAR}`: {part.strip()!r} is not `<measure> >= <n>` with a measure of {', '.join(MEASURES)}"
            )
        out[m.group(1)] = int(m.group(2))
    return out


def _latest(folder: Path, pattern: str) -> Path | None:
    files = sorted(folder.glob(pattern))  # names carry the experiment's start time
    return files[-1] if files else None


def saved_measures(experiment: str | os.PathLike) -> dict[str, int] | None:
    """The measures of the experiment state saved under ``experiment``, or None while there is
    none or it is being written."""
    folder = Path(experiment)
    state_file = _latest(folder, "experiment_state-*.json")
    if state_file is None:
        return None
    try:
        trials = [
            [json.loads(part) if isinstance(part, str) else part for part in entry]
            for entry in json.loads(state_file.read_text())["trial_data"]
        ]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    iterations = [int((meta.get("last_result") or {}).get("training_iteration", 0)) for _, meta in trials]
    measures = {
        "trials": len(trials),
        "finished": sum(state.get("status") == "TERMINATED" for state, _ in trials),
        "reported": sum(it >= 1 for it in iterations),
        "iteration": max(iterations or [0]),
        "handed_out": 0,
    }
    searcher = _latest(folder, "basic-variant-state-*.json")
    if searcher is not None:
        try:
            measures["handed_out"] = sum(it.counter for it in cloudpickle.loads(searcher.read_bytes())["_iterators"])
        except Exception:  # being written now: read it at the next step
            return None
    return measures


class KillWhenSaved(tune.Callback):
    """SIGKILL this process once the experiment state saved under ``experiment`` meets the
    conditions of ``RAYSO_KILL_WHEN`` (see the module docstring). The conditions are read from
    this process's environment at every step: a restored Tuner unpickles its callbacks with
    it, and a rerun without the variable must not die."""

    def __init__(self, experiment: str | os.PathLike):
        self.experiment = Path(experiment)

    def on_step_end(self, iteration: int, trials: list, **info: Any) -> None:
        text = os.environ.get(ENV_VAR)
        if not text:
            return
        measures = saved_measures(self.experiment)
        if measures is not None and all(measures[k] >= n for k, n in parse_conditions(text).items()):
            os.kill(os.getpid(), signal.SIGKILL)


def kill_switch(experiment: str | os.PathLike) -> list[tune.Callback]:
    """``[KillWhenSaved]`` when ``RAYSO_KILL_WHEN`` is set, else ``[]``. Set, Tune saves its
    experiment state every second (unless ``TUNE_GLOBAL_CHECKPOINT_S`` says otherwise), so the
    saved state follows the run closely."""
    text = os.environ.get(ENV_VAR)
    if not text:
        return []
    parse_conditions(text)  # a bad value fails now, naming the variable
    os.environ.setdefault("TUNE_GLOBAL_CHECKPOINT_S", "1")
    return [KillWhenSaved(experiment)]
