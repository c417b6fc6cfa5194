"""Tier II: config as data, the flat n-step replay, and a short learning run."""

from __future__ import annotations

import numpy as np
import pytest

from rayso.algorithms.dqn.replay import TransitionReplay
from rayso.common.config import CONFIG_DIR
from rayso.tier2.config import Tier2Config


def test_profiles_load_and_every_key_is_commented():
    quick, paper = Tier2Config.load("quick"), Tier2Config.load("paper")
    assert paper.tier2.games == 30_000 and paper.dqn.hiddens == (256, 128) and paper.dqn.lr == 1e-4
    assert quick.tier2.games < paper.tier2.games
    assert quick.eval.games == 1000 and quick.eval.seed == 10**9
    for line in (CONFIG_DIR / "tier2.yaml").read_text().splitlines():
        stripped = line.strip()
        if stripped and not stripped.startswith("#") and not stripped.endswith(":"):
            assert "#" in line, f"uncommented key: {line!r}"


def test_overrides_nested_and_flat():
    cfg = Tier2Config.load(
        "quick", overrides={"w": 10.0, "vision_cost": 0.5, "comm_cost": 0.3, "seed": 4, "dqn": {"lr": 3e-4}}
    )
    assert (cfg.env.weight, cfg.env.vision_cost, cfg.env.comm_cost) == (10.0, 0.5, 0.3)
    assert cfg.tier2.seed == 4 and cfg.dqn.lr == 3e-4


@pytest.mark.parametrize(
    "overrides, key",
    [
        ({"dqn": {"lrr": 1.0}}, "dqn.lrr"),
        ({"dqn": {"lr": -1.0}}, "dqn.lr"),
        ({"eval": {"seed": 5}}, "eval.seed"),
        ({"tier2": {"games": 0}}, "tier2.games"),
        ({"bogus": 1}, "bogus"),
        ({"env": {"weight": -1.0}}, "weight"),
    ],
)
def test_bad_config_names_the_key(overrides, key):
    with pytest.raises(ValueError, match=f"`{key}`"):
        Tier2Config.load("quick", overrides=overrides)


def test_unknown_profile_is_named():
    with pytest.raises(ValueError, match="`huge`"):
        Tier2Config.load("huge")


def test_replay_n_step_returns_and_bootstrap():
    buf = TransitionReplay(capacity=100, obs_dim=1, n_step=3, gamma=0.5, seed=0)
    obs = np.arange(6, dtype=np.float32)[:, None]  # obs 0..5, 5 transitions
    buf.add_chunk(obs, np.arange(5), np.array([1.0, 2.0, 3.0, 4.0, 5.0]), terminated=True)
    assert buf.size == 5
    # t=0: 1 + .5*2 + .25*3 = 2.75, bootstrap from obs 3 after 3 steps
    np.testing.assert_allclose(buf.rewards[:5], [2.75, 2 + 1.5 + 1.0, 3 + 2 + 1.25, 4 + 2.5, 5])
    np.testing.assert_array_equal(buf.next_obs[:5, 0], [3, 4, 5, 5, 5])
    np.testing.assert_array_equal(buf.steps[:5], [3, 3, 3, 2, 1])
    # Only transitions whose bootstrap is the terminal observation are terminal.
    np.testing.assert_array_equal(buf.terminateds[:5], [False, False, True, True, True])


def test_replay_ring_wraps_and_samples_reproducibly():
    a, b = (TransitionReplay(capacity=8, obs_dim=2, n_step=1, gamma=0.9, seed=1) for _ in range(2))
    for buf in (a, b):
        for k in range(3):
            obs = np.full((6, 2), k, np.float32)
            buf.add_chunk(obs, np.zeros(5, np.int64), np.ones(5), terminated=False)
    assert a.size == 8 and a.pos == 15 % 8
    assert set(a.obs[:, 0]) == {1.0, 2.0}  # the oldest chunk was overwritten
    sa, sb = a.sample(16), b.sample(16)
    for key in sa:
        np.testing.assert_array_equal(sa[key], sb[key])
    assert sa["n_step"].tolist() == [1.0] * 16 and sa["weights"].sum() == 16


