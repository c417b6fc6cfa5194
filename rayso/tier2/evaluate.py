"""Games -> tidy CSVs: every manager plays the same held-out games with the same frozen workers.

``evaluate`` plays all games of one manager as one batch (B = games worlds, 50 steps, one
worker forward and one manager call per step) and returns two frames:

    games  (GAME_COLUMNS)  one row per (manager, game): regret and cost summed over the game,
                           score = regret + w * cost (lower is better)
    steps  (STEP_COLUMNS)  one row per (manager, game, t): the option and that step's regret, cost

Every manager sees the same world seeds (``seed + game``), so differences between managers are
paired. Seeds start at ``EVAL_SEED_BASE`` = 10**9 by default, above every training seed.

``evaluate_with_decisions`` also returns the learned manager's decisions with the full
observations; ``write_results`` writes games.csv, steps.csv, manifest.json and decisions.npz (the learned
manager's decisions with the full observations, for ``rayso.heuristics``), each atomically, and
only after everything was computed: a failed run leaves an earlier one untouched.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import io
import platform
import subprocess
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rayso.common.io import atomic_write, write_json
from rayso.common.schema import DECISIONS_FILE, GAME_COLUMNS, MANIFEST_FILE, OPTIONS, STEP_COLUMNS, TEAM_STEP_COLUMNS
from rayso.env.config import EnvConfig
from rayso.env.vector import SoSVectorEnv
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import resolve_workers, single_thread_torch
from rayso.tier2.managers import make_manager, parse_names
from rayso.tier2.teams import Team
from rayso.tier2.train import default_paths, read_run_info, workers_spec

DEFAULT_MANAGERS = ("learned", "always_none", "always_vision", "always_comm", "always_both", "random")
PACKAGES = ("rayso", "ray", "torch", "gymnasium", "numpy", "pandas", "pettingzoo")


@dataclasses.dataclass(eq=False)
class Decisions:
    """One manager's decisions: full_obs (M, N*D), t, option, game (M,), M = games * steps."""

    full_obs: np.ndarray
    t: np.ndarray
    option: np.ndarray
    game: np.ndarray

    def __deepcopy__(self, memo) -> Decisions:
        # pandas deep-copies DataFrame.attrs into every derived frame; the arrays are never
        # written after play(), so sharing them is safe and saves copying ~8 MB each time.
        return self


