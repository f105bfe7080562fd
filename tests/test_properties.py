"""Property tests: invariants of the game over random configs, seeds and actions."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import odg_env
from odg_env import BatchedODG, ODGConfig
from odg_env.sim import observation_order

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

configs = st.builds(
    ODGConfig,
    n_defenders=st.integers(1, 5),
    n_attackers=st.integers(1, 5),
    crash_mode=st.sampled_from(["freeze", "continue"]),
    agent_radius=st.floats(0.03, 0.15),
    target_radius=st.floats(0.03, 0.2),
    max_speed=st.floats(0.3, 2.0),
    alive_flags=st.booleans(),
    random_target=st.booleans(),
    sentinel=st.tuples(st.floats(-3, 3), st.floats(-3, 3)),
    crash_pairs=st.sampled_from(
        [("defender-attacker",), ("defender-attacker", "defender-defender", "attacker-attacker")]
    ),
)


@SETTINGS
@given(config=configs, seed=st.integers(0, 2**31 - 1), scale=st.floats(0.5, 4.0))
def test_batched_invariants(config, seed, scale):
    b, n = 6, config.n_agents
    sim = BatchedODG(config, b)
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed)
    order = observation_order(config.n_defenders, config.n_attackers)
    for _ in range(60):
        alive_before = sim.alive.copy()
        pos_before = sim.pos.copy()
        out = sim.step(rng.uniform(-scale, scale, (b, n, 2)))
        # Frozen agents never move again and never come back.
        np.testing.assert_array_equal(sim.pos[~alive_before], pos_before[~alive_before])
        assert not (sim.alive & ~alive_before).any()
        # Only agents alive at the start of the step are rewarded, and rewards are finite.
        assert np.isfinite(out.rewards).all()
        assert (out.rewards[~out.acted] == 0).all()
        np.testing.assert_array_equal(out.acted, alive_before)
        # Nobody crashes in continue mode; in freeze mode a crash means terminated and frozen.
        if config.crash_mode == "continue":
            assert sim.alive.all()
        np.testing.assert_array_equal(out.events.crashed, alive_before & ~sim.alive)
        assert (out.terminated[out.events.crashed]).all()
        assert not (out.terminated & out.truncated).any()
        # The sentinel appears exactly for crashed agents.
        others = out.obs[:, :, 4 : 4 + 2 * (n - 1)].reshape(b, n, n - 1, 2)
        is_sentinel = (others == np.float32(config.sentinel)).all(axis=-1)
        np.testing.assert_array_equal(is_sentinel, ~sim.alive[:, order])
        if config.alive_flags:
            np.testing.assert_array_equal(out.obs[:, :, 4 + 2 * (n - 1) :], sim.alive[:, order])
        # Worlds end with every live agent terminated or truncated, and never otherwise.
        ended = out.outcome != 0
        done = out.terminated | out.truncated | ~out.acted
        np.testing.assert_array_equal(done.all(axis=1) & ended, ended)
        assert ((out.truncated.any(axis=1)) <= (out.outcome == 3)).all()
        sim.reset(mask=sim.done)


@SETTINGS
@given(config=configs, seed=st.integers(0, 2**31 - 1))
def test_parallel_env_agents_only_shrink(config, seed):
    env = odg_env.parallel_env(config)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    previous = set(env.agents)
    while env.agents:
        _, rew, term, trunc, _ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        assert set(rew) == previous
        assert all(math.isfinite(r) for r in rew.values())
        now = set(env.agents)
        assert now <= previous
        assert previous - now == {a for a in previous if term[a] or trunc[a]}
        previous = now


@SETTINGS
@given(config=configs, seed=st.integers(0, 2**31 - 1), big=st.floats(1.0, 1e6))
def test_actions_are_clipped_to_unit_box(config, seed, big):
    a, b = BatchedODG(config, 3), BatchedODG(config, 3)
    a.reset(seed=seed)
    b.reset(seed=seed)
    signs = np.random.default_rng(seed).choice([-1.0, 1.0], (3, config.n_agents, 2))
    ra, rb = a.step(signs * big), b.step(signs)
    np.testing.assert_array_equal(ra.obs, rb.obs)
    np.testing.assert_array_equal(ra.rewards, rb.rewards)


@SETTINGS
@given(
    seed=st.integers(0, 1000),
    agent=st.integers(0, 5),
    axis=st.integers(0, 1),
    value=st.sampled_from([math.nan, math.inf, -math.inf]),
)
def test_non_finite_actions_are_refused_naming_the_agent(seed, agent, axis, value):
    env = odg_env.parallel_env()
    env.reset(seed=seed)
    actions = {a: np.zeros(2) for a in env.agents}
    name = env.possible_agents[agent]
    actions[name][axis] = value
    with pytest.raises(ValueError, match=name):
        env.step(actions)


bad_floats = st.one_of(st.floats(max_value=0.0), st.just(math.nan), st.just(math.inf), st.just(-math.inf))


@SETTINGS
@given(
    field=st.sampled_from(
        ["agent_radius", "target_radius", "dt", "mass", "max_force", "max_speed", "canvas"]
    ),
    value=bad_floats,
)
def test_non_positive_or_non_finite_parameters_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        ODGConfig(**{field: value})


@SETTINGS
@given(field=st.sampled_from(["n_defenders", "n_attackers", "max_cycles"]), value=st.integers(-100, 0))
def test_non_positive_counts_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        ODGConfig(**{field: value})
