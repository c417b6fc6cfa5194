"""The resource-value table (design.md §7) and the masked coordinating worker it is judged against."""

from __future__ import annotations

import numpy as np
import pytest

from rayso.env import EnvConfig
from rayso.env.policies import masked_coordination_actions, masked_coordination_targets
from rayso.tier1.resource_value import format_table, mean_regret, resource_table


def _obs(n: int, l: int, lm: dict, others: dict, b: int = 1) -> np.ndarray:
    """One agent's masked observation: vel 0, pos 0, seen landmarks / agents at given offsets."""
    d = 2 * (l + n + 1)
    obs = np.zeros((b, n, d))
    for k, xy in lm.items():
        obs[:, 0, 4 + 2 * k : 6 + 2 * k] = xy
    for j, xy in others.items():  # j: slot among the N - 1 others
        obs[:, 0, 4 + 2 * l + 2 * j : 6 + 2 * l + 2 * j] = xy
    return obs


def test_agent_yields_its_nearest_landmark_to_a_seen_agent_nearer_to_it():
    # Agent 0 at the origin sees landmarks A (0.3, 0) and B (-0.6, 0) and an agent at (0.35, 0)
    # that sits on A: nearest-landmark greed would send both to A; the assignment sends 0 to B.
    cfg = EnvConfig(num_agents=3, num_landmarks=3)
    target, has = masked_coordination_targets(_obs(3, 3, {0: (0.3, 0.0), 1: (-0.6, 0.0)}, {0: (0.35, 0.0)}), cfg)
    assert has[0, 0] and np.allclose(target[0, 0], (-0.6, 0.0))
    # Without the other agent in view it takes its nearest landmark, A.
    target, _ = masked_coordination_targets(_obs(3, 3, {0: (0.3, 0.0), 1: (-0.6, 0.0)}, {}), cfg)
    assert np.allclose(target[0, 0], (0.3, 0.0))


def test_agent_left_out_takes_its_nearest_seen_landmark_and_blind_agent_heads_home():
    cfg = EnvConfig(num_agents=3, num_landmarks=3)
    # One landmark seen, two agents nearer to it: agent 0 is left out, keeps its nearest.
    target, has = masked_coordination_targets(_obs(3, 3, {2: (0.5, 0.5)}, {0: (0.45, 0.5), 1: (0.5, 0.45)}), cfg)
    assert has[0, 0] and np.allclose(target[0, 0], (0.5, 0.5))
    obs = _obs(3, 3, {}, {})
    obs[0, 0, 2:4] = (0.4, -0.2)  # own position; nothing seen: head for the centre
    act = masked_coordination_actions(obs, cfg)
    assert not masked_coordination_targets(obs, cfg)[1][0, 0]
    assert np.allclose(act[0, 0], np.clip(4.0 * np.array([-0.4, 0.2]), -1, 1))


@pytest.mark.parametrize("n,l", [(2, 3), (4, 3)])
def test_other_team_sizes_run(n, l):
    cfg = EnvConfig(num_agents=n, num_landmarks=l)
    table = resource_table(None, cfg, games=20, seed=10**9)
    assert set(table["rows"]) == {"reference", "coordinated"}


