"""Several managers over a partition of the workers (``tier2.groups``, rayso.tier2.teams).

A one-group team sees, grants and pays as the single manager (training runs every manager through
the team code: tests/tier2/test_tier2_fast.py holds its games to the single manager's); a partition's units
see, grant, pay and are paid as design.md §8 says; three managers train and evaluate end to end
from the command line; every bad partition is refused with one line, by every command, before
anything is written.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

import rayso.common.config
from rayso.cli import main as cli
from rayso.common.config import CONFIG_DIR, deep_merge
from rayso.env.config import EnvConfig
from rayso.env.core import SoSCore
from rayso.tier2.config import Tier2Config
from rayso.tier2.evaluate import evaluate
from rayso.tier2.manager_env import ManagerWorlds, resolve_workers
from rayso.tier2.managers import TeamManager, load_learned, make_manager
from rayso.tier2.teams import Team
from rayso.tier2.train import train_members

# A tiny budget that still makes updates: 200 games of 8 worlds, updates from game 4 on.
TINY = {
    "games": 200,
    "tier2": {"num_envs": 8},
    "dqn": {"learning_starts": 200, "hiddens": [16], "buffer_size": 2000, "batch_size": 32},
}
ENV = EnvConfig(resource="none")


def tiny(**tier2) -> list[Tier2Config]:
    """Two members (w = 1 and 3) of a tiny bundle with the given team settings."""
    return [Tier2Config.load("quick", overrides=deep_merge(TINY, {"w": w, "tier2": tier2})) for w in (1.0, 3.0)]


# ------------------------------------------------------------------ one manager is the paper's


def test_one_group_team_sees_grants_and_pays_as_the_single_manager():
    team = Team(ENV, ((0, 1, 2),))
    worlds = ManagerWorlds(ENV, resolve_workers("greedy", ENV), 4)
    teamed = ManagerWorlds(ENV, resolve_workers("greedy", ENV), 4, team=team)
    seeds = np.arange(4) + 10
    assert np.array_equal(worlds.reset(seeds), teamed.reset(seeds)[:, 0])
    for options in ([0, 1, 2, 3], [3, 3, 1, 0]):
        a, b = worlds.step(np.array(options)), teamed.step(np.array(options)[:, None])
        assert np.array_equal(a[0], b[0][:, 0]) and np.array_equal(a[1], b[1][:, 0])
        assert np.array_equal(a[3], b[3]) and np.array_equal(a[4], b[4])


# ------------------------------------------------------------------ what units see, grant, pay


def test_views_of_groups():
    """observe: group -> each worker's own vel, pos and landmarks and its group mates; all -> and
    the others' absolute positions; a single group sees the full view in its order."""
    env, D, L = ENV, ENV.obs_dim, ENV.num_landmarks
    full = np.random.default_rng(0).normal(size=(5, 3 * D)).astype(np.float32)
    alone = Team(env, ((0,), (1,), (2,)))
    views = alone.unit_obs(full)
    assert views.shape == (5, 3, 4 + 2 * L)
    for i in range(3):
        assert np.array_equal(views[:, i], full[:, i * D : i * D + 4 + 2 * L])
    seeing = Team(env, ((0,), (1,), (2,)), observe="all")
    views = seeing.unit_obs(full)
    assert np.array_equal(views[:, 1, 4 + 2 * L :], full[:, [2, 3, 2 * D + 2, 2 * D + 3]])  # workers 0 and 2's pos
    pair = Team(env, ((0, 2), (1,)))
    assert pair.view_dims == (2 * (4 + 2 * L + 2), 4 + 2 * L)
    # worker 0's mate is worker 2: its slot among worker 0's others is 1; worker 2's mate 0 is slot 0
    own = 4 + 2 * L
    v = pair.unit_obs(full)[:, 0]
    assert np.array_equal(v[:, own : own + 2], full[:, own + 2 : own + 4])
    assert np.array_equal(v[:, 2 * own + 2 : 2 * own + 4], full[:, 2 * D + own : 2 * D + own + 2])
    assert np.array_equal(Team(env, ((0, 1, 2),)).unit_obs(full)[:, 0], full)
    shared = Team(env, ((0,), (1,), (2,)), sharing="shared").unit_obs(full)
    assert np.array_equal(shared[:, :, -3:], np.broadcast_to(np.eye(3, dtype=np.float32), (5, 3, 3)))


