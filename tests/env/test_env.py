"""The SoS env: PettingZoo API, seeding, MPE physics, vector == single, bad input.

Observation masking, regret and cost on hand-placed worlds are in test_env_observation.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from rayso.env import (
    OPTIONS,
    EnvConfig,
    SoSCore,
    SoSParallelEnv,
    SoSVectorEnv,
    WorldState,
    parallel_env,
)
from rayso.env.core import COLLISION_DIST


def random_game_actions(seed: int, steps: int, shape: tuple[int, ...]) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, size=(steps, *shape))


# --- (1) PettingZoo API and seeding ------------------------------------------------------


@pytest.mark.parametrize("n", [3, 6])
def test_parallel_api(n):
    env = parallel_env(num_agents=n, num_landmarks=n)
    parallel_api_test(env, num_cycles=60)
    obs, infos = env.reset(seed=1)
    assert env.agents == [f"agent_{i}" for i in range(n)]
    assert obs["agent_0"].shape == (4 + 2 * n + 2 * (n - 1),) and obs["agent_0"].dtype == np.float32
    assert env.observation_space("agent_0").contains(obs["agent_0"])
    assert infos["agent_0"]["next_option"] == "both"


def test_episode_truncates_after_max_steps_and_empties_agents():
    env = parallel_env(max_steps=7)
    env.reset(seed=0)
    for t in range(7):
        assert env.agents, f"agents gone after {t} steps"
        _, rew, term, trunc, infos = env.step({a: np.zeros(2) for a in env.agents})
        assert not any(term.values())
        assert all(trunc.values()) == (t == 6)
        assert set(infos["agent_2"]) == {"regret", "cost", "option", "next_option"}
        assert rew["agent_2"] == pytest.approx(-infos["agent_2"]["regret"])
    assert env.agents == []
    with pytest.raises(ValueError, match="reset"):
        env.step({})


def test_seeded_reset_reproducible_and_seeds_differ():
    a, b = parallel_env(), parallel_env()
    obs_a, _ = a.reset(seed=123)
    obs_b, _ = b.reset(seed=123)
    obs_c, _ = parallel_env().reset(seed=124)
    for agent in a.agents:
        np.testing.assert_array_equal(obs_a[agent], obs_b[agent])
    assert not np.array_equal(obs_a["agent_0"], obs_c["agent_0"])
    actions = random_game_actions(0, 50, (3, 2))
    for t in range(50):
        step_a = a.step({ag: actions[t, i] for i, ag in enumerate(a.possible_agents)})
        step_b = b.step({ag: actions[t, i] for i, ag in enumerate(b.possible_agents)})
        for agent in a.possible_agents:
            np.testing.assert_array_equal(step_a[0][agent], step_b[0][agent])
            assert step_a[1][agent] == step_b[1][agent]
    # An unseeded reset after a seeded one continues a reproducible seed stream.
    first = [a.reset()[0]["agent_0"] for _ in range(2)]
    a.reset(seed=123)
    again = [a.reset()[0]["agent_0"] for _ in range(2)]
    np.testing.assert_array_equal(np.stack(first), np.stack(again))
    assert not np.array_equal(first[0], first[1])


def _mpe2_simple_spread():
    """mpe2's cooperative navigation env module: ``simple_spread_v4`` (mpe2 >= 1.2), else
    ``simple_spread_v3`` (mpe2 1.1); both draw the same worlds from a seed."""
    import importlib

    for name in ("mpe2.simple_spread_v4", "mpe2.simple_spread_v3"):
        try:
            return importlib.import_module(name)
        except ImportError:
            continue
    pytest.fail("mpe2 has neither simple_spread_v4 nor simple_spread_v3")


def test_reset_draws_the_world_as_mpe2_does():
    mpe = _mpe2_simple_spread().parallel_env(N=3, continuous_actions=True)
    mpe.reset(seed=2024)
    world = mpe.unwrapped.world
    state = SoSCore(EnvConfig()).reset([2024])
    np.testing.assert_array_equal(state.pos[0], [a.state.p_pos for a in world.agents])
    np.testing.assert_array_equal(state.landmarks[0], [lm.state.p_pos for lm in world.landmarks])
    assert not state.vel.any()
    assert (np.abs(state.pos) <= 1).all() and (np.abs(state.landmarks) <= 1).all()


# --- (2) physics and scenario match mpe2 -------------------------------------------------


def _mpe2_world(state: WorldState, b: int = 0):
    from mpe2.simple_spread.simple_spread import Scenario

    scenario = Scenario()
    world = scenario.make_world(state.pos.shape[1])
    assert len(world.landmarks) == state.landmarks.shape[1]
    for i, agent in enumerate(world.agents):
        agent.state.p_pos = state.pos[b, i].copy()
        agent.state.p_vel = state.vel[b, i].copy()
        agent.state.c = np.zeros(world.dim_c)
    for k, landmark in enumerate(world.landmarks):
        landmark.state.p_pos = state.landmarks[b, k].copy()
        landmark.state.p_vel = np.zeros(world.dim_p)
    return scenario, world


def _overlapping_start(n: int, seed: int) -> WorldState:
    """Agents in a tight cluster (all pairs overlapping) with random velocities."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-0.1, 0.1, size=(1, n, 2))
    pos[0, 1] = pos[0, 0] + [0.05, 0.0]  # a deep overlap
    return WorldState(
        pos=pos,
        vel=rng.uniform(-0.5, 0.5, size=(1, n, 2)),
        landmarks=rng.uniform(-1, 1, size=(1, n, 2)),
        t=np.zeros(1, int),
    )


