"""A rule tree distilled from the learned manager: interpretable state features -> option.

``state_features`` turns the manager's full observation (the concatenation of every worker's
unmasked observation, design.md §1) into a handful of quantities a person can reason about;
``fit_rule_tree`` fits shallow decision trees to the learned manager's decisions and measures
their *fidelity* (agreement with the manager) on games held out of the fit; ``TreeManager``
plays the chosen tree as a manager, with the evaluator's calling convention.

Depth rule (``choose_depth``): the smallest depth whose held-out fidelity is within
``FIDELITY_TOLERANCE`` (1 percentage point) of the best held-out fidelity over all depths
tried. A deeper tree is accepted only if it buys more than one point of agreement, because every
extra level doubles the rules a reader must hold in mind.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.ensemble import RandomForestClassifier
from sklearn.tree import DecisionTreeClassifier, export_text

from rayso.common.io import atomic_write, write_json
from rayso.common.schema import OPTIONS, TREE_FILE, TREE_FIT_FILE

FIDELITY_TOLERANCE = 0.01
DEPTHS = range(1, 6)
HOLDOUT_FRACTION = 0.3
MIN_SAMPLES_LEAF = 10  # no rule rests on fewer than 10 decisions
FOREST_TREES = 50  # the fidelity ceiling: a random forest on the raw state (not interpretable)
DEPTH_RULE = (
    f"smallest depth whose held-out fidelity is within {FIDELITY_TOLERANCE:.0%} "
    "(absolute) of the best held-out fidelity over the depths tried"
)


def obs_dim(num_agents: int, num_landmarks: int) -> int:
    """D: one worker's block of the manager observation."""
    return 4 + 2 * num_landmarks + 2 * (num_agents - 1)


def feature_names(num_agents: int) -> list[str]:
    names = ["t"]
    names += [f"seen_{i}" for i in range(num_agents)] + ["seen_min", "seen_mean", "blind_agents", "unseen_landmarks"]
    names += [f"nearest_{i}" for i in range(num_agents)] + ["nearest_max", "nearest_mean", "coverage", "speed_mean"]
    if num_agents > 1:
        names += ["closest_pair", "comm_gain"]
    return names