def play(
    manager, workers, env: EnvConfig, games: int, seed: int, team: Team | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All ``games`` games of one manager as one batch.

    Returns options, regret, cost (T, G) per step and full_obs (T, G, N*D) float32; with a
    ``team`` of several managers, options, regret, cost (T, G, M) per unit (regret: its
    group's, cost: its share)."""
    options, regret, full = play_members([manager], workers, env, games, seed, keep_obs=True, team=team)
    options, regret = options[:, 0], regret[:, 0]
    cost = env.cost_table[options] * (team.share if options.ndim == 3 else 1.0)
    return options, regret, cost, full[:, 0]


def team_of(managers: Sequence[Any]) -> Team | None:
    """The team of several managers among ``managers`` (a ``TeamManager``'s), or None."""
    teams = [m.team for m in managers if isinstance(getattr(m, "team", None), Team) and not m.team.single]
    return teams[0] if teams else None


def play_members(
    managers: Sequence[Any],
    workers,
    env: EnvConfig,
    games: int,
    seed: int,
    keep_obs: bool = False,
    team: Team | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The same ``games`` held-out games played by each of K managers, all K x G worlds in one
    batch: one worker forward per step for every world, each manager called on its own G worlds.
    The workers and the physics do not see the costs or w, so one world serves every setting.

    Returns options, regret (T, K, G) and, with ``keep_obs``, full_obs (T, K, G, N*D) float32.
    With a ``team`` of several managers, options and regret are (T, K, G, M), per unit: a
    manager that answers one option per world (static, random) grants it to every group."""
    single_thread_torch()
    env = dataclasses.replace(env, resource="none")  # every option comes from the managers
    units = team is not None and not team.single
    K, G, T = len(managers), int(games), env.max_steps
    M = team.units if units else 1
    worlds = SoSVectorEnv(env, num_worlds=K * G)
    worlds.reset(np.tile(np.arange(seed, seed + G, dtype=np.int64), K))  # member-major: worlds k*G .. k*G+G-1
    options = np.empty((T, K, G, M), dtype=np.int64)
    regret = np.empty((T, K, G, M))
    full = np.empty((T, K, G, env.manager_obs_dim), dtype=np.float32) if keep_obs else None
    for manager in managers:
        if hasattr(manager, "reset"):
            manager.reset()
    steps = np.full(G, 0, dtype=np.int64)
    for t in range(T):
        view = worlds.manager_obs().astype(np.float32, copy=False).reshape(K, G, -1)  # (K, G, N*D)
        if full is not None:
            full[t] = view
        steps.fill(t)
        chosen = [np.asarray(m(view[k], steps)) for k, m in enumerate(managers)]
        if units:
            per_unit = np.concatenate([c if c.ndim == 2 else np.repeat(c[:, None], M, axis=1) for c in chosen])
            obs = worlds.set_options(team.worker_options(per_unit))  # validates shape and range
            _, _, _, _, info = worlds.step(workers(obs))
            options[t] = per_unit.reshape(K, G, M)
            regret[t] = team.unit_regret(info["regret"]).reshape(K, G, M)
        else:
            obs = worlds.set_options(np.concatenate(chosen))  # validates shape and range
            _, _, _, _, info = worlds.step(workers(obs))
            options[t] = info["option"].reshape(K, G, 1)
            regret[t] = info["regret"].sum(axis=1).reshape(K, G, 1)  # (K*G, N) -> (K, G)
    if not units:
        options, regret = options[..., 0], regret[..., 0]
    return options, regret, full


def evaluate(
    managers: Mapping[str, Any], workers, env_config: EnvConfig | Mapping[str, Any], games: int, seed: int
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Play ``games`` held-out games (world seeds ``seed .. seed + games - 1``) with each manager
    of ``managers`` (name -> callable, in the mapping's order) -> (games_df, steps_df).

    The learned manager's decisions ride along in ``games_df.attrs["decisions"]`` (a
    ``Decisions``, or None), so that ``write_results(out, games_df, steps_df, manifest)`` can
    write decisions.npz; ``evaluate_with_decisions`` returns them explicitly."""
    games_df, steps_df, decisions = evaluate_with_decisions(managers, workers, env_config, games, seed)
    games_df.attrs["decisions"] = decisions
    return games_df, steps_df


def evaluate_with_decisions(
    managers: Mapping[str, Any],
    workers,
    env_config: EnvConfig | Mapping[str, Any],
    games: int,
    seed: int,
    keep: str | None = "learned",
):
    """``evaluate`` plus the decisions of manager ``keep`` (a ``Decisions``, or None if ``keep``
    is not among ``managers``) for ``write_results``' decisions.npz."""
    env = env_config if isinstance(env_config, EnvConfig) else EnvConfig.from_dict(env_config)
    if isinstance(games, bool) or not isinstance(games, (int, np.integer)) or games < 1:
        raise ValueError(f"`games` must be a positive integer, got {games!r}")
    if seed < 0:
        raise ValueError(f"`seed` must be >= 0, got {seed}")
    if not managers:
        raise ValueError("no manager to evaluate")
    T, G = env.max_steps, int(games)
    team = team_of(list(managers.values()))
    game_frames, step_frames = [], []
    decisions = None
    for name, manager in managers.items():
        options, regret, cost, full = play(manager, workers, env, G, seed, team=team)
        games_df, steps_df = _frames(name, options, regret, cost, env.weight, seed, team)
        game_frames.append(games_df)
        step_frames.append(steps_df)
        if name == keep:
            decisions = Decisions(
                full_obs=full.transpose(1, 0, 2).reshape(G * T, -1),  # (T, G, K) -> (G*T, K)
                t=np.tile(np.arange(T), G),
                option=options.swapaxes(0, 1).reshape(G * T, *options.shape[2:]),  # (G*T,) or (G*T, M)
                game=np.repeat(np.arange(G), T),
            )
    games_df = pd.concat(game_frames, ignore_index=True)[list(GAME_COLUMNS)]
    steps_df = pd.concat(step_frames, ignore_index=True)[list(step_columns(team))]
    return games_df, steps_df, decisions


def step_columns(team: Team | None) -> tuple[str, ...]:
    """steps.csv's columns: one row per step, or with several managers per (step, unit)."""
    return TEAM_STEP_COLUMNS if team is not None and not team.single else STEP_COLUMNS


def _frames(
    name: str, options: np.ndarray, regret: np.ndarray, cost: np.ndarray, w: float, seed: int, team: Team | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """One manager's (T, G) options, regret and cost -> its rows of games_df and steps_df; with
    several managers (T, G, M), per unit: a game's regret and cost are the units' sums."""
    T, G = options.shape[:2]
    M = options.shape[2] if options.ndim == 3 else 1
    g_regret, g_cost = regret.reshape(T, G, -1).sum(axis=(0, 2)), cost.reshape(T, G, -1).sum(axis=(0, 2))
    games_df = pd.DataFrame(
        {
            "manager": name,
            "game": np.arange(G),
            "seed": np.arange(seed, seed + G),
            "regret": g_regret,
            "cost": g_cost,
            "score": g_regret + w * g_cost,
        }
    )
    # (T, G[, M]) -> game-major rows: game 0 steps 0..T-1 (each step's units in order), game 1 ...
    order = (1, 0, 2) if options.ndim == 3 else (1, 0)
    steps = {
        "manager": name,
        "game": np.repeat(np.arange(G), T * M),
        "t": np.tile(np.repeat(np.arange(T), M), G),
        "option": np.asarray(OPTIONS)[options.transpose(order).ravel()],
        "regret": regret.transpose(order).ravel(),
        "cost": cost.transpose(order).ravel(),
    }
    if options.ndim == 3:
        steps["unit"] = np.tile(np.arange(M), G * T)
        steps["group"] = np.asarray(team.labels())[steps["unit"]]
    return games_df, pd.DataFrame(steps)


# Settings a bundle's members may differ in: the booking, which the workers and physics never see.
SETTING_FIELDS = ("weight", "vision_cost", "comm_cost")


def evaluate_bundle(
    learned: Sequence[Any],
    envs: Sequence[EnvConfig],
    workers,
    games: int,
    seed: int,
    shared: Mapping[str, Any] | None = None,
) -> list[tuple[pd.DataFrame, pd.DataFrame]]:
    """Per member k, what ``evaluate({"learned": learned[k], **shared}, workers, envs[k], games,
    seed)`` returns, played as one batch: the K learned managers step their K x G worlds together
    (``play_members``), and each ``shared`` manager (one whose options do not depend on the
    setting: random, static) plays the games once and is booked at every member's w and costs.
    ``envs`` may differ only in w and the costs."""
    if len(learned) != len(envs) or not envs:
        raise ValueError(f"{len(learned)} learned managers for {len(envs)} member settings")
    base = {k: v for k, v in dataclasses.asdict(envs[0]).items() if k not in SETTING_FIELDS}
    for k, env in enumerate(envs[1:], start=1):
        other = {key: v for key, v in dataclasses.asdict(env).items() if key not in SETTING_FIELDS}
        if other != base:
            key = next(key for key in base if base[key] != other[key])
            raise ValueError(f"bundle member {k}'s world differs from member 0's in `env.{key}`: only w and costs may")
    team = team_of(learned)
    share = team.share if team is not None else 1.0  # each unit's part of a step's price
    options, regret, _ = play_members(learned, workers, envs[0], games, seed, team=team)
    played = {name: play_members([m], workers, envs[0], games, seed, team=team) for name, m in (shared or {}).items()}
    out = []
    for k, env in enumerate(envs):
        games_of = [("learned", options[:, k], regret[:, k])]
        games_of += [(name, opts[:, 0], reg[:, 0]) for name, (opts, reg, _) in played.items()]
        frames = [_frames(n, o, r, env.cost_table[o] * share, env.weight, seed, team) for n, o, r in games_of]
        out.append(
            (
                pd.concat([f[0] for f in frames], ignore_index=True)[list(GAME_COLUMNS)],
                pd.concat([f[1] for f in frames], ignore_index=True)[list(step_columns(team))],
            )
        )
    return out


def summarize(games_df: pd.DataFrame) -> pd.DataFrame:
    """The Fig 3 table: per manager mean and sd of regret, cost, score (in evaluation order)."""
    order = list(dict.fromkeys(games_df["manager"]))
    table = games_df.groupby("manager", sort=False)[["regret", "cost", "score"]].agg(["mean", "std"])
    table.columns = [f"{a}_{b}".replace("_std", "_sd").replace("_mean", "") for a, b in table.columns]
    return table.loc[order]


# --------------------------------------------------------------------- provenance and writing
def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, cwd=Path(__file__).resolve().parent
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
        )
        return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "") if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def build_manifest(**fields: Any) -> dict[str, Any]:
    """Provenance: the caller's fields (configs, checkpoints, seeds) + package versions + commit."""
    return {**fields, "packages": package_versions(), "git_commit": git_commit()}


def decision_scalars(env: EnvConfig) -> dict[str, Any]:
    """The world scalars stored beside a manager's decisions (decisions.npz), which the rule tree's
    state features need."""
    return {"num_agents": env.num_agents, "num_landmarks": env.num_landmarks, "base_vision": env.base_vision}


def write_results(
    out_dir: str | Path,
    games_df: pd.DataFrame,
    steps_df: pd.DataFrame,
    manifest: Mapping[str, Any],
    decisions: Decisions | None = None,
    env: EnvConfig | None = None,
) -> list[Path]:
    """games.csv, steps.csv, manifest.json (+ decisions.npz from ``decisions``, else from
    ``games_df.attrs["decisions"]``; ``env`` or ``manifest["env"]`` gives its world scalars),
    each written atomically. Returns the paths."""
    if decisions is None:
        decisions = games_df.attrs.get("decisions")
    out = Path(out_dir)
    # Serialise everything first, so nothing is written unless all of it can be.
    games_csv = games_df.to_csv(index=False, float_format="%.6g")
    steps_csv = steps_df.to_csv(index=False, float_format="%.6g")
    npz = None
    if decisions is not None:
        env = env or EnvConfig.from_dict(manifest.get("env", {}))
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            full_obs=decisions.full_obs,
            t=decisions.t,
            option=decisions.option,
            game=decisions.game,
            **decision_scalars(env),
        )
        npz = buf.getvalue()

    def _put(name: str, text: str) -> Path:
        def _w(tmp: str) -> None:
            with open(tmp, "w") as f:
                f.write(text)

        return atomic_write(out / name, _w)

    paths = [_put("games.csv", games_csv), _put("steps.csv", steps_csv)]
    if npz is not None:

        def _wb(tmp: str) -> None:
            with open(tmp, "wb") as f:
                f.write(npz)

        paths.append(atomic_write(out / DECISIONS_FILE, _wb))
    paths.append(write_json(out / MANIFEST_FILE, dict(manifest)))
    return paths


def format_table(table: pd.DataFrame) -> str:
    lines = [f"{'manager':<14} {'regret':>16} {'cost':>14} {'score':>16}"]
    for name, r in table.iterrows():
        lines.append(
            f"{name:<14} {r.regret:8.2f} ± {r.regret_sd:5.2f} {r.cost:7.2f} ± {r.cost_sd:4.2f} "
            f"{r.score:8.2f} ± {r.score_sd:5.2f}"
        )
    return "\n".join(lines)


# --------------------------------------------------------------------- the `rayso evaluate` command
def main(args: argparse.Namespace) -> Path:
    """``rayso evaluate``: validate every input, play, then write results/<run>/ (the command
    draws the figures from them)."""
    cfg = Tier2Config.load(args.profile, args.config)
    games = cfg.eval.games if args.games is None else args.games
    if games < 1:
        raise ValueError(f"`--games` must be a positive integer, got {games}")
    names = parse_names(args.managers, DEFAULT_MANAGERS)
    workers_path, manager_path = default_paths(args.profile)
    workers_path = Path(args.workers) if args.workers else workers_path
    manager_path = Path(args.manager) if args.manager else manager_path
    env = cfg.env
    if "learned" in names:
        info = read_run_info(manager_path)  # the env the manager was trained in (w, costs)
        env = EnvConfig.from_dict(info["config"]["env"])
    workers = resolve_workers(workers_spec(workers_path), env)
    managers = {
        n: make_manager(
            n,
            checkpoint=manager_path,
            seed=cfg.eval.seed,
            tree=Path("results") / (args.run or args.profile) / "tree_manager.pkl",
        )
        for n in names
    }
    out = Path("results") / (args.run or args.profile)
    print(f"evaluate: {len(names)} managers x {games} games (seeds {cfg.eval.seed}..{cfg.eval.seed + games - 1})")
    t0 = time.perf_counter()
    games_df, steps_df, decisions = evaluate_with_decisions(managers, workers, env, games, cfg.eval.seed)
    wall = time.perf_counter() - t0
    manifest = build_manifest(
        profile=args.profile,
        env=dataclasses.asdict(env),
        tier2=cfg.to_dict(),
        games=games,
        seed=cfg.eval.seed,
        managers=names,
        workers_checkpoint=workers_spec(workers_path),
        manager_checkpoint=str(manager_path.resolve()) if "learned" in names else None,
        wall_s=round(wall, 2),
    )
    for p in write_results(out, games_df, steps_df, manifest, decisions=decisions, env=env):
        print(f"wrote {p}")
    print(format_table(summarize(games_df)))
    return out
