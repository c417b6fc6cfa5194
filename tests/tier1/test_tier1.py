"""Tier I: the multi-agent DDPG config (one module per agent, DTDE), export of frozen workers,
restoring a worker from its checkpoint alone, the evaluation, and bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import yaml
from ray.rllib.core.columns import Columns
from support.tier1 import tiny_tier1

from rayso.cli import main as cli
from rayso.common.config import config_path
from rayso.env.config import EnvConfig
from rayso.tier1.config import Tier1Config
from rayso.tier1.modules import module_ids, policy_mapping
from rayso.tier1.resource_value import evaluate_workers, progress_fraction
from rayso.tier1.train import banner, build_ddpg_config, export_workers
from rayso.tier1.workers import load_workers


def test_profiles_load_and_differ():
    quick, paper = Tier1Config.load("quick"), Tier1Config.load("paper")
    assert paper.tier1.games == 30_000 and quick.tier1.games < paper.tier1.games
    assert paper.ddpg.actor_hiddens == (256, 128) and paper.ddpg.critic_hiddens == (512, 512, 256)
    assert (paper.ddpg.actor_lr, paper.ddpg.critic_lr) == (1e-4, 1e-3)
    assert paper.tier1.resources == "both" and paper.train_env.resource == "both"


def test_banner_names_the_critic_the_profile_trains():
    dtde, maddpg = banner("quick", Tier1Config.load("quick")), banner("quick_maddpg", Tier1Config.load("quick_maddpg"))
    assert dtde.startswith("Tier I (quick): 3 workers, 12000 games x 50 steps") and "independent DDPG" in dtde
    assert "centralised critic" not in dtde
    assert maddpg.startswith("Tier I (quick_maddpg):") and maddpg.endswith(
        "independent DDPG with a centralised critic (MADDPG; execution decentralised)"
    )


@pytest.mark.parametrize("idle_share,busy_load", [(1.0, 1.5), (0.5, 0.0), (0.0, 0.0)])
def test_auto_torch_threads_count_the_cores_idle_now_not_the_load_average(monkeypatch, idle_share, busy_load):
    """Right after an install the 1-minute load average still says ~1.5 busy cores; the auto
    thread count reads the idle share of the last second instead (/proc/stat)."""
    import io
    import os

    import rayso.tier1.train as t1

    samples = iter([(0, 0), (int(1000 * idle_share), 1000)])

    def fake_open(path, *a, **k):
        assert path == "/proc/stat"
        idle, total = next(samples)
        return io.StringIO(f"cpu  {total - idle} 0 0 {idle} 0 0 0 0 0 0\n")

    monkeypatch.setattr(t1, "open", fake_open, raising=False)
    monkeypatch.setattr(t1.time, "sleep", lambda s: None)
    monkeypatch.setattr(os, "getloadavg", lambda: (busy_load, 0.0, 0.0))
    cores = os.cpu_count()
    want = max(1, min(cores, int(cores * idle_share + 0.5)))
    assert t1.torch_threads(0) == want
    assert t1.torch_threads(3) == 3  # a set value is kept


def test_policy_mapping_is_one_module_per_agent_or_shared():
    env = EnvConfig()
    assert policy_mapping(env, False) == {"agent_0": "worker_0", "agent_1": "worker_1", "agent_2": "worker_2"}
    assert set(policy_mapping(env, True).values()) == {"worker"}


@pytest.mark.parametrize("shared", [False, True])
def test_multi_agent_config_builds_decentralised_critics(ray_local, shared):
    cfg = tiny_tier1(shared=shared)
    algo = build_ddpg_config(cfg).build_algo()
    try:
        multi = algo.learner_group._learner.module
        assert sorted(multi.keys()) == sorted(module_ids(cfg.env, shared))
        for mid in multi.keys():
            m = multi[mid].unwrapped()
            # DTDE: each critic reads its own observation and action only.
            assert m.qf[0].in_features == cfg.env.obs_dim + 2
            assert m.pi[0].in_features == cfg.env.obs_dim
    finally:
        algo.stop()


def test_centralised_critic_trains_all_workers_critics_on_joint_rows(ray_local):
    """``ddpg.centralised_critic``: each critic reads the 3 workers' (o, a), the actors their own
    o (decentralised execution); one iteration trains through the joint replay."""
    cfg = tiny_tier1()
    cfg = dataclasses.replace(cfg, ddpg=dataclasses.replace(cfg.ddpg, centralised_critic=True))
    algo = build_ddpg_config(cfg).build_algo()
    try:
        for mid, m in (
            (mid, algo.learner_group._learner.module[mid].unwrapped()) for mid in module_ids(cfg.env, False)
        ):
            assert m.qf[0].in_features == 3 * (cfg.env.obs_dim + 2) and m.pi[0].in_features == cfg.env.obs_dim, mid
        result = algo.train()
        trained = result["learners"]["worker_0"]["num_module_steps_trained_lifetime"]
        assert trained > 0
    finally:
        algo.stop()


def test_centralised_critic_refuses_a_shared_module_or_the_slow_path():
    quick = Tier1Config.load("quick")
    with pytest.raises(ValueError, match="ddpg.centralised_critic.*tier1.shared: false"):
        dataclasses.replace(
            quick,
            tier1=dataclasses.replace(quick.tier1, shared=True),
            ddpg=dataclasses.replace(quick.ddpg, centralised_critic=True),
        )
    with pytest.raises(ValueError, match="ddpg.centralised_critic.*ddpg.fast_path: true"):
        dataclasses.replace(quick.ddpg, centralised_critic=True, fast_path=False)


def test_tier1_hands_its_resolved_precision_to_the_learner(monkeypatch):
    """``ddpg.precision`` reaches ``DDPGConfig.training(precision=...)`` resolved (``auto`` at fp32
    until ``ddpg.bf16_validated``), and is refused by key where the stacked update cannot run it."""
    from rayso.common import precision

    monkeypatch.setattr(precision, "native_bf16", lambda: True)
    quick = Tier1Config.load("quick")
    for asked, validated, runs in (("fp32", False, "fp32"), ("bf16", False, "bf16"), ("auto", False, "fp32"),
                                   ("auto", True, "bf16")):  # fmt: skip
        cfg = dataclasses.replace(
            quick, ddpg=dataclasses.replace(quick.ddpg, precision=asked, bf16_validated=validated)
        )
        assert build_ddpg_config(cfg).precision == runs == cfg.training_record()["ddpg"]["precision"], asked
    with pytest.raises(ValueError, match="`ddpg.precision` bf16 needs ddpg.fast_path: true"):
        dataclasses.replace(quick.ddpg, precision="bf16", fast_path=False)


def test_checkpoint_carries_the_replay_and_the_world_streams(ray_local, tmp_path):
    """A Tier I checkpoint restores the flat replay (same batches) and the runner's seed
    streams (the same next games), not an empty buffer and fresh streams."""
    cfg = tiny_tier1()
    config = build_ddpg_config(cfg)
    a, b = config.build_algo(), config.build_algo()
    try:
        a.train()
        a.save_checkpoint(str(tmp_path))
        assert (tmp_path / "flat_replay.npz").is_file()
        b.load_checkpoint(str(tmp_path))
        assert b.transitions.sizes() == a.transitions.sizes() and len(a.transitions) > 0
        sa, sb = a.transitions.sample(32), b.transitions.sample(32)
        for mid in sa:
            for col in sa[mid]:
                np.testing.assert_array_equal(sa[mid][col], sb[mid][col])
        games = [
            [
                ep.agent_episodes["agent_0"].infos[0]["seed"]
                for ep in algo.env_runner.sample(num_episodes=2, explore=True)
            ]
            for algo in (a, b)
        ]
        assert games[0] == games[1]
    finally:
        a.stop(), b.stop()


def test_trained_workers_restore_alone_with_identical_actions(ray_local, tmp_path):
    cfg = tiny_tier1()
    algo = build_ddpg_config(cfg).build_algo()
    try:
        result = algo.train()
        assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= 1000
        trained = result["learners"]["worker_0"]["num_module_steps_trained_lifetime"]
        assert trained > 0, "no gradient update happened"
        export_workers(algo, cfg, tmp_path)
        workers = load_workers(tmp_path)
        obs = np.random.default_rng(0).normal(size=(64, cfg.env.num_agents, cfg.env.obs_dim)).astype(np.float32)
        got = workers(obs)
        modules = algo.learner_group._learner.module
        for i in range(cfg.env.num_agents):
            with torch.no_grad():
                want = modules[f"worker_{i}"].forward_inference({Columns.OBS: torch.from_numpy(obs[:, i])})[
                    Columns.ACTIONS
                ]
            np.testing.assert_array_equal(got[:, i], want.numpy())
        # The workers differ: independent modules, not one copy.
        assert not np.allclose(got[:, 0], got[:, 1])
    finally:
        algo.stop()


def test_evaluation_orders_random_learned_reference():
    """Scripted resource-sensitive workers (GreedyWorkers) with a narrow base vision (0.5), so
    that `both` matters: reference < learned under `both` < learned under `none` < random, and
    the learned rows are these workers' own games (a rollout written out here)."""
    from rayso.env.vector import SoSVectorEnv
    from rayso.tier1.scripted import GreedyWorkers

    env = dataclasses.replace(EnvConfig(), base_vision=0.5)
    games, seed = 64, 500_000_000
    workers = GreedyWorkers(env)
    scores = evaluate_workers(workers, env, games=games, seed=seed)
    assert set(scores) == {"random", "learned_both", "learned_none", "reference"}
    assert scores["reference"] < scores["learned_both"] < scores["learned_none"] < scores["random"], scores
    assert scores["learned_none"] - scores["learned_both"] > 5, scores  # ~15: the option reaches them
    for option in ("both", "none"):
        venv = SoSVectorEnv(dataclasses.replace(env, resource=option), num_worlds=games)
        obs, _ = venv.reset(np.arange(seed, seed + games))
        total = 0.0
        for _ in range(env.max_steps):
            obs, reward, *_ = venv.step(workers(obs))
            total -= reward.sum()
        assert scores[f"learned_{option}"] == pytest.approx(total / games, rel=1e-9)
    # Workers that ignore what they see score the same under both options.
    still = evaluate_workers(lambda o: np.zeros((*o.shape[:2], 2), np.float32), env, games=games, seed=seed)
    assert still["learned_both"] == still["learned_none"] != scores["learned_both"]
    assert still["random"] == scores["random"] and still["reference"] == scores["reference"]
    p = progress_fraction({"random": 100.0, "learned_both": 60.0, "reference": 0.0})
    assert p == pytest.approx(0.4)