def test_table_rows_values_and_prices_on_spec_games():
    # design.md §7 (1,000 games from 10^9): coordinated 46.5 / 26.9 / 45.2 / 23.2. On 200 of them
    # vision must be worth > 10 (its price) and the full-information reference must stay below.
    cfg = EnvConfig()
    table = resource_table(lambda o: np.zeros(o.shape[:2] + (2,)), cfg, games=200, seed=10**9)
    co, ref, still = table["rows"]["coordinated"], table["rows"]["reference"], table["rows"]["learned"]
    assert co["value"]["vision"] > 10 and co["value"]["both"] > 15 and abs(co["value"]["comm"]) < 5
    assert all(ref["regret"][o] < co["regret"][o] for o in co["regret"])
    assert all(co["regret"][o] < still["regret"][o] for o in co["regret"])
    for o, r in co["regret"].items():
        assert co["value"][o] == pytest.approx(co["regret"]["none"] - r)
    assert table["price"] == pytest.approx({"none": 0.0, "vision": 10.0, "comm": 5.0, "both": 15.0})
    # Standing still: no resource changes anything.
    assert max(abs(v) for v in still["value"].values()) < 1e-9
    assert mean_regret(co) == pytest.approx(np.mean(list(co["regret"].values())))
    text = format_table(table)
    assert "coordinated" in text and "price" in text and f"{co['regret']['both']:.1f}" in text
    # 95% CIs over the 200 games: around each mean; a value's CI is paired per game, so it is
    # narrower than the two regrets' CIs side by side; standing still is worth exactly 0.
    assert table["ci"].startswith("95% bootstrap CI over games") and "regret_ci" not in ref
    for o in co["regret"]:
        low, high = co["regret_ci"][o]
        assert low < co["regret"][o] < high and high - low < 15
    for o in ("vision", "comm", "both"):
        low, high = co["value_ci"][o]
        assert low < co["value"][o] < high
        assert high - low < (co["regret_ci"]["none"][1] - co["regret_ci"]["none"][0]) + (
            co["regret_ci"][o][1] - co["regret_ci"][o][0]
        )
        assert still["value_ci"][o] == pytest.approx([0.0, 0.0], abs=1e-9)
    low, high = co["value_ci"]["vision"]
    lines = text.splitlines()
    beneath = lines[[k for k, x in enumerate(lines) if x.startswith("coordinated")][0] + 1]
    assert beneath.startswith("  95% CI") and f"[{low:.1f}, {high:.1f}]" in beneath
    lean = resource_table(None, cfg, games=20, seed=10**9, cis=False)
    assert "ci" not in lean and "regret_ci" not in lean["rows"]["coordinated"]
    assert "95% CI" not in format_table(lean)


def test_coordinated_workers_resolve_for_tier2():
    from rayso.tier1.scripted import CoordinatedWorkers
    from rayso.tier2.manager_env import resolve_workers
    from rayso.tier2.train import workers_spec

    assert workers_spec("coordinated") == "coordinated"
    workers = resolve_workers("coordinated", EnvConfig())
    assert isinstance(workers, CoordinatedWorkers)
    obs = np.random.default_rng(0).normal(size=(5, 3, 18))
    assert workers(obs).shape == (5, 3, 2) and np.abs(workers(obs)).max() <= 1.0


def test_run_counters_come_from_rllib_metrics():
    from rayso.tier1.train import run_counters

    metrics = {"num_env_steps_sampled_lifetime": 52000, "env_runners": {"num_episodes_lifetime": 1040}}
    assert run_counters(metrics) == (1040, 52000)


def test_heuristics_report_shows_the_table_from_tier1_eval(tmp_path):
    import json

    from analysis import tier1_section as section

    cfg = EnvConfig()
    table = resource_table(None, cfg, games=20, seed=10**9)
    workers = tmp_path / "tier1"
    workers.mkdir()
    (workers / "tier1_eval.json").write_text(json.dumps({"resource_value": table}))
    results = tmp_path / "results"
    results.mkdir()
    assert section.tier1_section(results) is None  # no manifest: no section
    assert "absent" in "\n".join(section.render(None))
    (results / "manifest.json").write_text(json.dumps({"workers_checkpoint": str(workers)}))
    got = section.tier1_section(results)
    text = "\n".join(section.render(got))
    co = table["rows"]["coordinated"]
    assert "| coordinated |" in text and f"{co['regret']['vision']:.1f}" in text and "| price |" in text


