"""Ctrl-C during a grid: Tune saves the experiment and returns; the study stops there instead of
going on to the next grid or draw and rewriting its tables and report."""

import pytest

from rayso.sweep.run import stop_if_interrupted


class Grid(list):
    """What ``stop_if_interrupted`` reads of Tune's ``ResultGrid``: one entry per trial and the
    counts of trials that finished and that failed."""

    def __init__(self, trials: int, terminated: int, errors: int) -> None:
        super().__init__(range(trials))
        self.num_terminated, self.num_errors = terminated, errors


def test_a_grid_whose_trials_all_ended_goes_on():
    ended = Grid(4, 3, 1)  # a failed trial ends too: the study reports it and goes on
    assert stop_if_interrupted("costs", ended) is ended


def test_a_grid_left_with_unfinished_trials_stops_the_study(capsys):
    with pytest.raises(KeyboardInterrupt):
        stop_if_interrupted("costs", Grid(4, 2, 1))
    assert capsys.readouterr().out == "costs: interrupted; run the same command again to resume it\n"