@pytest.mark.parametrize("n,start", [(3, "seeded"), (3, "overlap"), (6, "overlap")])
def test_physics_observation_and_reward_match_mpe2(n, start):
    config = EnvConfig(num_agents=n, num_landmarks=n, reward="coverage")
    core = SoSCore(config)
    state = core.reset([11]) if start == "seeded" else _overlapping_start(n, seed=n)
    scenario, world = _mpe2_world(state)
    actions = random_game_actions(n, 50, (1, n, 2))
    contacts = 0
    for t in range(50):
        for i, agent in enumerate(world.agents):
            agent.action.u = actions[t, 0, i] * 5.0
            agent.action.c = np.zeros(world.dim_c)
        world.step()
        state = core.step(state, actions[t])
        mpe_pos = np.array([a.state.p_pos for a in world.agents])
        mpe_vel = np.array([a.state.p_vel for a in world.agents])
        np.testing.assert_allclose(state.pos[0], mpe_pos, rtol=0, atol=1e-6, err_msg=f"t={t}")
        np.testing.assert_allclose(state.vel[0], mpe_vel, rtol=0, atol=1e-6, err_msg=f"t={t}")
        # Unmasked observation = MPE's minus its trailing (silent, all-zero) comm channels.
        mpe_obs = np.stack([scenario.observation(a, world) for a in world.agents])
        np.testing.assert_allclose(core.full_observation(state)[0], mpe_obs[:, : config.obs_dim], rtol=0, atol=1e-9)
        # Coverage regret is exactly minus MPE's global + local reward.
        mpe_regret = [-(scenario.global_reward(world) + scenario.reward(a, world)) for a in world.agents]
        np.testing.assert_allclose(core.regret(state)[0], mpe_regret, rtol=0, atol=1e-9)
        contacts += sum(scenario.is_collision(a, b) for a in world.agents for b in world.agents if a is not b)
    if start == "overlap":
        assert contacts > 0, "the overlapping start never produced a collision"


def test_contact_force_pushes_overlapping_agents_apart():
    core = SoSCore(EnvConfig(num_agents=2, num_landmarks=1))
    state = WorldState(pos=[[[0.0, 0.0], [0.1, 0.0]]], vel=np.zeros((1, 2, 2)), landmarks=[[[5.0, 5.0]]], t=[0])
    after = core.step(state, np.zeros((1, 2, 2)))
    # penetration ~ 0.2, force ~ 100 * 0.2 = 20, dv = 2 per step, opposite directions.
    assert after.vel[0, 0, 0] < -1.9 and after.vel[0, 1, 0] > 1.9
    np.testing.assert_allclose(after.vel[0, 0], -after.vel[0, 1])
    # Coincident agents: direction undefined, so no contact force (and no NaN).
    same = WorldState(pos=np.zeros((1, 2, 2)), vel=np.zeros((1, 2, 2)), landmarks=[[[1.0, 1.0]]], t=[0])
    np.testing.assert_array_equal(core.step(same, np.zeros((1, 2, 2))).vel, 0.0)


# --- (6) a batch of worlds equals the same worlds one by one -----------------------------


