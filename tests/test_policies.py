"""Scripted reference policies: protocol, shapes, frozen-agent detection, and strength against random."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from odg_env import BatchedODG, ODGConfig
from odg_env.eval.policy import Policy, Team
from odg_env.eval.scripted import (
    HeadForTargetAttackers,
    InterceptDefenders,
    RandomPolicy,
    TeamPolicyBase,
    ZeroPolicy,
    make_policy,
)
from odg_env.sim import State, observation_order
from odg_env.sim.observations import observe
from odg_env.sim.state import ATTACKERS_WIN, DEFENDERS_WIN

CONFIGS = [
    pytest.param({}, id="3v3"),
    pytest.param({"preset": "3v5"}, id="3v5"),
    pytest.param({"preset": "4v3"}, id="4v3"),
    pytest.param({"n_defenders": 1, "n_attackers": 2, "alive_flags": True}, id="1v2-flags"),
    pytest.param({"crash_mode": "continue", "sentinel": (5.0, 5.0)}, id="continue"),
]


def rows(config: ODGConfig, team: Team) -> slice:
    nd = config.n_defenders
    return slice(0, nd) if team == "defender" else slice(nd, config.n_agents)


def play(
    config: ODGConfig, defenders: Policy, attackers: Policy, worlds: int = 400, seed: int = 0
) -> tuple[NDArray[np.int8], float]:
    """One episode in each of ``worlds`` worlds: outcome codes and mean attackers intercepted."""
    sim = BatchedODG(config, num_worlds=worlds)
    obs = sim.reset(seed=seed)
    nd = config.n_defenders
    outcome = np.zeros(worlds, dtype=np.int8)
    intercepted = np.zeros(worlds)
    while True:
        actions = np.concatenate([defenders.act(obs[:, :nd]), attackers.act(obs[:, nd:])], axis=1)
        out = sim.step(actions)
        running = outcome == 0
        intercepted += np.where(running, out.events.intercepted.sum(axis=1), 0)
        outcome = np.where(running, out.outcome, outcome)
        if (outcome != 0).all():
            return outcome, float(intercepted.mean())
        # Worlds that have ended are restarted only to keep the batch stepping; they no longer count.
        obs = sim.reset(mask=sim.done) if sim.done.any() else out.obs


@pytest.mark.parametrize("kwargs", CONFIGS)
@pytest.mark.parametrize("team", ["defender", "attacker"])
@pytest.mark.parametrize("name", ["random", "scripted", "zero"])
def test_policies_return_bounded_actions_of_the_team_shape(kwargs: dict, team: Team, name: str) -> None:
    config = ODGConfig.from_kwargs(**kwargs)
    policy = make_policy(name, config, team, seed=3)
    assert isinstance(policy, Policy)
    sim = BatchedODG(config, num_worlds=7)
    obs = sim.reset(seed=1)
    n_team = config.n_defenders if team == "defender" else config.n_attackers
    for _ in range(config.max_cycles):
        a = policy.act(obs[:, rows(config, team)])
        assert a.shape == (7, n_team, 2)
        assert a.dtype == np.float32
        assert np.isfinite(a).all() and (np.abs(a) <= 1.0).all()
        full = np.zeros((7, config.n_agents, 2))
        full[:, rows(config, team)] = a
        out = sim.step(full)
        obs = sim.reset(mask=sim.done) if sim.done.any() else out.obs


def test_make_policy_names_and_scripted_defaults() -> None:
    config = ODGConfig()
    assert isinstance(make_policy("scripted", config, "defender"), InterceptDefenders)
    assert isinstance(make_policy("scripted", config, "attacker"), HeadForTargetAttackers)
    assert isinstance(make_policy("random", config, "attacker"), RandomPolicy)
    assert isinstance(make_policy("zero", config, "defender"), ZeroPolicy)
    with pytest.raises(ValueError, match="'greedy'"):
        make_policy("greedy", config, "defender")
    with pytest.raises(ValueError, match="'goalie'"):
        make_policy("random", config, "goalie")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="'closest'"):
        InterceptDefenders(config, assignment="closest")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="ODGConfig"):
        RandomPolicy({"n_defenders": 3}, "defender")  # type: ignore[arg-type]


@pytest.mark.parametrize("team", ["defender", "attacker"])
def test_wrong_observation_shape_raises(team: Team) -> None:
    config = ODGConfig()
    for policy in (make_policy("scripted", config, team), make_policy("random", config, team)):
        with pytest.raises(ValueError, match=r"\(B, 3, 14\)"):
            policy.act(np.zeros((2, 4, 14), dtype=np.float32))
        with pytest.raises(ValueError, match=r"\(B, 3, 14\)"):
            policy.act(np.zeros((3, 14), dtype=np.float32))


def test_random_policy_is_seeded_by_its_own_generator() -> None:
    config = ODGConfig()
    obs = np.zeros((5, 3, config.obs_dim), dtype=np.float32)
    a, b = RandomPolicy(config, "attacker", seed=7), RandomPolicy(config, "attacker", seed=7)
    first = a.act(obs)
    np.testing.assert_array_equal(first, b.act(obs))
    assert not np.array_equal(first, a.act(obs))  # the stream moves on
    a.reset(7)
    np.testing.assert_array_equal(a.act(obs), first)
    a.reset(None)  # keeps the generator
    np.testing.assert_array_equal(a.act(obs), b.act(obs))
    state = str(np.random.get_state())  # noqa: NPY002  (checks that the legacy global RNG is untouched)
    RandomPolicy(config, "attacker", seed=1).act(obs)
    assert str(np.random.get_state()) == state  # noqa: NPY002


@pytest.mark.parametrize("alive_flags", [False, True])
@pytest.mark.parametrize("team", ["defender", "attacker"])
def test_parse_detects_frozen_agents(alive_flags: bool, team: Team) -> None:
    config = ODGConfig(alive_flags=alive_flags, n_defenders=3, n_attackers=4)
    policy = TeamPolicyBase(config, team)
    sim = BatchedODG(config, num_worlds=64)
    obs = sim.reset(seed=5)
    defenders, attackers = InterceptDefenders(config), HeadForTargetAttackers(config)
    nd, r = config.n_defenders, rows(config, team)
    order = observation_order(nd, config.n_attackers)[r]  # (n_team, N - 1) global indices of the others
    k = policy.n_team - 1
    seen_frozen = 0
    for _ in range(config.max_cycles):
        view = policy.parse(obs[:, r])
        alive = sim.alive[:, order]  # (B, n_team, N - 1)
        np.testing.assert_array_equal(view.mates_alive, alive[:, :, :k])
        np.testing.assert_array_equal(view.foes_alive, alive[:, :, k:])
        np.testing.assert_allclose(view.pos, (sim.pos - sim.target[:, None])[:, r], atol=1e-6)
        seen_frozen += int((~alive).sum())
        out = sim.step(np.concatenate([defenders.act(obs[:, :nd]), attackers.act(obs[:, nd:])], axis=1))
        obs = sim.reset(mask=sim.done) if sim.done.any() else out.obs
    assert seen_frozen > 0  # the check saw frozen agents


def one_world_obs(config: ODGConfig, team: Team, positions: list[tuple[float, float]]) -> NDArray[np.float32]:
    """Observations of ``team`` in one world with agents (global order) at ``positions``, target at 0."""
    sim = BatchedODG(config, num_worlds=1)
    pos = np.asarray(positions, dtype=np.float64)[None]
    vel = np.zeros_like(pos)
    state = State(
        pos=pos,
        vel=vel,
        alive=np.ones((1, len(positions)), bool),
        target=np.zeros((1, 2)),
        steps=np.zeros(1, np.int64),
        outcome=np.zeros(1, np.int8),
    )
    return observe(sim.params, state)[:, rows(config, team)]


def test_attacker_with_a_free_path_flies_straight_at_the_target() -> None:
    config = ODGConfig(n_defenders=1, n_attackers=1)
    obs = one_world_obs(config, "attacker", [(-0.9, 0.9), (0.5, 0.5)])
    a = HeadForTargetAttackers(config).act(obs)[0, 0]
    np.testing.assert_allclose(a, [-1.0, -1.0], atol=1e-6)


def test_attacker_sidesteps_a_defender_in_its_way() -> None:
    config = ODGConfig(n_defenders=1, n_attackers=1)
    obs = one_world_obs(config, "attacker", [(0.45, 0.0), (0.75, 0.0)])
    a = HeadForTargetAttackers(config).act(obs)[0, 0]
    assert a[0] < 0.0  # still heads for the target ...
    assert abs(a[1]) > 0.3  # ... but sideways around the defender


def test_defender_leads_an_attacker_heading_for_the_target() -> None:
    config = ODGConfig(n_defenders=1, n_attackers=1)
    policy = InterceptDefenders(config)
    obs = one_world_obs(config, "defender", [(0.0, 0.6), (0.8, 0.0)])
    times, aim = policy.intercepts(policy.parse(obs))
    x, y = aim[0, 0, 0]
    assert y == pytest.approx(0.0) and 0.15 < x < 0.8  # ahead of the attacker, on its path
    assert np.isfinite(times).all()
    a = policy.act(obs)[0, 0]
    assert a[0] > 0.0 and a[1] < 0.0  # towards the aim point, not straight down to the target


def test_assigned_defenders_take_distinct_attackers() -> None:
    config = ODGConfig(n_defenders=3, n_attackers=3)
    sim = BatchedODG(config, num_worlds=200)
    obs = sim.reset(seed=2)[:, :3]
    nearest, assigned = InterceptDefenders(config, "nearest"), InterceptDefenders(config, "assigned")
    view = assigned.parse(obs)
    times, _ = assigned.intercepts(view)
    choice = assigned.choose(times, np.ones((200, 3), bool))
    assert all(len(set(row)) == 3 for row in choice.tolist())
    near = nearest.choose(times, np.ones((200, 3), bool))
    np.testing.assert_array_equal(near, times.argmin(axis=-1))
    assert any(len(set(row)) < 3 for row in near.tolist())  # nearest really differs


@pytest.mark.parametrize("team", ["defender", "attacker"])
def test_scripted_policies_act_on_each_world_independently(team: Team) -> None:
    config = ODGConfig.from_kwargs(preset="3v4")
    sim = BatchedODG(config, num_worlds=9)
    obs = sim.reset(seed=4)[:, rows(config, team)]
    policy = make_policy("scripted", config, team)
    batched = policy.act(obs)
    single = np.concatenate([policy.act(obs[k : k + 1]) for k in range(9)])
    np.testing.assert_allclose(batched, single, atol=1e-6)


@pytest.mark.parametrize("kwargs", [{}, {"preset": "4v3"}])
def test_scripted_attackers_beat_random_defenders_far_more_than_random_attackers(kwargs: dict) -> None:
    config = ODGConfig.from_kwargs(**kwargs)
    rand_def = RandomPolicy(config, "defender", seed=1)
    scripted, _ = play(config, rand_def, HeadForTargetAttackers(config))
    rand_def.reset(1)
    random_, _ = play(config, rand_def, RandomPolicy(config, "attacker", seed=2))
    # Measured (400 worlds): scripted ~1.00, random ~0.10.
    assert (scripted == ATTACKERS_WIN).mean() >= 0.9
    assert (random_ == ATTACKERS_WIN).mean() <= 0.3


def test_scripted_defenders_beat_random_attackers_far_more_than_random_defenders() -> None:
    config = ODGConfig()
    rand_att = RandomPolicy(config, "attacker", seed=2)
    scripted, caught_s = play(config, InterceptDefenders(config), rand_att)
    rand_att.reset(2)
    nearest, caught_n = play(config, InterceptDefenders(config, "nearest"), rand_att)
    rand_att.reset(2)
    random_, caught_r = play(config, RandomPolicy(config, "defender", seed=1), rand_att)
    # Measured (400 worlds): assigned ~0.87 wins / 2.8 intercepts, nearest ~0.64, random 0.0 / 0.3.
    assert (scripted == DEFENDERS_WIN).mean() >= 0.7
    assert (nearest == DEFENDERS_WIN).mean() >= 0.4
    assert (random_ == DEFENDERS_WIN).mean() <= 0.05
    assert caught_s >= 2.0 and caught_n >= 2.0 and caught_r <= 1.0
    assert (scripted == DEFENDERS_WIN).mean() > (nearest == DEFENDERS_WIN).mean()


def test_scripted_defenders_stop_scripted_attackers_more_often_than_random_defenders() -> None:
    config = ODGConfig.from_kwargs(preset="4v3")
    attackers = HeadForTargetAttackers(config)
    scripted, _ = play(config, InterceptDefenders(config), attackers)
    random_, _ = play(config, RandomPolicy(config, "defender", seed=1), attackers)
    assert (scripted == DEFENDERS_WIN).mean() >= (random_ == DEFENDERS_WIN).mean() + 0.1
