"""``rayso equivalence A B``: is study B equivalent to study A, draw for draw, within fixed margins?

The precision validation of design.md §2.6 (A trained in fp32, B in bf16), and any other change
of recipe that should change nothing. A and B are studies of several training draws
(``results/<profile>_draws<K>/`` of ``rayso sweep --draws K``) of the same draws: draw k of A and
draw k of B share their Tier I seed, their Tier II seeds and every held-out game. Per draw, each
quantity's B − A is taken; across the draws:

- the mean B − A with its stratified-bootstrap CI (``stats.across_draws``; the learned manager's
  score also resamples the paired held-out games within each draw) and the t CI over the draws;
- the verdict against the quantity's margin m (``MARGINS``, fixed in design.md §2.6 before any
  run): ``equivalent`` when both CIs lie inside ±m (two one-sided tests, read off the wider
  interval: five draws' percentile bootstrap alone is too narrow to carry the claim),
  ``not equivalent`` when the bootstrap CI lies wholly outside ±m, ``not decidable`` otherwise.

Quantities without a margin (the other options' regret and value) are reported, not judged.
Written to ``out``: ``equivalence.csv`` (one row per quantity) and ``equivalence.md``. Refused,
with a ``ValueError`` naming what differs, before anything is written: studies of other draws
or Tier I seeds, or whose learned managers did not play the same held-out games.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.draws import DRAW, with_draw
from rayso.common import stats
from rayso.common.io import csv_file, read_json, write_csv, write_text
from rayso.common.schema import MANIFEST_FILE, OPTIONS, TIER1_DRAWS_FILE

# design.md §2.6: |B - A| allowed, and its across-draw CI must lie inside +-it.
MARGINS = {"value(both)": 2.0, "regret(both)": 2.0, "learned score": 1.5}
LEARNED = "learned"  # the manager of games.csv judged: the Figs 3-4 one, at the default setting
TABLE_FILE, REPORT_FILE = "equivalence.csv", "equivalence.md"
EQUIVALENT, NOT_EQUIVALENT = "equivalent", "not equivalent"


@dataclass
class Study:
    name: str
    manifest: dict
    tier1: pd.DataFrame  # tier1_draws.csv: draw, option, regret, value, precision
    games: pd.DataFrame  # games.csv of the learned manager, with its draw


def load(folder: str | os.PathLike) -> Study:
    folder = Path(folder)
    found = {name: csv_file(folder, name) for name in (MANIFEST_FILE, TIER1_DRAWS_FILE, "games.csv")}
    for name, path in found.items():
        if path is None:
            raise ValueError(f"{folder} has no {name}: not the study of several draws (`rayso sweep --draws K`)")
    games = with_draw(pd.read_csv(found["games.csv"]))
    return Study(
        folder.name,
        read_json(folder / MANIFEST_FILE),
        pd.read_csv(folder / TIER1_DRAWS_FILE),
        games[games["manager"] == LEARNED],
    )


def check(a: Study, b: Study) -> list[int]:
    """The shared draws, or a ``ValueError`` naming what keeps the studies from being paired."""
    seeds = {s.name: {d[DRAW]: d["tier1_seed"] for d in s.manifest.get("draws", [])} for s in (a, b)}
    if seeds[a.name] != seeds[b.name]:
        raise ValueError(
            f"{a.name} and {b.name} are not the same draws (Tier I seeds {seeds[a.name]} and {seeds[b.name]})"
        )
    draws = sorted(seeds[a.name])
    for d in draws:
        ga, gb = (set(s.games.loc[s.games[DRAW] == d, "seed"]) for s in (a, b))
        if not ga or ga != gb:
            raise ValueError(f"{a.name} and {b.name} did not play the same held-out games at draw {d}")
    return draws


def _tier1(s: Study, draws: list[int], column: str, option: str) -> np.ndarray:
    t = s.tier1[s.tier1["option"] == option].set_index(DRAW)[column]
    return np.array([float(t.loc[d]) for d in draws])


def _paired_games(a: Study, b: Study, draws: list[int]) -> list[np.ndarray]:
    """Per draw, the learned manager's B − A score on each shared held-out game."""
    out = []
    for d in draws:
        pa, pb = (s.games[s.games[DRAW] == d][["seed", "score"]] for s in (a, b))
        m = pa.merge(pb, on="seed", suffixes=("_a", "_b"))
        out.append((m["score_b"] - m["score_a"]).to_numpy())
    return out