def test_missing_or_corrupt_workers_checkpoint_is_named(tmp_path):
    with pytest.raises(ValueError, match="no workers.json"):
        load_workers(tmp_path)
    (tmp_path / "workers.json").write_text("{not json")
    with pytest.raises(ValueError, match="corrupt"):
        load_workers(tmp_path)


@pytest.mark.parametrize(
    "args, culprit",
    [(["--profile", "nope"], "nope"), (["--config", "/nonexistent.yaml"], "nonexistent")],
)
def test_cli_refuses_bad_input_in_one_line(tmp_path, capsys, args, culprit):
    code = cli(["train-workers", *args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code != 0 and len(err.splitlines()) == 1 and culprit in err
    assert not (tmp_path / "out").exists()


def test_config_rejects_unknown_and_bad_keys(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("defaults:\n  ddpg: {tua: 0.1}\nprofiles: {quick: {}}\n")
    with pytest.raises(ValueError, match="tua"):
        Tier1Config.load("quick", p)
    p.write_text("defaults:\n  tier1: {games: 0}\nprofiles: {quick: {}}\n")
    with pytest.raises(ValueError, match="tier1.games"):
        Tier1Config.load("quick", p)
    p.write_text("defaults:\n  ddpg: {precision: fp16}\nprofiles: {quick: {}}\n")
    with pytest.raises(ValueError, match="ddpg.precision"):
        Tier1Config.load("quick", p)
    p.write_text("defaults:\n  eval: {seed: 499999999}\nprofiles: {quick: {}}\n")  # a training seed
    with pytest.raises(ValueError, match="`eval.seed` must be >= 500000000"):
        Tier1Config.load("quick", p)


def test_config_refuses_a_missing_ddpg_key_by_name(tmp_path):
    """tier1.yaml is the one home of the DDPG values: a key it lacks is refused, not defaulted."""
    data = yaml.safe_load(config_path("tier1.yaml").read_text())
    del data["defaults"]["ddpg"]["tau"]
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match="missing config key `ddpg.tau`"):
        Tier1Config.load("quick", p)
