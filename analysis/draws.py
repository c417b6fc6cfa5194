"""A study's training draws: the tables of one results folder, split by draw.

A **draw** is one Tier I training seed with the Tier II training seeds derived from it; every
draw plays the same held-out games. A study of several draws keeps tidy tables: every results
CSV (games, steps, summary, option_by_step, trial_games, units) and trials.json carry a ``draw``
column, the draw's index 0..K-1. A table without the column (a single-draw study, or one
published before draws existed) is draw 0's.

``split`` turns one study's tables into one dict of tables per draw, in draw order, each the
tables a single-draw study has, so that anything written for one draw (a claim's statistic, a
figure's aggregation) reads a draw unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping

import pandas as pd

DRAW = "draw"  # the column that names a row's training draw


def draw_ids(tables: Mapping[str, pd.DataFrame]) -> list[int]:
    """The draws a study's tables hold, sorted; [0] when no table names a draw."""
    ids = {int(d) for frame in tables.values() if frame is not None and DRAW in frame for d in frame[DRAW].unique()}
    return sorted(ids) or [0]


def split(tables: Mapping[str, pd.DataFrame]) -> list[dict[str, pd.DataFrame]]:
    """One dict of tables per draw (``draw_ids`` order), each without the ``draw`` column. A table
    that names no draw is shared by every draw only if the study has one draw; with several it
    would be ambiguous, so it is refused with a ``ValueError`` naming it."""
    ids = draw_ids(tables)
    if len(ids) > 1:
        loose = [name for name, frame in tables.items() if frame is not None and DRAW not in frame]
        if loose:
            raise ValueError(
                f"a study of {len(ids)} draws needs a `{DRAW}` column in every table; {', '.join(loose)} has none"
            )
    out = []
    for d in ids:
        one = {}
        for name, frame in tables.items():
            if frame is None:
                continue
            one[name] = frame if DRAW not in frame else frame[frame[DRAW] == d].drop(columns=DRAW)
        out.append(one)
    return out


def tag(frame: pd.DataFrame, draw: int) -> pd.DataFrame:
    """``frame`` with its ``draw`` column set to ``draw`` (first column: tidy tables read left to right)."""
    out = frame.drop(columns=DRAW, errors="ignore")  # a copy
    out.insert(0, DRAW, int(draw))
    return out


def with_draw(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` as it is when it names its draws, else as draw 0's (the module docstring's rule)."""
    return frame if DRAW in frame else tag(frame, 0)