@pytest.mark.parametrize("resource", ["both", "random"])
def test_vector_env_equals_single_envs(resource):
    config = EnvConfig(resource=resource)
    seeds = [3, 11, 0, 42]
    vec = SoSVectorEnv(config, num_worlds=len(seeds))
    singles = [SoSVectorEnv(config, num_worlds=1) for _ in seeds]
    pz = SoSParallelEnv(config)
    obs, _ = vec.reset(seeds)
    pz_obs, _ = pz.reset(seed=seeds[2])
    for b, env in enumerate(singles):
        np.testing.assert_array_equal(obs[b], env.reset([seeds[b]])[0][0])
    np.testing.assert_array_equal(np.stack(list(pz_obs.values())), obs[2].astype(np.float32))
    actions = random_game_actions(5, 50, (len(seeds), 3, 2)) * 1.5  # some get clipped
    used = []
    for t in range(50):
        obs, rew, term, trunc, info = vec.step(actions[t])
        used.append(info["option"])
        for b, env in enumerate(singles):
            o, r, te, tr, inf = env.step(actions[t, b : b + 1])
            np.testing.assert_array_equal(obs[b], o[0], err_msg=f"t={t} world {b}")
            np.testing.assert_array_equal(rew[b], r[0])
            assert trunc[b] == tr[0] == (t == 49) and not term[b] and not te[0]
            for key in ("regret", "cost", "option", "full_obs"):
                np.testing.assert_array_equal(info[key][b], inf[key][0])
        pz_actions = {a: actions[t, 2, i] for i, a in enumerate(pz.possible_agents)}
        p_obs, p_rew, _, _, p_info = pz.step(pz_actions)
        np.testing.assert_array_equal(np.stack(list(p_obs.values())), obs[2].astype(np.float32))
        assert [p_rew[a] for a in pz.possible_agents] == rew[2].tolist()
        assert p_info["agent_0"]["option"] == OPTIONS[info["option"][2]]
        assert p_info["agent_0"]["cost"] == info["cost"][2]
    used = np.stack(used)  # (50, B)
    if resource == "random":
        assert set(np.unique(used)) == {0, 1, 2, 3}
        assert not (used == used[:, :1]).all(), "worlds should draw their options independently"
    else:
        assert (used == 3).all()


# --- the order of option, observation and booking ----------------------------------------


def test_set_options_rebuilds_obs_and_step_books_them():
    config = EnvConfig(resource="none")
    env = SoSVectorEnv(config, num_worlds=3)
    obs, info = env.reset([0, 1, 2])
    core = env.core
    np.testing.assert_array_equal(obs, core.observe(env.state, np.zeros(3, int)))
    np.testing.assert_array_equal(info["full_obs"], env.full_obs())
    assert env.manager_obs().shape == (3, config.manager_obs_dim)
    chosen = np.array([1, 2, 3])
    obs = env.set_options(chosen)
    np.testing.assert_array_equal(obs, core.observe(env.state, chosen))
    with pytest.raises(ValueError, match="set_options"):
        env.step(np.zeros((3, 3, 2)), options=[0, 0, 0])
    obs, rew, _, _, info = env.step(np.zeros((3, 3, 2)), options=chosen)
    np.testing.assert_array_equal(info["option"], chosen)
    np.testing.assert_allclose(info["cost"], [0.2, 0.1, 0.3])
    np.testing.assert_array_equal(rew, -core.regret(env.state))
    # The next observation is back under the config's resource.
    np.testing.assert_array_equal(info["next_option"], [0, 0, 0])
    np.testing.assert_array_equal(obs, core.observe(env.state, np.zeros(3, int)))
    with pytest.raises(ValueError, match="`options`"):
        env.set_options([0, 4, 1])


def test_pettingzoo_set_option():
    env = parallel_env(resource="none")
    env.reset(seed=0, options={"option": "vision"})
    _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert infos["agent_1"]["option"] == "vision" and infos["agent_1"]["cost"] == 0.2
    assert infos["agent_1"]["next_option"] == "none"
    env.set_option(3)
    _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert infos["agent_1"]["option"] == "both"
    assert infos["agent_1"]["cost"] == pytest.approx(0.3)
    assert env.state().shape == (42,)


# --- (5) bad input -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "data,key",
    [
        ({"num_agent": 3}, "num_agent"),
        ({"num_agents": 0}, "num_agents"),
        ({"num_landmarks": -1}, "num_landmarks"),
        ({"max_steps": 0}, "max_steps"),
        ({"base_vision": -0.1}, "base_vision"),
        ({"boosted_vision": -1.0, "base_vision": 0.0}, "boosted_vision"),
        ({"vision_cost": -0.2}, "vision_cost"),
        ({"comm_cost": -1e-9}, "comm_cost"),
        ({"weight": -1.0}, "weight"),
        ({"boosted_vision": 0.7}, "boosted_vision"),
        ({"reward": "sum"}, "reward"),
        ({"resource": "all"}, "resource"),
        ({"num_agents": 2.5}, "num_agents"),
    ],
)
def test_bad_config_names_the_key(data, key):
    with pytest.raises(ValueError, match=f"`{key}`"):
        EnvConfig.from_dict(data)


def test_bad_config_direct_and_via_parallel_env():
    with pytest.raises(ValueError, match="`num_agents` must be >= 1, got 0"):
        EnvConfig(num_agents=0)
    with pytest.raises(ValueError, match="`boosted_vision`"):
        EnvConfig(base_vision=1.0, boosted_vision=0.9)
    with pytest.raises(ValueError, match="`sight`"):
        parallel_env(sight=2.0)
    assert EnvConfig(boosted_vision=0.8).vision_table.tolist() == [0.8, 0.8, 0.8, 0.8]


