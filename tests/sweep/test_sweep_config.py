"""The sweep's data and its refusals: grids expand to the paper's trials, bad input is refused
with one line before Ray starts, and the tidy rows a trial contributes are right. No Ray here."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
import yaml
from support.sweep import free_port, make_tiny_workers, write_tiny_config

from rayso import cli
from rayso.common.config import CONFIG_DIR
from rayso.common.grids import load_grid, paper_cost_pairs
from rayso.common.schema import OPTIONS, SUMMARY_COLUMNS
from rayso.common.seeding import EVAL_SEED_BASE, draw_seed
from rayso.sweep.config import bundle_points, expand, plan
from rayso.sweep.run import TrialOutput, aggregate
from rayso.sweep.trial import (
    OPTION_BY_STEP_COLUMNS,
    TRIAL_GAMES_COLUMNS,
    option_by_step_rows,
    summary_rows,
    trial_games_rows,
    trial_metrics,
)
from rayso.tier2.config import Tier2Config

# ---------------------------------------------------------------- the grids


def test_quick_and_paper_trial_counts():
    quick, paper = plan("quick"), plan("paper")
    assert {g: len(p) for g, p in quick.points.items()} == {"weight_ratio": 11, "costs": 11}
    assert {g: len(p) for g, p in paper.points.items()} == {"weight_ratio": 11, "costs": 33}
    assert quick.num_trials == 22 and paper.num_trials == 44


def test_weight_grid_is_log_spaced_from_001_to_100_through_1():
    w = np.array(plan("quick").grids["weight_ratio"].weights)
    assert len(w) == 11 and w[0] == 0.01 and w[-1] == 100.0 and 1.0 in w
    assert np.allclose(np.diff(np.log10(w)), 0.4, atol=1e-5)


# The paper's Fig 7 pairs (c_v, c_c), in its order (design.md §4).
PAPER_COST_PAIRS = (
    (10.0, 0.1),
    (0.5, 0.1),
    (0.4, 0.1),
    (0.3, 0.1),
    (0.2, 0.1),
    (0.1, 0.1),
    (0.1, 0.2),
    (0.1, 0.3),
    (0.1, 0.4),
    (0.1, 0.5),
    (0.1, 10.0),
)


def test_cost_grid_is_the_papers_pairs_and_seeds():
    quick, paper = plan("quick").grids["costs"], plan("paper").grids["costs"]
    assert tuple(map(tuple, paper.cost_pairs)) == PAPER_COST_PAIRS
    assert paper_cost_pairs() == PAPER_COST_PAIRS  # what the figures and the claims read
    assert paper.seeds == (0, 1, 2) and quick.seeds == (0,)
    points = expand("costs", paper)
    assert len({(p.vision_cost, p.comm_cost, p.seed) for p in points}) == 33
    assert len({p.trial for p in points}) == 33


def test_the_scaling_studies_price_every_pair_at_n_over_3_times_the_papers():
    paper = plan("paper").grids
    for profile, n in (("quick_n6", 6), ("quick_n6_shared", 6), ("quick_n12", 12)):
        p = plan(profile)
        tier2 = Tier2Config.load(p.config.tier2.profile)
        assert tier2.env.num_agents == p.tier1_config().env.num_agents == n
        for grid in ("weight_ratio", "costs"):
            got = [(t.vision_cost, t.comm_cost) for t in p.points[grid]]
            want = [(cv * n / 3, cc * n / 3) for cv, cc in paper[grid].pairs]
            assert np.allclose(got, want, rtol=1e-9) and got[0] != paper[grid].pairs[0]
        # the default setting of the w grid is the Tier II config's, so Figs 3-4 reuse its trial
        assert (tier2.env.vision_cost, tier2.env.comm_cost) == pytest.approx(p.grids["weight_ratio"].pairs[0])


def test_every_yaml_key_is_commented():
    for name in ("sweep", "weight_ratio", "costs"):
        lines = (CONFIG_DIR / f"{name}.yaml").read_text().splitlines()
        for i, line in enumerate(lines):
            m = re.match(r"^(\s*)([A-Za-z_][\w]*):", line)
            if not m or m.group(2) in ("defaults", "profiles"):
                continue
            above = lines[i - 1].strip() if i else ""
            assert "#" in line or above.startswith("#"), f"{name}.yaml:{i + 1} `{m.group(2)}` has no comment"


def test_experiment_name_is_stable_and_follows_the_grid(tmp_path):
    a = plan("quick")
    assert a.experiment_name("costs") == plan("quick").experiment_name("costs")
    assert a.experiment_name("costs").startswith("quick_costs_")
    # Same profile, same prefix: only the hash can tell what the trials compute.
    workers = tmp_path / "tier1"

    def name(root, grid="costs", **kw):
        return plan("tiny", write_tiny_config(tmp_path / root, workers, dashboard_port=1, **kw)).experiment_name(grid)

    base = name("a")
    assert base == name("b") and base.startswith("tiny_costs_")  # output folders are not in the key
    assert name("c", cost_pairs=((0.5, 0.2),)) != base  # a grid point
    assert name("d", weights=(1.0, 2.0), grid="weight_ratio") != name("e", grid="weight_ratio")
    config = write_tiny_config(tmp_path / "f", workers, dashboard_port=1)
    body = yaml.safe_load(config.read_text())
    for section, key, value in (
        ("eval", "games", 41),
        ("eval", "seed", 2 * 10**9),
        ("tier2", "overrides", {"games": 2}),
    ):
        changed = yaml.safe_load(config.read_text())
        changed["defaults"][section][key] = value
        config.write_text(yaml.safe_dump(changed))
        other = plan("tiny", config).experiment_name("costs")
        assert other.startswith("tiny_costs_") and other != base, (section, key)
        config.write_text(yaml.safe_dump(body))
    assert plan("tiny", config).experiment_name("costs") == base


def test_bundles_cut_a_grid_evenly_and_only_bundles_change_the_experiment_name(tmp_path):
    points = plan("paper").points
    sizes = {g: [len(b) for b in bundle_points(g, pts, 6).values()] for g, pts in points.items()}
    assert sizes == {"weight_ratio": [6, 5], "costs": [6, 5, 5, 6, 6, 5]}
    cut = bundle_points("costs", points["costs"], 6)
    assert [m for b in cut.values() for m in b] == points["costs"]  # every point once, in order
    assert list(cut)[0] == "costs_bundle_00"
    assert [len(b) for b in bundle_points("w", points["weight_ratio"], 1).values()] == [1] * 11
    assert [len(b) for b in bundle_points("w", points["weight_ratio"], 99).values()] == [11]
    workers = tmp_path / "tier1"
    one = plan("tiny", write_tiny_config(tmp_path / "a", workers, dashboard_port=1))
    assert one.config.tune.bundle_size == 1
    two = plan("tiny", write_tiny_config(tmp_path / "b", workers, dashboard_port=1, bundle_size=2))
    assert two.experiment_name("costs") != one.experiment_name("costs")


def test_a_bad_bundle_size_is_refused(tiny, capsys):
    tmp_path, config = tiny
    body = yaml.safe_load(config.read_text())
    body["defaults"]["tune"]["bundle_size"] = 0
    config.write_text(yaml.safe_dump(body))
    line = _refused(capsys, ["sweep", "--profile", "tiny", "--config", str(config)], tmp_path, "`tune.bundle_size`")
    assert "= 0 must be an integer >= 1" in line


def _grid_file(tmp_path, body: dict) -> str:
    (tmp_path / "g.yaml").write_text(yaml.safe_dump({"defaults": body, "profiles": {"p": {}}}))
    return "g"


@pytest.mark.parametrize(
    "body, key",
    [
        ({"w": [1.0, -2.0]}, "w[1]"),
        ({"w": [0.0]}, "w[0]"),
        ({"w_logspace": [0.0, 100.0, 11]}, "w_logspace[0]"),
        ({"w": [1.0], "cost_pairs": [[0.2, 0.1], [-0.1, 0.1]]}, "cost_pairs[1][0]"),
        ({"w": [1.0], "cost_pairs": [[0.2, -1.0]]}, "cost_pairs[0][1]"),
        ({"w": [1.0], "cost_scale": 0.0}, "cost_scale"),
        ({"w": [1.0], "seeds": [0, 0]}, "seeds"),
        ({"w": [1.0], "seeds": [0, 10**9]}, "seeds[1]"),
        ({"w": [1.0], "speed": 3}, "speed"),
    ],
)
def test_bad_grid_names_file_and_key(tmp_path, body, key):
    name = _grid_file(tmp_path, body)
    with pytest.raises(ValueError) as err:
        load_grid(name, "p", tmp_path)
    assert "g.yaml" in str(err.value) and f"`{key}`" in str(err.value)


# ---------------------------------------------------------------- refused before any trial


@pytest.fixture
def tiny(tmp_path):
    workers = tmp_path / "tier1"  # never read: every case below is refused before Tier I
    return tmp_path, write_tiny_config(tmp_path, workers)


def _refused(capsys, argv, tmp_path, needle):
    import ray

    rc = cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0
    assert len(err) == 1 and needle in err[0], err
    assert not ray.is_initialized()
    assert not (tmp_path / "checkpoints").exists() and not (tmp_path / "results").exists()
    return err[0]


def test_unknown_profile_is_refused(tiny, capsys):
    tmp_path, config = tiny
    _refused(capsys, ["sweep", "--profile", "nope", "--config", str(config)], tmp_path, "`nope`")
    _refused(capsys, ["sweep", "--profile", "nope"], tmp_path, "`nope`")


@pytest.mark.parametrize(
    "grid, body, key",
    [
        ("costs", {"w": [1.0], "cost_pairs": [[-0.5, 0.1]]}, "cost_pairs[0][0]"),
        ("weight_ratio", {"w": [1.0, 0.0]}, "w[1]"),
    ],
)
def test_bad_grid_is_refused(tiny, capsys, grid, body, key):
    tmp_path, config = tiny
    (config.parent / f"{grid}.yaml").write_text(yaml.safe_dump({"defaults": body, "profiles": {"tiny": {}}}))
    line = _refused(capsys, ["sweep", "--profile", "tiny", "--config", str(config)], tmp_path, f"`{key}`")
    assert f"{grid}.yaml" in line


@pytest.mark.parametrize("via", ["env", "flag"])
def test_unreachable_ray_address_is_refused(tiny, capsys, monkeypatch, via):
    tmp_path, config = tiny
    address = f"127.0.0.1:{free_port()}"  # nothing listens there
    argv = ["sweep", "--profile", "tiny", "--config", str(config)]
    if via == "env":
        monkeypatch.setenv("RAY_ADDRESS", address)
    else:
        argv += ["--address", address]
    line = _refused(capsys, argv, tmp_path, f"`{address}`")
    assert ("RAY_ADDRESS" if via == "env" else "--address") in line and "unreachable" in line


@pytest.mark.parametrize("seed", [0, 10**9 - 1])
def test_eval_seed_below_the_held_out_base_is_refused(tiny, capsys, seed):
    """The sweep's evaluation games must be held-out games, as tier2.yaml's `eval.seed` must."""
    tmp_path, config = tiny
    body = yaml.safe_load(config.read_text())
    body["defaults"]["eval"]["seed"] = seed
    config.write_text(yaml.safe_dump(body))
    line = _refused(capsys, ["sweep", "--profile", "tiny", "--config", str(config)], tmp_path, "`eval.seed`")
    assert str(seed) in line and "1000000000" in line
    body["defaults"]["eval"]["seed"] = 10**9  # the base itself is held out
    config.write_text(yaml.safe_dump(body))
    assert plan("tiny", config).config.eval.seed == 10**9


def test_unknown_grid_subset_is_refused(tiny, capsys):
    tmp_path, config = tiny
    _refused(
        capsys, ["sweep", "--profile", "tiny", "--config", str(config), "--grids", "costs,speed"], tmp_path, "`speed`"
    )


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--draws", "0"], "`--draws` = 0"),
        (["--seeds", "0"], "`--draws` = 0"),  # the alias
        (["--draws", "2"], "`--draws` trains each draw's own workers"),
    ],
)
def test_bad_draws_are_refused(tiny, capsys, extra, needle):
    """`--draws` below 1, or with a named Tier I checkpoint (one set of workers cannot be three
    draws' workers): one line before Ray starts, nothing written."""
    tmp_path, config = tiny
    _refused(capsys, ["sweep", "--profile", "tiny", "--config", str(config), *extra], tmp_path, needle)


def test_a_draw_has_folders_of_its_own_and_draw_0_is_the_profile(tmp_path):
    """Draw k trains at the Tier I profile's seed + k, its trials at ``draw_seed(seed, k)``, into
    folders of its own; draw 0 is the profile's study itself."""
    config = write_tiny_config(tmp_path, None, tier1_overrides={"tier1": {"seed": 7}})
    own, other = plan("tiny", config, draw=0), plan("tiny", config, draw=2)
    assert own == plan("tiny", config) and own.tier1_config().tier1.seed == 7
    assert other.profile == "tiny_draw2" and other.tier1_config().tier1.seed == 9 and other.draw == 2
    assert other.results == tmp_path / "results" / "tiny_draw2"
    assert other.workers == tmp_path / "checkpoints" / "tiny_draw2" / "tier1"
    assert other.storage_path == str(tmp_path / "checkpoints" / "tiny_draw2" / "sweep")
    assert other.experiment_name("costs").startswith("tiny_draw2_costs_")
    # Tier II seeds: the profile's at draw 0, derived (and distinct) at draw 2, below the held-out base
    for grid in own.points:
        seeds0 = [p.seed for p in own.points[grid]]
        seeds2 = [p.seed for p in other.points[grid]]
        assert seeds2 == [draw_seed(s, 2) for s in seeds0] and not set(seeds0) & set(seeds2)
        assert all(0 <= s < EVAL_SEED_BASE for s in seeds2)
    # Seed aside, both draws train the same recipe: the overrides reach the Tier I config.
    assert own.tier1_config().training_record() == {
        **other.tier1_config().training_record(),
        "tier1": {**other.tier1_config().training_record()["tier1"], "seed": 7},
    }


def test_a_study_over_another_profiles_workers_takes_them_draw_by_draw():
    """quick_m3 (``tier1.workers_of: quick``) plays over the quick study's workers at every draw,
    trains them there when missing, and keeps its own trials, storage and results."""
    for k in (0, 3):
        quick, m3 = plan("quick", draw=k), plan("quick_m3", draw=k)
        assert m3.workers == quick.workers and m3.tier1_config() == quick.tier1_config()
        assert m3.profile == ("quick_m3" if k == 0 else "quick_m3_draw3")
        assert m3.results.name == m3.profile and m3.storage_path != quick.storage_path
        assert [p.seed for p in m3.points["costs"]] == [p.seed for p in quick.points["costs"]]
        assert m3.base_tier2.tier2.groups != quick.base_tier2.tier2.groups
    assert m3.config.tier1.draws == quick.config.tier1.draws == 5


def _workers_of_config(tmp_path, other: dict, own: dict | None = None):
    config = write_tiny_config(tmp_path, None)
    body = yaml.safe_load(config.read_text())
    body["profiles"] = {"tiny": other, "over": {"tier1": {"workers_of": "tiny", **(own or {})}}}
    config.write_text(yaml.safe_dump(body))
    for grid in ("weight_ratio", "costs"):
        path = config.parent / f"{grid}.yaml"
        path.write_text(path.read_text().replace("tiny: {}", "tiny: {}\n  over: {}"))
    return config


@pytest.mark.parametrize(
    ("other", "own", "needle"),
    [
        ({"tier1": {"overrides": {"tier1": {"seed": 3}}}}, None, "= tiny trains other workers"),
        ({"tier1": {"profile": "quick_maddpg"}}, None, "= tiny trains other workers"),
        ({"tier1": {"workers": "w"}}, None, "= tiny must train its own workers"),
        ({}, {"workers": "w"}, "= tiny takes that profile's workers: drop --workers"),
        ({}, {"workers_of": "nope"}, "tier1.workers_of = nope: unknown profile `nope`"),
    ],
)
def test_workers_of_a_profile_that_trains_other_workers_is_refused(tmp_path, other, own, needle):
    with pytest.raises(ValueError, match=re.escape(needle)):
        plan("over", _workers_of_config(tmp_path, other, own))


def test_workers_of_a_profile_share_its_tier1_experiment(tmp_path):
    """The Tier I draws experiment of a study over another profile's workers is that profile's
    (same storage, same name), so neither trains a draw the other has trained or is training."""
    from rayso.sweep.draws import tier1_storage
    from rayso.tier1.train import draws_experiment_name

    config = _workers_of_config(tmp_path, {})
    own = [plan("tiny", config, draw=k) for k in range(3)]
    over = [plan("over", config, draw=k) for k in range(3)]
    assert [p.workers for p in over] == [p.workers for p in own]
    assert over[1].workers == tmp_path / "checkpoints" / "tiny_draw1" / "tier1"
    assert draws_experiment_name([p.workers for p in over]) == draws_experiment_name([p.workers for p in own])
    assert tier1_storage(over) == tier1_storage(own) == tmp_path / "checkpoints" / "tiny_draws" / "tune"


@pytest.mark.parametrize(
    ("key", "value"), [("num_agents", 4), ("num_landmarks", 2), ("arena", 2.0), ("boosted_vision", 1.5)]
)
@pytest.mark.parametrize("trained", [True, False])
def test_a_tier2_world_other_than_the_workers_is_refused(tmp_path, capsys, key, value, trained):
    """The manager's world must be its workers' (the checkpoint's, or the Tier I profile's when
    the sweep is to train it): refused before Ray starts, naming the key and whose world."""
    workers = make_tiny_workers(tmp_path / "tier1") if trained else None
    config = write_tiny_config(tmp_path, workers)
    body = yaml.safe_load(config.read_text())
    body["defaults"]["tier2"]["overrides"]["env"] = {key: value}
    config.write_text(yaml.safe_dump(body))
    line = _refused(capsys, ["sweep", "--profile", "tiny", "--config", str(config)], tmp_path, f"`env.{key}` = {value}")
    assert ("workers.json" if trained else "tier1.yaml's profile `quick`") in line


# ---------------------------------------------------------------- a trial's rows


def _frames(games=4, T=3):
    """Two managers: learned always picks `vision` at t=0 then `none`; random cycles."""
    from rayso.sweep.config import TrialPoint

    point = TrialPoint("costs", "costs_03", 1.0, 0.3, 0.1, 2)
    g = pd.DataFrame(
        {
            "manager": ["learned"] * games + ["random"] * games,
            "game": list(range(games)) * 2,
            "seed": list(range(games)) * 2,
            "regret": np.arange(2 * games, dtype=float),
            "cost": 1.0,
            "score": np.arange(2 * games, dtype=float) + 1.0,
        }
    )
    rows = []
    for m in ("learned", "random"):
        for game in range(games):
            for t in range(T):
                opt = (1 if t == 0 else 0) if m == "learned" else (game + t) % 4
                rows.append({"manager": m, "game": game, "t": t, "option": OPTIONS[opt], "regret": 1.0, "cost": 0.1})
    return point, g, pd.DataFrame(rows)


def test_summary_rows_are_per_manager_means_and_shares():
    point, games, steps = _frames()
    s = summary_rows(point, games, steps, iterations=7)
    assert list(s.columns) == list(SUMMARY_COLUMNS) and list(s["manager"]) == ["learned", "random"]
    learned = s.iloc[0]
    assert learned["score"] == pytest.approx(2.5) and learned["score_sd"] == pytest.approx(np.std([1, 2, 3, 4], ddof=1))
    assert learned["share_vision"] == pytest.approx(1 / 3) and learned["share_none"] == pytest.approx(2 / 3)
    assert learned["share_both"] == 0 and learned["iterations"] == 7
    assert learned[["grid", "trial", "w", "vision_cost", "comm_cost", "seed"]].tolist() == [
        "costs",
        "costs_03",
        1.0,
        0.3,
        0.1,
        2,
    ]
    assert np.allclose(s[[f"share_{o}" for o in OPTIONS]].sum(axis=1), 1.0)
    m = trial_metrics(s)
    assert m["eval/score"] == pytest.approx(2.5) and m["eval/random_score"] == pytest.approx(6.5)
    assert m["eval/share_vision"] == pytest.approx(1 / 3)


def test_summary_rows_carry_bootstrap_cis_and_the_paired_difference_to_random():
    """score_ci_*: the seeded bootstrap CI over the trial's games; diff_random*: learned - random
    paired on the game seed (not on row order: random's rows are in reverse seed order)."""
    from rayso.common import stats
    from rayso.sweep.config import TrialPoint

    rng = np.random.default_rng(0)
    n = 200
    seeds = np.arange(1000, 1000 + n)
    world = rng.normal(50, 10, n)  # a hard world is hard for both managers: pairing removes it
    learned = world - 2 + rng.normal(0, 1, n)
    random = world + rng.normal(0, 1, n)
    games = pd.DataFrame(
        {
            "manager": ["learned"] * n + ["random"] * n,
            "game": np.r_[np.arange(n), np.arange(n)],
            "seed": np.r_[seeds, seeds[::-1]],
            "regret": np.r_[learned, random[::-1]],
            "cost": 0.0,
            "score": np.r_[learned, random[::-1]],
        }
    )
    steps = pd.DataFrame(
        {
            "manager": ["learned", "random"],
            "game": [0, 0],
            "t": [0, 0],
            "option": ["none", "both"],
            "regret": 1.0,
            "cost": 0.0,
        }
    )
    s = summary_rows(TrialPoint("costs", "costs_00", 1.0, 0.2, 0.1, 0), games, steps, iterations=1)
    row, rnd = s.iloc[0], s.iloc[1]
    ci = stats.bootstrap_ci(learned)
    assert (row["score_ci_low"], row["score_ci_high"]) == pytest.approx((ci.low, ci.high))
    assert row["score_ci_low"] < row["score"] < row["score_ci_high"]
    assert row["diff_random"] == pytest.approx(np.mean(learned - random))
    # paired on seed: the CI is about +-0.2 wide; unpaired (or misaligned) it would be ~ +-2
    assert row["diff_random_ci_high"] - row["diff_random_ci_low"] < 0.5
    assert row["diff_random_ci_low"] < row["diff_random"] < row["diff_random_ci_high"] < 0
    assert np.isnan(rnd["diff_random"]) and np.isnan(rnd["diff_random_ci_low"])
    # seeded: the same rows again
    pd.testing.assert_frame_equal(
        s, summary_rows(TrialPoint("costs", "costs_00", 1.0, 0.2, 0.1, 0), games, steps, iterations=1)
    )


def test_option_by_step_counts_every_option_and_game():
    point, games, steps = _frames(games=4, T=3)
    obs = option_by_step_rows(point, steps)
    assert list(obs.columns) == list(OPTION_BY_STEP_COLUMNS)
    assert len(obs) == 2 * 3 * 4  # managers x steps x options, zeros included
    assert (obs.groupby(["manager", "t"])["count"].sum() == 4).all()
    first = obs[(obs.manager == "learned") & (obs.t == 0)].set_index("option")["count"]
    assert first["vision"] == 4 and first["none"] == 0


def test_aggregate_dedupes_and_keeps_other_grids(tmp_path):
    """One row per (grid, trial, manager): of two outputs of one trial the later one is kept, a
    grid run this time replaces its rows of the previous summary, other grids' rows stay."""
    point, games, steps = _frames()

    def output(games, steps, iterations):
        summary, obs = summary_rows(point, games, steps, iterations), option_by_step_rows(point, steps)
        return TrialOutput(point, None, summary, obs, games=trial_games_rows(point, games))

    first = output(games, steps, 3)
    games2 = games.assign(score=games["score"] + 10.0)
    steps2 = steps.assign(option="both")
    second = output(games2, steps2, 5)
    other = summary_rows(point, games, steps, 9).assign(grid="weight_ratio", trial="weight_ratio_00")
    stale = summary_rows(point, games, steps, 1)  # costs_03 from an earlier run of the costs grid
    pd.concat([other, stale]).to_csv(tmp_path / "summary.csv", index=False)
    obs_other = option_by_step_rows(point, steps).assign(grid="weight_ratio", trial="weight_ratio_00")
    pd.concat([obs_other, option_by_step_rows(point, steps)]).to_csv(tmp_path / "option_by_step.csv", index=False)

    other_games = trial_games_rows(point, games).assign(grid="weight_ratio", trial="weight_ratio_00")
    other_games.to_csv(tmp_path / "trial_games.csv", index=False)

    summary, obs, trial_games, _, _ = aggregate([first, second], previous=tmp_path)
    # The learned and random managers' games of each trial: the later output's for costs_03, the
    # kept grid's as they were.
    assert list(trial_games.columns) == list(TRIAL_GAMES_COLUMNS)
    assert sorted(set(trial_games["trial"])) == ["costs_03", "weight_ratio_00"]
    for m in ("learned", "random"):
        own = games[games["manager"] == m]
        again = trial_games[(trial_games["trial"] == "costs_03") & (trial_games["manager"] == m)]
        assert len(again) == len(own) and np.allclose(again["score"], own["score"] + 10.0)
    assert len(summary) == 4 and not summary.duplicated(["grid", "trial", "manager"]).any()
    rows = summary.set_index(["trial", "manager"])
    assert rows.loc[("costs_03", "learned"), "iterations"] == 5 and rows.loc[("costs_03", "random"), "iterations"] == 5
    assert rows.loc[("costs_03", "learned"), "score"] == pytest.approx(12.5)  # the later output's
    assert rows.loc[("costs_03", "learned"), "share_both"] == 1.0
    assert rows.loc[("weight_ratio_00", "learned"), "iterations"] == 9  # kept from the previous run
    assert not obs.duplicated(["grid", "trial", "manager", "t", "option"]).any()
    mine = obs[obs.trial == "costs_03"].set_index(["manager", "t", "option"])["count"]
    assert (mine.xs("both", level="option") == 4).all() and (mine.drop("both", level="option") == 0).all()
    kept = obs[obs.trial == "weight_ratio_00"].set_index(["manager", "t", "option"])["count"]
    assert kept.loc[("learned", 0, "vision")] == 4  # the previous run's counts


def test_tier1_is_trained_once_when_its_checkpoint_is_missing(tmp_path, monkeypatch):
    from rayso.sweep import run as sweep_mod
    from rayso.tier1 import train as tier1

    config = write_tiny_config(tmp_path, tmp_path / "tier1")
    p = plan("tiny", config)
    calls = []

    def fake_train(cfg, out, **kwargs):  # stands in for minutes of DDPG: writes what a Tier I run leaves
        calls.append((cfg, out, kwargs))
        (out / "workers.json").parent.mkdir(parents=True, exist_ok=True)
        (out / "workers.json").write_text("{}")
        return out

    monkeypatch.setattr(tier1, "train", fake_train)
    assert sweep_mod.ensure_tier1(p) == p.workers
    assert sweep_mod.ensure_tier1(p) == p.workers  # present now: reused, not retrained
    assert len(calls) == 1 and calls[0][1] == p.workers
    assert calls[0][0] == tier1.Tier1Config.load(p.config.tier1.profile)
    # Quiet Tune (no RLlib config dump) and the sweep's games progress line, unless --verbose.
    from rayso.common.console import GamesProgress

    assert calls[0][2]["verbose"] == 0
    assert [type(c) for c in calls[0][2]["callbacks"]] == [GamesProgress]


def test_a_retrained_tier1_is_noticed(tmp_path):
    """A Tier I checkpoint replaced under a sweep must neither be resumed over nor mixed in."""
    from rayso.sweep.config import workers_fingerprint
    from rayso.sweep.trial import check_workers

    workers = tmp_path / "tier1"
    module = workers / "modules" / "worker_0"
    module.mkdir(parents=True)
    (workers / "workers.json").write_text('{"modules": {"worker_0": "modules/worker_0"}}')
    (module / "module_state.pt").write_bytes(b"weights v1")
    config = write_tiny_config(tmp_path, workers)
    name, fp = plan("tiny", config).experiment_name("costs"), workers_fingerprint(workers)
    check_workers(str(workers), fp)  # unchanged: fine
    (module / "module_state.pt").write_bytes(b"weights v2")
    assert workers_fingerprint(workers) != fp
    assert plan("tiny", config).experiment_name("costs") != name
    with pytest.raises(ValueError, match="changed while the sweep ran"):
        check_workers(str(workers), fp)


def test_profiles_extend_one_another_and_loops_are_refused(tmp_path):
    from rayso.common.config import load_profile

    path = tmp_path / "c.yaml"
    path.write_text(
        "defaults: {a: 1, b: {c: 1, e: 1}}\n"
        "profiles:\n"
        "  base: {b: {c: 2}, d: 1}\n"
        "  child: {extends: base, d: 3, b: {e: 5}}\n"
        "  loop: {extends: loop2}\n"
        "  loop2: {extends: loop}\n"
    )
    assert load_profile(path, "child") == {"a": 1, "b": {"c": 2, "e": 5}, "d": 3}
    assert load_profile(path, "base") == {"a": 1, "b": {"c": 2, "e": 1}, "d": 1}
    with pytest.raises(ValueError, match="loop -> loop2 -> loop"):
        load_profile(path, "loop")


def test_quick_maddpg_still_trains_its_published_workers():
    """quick_maddpg keeps the recipe its published study was trained with (the quick profile
    has since moved on): its training record is that of docs/results/quick_maddpg/."""
    from rayso.tier1.config import RUN_ONLY_KEYS, Tier1Config, record_differences

    maddpg = Tier1Config.load("quick_maddpg")
    assert maddpg.ddpg.centralised_critic and not Tier1Config.load("quick").ddpg.centralised_critic
    published = json.loads((CONFIG_DIR.parent / "docs/results/quick_maddpg/tier1_eval.json").read_text())["config"]
    record = {
        section: {k: v for k, v in published[section].items() if (section, k) not in RUN_ONLY_KEYS}
        for section in ("env", "tier1", "ddpg")
    }
    assert record_differences(record, maddpg.training_record()) == []
    p = plan("quick_maddpg")
    assert p.config.tier1.profile == "quick_maddpg" and p.config.tier2.profile == "quick" and p.num_trials == 22


def test_paper_maddpg_is_paper_with_the_centralised_critic_and_two_updates_per_game():
    import dataclasses

    from rayso.tier1.config import Tier1Config

    paper, maddpg = Tier1Config.load("paper"), Tier1Config.load("paper_maddpg")
    assert maddpg.ddpg.centralised_critic and maddpg.ddpg.updates_per_step == 2 * paper.ddpg.updates_per_step
    assert (
        dataclasses.replace(
            maddpg,
            ddpg=dataclasses.replace(
                maddpg.ddpg, centralised_critic=False, updates_per_step=paper.ddpg.updates_per_step
            ),
        )
        == paper
    )
    p, base = plan("paper_maddpg"), plan("paper")
    assert p.config.tier1.profile == "paper_maddpg" and p.config.tier2.profile == "paper"
    assert p.num_trials == base.num_trials == 44


def test_a_run_without_the_w_grid_keeps_its_figs_3_4_evaluation(tmp_path):
    from support.sweep import make_tiny_workers, write_tiny_config

    from rayso.common.io import write_json
    from rayso.sweep.run import kept_default

    workers = make_tiny_workers(tmp_path / "workers")
    config = write_tiny_config(tmp_path, workers)
    costs_only, both = plan("tiny", config, "costs"), plan("tiny", config)
    res = costs_only.results
    res.mkdir(parents=True)
    for name in ("games.csv", "steps.csv"):
        (res / name).write_text("manager\n")
    source = "trial weight_ratio_00 (weight_ratio_00_w=1_cv=0.5_cc=0.1_seed=0)"
    write_json(res / "manifest.json", {"manager_source": source, "workers_checkpoint": str(workers)})
    assert kept_default(costs_only) == source
    assert kept_default(both) is None  # the w grid runs again: Figs 3-4 are evaluated anew
    write_json(
        res / "manifest.json", {"manager_source": "trial costs_00 (costs_00_w=1)", "workers_checkpoint": str(workers)}
    )
    assert kept_default(costs_only) is None  # a costs-grid manager is not the default grid's
    write_json(res / "manifest.json", {"manager_source": source, "workers_checkpoint": str(tmp_path / "other")})
    assert kept_default(costs_only) is None  # other workers
    (res / "steps.csv").unlink()
    write_json(res / "manifest.json", {"manager_source": source, "workers_checkpoint": str(workers)})
    assert kept_default(costs_only) is None  # an incomplete evaluation


def test_timings_of_a_study_split_over_runs_keep_every_stage():
    """`--grids costs` after a weight-ratio run: the weight-ratio grid's time and the kept
    Figs 3-4 evaluation's survive, the run history lists both runs; a file from before `runs`
    becomes the first entry."""
    from rayso.sweep.run import merge_timings

    first = {
        "tier1_s": 900.0,
        "grids_s": {"weight_ratio": 3000.0},
        "eval_fig3_4_s": 7.0,
        "figures_s": 8.0,
        "report_s": 60.0,
        "total_s": 3975.0,
    }
    second = {
        "tier1_s": 0.0,
        "grids_s": {"costs": 3800.0},
        "eval_fig3_4_s": 0.0,
        "figures_s": 7.5,
        "report_s": 48.0,
        "total_s": 3860.0,
    }
    merged = merge_timings(first, second, kept_fig3_4=True)
    assert merged["grids_s"] == {"weight_ratio": 3000.0, "costs": 3800.0}
    assert merged["eval_fig3_4_s"] == 7.0 and merged["total_s"] == 3860.0 and merged["tier1_s"] == 0.0
    assert merged["runs"] == [first, second]
    # A third run that reruns the costs grid (and evaluates Figs 3-4 itself) replaces its times.
    third = {**second, "grids_s": {"costs": 100.0}, "eval_fig3_4_s": 5.0}
    again = merge_timings(merged, third)
    assert again["grids_s"] == {"weight_ratio": 3000.0, "costs": 100.0} and again["eval_fig3_4_s"] == 5.0
    assert again["runs"] == [first, second, third]
    assert merge_timings(None, first) == {**first, "experiments": {}, "runs": [first]}


def test_timings_of_a_resumed_grid_add_up():
    """A grid resumed in its same Tune experiment (a cut-off run, or a finished study run again,
    as `--draws` does for draw 0) adds its time; a new experiment replaces it."""
    from rayso.sweep.run import merge_timings

    first = {"grids_s": {"costs": 76.4}, "experiments": {"costs": "quick_costs_f8a8e980"}, "total_s": 773.8}
    again = {"grids_s": {"costs": 0.1}, "experiments": {"costs": "quick_costs_f8a8e980"}, "total_s": 48.3}
    assert merge_timings(first, again)["grids_s"] == {"costs": 76.5}
    changed = {"grids_s": {"costs": 90.0}, "experiments": {"costs": "quick_costs_0badbeef"}, "total_s": 800.0}
    merged = merge_timings(first, changed)
    assert merged["grids_s"] == {"costs": 90.0} and merged["experiments"] == {"costs": "quick_costs_0badbeef"}


# ---------------------------------------------------------------- stale Tier I checkpoints


def _default_folder_config(tmp_path, record=None):
    """A tiny sweep config whose Tier I checkpoint is the default folder (tier1.workers null),
    holding untrained workers with the given training record (None: a checkpoint from before
    the record existed)."""
    from rayso.tier1.config import Tier1Config, record_fingerprint
    from rayso.tier1.workers import MANIFEST

    config = write_tiny_config(tmp_path, tmp_path / "unused")
    body = yaml.safe_load(config.read_text())
    body["defaults"]["tier1"]["workers"] = None
    config.write_text(yaml.safe_dump(body))
    folder = tmp_path / "checkpoints" / "tiny" / "tier1"
    make_tiny_workers(folder)
    if record is not None:
        record = record(Tier1Config.load("quick").training_record())
        manifest = json.loads((folder / MANIFEST).read_text())
        manifest["training"] = {"config": record, "fingerprint": record_fingerprint(record)}
        (folder / MANIFEST).write_text(json.dumps(manifest))
    return config, folder


def _stale(tmp_path, capsys, config, needle):
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    line = _refused_keeping(capsys, ["sweep", "--profile", "tiny", "--config", str(config)], needle)
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before  # nothing written
    return line


def _refused_keeping(capsys, argv, needle):
    rc = cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and needle in err[0], err
    return err[0]


def test_a_checkpoint_trained_by_another_profile_is_refused(tmp_path, capsys):
    def changed(record):
        record["ddpg"]["actor_lr"] *= 2
        record["tier1"]["games"] += 1
        return record

    config, folder = _default_folder_config(tmp_path, changed)
    line = _stale(tmp_path, capsys, config, "was trained with another config than tier1.yaml's profile `quick`")
    assert "`ddpg.actor_lr`, `tier1.games`" in line
    assert f"delete `{folder}` to retrain it, or pass it with `--workers {folder}`" in line


def test_a_checkpoint_trained_at_another_precision_is_refused(tmp_path, capsys):
    # bf16 workers (design.md §2.6) before an fp32 sweep: refused as any other change of recipe.
    def bf16(record):
        assert record["ddpg"]["precision"] == "fp32"
        record["ddpg"]["precision"] = "bf16"
        return record

    config, folder = _default_folder_config(tmp_path, bf16)
    line = _stale(tmp_path, capsys, config, "was trained with another config than tier1.yaml's profile `quick`")
    assert "(it differs in `ddpg.precision`)" in line


def test_a_checkpoint_from_before_the_precision_key_is_fp32(tmp_path):
    from rayso.sweep.run import validate

    def older(record):
        del record["ddpg"]["precision"]
        return record

    config, _ = _default_folder_config(tmp_path, older)
    validate(plan("tiny", config))  # trained at fp32, the only precision there was: accepted


def test_a_checkpoint_without_a_training_record_is_refused(tmp_path, capsys):
    config, folder = _default_folder_config(tmp_path)
    line = _stale(tmp_path, capsys, config, "records no training config")
    assert f"`{folder}`" in line


def test_a_matching_or_named_checkpoint_is_used(tmp_path):
    from rayso.sweep.run import validate

    config, folder = _default_folder_config(tmp_path, lambda record: record)
    validate(plan("tiny", config))  # trained by the profile as it reads now: accepted
    stale, old = _default_folder_config(tmp_path / "old")
    p = plan("tiny", stale, workers=str(old))
    assert p.workers == old.resolve() and p.workers_named
    validate(p)  # named with --workers: used as it is


def test_the_draws_trained_together_are_timed_once_for_all(monkeypatch):
    """BackgroundWorkers times the Tier I training of the missing draws, from its start to its
    end (a faked clock), also when it fails."""
    from rayso.sweep import draws

    clock = iter([100.0, 142.5, 200.0, 203.0])
    monkeypatch.setattr(draws, "perf_counter", lambda: next(clock))
    monkeypatch.setattr(draws, "train_missing_workers", lambda *a: None)
    ok = draws.BackgroundWorkers([], [])
    ok.join()
    assert ok.wall_s == 42.5

    def fail(*a):
        raise RuntimeError("no workers")

    monkeypatch.setattr(draws, "train_missing_workers", fail)
    failed = draws.BackgroundWorkers([], [])
    with pytest.raises(RuntimeError, match="no workers"):
        failed.join()
    assert failed.wall_s == 3.0


def test_the_study_of_all_draws_times_each_draw_by_its_own_timings(tmp_path):
    """Each draw's stage times come from its own timings.json (a draw an earlier run finished
    included); a draw without one is listed with no times, not skipped."""
    from types import SimpleNamespace

    from rayso.common.io import write_json
    from rayso.sweep.run import draw_timings

    own = {
        "total_s": 4000.0,
        "tier1_s": 1650.0,
        "tier1_train_s": 1600.0,
        "grids_s": {"costs": 2300.0},
        "report_s": 20.0,
    }
    (tmp_path / "paper").mkdir()
    write_json(tmp_path / "paper" / "timings.json", own)
    plans = [
        SimpleNamespace(draw=0, results=tmp_path / "paper"),
        SimpleNamespace(draw=1, results=tmp_path / "paper_draw1"),
    ]
    assert draw_timings(plans) == [
        {
            "draw": 0,
            "study": "paper",
            "total_s": 4000.0,
            "tier1_s": 1650.0,
            "tier1_train_s": 1600.0,
            "grids_s": {"costs": 2300.0},
        },
        {"draw": 1, "study": "paper_draw1"},
    ]