def state_features(full_obs, t, num_agents: int, num_landmarks: int, base_vision: float) -> pd.DataFrame:
    """Interpretable features of M manager observations, one row each (columns ``feature_names``).

    ``full_obs`` (M, N*D), or (M, N, D): agent i's block is [vel (2), pos (2), landmark_k - pos for each k (2L),
    other_j - pos for j != i in index order (2(N-1))]. ``t`` (M,) or a scalar. Features, all at the
    base vision range (no resource granted):
      t; seen_i = landmarks agent i sees; seen_min / seen_mean; blind_agents = agents seeing none;
      unseen_landmarks = landmarks no agent sees; nearest_i = agent i's distance to its nearest
      landmark (its regret term), nearest_max / nearest_mean; coverage = sum over landmarks of the
      nearest agent's distance; speed_mean = mean agent speed; closest_pair = smallest
      inter-agent distance (collision risk); comm_gain = (agent, landmark) pairs an agent does not
      see but an agent it sees does, i.e. what one hop of communication would fill in.
    """
    N, L = num_agents, num_landmarks
    D = obs_dim(N, L)
    obs = np.asarray(full_obs, dtype=float)
    if obs.ndim == 3 and obs.shape[1:] == (N, D):
        obs = obs.reshape(len(obs), N * D)  # (M, N, D) as the env returns it -> (M, N * D)
    if obs.ndim != 2 or obs.shape[1] != N * D:
        raise ValueError(f"`full_obs` must have shape (M, {N * D}) for {N} agents and {L} landmarks, got {obs.shape}")
    M = len(obs)
    blocks = obs.reshape(M, N, D)  # (M, N, D)
    vel = blocks[:, :, 0:2]  # (M, N, 2)
    landmark_rel = blocks[:, :, 4 : 4 + 2 * L].reshape(M, N, L, 2)
    landmark_dist = np.linalg.norm(landmark_rel, axis=-1)  # (M, N, L)
    sees = landmark_dist <= base_vision  # (M, N, L)
    seen = sees.sum(axis=2)  # (M, N)
    nearest = landmark_dist.min(axis=2)  # (M, N)
    cols: dict[str, np.ndarray] = {"t": np.broadcast_to(np.asarray(t, dtype=float), (M,)).copy()}
    for i in range(N):
        cols[f"seen_{i}"] = seen[:, i].astype(float)
    cols["seen_min"] = seen.min(axis=1).astype(float)
    cols["seen_mean"] = seen.mean(axis=1)
    cols["blind_agents"] = (seen == 0).sum(axis=1).astype(float)
    cols["unseen_landmarks"] = (~sees.any(axis=1)).sum(axis=1).astype(float)
    for i in range(N):
        cols[f"nearest_{i}"] = nearest[:, i]
    cols["nearest_max"] = nearest.max(axis=1)
    cols["nearest_mean"] = nearest.mean(axis=1)
    cols["coverage"] = landmark_dist.min(axis=1).sum(axis=1)
    cols["speed_mean"] = np.linalg.norm(vel, axis=-1).mean(axis=1)
    if N > 1:
        other_rel = blocks[:, :, 4 + 2 * L :].reshape(M, N, N - 1, 2)
        other_dist = np.linalg.norm(other_rel, axis=-1)  # (M, N, N-1)
        cols["closest_pair"] = other_dist.min(axis=(1, 2))
        # dist[m, i, j] between agents i and j, from i's block (others in index order, i skipped).
        others = np.array([[j for j in range(N) if j != i] for i in range(N)])  # (N, N-1)
        dist = np.full((M, N, N), np.inf)
        dist[:, np.arange(N)[:, None], others] = other_dist
        neighbour = dist <= base_vision  # (M, N, N): i sees agent j
        # heard[m, i, k]: some neighbour j of i sees landmark k.
        heard = np.einsum("mij,mjk->mik", neighbour.astype(float), sees.astype(float)) > 0
        cols["comm_gain"] = (heard & ~sees).sum(axis=(1, 2)).astype(float)
    return pd.DataFrame(cols, columns=feature_names(N))


def option_index(options) -> np.ndarray:
    """Options as integers 0..3, from names in ``OPTIONS`` or integers."""
    options = np.asarray(options)
    if options.dtype.kind in "iu":
        return options.astype(np.int64)
    lookup = {o: i for i, o in enumerate(OPTIONS)}
    unknown = sorted(set(options.tolist()) - set(lookup))
    if unknown:
        raise ValueError(f"unknown option(s) {unknown[:3]}, expected one of {OPTIONS}")
    return np.array([lookup[o] for o in options.tolist()], dtype=np.int64)


def choose_depth(fidelity: dict[int, float], tolerance: float = FIDELITY_TOLERANCE) -> int:
    best = max(fidelity.values())
    return min(d for d, f in fidelity.items() if f >= best - tolerance)


@dataclass
class RuleTreeFit:
    tree: DecisionTreeClassifier  # the chosen depth's tree, fitted on the training games
    feature_names: list[str]
    depth: int
    fidelity: dict[int, float]  # held-out agreement with the manager, per depth
    train_fidelity: dict[int, float]
    majority_fidelity: float  # held-out agreement of "always the most common training option"
    train_games: list = field(repr=False)
    holdout_games: list = field(repr=False)
    decisions: int = 0
    depth_rule: str = DEPTH_RULE
    # Held-out agreement of a random forest on the raw manager observation and t (same split):
    # how much of the manager's choice the state explains at all, the ceiling a tree is read against.
    forest_fidelity: float | None = None

    def to_dict(self) -> dict:
        return {
            "depth": self.depth,
            "depth_rule": self.depth_rule,
            "fidelity_by_depth": {int(d): f for d, f in self.fidelity.items()},
            "train_fidelity_by_depth": {int(d): f for d, f in self.train_fidelity.items()},
            "majority_fidelity": self.majority_fidelity,
            "forest_fidelity": self.forest_fidelity,
            "decisions": self.decisions,
            "train_games": len(self.train_games),
            "holdout_games": len(self.holdout_games),
            "features": list(self.feature_names),
            "rules": tree_rules_text(self.tree, self.feature_names),
        }