def test_per_worker_options():
    """(B, N) options: all equal -> the per-world observation; a worker without communication sees
    what it sees under its own option, whatever the others hold."""
    core = SoSCore(ENV)
    state = core.reset(np.arange(20))
    for o in range(4):
        assert np.array_equal(core.observe(state, np.full((20, 3), o)), core.observe(state, np.full(20, o)))
    mixed = np.tile([1, 0, 3], (20, 1))  # vision, none, both
    obs = core.observe(state, mixed)
    assert np.array_equal(obs[:, 0], core.observe(state, np.full(20, 1))[:, 0])
    assert np.array_equal(obs[:, 1], core.observe(state, np.full(20, 0))[:, 1])
    assert not np.array_equal(obs[:, 2], obs[:, 0])


def test_costs_shares_and_rewards():
    """A unit pays |g|/N of its option's price; everyone on `both` costs the paper's c_v + c_c;
    group rewards sum to the team reward, and team rewards are the same for every unit."""
    groups = ((0, 1), (2,))
    workers = resolve_workers("greedy", ENV)
    group = ManagerWorlds(ENV, workers, 6, team=Team(ENV, groups, reward="group"))
    team = ManagerWorlds(ENV, workers, 6, team=Team(ENV, groups, reward="team"))
    group.reset(np.arange(6))
    team.reset(np.arange(6))
    options = np.array([[3, 3], [0, 0], [1, 2], [2, 1], [0, 3], [3, 0]])
    _, rg, _, regret, cost = group.step(options)
    _, rt, _, regret_t, cost_t = team.step(options)
    c = ENV.cost_table
    assert np.allclose(cost, [c[3], 0, c[1] * 2 / 3 + c[2] / 3, c[2] * 2 / 3 + c[1] / 3, c[3] / 3, c[3] * 2 / 3])
    assert np.allclose(rg.sum(axis=1), rt[:, 0]) and np.array_equal(rt[:, 0], rt[:, 1])
    assert np.allclose(rt[:, 0], -(regret + ENV.weight * cost))
    assert np.array_equal(regret, regret_t) and np.array_equal(cost, cost_t)


def test_static_manager_scores_the_same_under_any_partition():
    """A static scheme grants every worker the same option whoever decides: its games are the
    single manager's, whatever the partition (the workers and the costs see no difference)."""
    workers = resolve_workers("greedy", ENV)
    single, _ = evaluate({"always_both": make_manager("always_both")}, workers, ENV, 12, 10**9)

    class Three:  # a team manager that always grants both: the unit path
        team = Team(ENV, ((0,), (1,), (2,)))

        def __call__(self, full_obs, t):
            return np.full((len(full_obs), 3), 3)

    split, steps = evaluate({"learned": Three()}, workers, ENV, 12, 10**9)
    assert np.allclose(single["regret"], split["regret"]) and np.allclose(single["cost"], split["cost"])
    assert set(steps["unit"]) == {0, 1, 2} and set(steps["group"]) == {"0", "1", "2"}


# ------------------------------------------------------------------ end to end and refusals


@pytest.fixture
def configs(tmp_path, monkeypatch):
    """A copy of tune_configs/ that every command reads, and tmp_path as the working directory."""
    copy = tmp_path / "tune_configs"
    shutil.copytree(CONFIG_DIR, copy)
    monkeypatch.setattr(rayso.common.config, "CONFIG_DIR", copy)
    monkeypatch.chdir(tmp_path)
    return copy


def set_quick(configs: Path, tier2: dict, extra: dict | None = None) -> Path:
    """tier2.yaml's quick profile with ``tier2`` (and ``extra``) merged in."""
    path = configs / "tier2.yaml"
    data = yaml.safe_load(path.read_text())
    data["profiles"]["quick"] = deep_merge(data["profiles"]["quick"], {"tier2": tier2, **(extra or {})})
    path.write_text(yaml.safe_dump(data))
    return path