def judge(boot: stats.Interval, t: stats.Interval, margin: float | None) -> str:
    if margin is None:
        return "-"
    if boot.defined and (boot.low > margin or boot.high < -margin):
        return NOT_EQUIVALENT
    inside = all(ci.defined and -margin <= ci.low and ci.high <= margin for ci in (boot, t))
    return EQUIVALENT if inside and abs(boot.mean) <= margin else "not decidable"


def rows(a: Study, b: Study, draws: list[int]) -> pd.DataFrame:
    quantities = [(f"value({o})", "value", o) for o in OPTIONS[1:]] + [(f"regret({o})", "regret", o) for o in OPTIONS]
    out = []
    for name, column, option in quantities:
        va, vb = _tier1(a, draws, column, option), _tier1(b, draws, column, option)
        out.append((name, va, vb, None))
    per_game = _paired_games(a, b, draws)
    score = lambda s: np.array([s.games.loc[s.games[DRAW] == d, "score"].mean() for d in draws])  # noqa: E731
    out.append(("learned score", score(a), score(b), per_game))
    table = []
    for name, va, vb, games in out:
        delta = vb - va
        boot, t = stats.across_draws(delta, games), stats.t_ci(delta)
        margin = MARGINS.get(name)
        table.append(
            {
                "quantity": name,
                "draws": len(draws),
                "a": float(va.mean()),
                "b": float(vb.mean()),
                "delta": boot.mean,
                "boot_low": boot.low,
                "boot_high": boot.high,
                "t_low": t.low,
                "t_high": t.high,
                "margin": margin if margin is not None else np.nan,
                "verdict": judge(boot, t, margin),
                "per_draw_delta": " ".join(f"{x:+.2f}" for x in delta),
            }
        )
    return pd.DataFrame(table)


def render(a: Study, b: Study, table: pd.DataFrame) -> str:
    judged = table[table["verdict"] != "-"]
    holds = bool((judged["verdict"] == EQUIVALENT).all())
    f = lambda x: f"{x:+.2f}" if np.isfinite(x) else "nan"  # noqa: E731
    lines = [
        f"# {b.name} against {a.name}, draw for draw",
        "",
        f"**{b.name} is {'equivalent' if holds else 'not shown equivalent'} to {a.name}** within the margins "
        f"of design.md §2.6 ({', '.join(f'{q} ±{m:g}' for q, m in MARGINS.items())}), over "
        f"{int(table['draws'].iloc[0])} paired draws.",
        "",
        "B − A per quantity: the mean over draws, its "
        f"{stats.DRAWS_GAMES_KIND} (the learned score; the Tier I rows resample draws only) and the "
        f"{stats.T_KIND.replace('seeds', 'draws')}. Equivalent: both CIs inside ± the margin.",
        "",
        f"| quantity | {a.name} | {b.name} | B − A | bootstrap CI | t CI | margin | verdict | per draw |",
        "| --- | ---: | ---: | ---: | --- | --- | ---: | --- | --- |",
    ]
    for r in table.itertuples():
        margin = f"±{r.margin:g}" if np.isfinite(r.margin) else "-"
        lines.append(
            f"| {r.quantity} | {r.a:.2f} | {r.b:.2f} | {f(r.delta)} | [{f(r.boot_low)}, {f(r.boot_high)}] | "
            f"[{f(r.t_low)}, {f(r.t_high)}] | {margin} | {r.verdict} | {r.per_draw_delta} |"
        )
    return "\n".join(lines) + "\n"


def equivalence(a_dir: str | os.PathLike, b_dir: str | os.PathLike, out: str | os.PathLike) -> pd.DataFrame:
    """Check, then write equivalence.csv and equivalence.md under ``out``; the table."""
    a, b = load(a_dir), load(b_dir)
    draws = check(a, b)
    if len(draws) < stats.MIN_DRAWS:
        raise ValueError(f"{len(draws)} shared draws: an across-draw CI needs at least {stats.MIN_DRAWS}")
    table = rows(a, b, draws)
    out = Path(out)
    write_csv(out / TABLE_FILE, table)
    write_text(out / REPORT_FILE, render(a, b, table))
    return table


def main(args: argparse.Namespace) -> pd.DataFrame:
    out = args.out or Path("results") / f"equivalence_{Path(args.a).name}_{Path(args.b).name}"
    table = equivalence(args.a, args.b, out)
    print((Path(out) / REPORT_FILE).read_text())
    return table