@pytest.mark.parametrize("bad,word", [(np.nan, "NaN"), (np.inf, "inf"), (-np.inf, "inf")])
def test_non_finite_action_names_the_agent(bad, word):
    env = parallel_env()
    env.reset(seed=0)
    actions = {a: np.zeros(2) for a in env.agents}
    actions["agent_1"] = np.array([0.0, bad])
    with pytest.raises(ValueError, match=f"action for `agent_1` contains {word}"):
        env.step(actions)
    vec = SoSVectorEnv(EnvConfig(), num_worlds=4)
    vec.reset([0, 1, 2, 3])
    batch = np.zeros((4, 3, 2))
    batch[2, 2, 0] = bad
    with pytest.raises(ValueError, match=f"action for `agent_2` contains {word} \\(world 2\\)"):
        vec.step(batch)


def test_wrong_shape_or_missing_action_names_the_agent():
    env = parallel_env()
    env.reset(seed=0)
    actions = {a: np.zeros(2) for a in env.agents}
    with pytest.raises(ValueError, match="action for `agent_2` must have shape \\(2,\\)"):
        env.step({**actions, "agent_2": np.zeros(3)})
    with pytest.raises(ValueError, match="action for `agent_0` is missing"):
        env.step({k: v for k, v in actions.items() if k != "agent_0"})
    with pytest.raises(ValueError, match="`agent_9`"):
        env.step({**actions, "agent_9": np.zeros(2)})
    vec = SoSVectorEnv(EnvConfig(), num_worlds=2)
    vec.reset([0, 1])
    with pytest.raises(ValueError, match="`actions` must have shape"):
        vec.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="reset"):
        SoSVectorEnv(EnvConfig(), num_worlds=2).step(np.zeros((2, 3, 2)))
    with pytest.raises(ValueError, match="`seeds`"):
        vec.reset([0, 1, 2])
    with pytest.raises(ValueError, match="`seeds`"):
        vec.reset([0, -1])


def test_out_of_range_action_is_clipped():
    a, b = parallel_env(), parallel_env()
    a.reset(seed=9)
    b.reset(seed=9)
    big = {"agent_0": np.array([5.0, -7.0]), "agent_1": np.array([0.5, 1.0001]), "agent_2": np.zeros(2)}
    unit = {"agent_0": np.array([1.0, -1.0]), "agent_1": np.array([0.5, 1.0]), "agent_2": np.zeros(2)}
    obs_a = a.step(big)[0]
    obs_b = b.step(unit)[0]
    for agent in a.possible_agents:
        np.testing.assert_array_equal(obs_a[agent], obs_b[agent])
    # ... and the clipped force really is the unit one: |dv| = 0.5 per step from rest.
    np.testing.assert_allclose(a.vector.state.vel[0, 0], [0.5, -0.5])


def test_world_state_is_read_only():
    state = SoSCore(EnvConfig()).reset([0])
    with pytest.raises(ValueError):
        state.pos[0, 0, 0] = 1.0
    assert COLLISION_DIST == pytest.approx(0.3)


def test_arena_scales_the_start_square():
    """`env.arena` a: agents and landmarks start uniform in [-a, a]^2, from the same draws (a = 1
    is MPE's square, value for value); a world check tells the arenas apart."""
    from rayso.env.core import SoSCore

    seeds = np.arange(200)
    unit = SoSCore(EnvConfig()).reset(seeds)
    wide = SoSCore(EnvConfig(arena=2.0)).reset(seeds)
    assert np.array_equal(SoSCore(EnvConfig(arena=1.0)).reset(seeds).pos, unit.pos)
    assert np.allclose(wide.pos, 2.0 * unit.pos) and np.allclose(wide.landmarks, 2.0 * unit.landmarks)
    assert np.abs(wide.pos).max() > 1.5 and np.abs(wide.pos).max() <= 2.0
    assert EnvConfig(arena=2.0).world_differences(EnvConfig()) == ["arena"]
    with pytest.raises(ValueError, match="`arena` must be > 0"):
        EnvConfig(arena=0.0)


def test_records_from_before_the_arena_match_mpe_s_arena():
    """A Tier I training record written before `env.arena` existed was trained in MPE's arena:
    it matches a config at arena 1 and differs from one at any other arena."""
    from rayso.tier1.config import record_differences

    old = {"env": {"num_agents": 3}, "tier1": {}, "ddpg": {}}
    assert record_differences(old, {"env": {"num_agents": 3, "arena": 1.0}, "tier1": {}, "ddpg": {}}) == []
    assert record_differences(old, {"env": {"num_agents": 3, "arena": 1.5}, "tier1": {}, "ddpg": {}}) == ["env.arena"]
