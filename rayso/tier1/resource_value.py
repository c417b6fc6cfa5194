"""Resource value: what each static option is worth to a set of workers (design.md §7).

On the same held-out games, a policy plays every game once under each of the four static
options (``rayso.common.schema.OPTIONS``). ``value(o) = regret(none) - regret(o)`` is what the resource
saves; ``price(o) = max_steps * cost(o)`` is what the manager pays for it over a game. The paper
calibrates the costs so that the two are about equal.

Rows: the learned workers and two scripted references, ``reference`` (full information, a
ceiling) and ``coordinated`` (the masked coordinating worker, ``rayso.env.policies``), all batched
(one ``SoSVectorEnv`` of all games per option).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rayso.common import stats
from rayso.common.schema import OPTIONS
from rayso.common.stats import BOOTSTRAP_KIND
from rayso.env.config import EnvConfig
from rayso.env.policies import masked_coordination_actions, random_actions, reference_actions
from rayso.env.vector import SoSVectorEnv

GAMES = 1000  # held-out games of the Tier I resource-value table
TIER1_EVAL = "tier1_eval.json"  # in a Tier I checkpoint: its held-out evaluation and this table
WORKERS_DIR = "workers"  # in a published study: its workers, inference only, beside its tier1_eval.json


def evaluation_file(workers: str | os.PathLike) -> Path | None:
    """The tier1_eval.json of a Tier I checkpoint, or of a published study's workers (which lies
    beside them, in the study's folder); None if neither exists."""
    workers = Path(workers)
    for candidate in (workers / TIER1_EVAL, workers.parent / TIER1_EVAL if workers.name == WORKERS_DIR else None):
        if candidate is not None and candidate.is_file():
            return candidate
    return None


def option_game_regrets(
    policy: Callable[[np.ndarray, np.ndarray], np.ndarray],
    env: EnvConfig,
    games: int,
    seed: int,
    options: tuple[str, ...] = OPTIONS,
) -> dict[str, np.ndarray]:
    """Per-game episode regret under each static option, the same games under every option:
    ``policy(obs, full_obs) -> actions``."""
    return {o: rollout_regret(policy, dataclasses.replace(env, resource=o), games, seed) for o in options}


def intervals(per_game: Mapping[str, np.ndarray]) -> dict[str, dict[str, list[float]]]:
    """95% bootstrap CIs over games (``rayso.common.stats``) of each option's mean regret and of each
    value, the latter paired per game: ``regret(none) - regret(o)`` on the same game."""

    def ci(x: np.ndarray) -> list[float]:
        interval = stats.bootstrap_ci(x)
        return [interval.low, interval.high]

    return {
        "regret_ci": {o: ci(r) for o, r in per_game.items()},
        "value_ci": {o: ci(per_game["none"] - r) for o, r in per_game.items() if o != "none"},
    }


def prices(env: EnvConfig) -> dict[str, float]:
    """``max_steps * cost`` of each option over one game."""
    return {o: float(env.max_steps * c) for o, c in zip(OPTIONS, env.cost_table)}


def repriced(table: Mapping[str, Any], env: Mapping[str, Any] | None) -> dict[str, Any]:
    """``table`` at a study's costs (``env``, its manifest's world): the same regrets and values,
    the price that study's manager pays (a larger team pays more, design.md §1.9). Unchanged
    without an ``env``."""
    if not env:
        return dict(table)
    return {**table, "price": prices(EnvConfig.from_dict(env))}


def values(regret: Mapping[str, float]) -> dict[str, float]:
    return {o: float(regret["none"] - regret[o]) for o in OPTIONS}


def reference_policies(env: EnvConfig) -> dict[str, Callable]:

    return {
        "reference": lambda o, f: reference_actions(f, env),
        "coordinated": lambda o, f: masked_coordination_actions(o, env),
    }


def resource_table(
    workers: Callable[[np.ndarray], np.ndarray] | None,
    env: EnvConfig,
    games: int = GAMES,
    seed: int = 10**9,
    references: bool = True,
    cis: bool = True,
) -> dict:
    """``{"games", "seed", "price": {o}, "rows": {name: {"regret": {o}, "value": {o}}}}``; with
    ``cis``, each row that the option changes also has ``regret_ci`` / ``value_ci`` (``{o: [low,
    high]}``, see ``intervals``) and the table names their kind in ``ci``."""
    policies: dict[str, Callable] = {}
    if workers is not None:
        policies["learned"] = lambda o, f: workers(o)
    if references:
        policies.update(reference_policies(env))
    rows = {}
    for name, pol in policies.items():
        if name == "reference":  # full information: the option changes nothing it sees, play once
            both = float(option_game_regrets(pol, env, games, seed, ("both",))["both"].mean())
            rows[name] = {"regret": dict.fromkeys(OPTIONS, both)}
        else:
            per_game = option_game_regrets(pol, env, games, seed)
            rows[name] = {"regret": {o: float(r.mean()) for o, r in per_game.items()}}
            if cis:
                rows[name].update(intervals(per_game))
        rows[name]["value"] = values(rows[name]["regret"])
    table = {"games": games, "seed": seed, "price": prices(env), "rows": rows}
    if cis:
        table["ci"] = BOOTSTRAP_KIND
    return table


