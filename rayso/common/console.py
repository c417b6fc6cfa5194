"""What ``rayso sweep`` prints: one line per stage, and progress with an ETA.

``Progress`` is a tqdm bar on a terminal and, in a log file or a pipe, one plain line per step
(tqdm's meter: ``done/total [elapsed<remaining]``), so a captured log reads top to bottom.
Two Tune callbacks drive it: ``GamesProgress`` (Tier I, games played out of the budget) and
``TrialsProgress`` (a grid, trials finished out of its total, with running and errored counts).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

from ray.tune import Callback
from tqdm import tqdm

BAR_FORMAT = "{desc}: {n_fmt}/{total_fmt} {unit} [{elapsed}<{remaining}]{postfix}"


class Progress:
    """``done/total`` with elapsed time and an ETA; a bar on a TTY, else a line every ``every``
    units (and at the end). ``initial`` counts work done before this run (a resumed grid): it is
    shown but not used for the rate. ``clock``: seconds now (a test passes a fake one)."""

    def __init__(
        self,
        desc: str,
        total: int,
        unit: str,
        initial: int = 0,
        every: int = 1,
        file: TextIO | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.desc, self.total, self.unit, self.every = desc, int(total), unit, max(1, int(every))
        self.file = file or sys.stdout
        self.n = self.initial = int(initial)
        self.postfix = ""
        self.clock = clock
        self.t0 = clock()
        self._printed = None
        self._bar = None
        if self.file.isatty():
            self._bar = tqdm(
                total=self.total,
                initial=self.initial,
                desc=desc,
                unit=unit,
                file=self.file,
                bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} {unit} [{elapsed}<{remaining}]{postfix}",
                dynamic_ncols=True,
            )

    def line(self) -> str:
        return tqdm.format_meter(
            self.n,
            self.total,
            self.clock() - self.t0,
            prefix=self.desc,
            unit=self.unit,
            initial=self.initial,
            bar_format=BAR_FORMAT,
            postfix=self.postfix or None,
        )

    def update(self, n: int, postfix: str = "") -> None:
        n = min(int(n), self.total)
        changed = n != self.n or postfix != self.postfix
        self.n, self.postfix = n, postfix
        if self._bar is not None:
            if changed:
                self._bar.set_postfix_str(postfix, refresh=False)
                self._bar.update(n - self._bar.n)
            return
        # In a log: the first line, then one per ``every`` units done, and the last.
        if self._printed is None or n - self._printed >= self.every or (n == self.total and self._printed != n):
            print(self.line(), file=self.file, flush=True)
            self._printed = n

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class GamesProgress(Callback):
    """Tier I: games played (env steps sampled / steps per game) out of the training budget."""

    def __init__(
        self, games: int, steps_per_game: int, desc: str = "Tier I", file: TextIO | None = None, runs: int = 1
    ) -> None:
        """``games``: each run's budget; ``runs``: the draws trained at once (their games add up)."""
        self.games, self.steps_per_game, self.desc, self.file = games * runs, steps_per_game, desc, file
        self.progress: Progress | None = None
        self.steps: dict[str, int] = {}  # trial id -> its env steps so far

    def on_trial_result(self, iteration: int, trials: list, trial: Any, result: dict, **info) -> None:
        if self.progress is None:
            self.progress = Progress(self.desc, self.games, "games", every=max(1, self.games // 10), file=self.file)
        self.steps[str(getattr(trial, "trial_id", trial))] = int(result.get("num_env_steps_sampled_lifetime") or 0)
        self.progress.update(sum(self.steps.values()) // self.steps_per_game)

    def on_experiment_end(self, trials: list, **info) -> None:
        if self.progress is not None:
            self.progress.close()


class TrialsProgress(Callback):
    """A grid: trials finished out of its total; trials already finished when a resumed grid
    starts are counted as done at the start."""

    def __init__(self, desc: str, total: int, file: TextIO | None = None, unit: str = "trials") -> None:
        self.desc, self.total, self.file, self.unit = desc, total, file, unit
        self.progress: Progress | None = None
        self.retries = 0

    def _counts(self, trials: list) -> tuple[int, int, int]:
        status = [t.status for t in trials]
        return status.count("TERMINATED"), status.count("ERROR"), status.count("RUNNING")

    def _postfix(self, errored: int, running: int) -> str:
        parts = [f"{running} running"]
        if errored:
            parts.append(f"{errored} errored")
        if self.retries:
            parts.append(f"{self.retries} retried")
        return ", ".join(parts)

    def on_step_end(self, iteration: int, trials: list, **info) -> None:
        done, errored, running = self._counts(trials)
        if self.progress is None:
            self.progress = Progress(self.desc, self.total, self.unit, initial=done + errored, file=self.file)
        self.progress.update(done + errored, self._postfix(errored, running))

    def on_trial_recover(self, iteration: int, trials: list, trial: Any, **info) -> None:
        self.retries += 1

    def on_experiment_end(self, trials: list, **info) -> None:
        if self.progress is not None:
            done, errored, running = self._counts(trials)
            self.progress.update(done + errored, self._postfix(errored, running))
            self.progress.close()


def rerun_config(tuner: Any, callbacks: list | None, verbose: int) -> None:
    """A restored ``Tuner`` keeps the RunConfig it was pickled with; give it this run's progress
    callbacks and verbosity (Ray 2.60 keeps the RunConfig on its local tuner)."""
    run_config = getattr(getattr(tuner, "_local_tuner", None), "_run_config", None)
    if run_config is not None:
        run_config.callbacks = list(callbacks or [])
        run_config.verbose = verbose