def fit_rule_tree(
    features_df: pd.DataFrame,
    options,
    depths=DEPTHS,
    holdout_fraction: float = HOLDOUT_FRACTION,
    seed: int = 0,
    games=None,
    min_samples_leaf: int = MIN_SAMPLES_LEAF,
    raw_state=None,
) -> RuleTreeFit:
    """Fit one tree per depth to (features -> option) and score it on held-out *games*.

    The split is by game (``games``, or a ``game`` column of ``features_df``): the steps of one
    game are strongly correlated, so a by-step split would measure memorisation of seen games.
    ``raw_state`` (M, K), e.g. the full observation with t: also fit a random forest on it with
    the same split, as the ceiling the tree's fidelity is read against.
    """
    if games is None:
        if "game" not in features_df.columns:
            raise ValueError("`features_df` needs a `game` column (or pass `games`) to hold out games")
        games = features_df["game"].to_numpy()
    x = features_df.drop(columns=["game"], errors="ignore")
    y = option_index(options)
    games = np.asarray(games)
    if not (len(x) == len(y) == len(games)):
        raise ValueError(f"features ({len(x)}), options ({len(y)}) and games ({len(games)}) differ in length")
    if not 0 < holdout_fraction < 1:
        raise ValueError(f"`holdout_fraction` must lie in (0, 1), got {holdout_fraction}")
    unique = np.unique(games)
    if len(unique) < 2:
        raise ValueError("need decisions from at least 2 games to hold games out")
    rng = np.random.default_rng(seed)
    n_hold = min(max(1, int(round(holdout_fraction * len(unique)))), len(unique) - 1)
    holdout = rng.choice(unique, size=n_hold, replace=False)
    test = np.isin(games, holdout)
    train = ~test
    trees, fidelity, train_fidelity = {}, {}, {}
    for depth in depths:
        tree = DecisionTreeClassifier(max_depth=depth, min_samples_leaf=min_samples_leaf, random_state=seed)
        tree.fit(x[train], y[train])
        trees[depth] = tree
        fidelity[depth] = float(np.mean(tree.predict(x[test]) == y[test]))
        train_fidelity[depth] = float(np.mean(tree.predict(x[train]) == y[train]))
    majority = np.bincount(y[train], minlength=len(OPTIONS)).argmax()
    depth = choose_depth(fidelity)
    forest = None
    if raw_state is not None:
        raw_state = np.asarray(raw_state)
        rf = RandomForestClassifier(
            n_estimators=FOREST_TREES, min_samples_leaf=min_samples_leaf, random_state=seed, n_jobs=2
        )
        rf.fit(raw_state[train], y[train])
        forest = float(np.mean(rf.predict(raw_state[test]) == y[test]))
    return RuleTreeFit(
        trees[depth],
        list(x.columns),
        depth,
        fidelity,
        train_fidelity,
        float(np.mean(y[test] == majority)),
        sorted(np.unique(games[train]).tolist()),
        sorted(holdout.tolist()),
        len(y),
        forest_fidelity=forest,
    )


def tree_rules_text(tree: DecisionTreeClassifier, feature_names) -> str:
    """The tree as indented if-then rules, leaves naming the option."""
    text = export_text(tree, feature_names=list(feature_names), decimals=3)
    return re.sub(r"class: (\d+)", lambda m: f"option: {OPTIONS[int(m.group(1))]}", text)


