"""Vision, communication, regret and cost on hand-placed worlds."""

from __future__ import annotations

import numpy as np

from rayso.env import OPTIONS, EnvConfig, SoSCore, WorldState

NONE, VISION, COMM, BOTH = (OPTIONS.index(o) for o in ("none", "vision", "comm", "both"))


def world(agents, landmarks, vel=None) -> WorldState:
    """One hand-placed world (B = 1)."""
    pos = np.asarray(agents, dtype=float)[None]
    return WorldState(
        pos=pos,
        vel=np.zeros_like(pos) if vel is None else np.asarray(vel)[None],
        landmarks=np.asarray(landmarks, dtype=float)[None],
        t=np.zeros(1, int),
    )


def slots(obs_i: np.ndarray, num_landmarks: int) -> tuple[np.ndarray, np.ndarray]:
    """(landmark rel positions (L, 2), other-agent rel positions (N - 1, 2)) of one agent."""
    rest = obs_i[4:].reshape(-1, 2)
    return rest[:num_landmarks], rest[num_landmarks:]


def observe(state: WorldState, option: int, **config) -> np.ndarray:
    n, l = state.pos.shape[1], state.landmarks.shape[1]
    core = SoSCore(EnvConfig(num_agents=n, num_landmarks=l, **config))
    return core.observe(state, np.array([option]))[0]  # (N, D)


# Agent 0 at the origin, landmarks at 0.79, 0.81 and 1.19; the other agents far away.
RANGE_WORLD = world(
    agents=[[0.0, 0.0], [5.0, 5.0], [-5.0, 5.0]],
    landmarks=[[0.79, 0.0], [0.0, -0.81], [-1.19, 0.0]],
    vel=[[0.1, -0.2], [0.0, 0.0], [0.0, 0.0]],
)