def test_three_managers_train_and_evaluate_from_the_command_line(configs, tmp_path, ray_local):
    """`rayso train-manager` (the Tier II run, one module per manager) then `rayso
    evaluate` with one manager per worker on a tiny budget (40 games, updates from game 4 on):
    an RLlib MultiRLModule of three managers, steps.csv with a row per unit and its group."""
    path = set_quick(configs, {"groups": [[0], [1], [2]], "games": 40}, {"dqn": TINY["dqn"]})
    assert cli(["train-manager", "--config", str(path), "--workers", "greedy", "--out", "m3"]) == 0
    manager = load_learned(tmp_path / "m3")
    assert isinstance(manager, TeamManager) and manager.team.units == 3
    curve = pd.read_json(tmp_path / "m3" / "tier2.json", typ="series")["curve"]
    assert curve[-1]["games"] >= 40
    args = ["evaluate", "--config", str(path), "--workers", "greedy", "--manager", "m3", "--games", "10"]
    assert cli([*args, "--managers", "learned,always_none,random", "--run", "m3"]) == 0
    steps = pd.read_csv(tmp_path / "results" / "m3" / "steps.csv")
    games = pd.read_csv(tmp_path / "results" / "m3" / "games.csv")
    assert len(games) == 30 and len(steps) == 3 * 10 * 50 * 3
    learned = steps[steps["manager"] == "learned"]
    assert sorted(learned["unit"].unique()) == [0, 1, 2] and set(learned["group"].astype(str)) == {"0", "1", "2"}
    per_game = learned.groupby("game")[["regret", "cost"]].sum()
    g = games[games["manager"] == "learned"].set_index("game")
    assert np.allclose(per_game["regret"], g["regret"]) and np.allclose(per_game["cost"], g["cost"])
    assert (steps[steps["manager"] == "always_none"]["cost"] == 0).all()


@pytest.mark.parametrize("sharing", ["independent", "shared"])
def test_a_bundle_of_teams_trains_saves_and_evaluates(tmp_path, sharing):
    """A run of two members, each two managers of unequal groups (their views zero-padded to one
    width) saves each member as a MultiRLModule that loads as a team and plays held-out games;
    the members, trained at w = 1 and 3, differ."""
    cfgs = tiny(groups=[[0, 1], [2]], manager_sharing=sharing, observe="all")
    outs = [tmp_path / m for m in "ab"]
    assert not train_members(cfgs, "greedy", outs).failed
    managers = [load_learned(out) for out in outs]
    assert all(isinstance(m, TeamManager) and m.team.labels() == ["0+1", "2"] for m in managers)
    workers = resolve_workers("greedy", ENV)
    full = ManagerWorlds(ENV, workers, 7).reset(np.arange(7))
    options = [m(full, np.zeros(7, dtype=np.int64)) for m in managers]
    assert options[0].shape == (7, 2) and options[0].min() >= 0 and options[0].max() < 4
    q = [m.q_values(full) for m in managers]
    assert not np.allclose(q[0], q[1])
    games, steps = evaluate({"learned": managers[0]}, workers, cfgs[0].env, 5, 10**9)
    assert len(games) == 5 and len(steps) == 5 * 50 * 2


BAD = {
    "twice": ([[0, 1], [1, 2]], "puts worker 1 in groups 0 and 1"),
    "none": ([[0], [1]], "leaves worker 2 in no group"),
    "index": ([[0, 1, 3], [2]], "names worker 3, but the world has 3 workers"),
    "empty": ([[0, 1, 2], []], "`tier2.groups[1]` is an empty group"),
}
UNKNOWN = {"observe": "everything", "manager_reward": "mine", "manager_sharing": "pooled"}
COMMANDS = {
    "train-manager": ["train-manager", "--config", "{cfg}", "--workers", "greedy", "--out", "m"],
    "evaluate": ["evaluate", "--config", "{cfg}", "--workers", "greedy", "--managers", "always_none"],
    "sweep": ["sweep", "--config", "{dir}/sweep.yaml"],
}


def _refused(configs, tmp_path, capsys, command, tier2, needle):
    path = set_quick(configs, tier2)
    args = [a.format(cfg=path, dir=configs) for a in COMMANDS[command]]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert cli(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("case", BAD)
def test_bad_partitions_are_refused(configs, tmp_path, capsys, command, case):
    groups, needle = BAD[case]
    _refused(configs, tmp_path, capsys, command, {"groups": groups}, needle)


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("key", UNKNOWN)
def test_unknown_team_settings_are_refused(configs, tmp_path, capsys, command, key):
    needle = f"`tier2.{key}` = {UNKNOWN[key]!r} must be one of"
    _refused(configs, tmp_path, capsys, command, {key: UNKNOWN[key]}, needle)
