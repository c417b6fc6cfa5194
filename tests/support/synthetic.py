"""Synthetic results with planted structure: phases, a rule, claims that pass or fail by design."""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.draws import tag
from rayso.common.grids import paper_cost_pairs
from rayso.common.io import write_csv
from rayso.common.schema import GAME_COLUMNS, OPTIONS, STEP_COLUMNS, SUMMARY_COLUMNS
from rayso.heuristics.tree import state_features

T, GAMES = 50, 1000
# option probabilities (none, vision, comm, both) of each planted phase
BOTH, VISION, NONE = [0.06, 0.1, 0.04, 0.8], [0.1, 0.75, 0.1, 0.05], [0.78, 0.03, 0.16, 0.03]
N, L, VISION_RANGE = 3, 3, 0.8


PLANT = [(0, 7, BOTH), (8, 21, VISION), (22, 49, NONE)]


def planted_counts(plant, games=GAMES, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([rng.multinomial(games, p) for start, end, p in plant for _ in range(start, end + 1)])


def make_observations(games: int, seed: int):
    """Random worlds laid out as the manager sees them: (games*T, N*D), t, game."""
    rng = np.random.default_rng(seed)
    M = games * T
    pos = rng.uniform(-1, 1, (M, N, 2))
    vel = rng.normal(0, 0.3, (M, N, 2))
    landmarks = rng.uniform(-1, 1, (M, L, 2))
    blocks = []
    for i in range(N):
        others = [pos[:, j] - pos[:, i] for j in range(N) if j != i]
        blocks.append(
            np.concatenate([vel[:, i], pos[:, i], (landmarks - pos[:, i : i + 1]).reshape(M, -1), *others], axis=1)
        )
    t = np.tile(np.arange(T), games)
    return np.concatenate(blocks, axis=1), t, np.repeat(np.arange(games), T)


def planted_rule(features: pd.DataFrame) -> np.ndarray:
    # both early; then vision while some agent sees no landmark; else none
    return np.where(features["t"] < 8, 3, np.where(features["seen_min"] < 1, 1, 0))


W_GRID = np.logspace(-2, 2, 11)


# (regret, cost) per game of each manager; always_o's cost is max_steps x c(o): its price.
MEANS = {
    "learned": (40.0, 10.0),
    "always_none": (70, 0),
    "always_vision": (50, 30),
    "always_comm": (60, 15),
    "always_both": (38, 50),
    "random": (55, 25),
}


def make_games(learned=(40.0, 10.0), w=1.0, games=50, seed=0, **means) -> pd.DataFrame:
    means = {**MEANS, "learned": learned, **means}
    rng = np.random.default_rng(seed)
    rows = []
    for m, (regret, cost) in means.items():
        r = regret + rng.normal(0, 1, games)
        c = np.full(games, float(cost))
        rows += [(m, g, 10_000 + g, r[g], c[g], r[g] + w * c[g]) for g in range(games)]
    return pd.DataFrame(rows, columns=GAME_COLUMNS)


def make_steps(early=BOTH, late=NONE, mid=VISION, games=200, seed=0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for t in range(T):
        p = early if t < 10 else (mid if t < 25 else late)
        for g, o in enumerate(rng.choice(4, size=games, p=p)):
            rows.append(("learned", g, t, OPTIONS[o], 1.0, 0.1))
    return pd.DataFrame(rows, columns=STEP_COLUMNS)


def margin_of(cv, cc, pattern="grows"):
    x = abs(np.log(cv / cc))
    if pattern == "grows":
        return 0.1 + 0.08 * x
    # the extremes beat the balanced pair (the old check), but the margin falls in between
    return 0.6 if x > 4 else (0.1 if x == 0 else 0.5 - 0.08 * x)


def make_summary(
    none_at_max=0.95,
    lose_at_w=None,
    margin="grows",
    cheap_share=0.95,
    seeds=3,
    w_shares=None,
    resource_share=0.5,
    diff_ci=1.0,
) -> pd.DataFrame:
    """summary.csv of both grids: learned beats random everywhere by a margin, per-trial CIs
    of +-1 over games (``diff_ci`` for the paired difference)."""
    rows, trial = [], 0

    def add(grid, w, cv, cc, seed, learned, random, lshares):
        nonlocal trial
        for m, score, shares in (("learned", learned, lshares), ("random", random, [0.25] * 4)):
            diff = learned - random if m == "learned" else np.nan
            rows.append(
                (
                    grid,
                    f"{grid}_{trial:02d}",
                    w,
                    cv,
                    cc,
                    seed,
                    m,
                    score,
                    3.0,
                    score - 1,
                    score + 1,
                    diff,
                    diff - diff_ci,
                    diff + diff_ci,
                    score - 5,
                    5.0,
                    *shares,
                    100,
                )
            )
        trial += 1

    for i, w in enumerate(W_GRID):
        none = 0.1 + (none_at_max - 0.1) * i / (len(W_GRID) - 1)
        shares = w_shares[i] if w_shares is not None else [none, *[(1 - none) / 3] * 3]
        for seed in range(seeds):
            learned = 40 + 5 * i + seed
            add("weight_ratio", w, 0.2, 0.1, seed, learned, learned * (0.9 if i == lose_at_w else 1.3), shares)
    for cv, cc in paper_cost_pairs():
        extreme = max(cv, cc) / min(cv, cc) >= 100
        cheap = "comm" if cv > cc else "vision"
        shares = dict(none=0.5, vision=0.2, comm=0.2, both=0.1)
        if extreme:
            other = "vision" if cheap == "comm" else "comm"
            r = resource_share
            shares = {
                "none": 1 - r,
                cheap: r * cheap_share,
                other: r * (1 - cheap_share) / 2,
                "both": r * (1 - cheap_share) / 2,
            }
        for seed in range(seeds):
            learned = 50.0 + seed
            add(
                "costs",
                1.0,
                cv,
                cc,
                seed,
                learned,
                learned / (1 - margin_of(cv, cc, margin)),
                [shares[o] for o in OPTIONS],
            )
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def make_option_by_step(summary: pd.DataFrame) -> pd.DataFrame:
    rows = []
    keys = summary[summary["manager"] == "learned"][["grid", "trial", "w", "vision_cost", "comm_cost", "seed"]]
    for k in keys.itertuples(index=False):
        plant = PLANT if k.w < 1 else [(0, 49, NONE)]
        counts = planted_counts(plant, games=100, seed=int(k.trial.rsplit("_", 1)[1]))
        for t in range(T):
            rows += [(*k, "learned", t, o, n) for o, n in zip(OPTIONS, counts[t])]
    return pd.DataFrame(rows, columns=[*keys.columns, "manager", "t", "option", "count"])


def with_default_steps(option_by_step: pd.DataFrame, steps: pd.DataFrame) -> pd.DataFrame:
    """``option_by_step`` whose rows at the default setting (the weight grid at w = 1) count the
    learned manager's steps of ``steps``: in a study they are the same manager on the same games."""
    counts = pd.crosstab(
        steps.loc[steps["manager"] == "learned", "t"], steps.loc[steps["manager"] == "learned", "option"]
    )
    counts = counts.reindex(columns=list(OPTIONS), fill_value=0)
    default = (option_by_step["grid"] == "weight_ratio") & np.isclose(option_by_step["w"], 1.0)
    rows = option_by_step[default]
    out = option_by_step.copy()
    out.loc[default, "count"] = [int(counts.at[t, o]) for t, o in zip(rows["t"], rows["option"])]
    return out


def write_results(folder, with_tree=True):
    games, steps, summary = make_games(), make_steps(games=60), make_summary()
    summary = summary[summary["w"].isin(W_GRID[[0, 5, 10]]) | (summary["grid"] == "costs")]
    if with_tree:
        tree_games = games[games["manager"] == "learned"].assign(manager="tree", regret=45.0, score=55.0)
        games = pd.concat([games, tree_games])
    write_csv(folder / "games.csv", games)
    write_csv(folder / "steps.csv", steps)
    write_csv(folder / "summary.csv", summary)
    write_csv(folder / "option_by_step.csv", with_default_steps(make_option_by_step(summary), steps))
    if with_tree:
        obs, t, game = make_observations(40, seed=2)
        option = planted_rule(state_features(obs, t, N, L, VISION_RANGE))
        np.savez(
            folder / "decisions.npz",
            full_obs=obs,
            t=t,
            option=option,
            game=game,
            num_agents=N,
            num_landmarks=L,
            base_vision=VISION_RANGE,
        )
    return games, steps, summary


SCORED = ("games", "summary", "trial_games")  # the tables whose rows carry a manager's score


def make_draws(k: int, tables, shift: float = 1.0, manager: str = "learned") -> dict[str, pd.DataFrame]:
    """``k`` training draws of planted tables, tidy (one ``draw`` column): ``tables`` is one dict of
    single-draw tables, copied for every draw, or a list of ``k`` such dicts. In draw d, the
    ``manager``'s score and regret (games.csv, summary.csv) are ``d * shift`` higher (worse: scores
    are losses), so draws differ by a planted amount."""
    per = list(tables) if isinstance(tables, (list, tuple)) else [tables] * k
    if len(per) != k:
        raise ValueError(f"{len(per)} tables for {k} draws")
    out: dict[str, list[pd.DataFrame]] = {}
    for d, one in enumerate(per):
        for name, frame in one.items():
            frame = frame.copy()
            if name in SCORED and "manager" in frame:
                rows = frame["manager"] == manager
                for col in ("score", "regret"):
                    if col in frame:
                        frame.loc[rows, col] = frame.loc[rows, col] + d * shift
            out.setdefault(name, []).append(tag(frame, d))
    return {name: pd.concat(frames, ignore_index=True) for name, frames in out.items()}