CALIBRATED = ("vision", "both")  # the options the paper prices at about their worth (claim 7)


def calibration(row: Mapping, price: Mapping[str, float]) -> float:
    """The smallest ``value(o) / price(o)`` over vision and both: >= 1 when each is worth at least
    its price, the paper's calibration of the costs (design.md §2)."""
    return float(min(row["value"][o] / price[o] for o in CALIBRATED))


def mean_regret(row: Mapping) -> float:
    """The search objective: regret averaged over the four options."""
    return float(np.mean([row["regret"][o] for o in OPTIONS]))


def format_table(table: Mapping, markdown: bool = False, workers: str = "learned") -> str:
    """The table as aligned text (or a markdown table): regret per option, value beside price;
    ``workers``: the name of the workers' row (``rayso.tier1.scripted.workers_name``)."""
    head = ["workers", *[f"regret {o}" for o in OPTIONS], *[f"value {o}" for o in OPTIONS[1:]]]
    price = table["price"]
    lines = []
    body = []
    order = ["learned", "coordinated", "reference"]  # JSON round trips sort the rows by name
    names = sorted(table["rows"], key=lambda n: (order.index(n) if n in order else len(order), n))
    span = lambda ci: f"[{ci[0]:.1f}, {ci[1]:.1f}]"  # noqa: E731
    for name, row in ((n, table["rows"][n]) for n in names):
        body.append(
            [
                workers if name == "learned" else name,
                *[f"{row['regret'][o]:.1f}" for o in OPTIONS],
                *[f"{row['value'][o]:+.1f}" for o in OPTIONS[1:]],
            ]
        )
        if "regret_ci" in row:  # the row's 95% CIs over games, beneath it
            body.append(
                [
                    "  95% CI",
                    *[span(row["regret_ci"][o]) for o in OPTIONS],
                    *[span(row["value_ci"][o]) for o in OPTIONS[1:]],
                ]
            )
    body.append(["price", "", "", "", "", *[f"{price[o]:.1f}" for o in OPTIONS[1:]]])
    if markdown:
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        lines += ["| " + " | ".join(r) + " |" for r in body]
    else:
        widths = [max(len(r[k]) for r in [head, *body]) for k in range(len(head))]
        for r in [head, *body]:
            lines.append("  ".join(c.rjust(w) if k else c.ljust(w) for k, (c, w) in enumerate(zip(r, widths))))
    return "\n".join(lines)


def rollout_regret(
    policy: Callable[[np.ndarray, np.ndarray], np.ndarray], env: EnvConfig, games: int, seed: int
) -> np.ndarray:
    """Per-game episode regret (summed over steps and agents) of a batched policy.

    ``policy(obs (B,N,D), full_obs (B,N,D)) -> actions (B,N,2)``; learned workers read only the
    masked ``obs``, the scripted reference reads ``full_obs``. All games run as one batch.
    """

    venv = SoSVectorEnv(env, num_worlds=games)
    obs, _ = venv.reset(np.arange(seed, seed + games))
    total = np.zeros(games)
    for _ in range(env.max_steps):
        obs, _, _, _, info = venv.step(policy(obs, venv.full_obs()))
        total += info["regret"].sum(axis=1)
    return total


def evaluate_workers(workers, env: EnvConfig, games: int, seed: int) -> dict[str, float]:
    """Mean episode regret of random, learned (under `both` and `none`) and reference."""
    rng = np.random.default_rng(seed)
    both = dataclasses.replace(env, resource="both")
    return {
        "random": float(
            rollout_regret(lambda o, f: random_actions(rng, o.shape[0], o.shape[1]), both, games, seed).mean()
        ),
        "learned_both": float(rollout_regret(lambda o, f: workers(o), both, games, seed).mean()),
        "learned_none": float(
            rollout_regret(lambda o, f: workers(o), dataclasses.replace(env, resource="none"), games, seed).mean()
        ),
        "reference": float(rollout_regret(lambda o, f: reference_actions(f, env), both, games, seed).mean()),
    }


def progress_fraction(scores: dict[str, float]) -> float:
    """How far the learned workers (with `both`) got from random (0) to the reference (1)."""
    return (scores["random"] - scores["learned_both"]) / (scores["random"] - scores["reference"])