def test_replay_state_holds_the_filled_rows_and_restores_the_same_samples():
    """A checkpoint of a replay not yet full holds only its filled rows; restored into an empty
    replay it samples as the original does, before and after the ring wraps."""
    a = TransitionReplay(capacity=8, obs_dim=2, n_step=1, gamma=0.9, seed=1)
    a.add_chunk(np.full((4, 2), 1, np.float32), np.ones(3, np.int64), np.ones(3), terminated=False)
    state = a.get_state()
    assert {k: len(v) for k, v in state["arrays"].items()} == {**dict.fromkeys(TransitionReplay.ARRAYS, 3), "frames": 4}
    for more in (0, 2):  # then 2 more chunks: the ring wraps
        b = TransitionReplay(capacity=8, obs_dim=2, n_step=1, gamma=0.9, seed=7)
        b.set_state(a.get_state())
        for buf in (a, b):
            for k in range(more):
                buf.add_chunk(np.full((4, 2), 2 + k, np.float32), np.zeros(3, np.int64), np.ones(3), terminated=False)
        assert (b.size, b.pos) == (a.size, a.pos)
        sa, sb = a.sample(16), b.sample(16)
        for key in sa:
            np.testing.assert_array_equal(sa[key], sb[key])
    assert a.size == 8 and a.pos == 9 % 8


class _TwoArrayReplay:
    """The replay's definition, one observation and one bootstrap observation kept per transition
    (as the replay stored them before it kept each observation once)."""

    def __init__(self, capacity, obs_dim, n_step, gamma, seed):
        self.capacity, self.n_step, self.gamma = capacity, n_step, gamma
        self.cols = {k: np.zeros((capacity, obs_dim), np.float32) for k in ("obs", "new_obs")}
        self.cols |= {"actions": np.zeros(capacity, np.int64), "rewards": np.zeros(capacity, np.float32)}
        self.cols |= {"terminateds": np.zeros(capacity, bool), "n_step": np.zeros(capacity, np.float32)}
        self.size = self.pos = 0
        self.rng = np.random.default_rng(seed)

    def add_chunk(self, obs, actions, rewards, terminated):
        T, idx = len(actions), np.arange(len(actions))
        end = np.minimum(idx + self.n_step, T)
        ret = sum(np.where(idx + k < T, self.gamma**k * rewards[np.minimum(idx + k, T - 1)], 0.0)
                  for k in range(self.n_step))  # fmt: skip
        rows = {"obs": obs[:T], "new_obs": obs[end], "actions": actions, "rewards": ret,
                "terminateds": terminated & (end == T), "n_step": end - idx}  # fmt: skip
        for t in range(T):  # one transition at a time: the oldest goes first
            for k, v in rows.items():
                self.cols[k][self.pos] = v[t]
            self.pos, self.size = (self.pos + 1) % self.capacity, min(self.size + 1, self.capacity)

    def sample(self, batch_size):
        i = self.rng.integers(0, self.size, batch_size)
        return {k: v[i] for k, v in self.cols.items()} | {"weights": np.ones(batch_size, np.float32)}