class TreeManager:
    """A fitted rule tree played as a manager: ``manager(full_obs (B, N*D), t (B,)) -> (B,) int``.

    Plain attributes only, so it pickles (the evaluator loads it as manager ``tree``).
    """

    def __init__(
        self, tree: DecisionTreeClassifier, feature_names, num_agents: int, num_landmarks: int, base_vision: float
    ):
        self.tree = tree
        self.feature_names = list(feature_names)
        self.num_agents = int(num_agents)
        self.num_landmarks = int(num_landmarks)
        self.base_vision = float(base_vision)

    @classmethod
    def from_fit(cls, fit: RuleTreeFit, num_agents: int, num_landmarks: int, base_vision: float) -> TreeManager:
        return cls(fit.tree, fit.feature_names, num_agents, num_landmarks, base_vision)

    def __call__(self, full_obs, t) -> np.ndarray:
        features = state_features(full_obs, t, self.num_agents, self.num_landmarks, self.base_vision)
        return self.tree.predict(features[self.feature_names]).astype(np.int64)

    def rules(self) -> str:
        return tree_rules_text(self.tree, self.feature_names)


@dataclass(frozen=True)
class Distilled:
    """The rule tree distilled from a learned manager's decisions: ``manager`` plays it, ``section``
    is the report's account of the fit (JSON-ready); ``manager`` is None when there is no tree
    (``section["skipped"]`` says why)."""

    manager: TreeManager | None
    section: dict


def distil(decisions: Mapping | None, seed: int = 0, missing: str = "no decisions") -> Distilled:
    """Fit the rule tree to ``decisions`` (the arrays of decisions.npz: full_obs, t, option, game,
    num_agents, num_landmarks, base_vision), once; ``missing`` says why there is none."""
    if decisions is None:
        return Distilled(None, {"skipped": missing})
    if np.ndim(decisions["option"]) == 2:
        return Distilled(None, {"skipped": "several managers: one tree per manager, in the section on each manager"})
    n, l, vision = int(decisions["num_agents"]), int(decisions["num_landmarks"]), float(decisions["base_vision"])
    features = state_features(decisions["full_obs"], decisions["t"], n, l, vision)
    raw = np.column_stack([decisions["full_obs"], decisions["t"]])  # (M, N*D + 1)
    fit = fit_rule_tree(features, decisions["option"], games=decisions["game"], seed=seed, raw_state=raw)
    section = {**fit.to_dict(), "tree_manager": TREE_FILE, "num_agents": n, "num_landmarks": l, "base_vision": vision}
    return Distilled(TreeManager.from_fit(fit, n, l, vision), section)


def _digest(decisions_file: Path) -> str:
    return hashlib.sha256(decisions_file.read_bytes()).hexdigest()


def save(folder: str | Path, distilled: Distilled, decisions_file: str | Path) -> Path | None:
    """tree_manager.pkl and tree.json in ``folder`` (each atomically), tree.json stamped with the
    digest of the decisions file it was fitted to; the pickle's path, or None when there is no
    tree (tree.json still says why)."""
    folder = Path(folder)
    if distilled.manager is not None:
        atomic_write(folder / TREE_FILE, lambda tmp: Path(tmp).write_bytes(pickle.dumps(distilled.manager)))
    write_json(folder / TREE_FIT_FILE, {**distilled.section, "decisions_sha256": _digest(Path(decisions_file))})
    return folder / TREE_FILE if distilled.manager is not None else None


def load_section(folder: str | Path, decisions_file: str | Path) -> dict | None:
    """The saved account of the fit to ``decisions_file`` (tree.json), or None when the folder
    has none, or one fitted to other decisions (a later evaluation replaced them)."""
    path, decisions_file = Path(folder) / TREE_FIT_FILE, Path(decisions_file)
    if not path.is_file() or not decisions_file.is_file():
        return None
    section = json.loads(path.read_text())
    if section.pop("decisions_sha256", None) != _digest(decisions_file):
        return None
    return section