def test_a_study_at_other_prices_shows_the_workers_table_at_its_own_prices(tmp_path):
    """The report's Tier I table keeps the workers' regrets and values and prices them at the
    study's costs (manifest.json's env): a study at twice the paper's costs pays twice."""
    import dataclasses
    import json

    from analysis.tier1_section import tier1_section

    table = resource_table(None, EnvConfig(num_agents=2, num_landmarks=2), games=4, seed=10**9)
    workers = tmp_path / "tier1"
    workers.mkdir()
    (workers / "tier1_eval.json").write_text(json.dumps({"resource_value": table}))
    study = {"env": dataclasses.asdict(EnvConfig(num_agents=2, num_landmarks=2, vision_cost=0.4, comm_cost=0.2))}
    (tmp_path / "manifest.json").write_text(json.dumps({**study, "workers_checkpoint": str(workers)}))
    section = tier1_section(tmp_path)
    assert table["price"] == {"none": 0.0, "vision": 10.0, "comm": 5.0, "both": pytest.approx(15.0)}
    assert section["price"] == {"none": 0.0, "vision": 20.0, "comm": 10.0, "both": pytest.approx(30.0)}
    assert section["rows"] == table["rows"]
    assert "| price |" in format_table(section, markdown=True) and "20.0" in format_table(section, markdown=True)


def test_a_published_study_reads_the_tier1_eval_beside_its_results(tmp_path):
    """A published folder's own tier1_eval.json is the one its games were played with: it wins
    over whatever checkpoint now lies at manifest.json's workers_checkpoint; without it, the
    checkpoint's file is read (a sweep's results folder)."""
    import json

    from analysis.tier1_section import tier1_section

    cfg = EnvConfig(num_agents=2, num_landmarks=2)
    played, other = (resource_table(None, cfg, games=4, seed=s) for s in (10**9, 10**9 + 7))
    assert played["rows"] != other["rows"]
    checkpoint = tmp_path / "checkpoints" / "tier1"
    checkpoint.mkdir(parents=True)
    (checkpoint / "tier1_eval.json").write_text(json.dumps({"resource_value": other}))
    study = tmp_path / "results" / "p"
    study.mkdir(parents=True)
    (study / "manifest.json").write_text(json.dumps({"workers_checkpoint": "checkpoints/tier1"}))
    assert tier1_section(study)["rows"] == other["rows"]  # resolved from the repository root
    (study / "tier1_eval.json").write_text(json.dumps({"resource_value": played}))
    assert tier1_section(study)["rows"] == played["rows"]


def test_a_study_of_several_draws_shows_its_workers_across_the_draws(tmp_path):
    """tier1_draws.csv beside a study's results gives the Tier I table across its draws: each
    option's regret and value as the mean over draws with its stratified bootstrap CI, the draws
    at which the option is worth its price, and the regret over the scripted coordinating
    worker's (draw 0's table: the same games at every draw); one draw gives none."""
    import pandas as pd

    from analysis.tier1_section import across_draws, render_across
    from rayso.common import stats

    regret = {0: [80, 70, 72, 55], 1: [76, 70, 70, 60], 2: [90, 72, 85, 62]}  # none, vision, comm, both
    rows = [
        {"draw": d, "option": o, "regret": r, "value": rs[0] - r}
        for d, rs in regret.items()
        for o, r in zip(("none", "vision", "comm", "both"), rs)
    ]
    section = {
        "price": {"none": 0.0, "vision": 10.0, "comm": 5.0, "both": 15.0},
        "rows": {"coordinated": {"regret": {"none": 40.0, "vision": 35.0, "comm": 40.0, "both": 20.0}}},
    }
    pd.DataFrame(rows[:4]).to_csv(tmp_path / "tier1_draws.csv", index=False)
    assert across_draws(tmp_path, section) is None  # one draw: the study's own table says it all
    pd.DataFrame(rows).to_csv(tmp_path / "tier1_draws.csv", index=False)
    got = {r["option"]: r for r in across_draws(tmp_path, section)["rows"]}
    vision = got["vision"]
    assert vision["value_per_draw"] == [10, 6, 18] and vision["draws_worth_price"] == 2  # 6 < 10
    assert vision["value"] == stats.across_draws([10, 6, 18]).to_dict()
    assert vision["value_over_price"] == pytest.approx(34 / 3 / 10)
    assert got["both"]["over_coordinated"] == stats.across_draws([55 / 20, 60 / 20, 62 / 20]).to_dict()
    assert "value" not in got["none"] and got["none"]["regret"]["mean"] == pytest.approx(82.0)
    text = "\n".join(render_across(across_draws(tmp_path, section)))
    assert "### Across the 3 training draws" in text and "| vision | 70.7 [" in text and " | 2/3 | " in text