@pytest.mark.parametrize("chunk_len", [3, 7])
def test_replay_keeps_each_observation_once_and_samples_what_two_arrays_would(chunk_len):
    """Chunks of random lengths >= chunk_len (some longer than the ring), then of chunk_len
    exactly (the most frames per transition), 3-step returns: every live transition's
    observations and every batch equal, bit for bit, the one-transition-at-a-time definition's,
    long after the rings wrap; the frames take capacity + (capacity - 1) // chunk_len + 1 rows
    instead of 2 x capacity (one fewer overwrites a live transition's observation: tried)."""
    rng = np.random.default_rng(0)
    new = TransitionReplay(capacity=20, obs_dim=2, n_step=3, gamma=0.9, seed=4, chunk_len=chunk_len)
    ref = _TwoArrayReplay(capacity=20, obs_dim=2, n_step=3, gamma=0.9, seed=4)
    assert len(new.frames) == 20 + 19 // chunk_len + 1
    for i in range(80):
        T = int(rng.integers(chunk_len, 25)) if i < 40 else chunk_len
        chunk = (rng.normal(size=(T + 1, 2)).astype(np.float32), rng.integers(0, 4, T), rng.normal(size=T))
        terminated = bool(rng.integers(2))
        for buf in (new, ref):
            buf.add_chunk(*chunk, terminated=terminated)
        for mine, theirs in ((new.obs, "obs"), (new.next_obs, "new_obs")):
            np.testing.assert_array_equal(mine[: new.size], ref.cols[theirs][: ref.size], err_msg=theirs)
        a, b = new.sample(16), ref.sample(16)
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key].astype(a[key].dtype), err_msg=key)
    with pytest.raises(ValueError, match="shorter than this replay's `chunk_len`"):
        new.add_chunk(np.zeros((chunk_len, 2), np.float32), np.zeros(chunk_len - 1, np.int64), np.zeros(chunk_len - 1),
                      terminated=False)  # fmt: skip


@pytest.mark.learning
def test_quick_dqn_beats_random_and_always_both(tmp_path):
    """Budget: 1,200 games of the quick profile (lr 1e-3, epsilon over 600 games; ~1 minute on 2
    free cores, up to ~3 under load) over the scripted resource-sensitive `greedy` workers, in a
    world where the option matters: base vision 0.3 (boosted 1.2), c_v = 0.5, c_c = 0.1, w = 1.
    There no static manager is good: vision pays off while some worker sees no landmark, not
    once all see one (a hand-written state rule scores ~69 against always-vision's ~81).
    Threshold: on 500 held-out games the learned manager beats every static manager and random:
    the 95% paired bootstrap CI (rayso.common.stats.paired_diff) of its per-game score difference lies
    below 0 (two runs: -11 and -13.5 vs always-vision, -6 and -8 vs random, CI half-widths < 3.5;
    63-112 s wall under load 15-20). A manager that collapsed to a constant option cannot pass (it
    ties a static one)."""
    import ray

    from rayso.common.schema import STATIC_MANAGERS
    from rayso.common.stats import paired_diff
    from rayso.tier1.scripted import GREEDY, GreedyWorkers
    from rayso.tier2.evaluate import evaluate
    from rayso.tier2.managers import make_manager
    from rayso.tier2.train import load_manager, train

    cfg = Tier2Config.load(
        "quick",
        overrides={
            "games": 1200,
            "env": {"base_vision": 0.3, "vision_cost": 0.5, "comm_cost": 0.1, "weight": 1.0},
            "dqn": {"epsilon_games": 600, "lr": 1e-3},
        },
    )
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        seen = []
        out = train(cfg, GREEDY, tmp_path / "tier2", progress=False, on_result=seen.append)
    finally:
        ray.shutdown()
    assert seen and seen[-1]["games"] >= 1200
    assert (out / "manager").is_dir() and (out / "tier2.json").is_file()
    managers = {
        "learned": load_manager(out),
        "random": make_manager("random", seed=cfg.eval.seed),
        **{name: make_manager(name) for name in STATIC_MANAGERS},
    }
    games, _ = evaluate(managers, GreedyWorkers(cfg.env), cfg.env, 500, cfg.eval.seed)
    # learned - other per game on the shared world seeds, with rayso.common.stats' seeded bootstrap CI
    gaps = {m: paired_diff(games, "learned", m) for m in managers if m != "learned"}
    shown = {m: ci.text(3) for m, ci in gaps.items()}
    print("learned - other: mean [95% paired bootstrap CI]", shown)
    assert all(ci.high < 0 for ci in gaps.values()), shown