def test_vision_range_is_inclusive_and_masks_beyond():
    lm, others = slots(observe(RANGE_WORLD, NONE)[0], 3)
    np.testing.assert_array_equal(lm, [[0.79, 0.0], [0.0, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(others, 0.0)
    lm, _ = slots(observe(RANGE_WORLD, VISION)[0], 3)
    np.testing.assert_array_equal(lm, [[0.79, 0.0], [0.0, -0.81], [-1.19, 0.0]])
    # Exactly at the range counts as seen (d <= range).
    lm, _ = slots(observe(RANGE_WORLD, NONE, base_vision=0.81)[0], 3)
    np.testing.assert_array_equal(lm[1], [0.0, -0.81])


def test_own_velocity_and_position_are_always_seen():
    obs = observe(RANGE_WORLD, NONE)
    np.testing.assert_array_equal(obs[0, :4], [0.1, -0.2, 0.0, 0.0])
    np.testing.assert_array_equal(obs[1, 2:4], [5.0, 5.0])
    # Agents 1 and 2 see nothing at all (everything is > 1.2 away).
    assert not obs[1:, 4:].any()


# A chain along x: a0 - 0.7 - a1 - 0.7 - a2 - 0.7 - landmark 0; landmark 1 near a1 only;
# landmark 2 far from everyone.
CHAIN = world(
    agents=[[0.0, 0.0], [0.7, 0.0], [1.4, 0.0]],
    landmarks=[[2.1, 0.0], [0.7, 0.5], [-3.0, -3.0]],
)


def test_comm_relays_what_a_visible_neighbour_sees_one_hop():
    direct = observe(CHAIN, NONE)
    relayed = observe(CHAIN, COMM)
    lm0, others0 = slots(direct[0], 3)
    # Under none a0 sees only a1 (0.7); landmark 1 is 0.86 away.
    np.testing.assert_array_equal(lm0, 0.0)
    np.testing.assert_array_equal(others0, [[0.7, 0.0], [0.0, 0.0]])
    lm0, others0 = slots(relayed[0], 3)
    # a1 sees landmark 1 and a2 directly; a0 sees a1, so both reach a0 at their true positions.
    np.testing.assert_allclose(lm0[1], [0.7, 0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(others0[1], [1.4, 0.0], rtol=0, atol=1e-15)
    # Landmark 0 is seen only by a2, two hops from a0: not relayed further. Landmark 2: nobody.
    np.testing.assert_array_equal(lm0[[0, 2]], 0.0)
    # a1 gets landmark 0 from a2 (one hop) at its true relative position.
    lm1, _ = slots(relayed[1], 3)
    np.testing.assert_allclose(lm1[0], [1.4, 0.0], rtol=0, atol=1e-15)
    # The relayed entry is j's relative position + (p_j - p_i).
    full = SoSCore(EnvConfig()).full_observation(CHAIN)[0]
    lm_a2, _ = slots(full[2], 3)
    _, others_a1 = slots(full[1], 3)
    np.testing.assert_allclose(lm1[0], lm_a2[0] + others_a1[1], rtol=0, atol=1e-15)


def test_neighbour_out_of_range_relays_nothing():
    # a1 is 0.9 from a0: out of range under comm (0.8), in range under both (1.2).
    state = world(agents=[[0.0, 0.0], [0.9, 0.0], [-4.0, 4.0]], landmarks=[[1.5, 0.0], [4.0, -4.0], [-4.0, -4.0]])
    lm0, others0 = slots(observe(state, COMM)[0], 3)
    np.testing.assert_array_equal(lm0, 0.0)
    np.testing.assert_array_equal(others0, 0.0)
    lm0, others0 = slots(observe(state, BOTH)[0], 3)
    np.testing.assert_allclose(lm0[0], [1.5, 0.0])  # a1 (in range) sees it at 0.6
    np.testing.assert_allclose(others0[0], [0.9, 0.0])
    # Vision alone widens the range but relays nothing.
    lm0, _ = slots(observe(state, VISION)[0], 3)
    np.testing.assert_array_equal(lm0, 0.0)


def test_batched_observe_uses_each_worlds_option():
    b = 4
    batch = WorldState(
        pos=np.repeat(CHAIN.pos, b, 0),
        vel=np.repeat(CHAIN.vel, b, 0),
        landmarks=np.repeat(CHAIN.landmarks, b, 0),
        t=np.zeros(b, int),
    )
    core = SoSCore(EnvConfig())
    options = np.array([BOTH, NONE, COMM, VISION])
    obs = core.observe(batch, options)
    for w, option in enumerate(options):
        np.testing.assert_array_equal(obs[w], core.observe(CHAIN, np.array([option]))[0])
    assert not np.array_equal(obs[0], obs[1])
    np.testing.assert_array_equal(core.full_observation(batch)[3], core.full_observation(CHAIN)[0])


# --- regret and cost ---------------------------------------------------------------------

# a0 and a1 overlap (0.2 apart), a2 touches a1 at exactly 0.3 (not a collision: d < 0.3).
REGRET_WORLD = world(
    agents=[[0.0, 0.0], [0.2, 0.0], [0.5, 0.0]],
    landmarks=[[0.0, 0.5], [3.0, 4.0], [0.5, -1.0]],
)


def test_nearest_regret_is_nearest_landmark_plus_collisions():
    core = SoSCore(EnvConfig())
    expected = [0.5 + 1, np.hypot(0.2, 0.5) + 1, np.hypot(0.5, 0.5) + 0]
    np.testing.assert_allclose(core.regret(REGRET_WORLD)[0], expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(core.collisions(REGRET_WORLD)[0], [1, 1, 0])


def test_coverage_regret_is_mpe_sum_of_min_distances_plus_collisions():
    core = SoSCore(EnvConfig(reward="coverage"))
    cover = 0.5 + np.hypot(2.5, 4.0) + 1.0  # landmark 0 <- a0, 1 <- a2, 2 <- a2
    np.testing.assert_allclose(core.regret(REGRET_WORLD)[0], [cover + 1, cover + 1, cover], rtol=0, atol=1e-12)


def test_regret_non_negative_and_zero_on_target():
    on_target = world(agents=[[0.0, 0.0], [1.0, 0.0]], landmarks=[[0.0, 0.0], [1.0, 0.0]])
    core = SoSCore(EnvConfig(num_agents=2, num_landmarks=2))
    np.testing.assert_array_equal(core.regret(on_target)[0], [0.0, 0.0])
    state = SoSCore(EnvConfig()).reset(np.arange(64))
    assert (SoSCore(EnvConfig()).regret(state) >= 0).all()


def test_cost_table_for_every_option():
    core = SoSCore(EnvConfig())
    np.testing.assert_allclose(core.cost(np.arange(4)), [0.0, 0.2, 0.1, 0.3])
    custom = SoSCore(EnvConfig(vision_cost=10.0, comm_cost=0.5))
    np.testing.assert_allclose(custom.cost(np.array([3, 2, 1, 0, 3])), [10.5, 0.5, 10.0, 0.0, 10.5])
    assert EnvConfig().cost_table.dtype == np.float64


def test_dimensions():
    config = EnvConfig(num_agents=4, num_landmarks=2)
    assert config.obs_dim == 4 + 4 + 6 and config.manager_obs_dim == 4 * 14
    state = SoSCore(config).reset([0, 1])
    assert SoSCore(config).full_observation(state).shape == (2, 4, 14)
    single = EnvConfig(num_agents=1, num_landmarks=1)
    state = SoSCore(single).reset([0])
    obs = SoSCore(single).observe(state, np.array([BOTH]))
    assert obs.shape == (1, 1, 6)
    assert SoSCore(single).step(state, np.ones((1, 1, 2))).vel[0, 0].tolist() == [0.5, 0.5]
