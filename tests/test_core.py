"""The batched core on hand-built situations whose outcome follows from the paper's equations."""

import copy
import dataclasses
import importlib.util
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from odg_env import BatchedODG, ODGConfig
from odg_env.sim import StepResult
from odg_env.sim.state import ATTACKERS_WIN, DEFENDERS_WIN, RUNNING, SOFTPLUS_CUTOFF, TIMEOUT


def placed(config, positions, target=(0.0, 0.0), velocities=None):
    """A one-world sim with agents put where the test wants them."""
    sim = BatchedODG(config, 1)
    sim.reset(seed=0)
    sim.pos[0] = np.asarray(positions, dtype=float)
    sim.target[0] = target
    sim.vel[0] = 0.0 if velocities is None else np.asarray(velocities, dtype=float)
    return sim


ONE_V_ONE = ODGConfig(n_defenders=1, n_attackers=1)


def test_distance_rewards_equations_5_and_6():
    # Defender at (0.5, 0), attacker at (-0.5, 0), target at the origin, nobody moves.
    sim = placed(ONE_V_ONE, [[0.5, 0.0], [-0.5, 0.0]])
    out = sim.step(np.zeros((1, 2, 2)))
    d_att_goal, d_att_def = 0.5, 1.0
    # eq. (5): -d(i, goal) + min_j d(i, good_j)
    assert out.rewards[0, 1] == pytest.approx(-d_att_goal + d_att_def)
    # eq. (6): min_j d(goal, att_j) - sum_j d(i, att_j)
    assert out.rewards[0, 0] == pytest.approx(d_att_goal - d_att_def)
    assert out.outcome[0] == RUNNING


def test_interception_crashes_both_and_defenders_win():
    sim = placed(ONE_V_ONE, [[0.3, 0.0], [0.38, 0.0]])  # 0.08 apart < 0.05 + 0.05
    out = sim.step(np.zeros((1, 2, 2)))
    assert out.events.crashed[0].tolist() == [True, True]
    assert out.events.contacts[0, 0, 1] and out.events.contacts[0, 1, 0]
    assert out.rewards[0, 1] == pytest.approx(-0.38 + 0.08 - 5.0)
    assert out.rewards[0, 0] == pytest.approx(0.38 - 0.08 - 1.0)
    assert out.outcome[0] == DEFENDERS_WIN
    assert out.terminated[0].all() and not out.truncated[0].any()
    assert not sim.alive[0].any()


def test_target_hit_ends_the_episode_for_everyone():
    cfg = ODGConfig(n_defenders=2, n_attackers=2)
    sim = placed(cfg, [[0.8, 0.8], [-0.8, 0.8], [0.12, 0.0], [0.0, -0.9]])
    out = sim.step(np.zeros((1, 4, 2)))
    assert out.events.hit_target[0].tolist() == [False, False, True, False]
    assert out.outcome[0] == ATTACKERS_WIN
    assert out.terminated[0].all()
    d = np.hypot
    hitter = -0.12 + min(d(0.12 - 0.8, -0.8), d(0.12 + 0.8, -0.8)) + 5.0
    assert out.rewards[0, 2] == pytest.approx(hitter)
    # Every defender: the shared mean (eq. 7) of r_att + r_def, with the -5 target penalty.
    r_att = min(0.12, 0.9) - 5.0
    r_def = [-(d(0.8 - 0.12, 0.8) + d(0.8, 1.7)), -(d(-0.8 - 0.12, 0.8) + d(-0.8, 1.7))]
    shared = np.mean([r_att + r for r in r_def])
    assert out.rewards[0, :2] == pytest.approx([shared, shared])


def test_shared_defender_reward_can_be_turned_off():
    cfg = ODGConfig(n_defenders=2, n_attackers=1, shared_defender_reward=False)
    sim = placed(cfg, [[0.5, 0.0], [0.0, 0.9], [-0.5, 0.0]])
    out = sim.step(np.zeros((1, 3, 2)))
    assert out.rewards[0, 0] == pytest.approx(0.5 - 1.0)
    assert out.rewards[0, 1] == pytest.approx(0.5 - np.hypot(0.5, 0.9))


def test_hit_and_intercept_in_one_step_is_an_attacker_win():
    sim = placed(ONE_V_ONE, [[0.2, 0.0], [0.12, 0.0]])
    out = sim.step(np.zeros((1, 2, 2)))
    assert out.events.hit_target[0, 1] and out.events.intercepted[0, 1]
    assert out.rewards[0, 1] == pytest.approx(-0.12 + 0.08 + 5.0 - 5.0)
    assert out.outcome[0] == ATTACKERS_WIN


def test_frozen_agent_stays_put_and_is_seen_as_sentinel():
    cfg = ODGConfig(n_defenders=2, n_attackers=2)
    sim = placed(cfg, [[0.3, 0.0], [-0.7, -0.7], [0.38, 0.0], [0.9, 0.9]])
    out = sim.step(np.zeros((1, 4, 2)))
    assert out.events.crashed[0].tolist() == [True, False, True, False]
    frozen = sim.pos[0, [0, 2]].copy()
    # The frozen agents' actions are ignored; the live attacker sees them as the sentinel.
    for _ in range(5):
        out = sim.step(np.ones((1, 4, 2)))
        np.testing.assert_array_equal(sim.pos[0, [0, 2]], frozen)
        assert not out.acted[0, 0] and not out.acted[0, 2]
        assert out.rewards[0, 0] == 0.0 and out.rewards[0, 2] == 0.0
    obs = sim.observe()[0]
    # attacker_1 (index 3): [own 4 | attacker_0 (2) | defender_0, defender_1 (4)]
    np.testing.assert_array_equal(obs[3, 4:6], [-1.0, -1.0])
    np.testing.assert_array_equal(obs[3, 6:8], [-1.0, -1.0])
    np.testing.assert_allclose(obs[3, 8:10], sim.pos[0, 1], rtol=1e-6)


def test_attacker_reward_min_over_no_defenders_is_zero():
    cfg = ODGConfig(n_defenders=1, n_attackers=2)
    sim = placed(cfg, [[0.3, 0.0], [0.38, 0.0], [-0.9, 0.0]])
    sim.step(np.zeros((1, 3, 2)))  # defender_0 and attacker_0 crash
    out = sim.step(np.zeros((1, 3, 2)))
    assert out.rewards[0, 2] == pytest.approx(-0.9)


def test_double_integrator_damping_and_speed_clip():
    cfg = ODGConfig(n_defenders=1, n_attackers=1, max_force=3.0, max_speed=0.4, target_position=(5, 5))
    sim = placed(cfg, [[0.0, 0.0], [-0.9, -0.9]], target=(5.0, 5.0))
    a = np.zeros((1, 2, 2))
    a[0, 0] = [1.0, 0.0]
    sim.step(a)
    # v1 = 0 * 0.75 + 3 / 1 * 0.1 = 0.3 ; x1 = 0.03
    assert sim.vel[0, 0, 0] == pytest.approx(0.3)
    assert sim.pos[0, 0, 0] == pytest.approx(0.03)
    sim.step(a)
    # v2 = 0.3 * 0.75 + 0.3 = 0.525 > 0.4 -> clipped to 0.4 ; x2 = 0.03 + 0.04
    assert sim.vel[0, 0, 0] == pytest.approx(0.4)
    assert sim.pos[0, 0, 0] == pytest.approx(0.07)


def test_heterogeneous_mass_and_force():
    cfg = ODGConfig(
        n_defenders=1, n_attackers=1, mass=(2.0, 1.0), max_force=(3.0, 4.0), target_position=(5, 5)
    )
    sim = placed(cfg, [[0.0, 0.0], [-0.9, -0.9]], target=(5.0, 5.0))
    sim.step(np.ones((1, 2, 2)))
    assert sim.vel[0, 0] == pytest.approx([0.15, 0.15])
    assert sim.vel[0, 1] == pytest.approx([0.4, 0.4])


def test_same_team_contact_pushes_apart_without_crash():
    cfg = ODGConfig(n_defenders=2, n_attackers=1)
    sim = placed(cfg, [[0.5, 0.0], [0.58, 0.0], [-0.9, -0.9]])
    out = sim.step(np.zeros((1, 3, 2)))
    assert not out.events.crashed.any()
    assert sim.vel[0, 0, 0] < 0.0 < sim.vel[0, 1, 0]  # pushed apart along x
    assert sim.vel[0, 0, 0] == pytest.approx(-sim.vel[0, 1, 0])


def test_same_team_crash_pairs_are_configurable():
    cfg = ODGConfig(n_defenders=2, n_attackers=1, crash_pairs=("defender-attacker", "defender-defender"))
    sim = placed(cfg, [[0.5, 0.0], [0.58, 0.0], [-0.9, -0.9]])
    out = sim.step(np.zeros((1, 3, 2)))
    assert out.events.crashed[0].tolist() == [True, True, False]
    assert out.rewards[0, 0] == pytest.approx(out.rewards[0, 1])  # no collision term for teammates


def test_continue_mode_scores_collisions_but_nobody_crashes():
    cfg = ODGConfig(n_defenders=1, n_attackers=1, crash_mode="continue")
    sim = placed(cfg, [[0.3, 0.0], [0.38, 0.0]])
    out = sim.step(np.zeros((1, 2, 2)))
    assert not out.events.crashed.any() and sim.alive.all()
    assert out.events.intercepted[0, 1] and out.events.defender_hit[0, 0]
    d = float(np.hypot(*(sim.pos[0, 1] - sim.pos[0, 0])))
    assert out.rewards[0, 1] == pytest.approx(-np.hypot(*sim.pos[0, 1]) + d - 5.0)
    assert out.outcome[0] == RUNNING
    # Opponents pass through each other (no contact force), so the overlap scores again next step.
    np.testing.assert_allclose(sim.vel[0], 0.0, atol=1e-12)
    out = sim.step(np.zeros((1, 2, 2)))
    assert out.events.intercepted[0, 1] and out.rewards[0, 1] == pytest.approx(-0.38 + 0.08 - 5.0)


def test_defenders_bounce_off_the_target_unless_disabled():
    for collides, expect_push in ((True, True), (False, False)):
        cfg = ODGConfig(n_defenders=1, n_attackers=1, target_collides=collides)
        sim = placed(cfg, [[0.14, 0.0], [-0.9, -0.9]])
        sim.step(np.zeros((1, 2, 2)))
        assert (sim.vel[0, 0, 0] > 1e-6) == expect_push


def test_timeout_truncates():
    cfg = ODGConfig(n_defenders=1, n_attackers=1, max_cycles=3)
    sim = placed(cfg, [[0.9, 0.9], [-0.9, -0.9]])
    results = [sim.step(np.zeros((1, 2, 2))) for _ in range(3)]
    assert [r.outcome[0] for r in results] == [RUNNING, RUNNING, TIMEOUT]
    assert [bool(r.truncated[0].all()) for r in results] == [False, False, True]
    assert not any(r.terminated.any() for r in results)
    with pytest.raises(RuntimeError, match="reset"):
        sim.step(np.zeros((1, 2, 2)))


def test_alive_flags_and_custom_sentinel():
    cfg = ODGConfig(n_defenders=1, n_attackers=2, alive_flags=True, sentinel=(9.0, 9.0))
    sim = placed(cfg, [[0.3, 0.0], [0.38, 0.0], [-0.9, 0.0]])
    sim.step(np.zeros((1, 3, 2)))
    obs = sim.observe()[0]
    # attacker_1: [own 4 | attacker_0 | defender_0 | alive(attacker_0), alive(defender_0)]
    np.testing.assert_array_equal(obs[2, 4:8], [9.0, 9.0, 9.0, 9.0])
    np.testing.assert_array_equal(obs[2, 8:10], [0.0, 0.0])
    assert obs.shape == (3, cfg.obs_dim)


# ---------------------------------------------------------------------------- spawning and batching
@pytest.mark.parametrize("cfg", [ODGConfig(), ODGConfig(n_defenders=10, n_attackers=10, random_target=True)])
def test_spawn_is_overlap_free_and_inside_the_canvas(cfg):
    sim = BatchedODG(cfg, 512)
    sim.reset(seed=0)
    pos = np.concatenate([sim.target[:, None], sim.pos], axis=1)
    radii = np.concatenate([[cfg.target_radius], sim.radius])
    gap = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    min_gap = radii[:, None] + radii[None]
    off = ~np.eye(len(radii), dtype=bool)
    assert (gap[:, off] >= min_gap[off]).all()
    assert (np.abs(sim.pos) <= cfg.canvas).all()
    assert (sim.vel == 0).all() and sim.alive.all()
    # Uniform: the spread of positions covers the canvas.
    assert sim.pos[..., 0].min() < -0.9 and sim.pos[..., 0].max() > 0.9


def test_world_k_equals_single_world_seeded_s_plus_k():
    cfg = ODGConfig(n_defenders=3, n_attackers=4)
    batch = BatchedODG(cfg, 5)
    batch.reset(seed=100)
    singles = [BatchedODG(cfg, 1) for _ in range(5)]
    for k, s in enumerate(singles):
        s.reset(seed=100 + k)
    rng = np.random.default_rng(0)
    for _ in range(120):
        acts = rng.uniform(-1, 1, (5, cfg.n_agents, 2))
        out = batch.step(acts)
        for k, s in enumerate(singles):
            o = s.step(acts[k : k + 1])
            np.testing.assert_array_equal(o.obs[0], out.obs[k])
            np.testing.assert_array_equal(o.rewards[0], out.rewards[k])
            if s.done[0]:
                s.reset()
        batch.reset(mask=batch.done)


def test_unseeded_worlds_get_one_fresh_stream_each_and_keep_it():
    """A world reset without a seed draws from fresh entropy once, then keeps that stream; a seeded
    world's stream is not replaced by a later unseeded reset of other worlds."""
    from odg_env.sim.spawn import WorldStreams

    streams = WorldStreams(4)
    streams.seed([2], [7])
    seeded = streams.world(2)
    first = streams.generators([3, 0, 2])
    assert first[2] is seeded and all(isinstance(g, np.random.Generator) for g in first)
    assert first[0] is not first[1] and first[0].bit_generator.state != first[1].bit_generator.state
    again = streams.generators([0, 3, 2, 1])
    assert again[0] is first[1] and again[1] is first[0] and again[2] is seeded
    assert streams.world(1) is again[3]
    # In a batch: the unseeded first reset of worlds 1 and 3 leaves world 0's seeded stream alone.
    sim = BatchedODG(ODGConfig(), 4)
    sim.reset(seed=[5, None, 6, None])
    single = BatchedODG(ODGConfig(), 1)
    single.reset(seed=5)
    assert sim.streams.state(0) == single.streams.state(0)
    assert np.array_equal(sim.pos[0], single.pos[0])
    assert sim.streams.state(1) != sim.streams.state(3)
    # A first reset without any seed: every world gets a stream of its own from fresh entropy, which a
    # later reset keeps drawing from.
    fresh = BatchedODG(ODGConfig(), 3)
    fresh.reset()
    streams = [fresh.streams.world(k) for k in range(3)]
    assert (
        len({id(g) for g in streams}) == 3
        and streams[0].bit_generator.state != streams[1].bit_generator.state
    )
    fresh.reset(mask=np.array([False, True, False]))
    assert fresh.streams.world(1) is streams[1]


def test_reset_by_mask_leaves_other_worlds_untouched():
    sim = BatchedODG(ODGConfig(), 4)
    sim.reset(seed=0)
    sim.step(np.zeros((4, 6, 2)))
    before = sim.pos.copy()
    sim.reset(mask=np.array([False, True, False, False]))
    np.testing.assert_array_equal(sim.pos[[0, 2, 3]], before[[0, 2, 3]])
    assert not np.array_equal(sim.pos[1], before[1])
    assert sim.steps.tolist() == [1, 0, 1, 1]


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_reset_by_mask_returns_every_worlds_current_observations(backend: str) -> None:
    """A masked reset computes only the reset worlds' observations and copies the others' from the last
    step: the result must equal a full observation, leave the step's own array alone, stay right when
    the state changed since that step (a second reset, a restored state) and when the caller wrote into
    the arrays it was given."""
    if backend == "torch":
        pytest.importorskip("torch")
    sim = BatchedODG(ODGConfig.from_kwargs(preset="3v4", alive_flags=True), 6, backend=backend)
    sim.reset(seed=4)
    rng = np.random.default_rng(2)
    resets = 0
    for t in range(80):
        out = sim.step(sim.backend.asarray(rng.uniform(-1, 1, (6, 7, 2))))
        if t % 2:  # the caller's arrays are the caller's: writing into them changes no later result
            out.obs[...] = 7.0
        step_obs = sim.backend.to_numpy(out.obs).copy()
        mask = sim.done | (rng.random(6) < 0.1)
        if mask.any():
            resets += 1
            obs = sim.reset(mask=mask)
            np.testing.assert_array_equal(sim.backend.to_numpy(obs), sim.backend.to_numpy(sim.observe()))
            np.testing.assert_array_equal(sim.backend.to_numpy(out.obs), step_obs)  # not written to
            obs[...] = -3.0  # nor into the reset's
            if t % 7 == 0:  # a second reset right after: the last step's observations are stale now
                obs = sim.reset(mask=mask[::-1].copy())
                np.testing.assert_array_equal(sim.backend.to_numpy(obs), sim.backend.to_numpy(sim.observe()))
        if t == 40:
            saved = sim.get_state()
            sim.step(sim.backend.asarray(np.zeros((6, 7, 2))))
            sim.set_state(saved)
            obs = sim.reset(mask=np.array([True] + [False] * 5))
            np.testing.assert_array_equal(sim.backend.to_numpy(obs), sim.backend.to_numpy(sim.observe()))
    assert resets > 10


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"mask": np.array([True, False])}, ValueError),
        ({"mask": np.array([1, 0, 1, 0])}, ValueError),
        ({"seed": -1}, ValueError),
        ({"seed": [1, 2]}, ValueError),
    ],
)
def test_bad_reset_arguments(kwargs, error):
    with pytest.raises(error):
        BatchedODG(ODGConfig(), 4).reset(**kwargs)


def test_bad_batched_actions():
    sim = BatchedODG(ODGConfig(), 2)
    sim.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros((2, 6)))
    bad = np.zeros((2, 6, 2))
    bad[1, 4, 0] = np.nan
    with pytest.raises(ValueError, match="attacker_1 in world 1"):
        sim.step(bad)
    with pytest.raises(TypeError, match="numeric"):
        sim.step(np.full((2, 6, 2), "x"))
    with pytest.raises(ValueError, match="num_worlds"):
        BatchedODG(ODGConfig(), 0)


def _fields(out: StepResult) -> list[NDArray[Any]]:
    """Every array of a step result, the events' included."""
    return [out.obs, out.rewards, out.terminated, out.truncated, out.acted, *out.events, out.outcome]


def _generator_states(sim: BatchedODG) -> list[Mapping[str, Any]]:
    return [sim.streams.state(k) for k in range(sim.num_worlds)]


@pytest.mark.parametrize(
    "config",
    [
        ODGConfig(max_cycles=6),
        ODGConfig(n_defenders=5, n_attackers=4, crash_mode="continue", alive_flags=True),
    ],
)
def test_step_with_active_mask_leaves_inactive_worlds_untouched(config: ODGConfig) -> None:
    b, n = 5, config.n_agents
    sim = BatchedODG(config, b)
    sim.reset(seed=3)
    solo = [BatchedODG(config, 1) for _ in range(b)]  # world k alone, stepped only when k is active
    for k, one in enumerate(solo):
        one.reset(seed=3 + k)
    rng = np.random.default_rng(0)
    patterns = [[True] * b, [False] * b, [True, False, False, False, False], [False, True, True, False, True]]
    seen_finished_inactive = False
    for t in range(40):
        active = np.array(patterns[t % 4] if t < 8 else rng.random(b) < 0.6)
        active &= ~sim.done  # finished worlds may be inactive; they are reset a few steps later
        if t % 3 == 0 and sim.done.any():
            finished = [bool(one.done[0]) for one in solo]
            assert finished == sim.done.tolist()
            obs_reset = sim.reset(mask=sim.done)
            for one in solo:
                if one.done[0]:
                    one.reset()
            np.testing.assert_array_equal(obs_reset, np.concatenate([one.observe() for one in solo]))
        seen_finished_inactive |= bool(sim.done.any())
        actions = rng.uniform(-1, 1, (b, n, 2))
        actions[~active] = np.nan  # inactive worlds' actions are ignored
        before = (sim.pos.copy(), sim.vel.copy(), sim.alive.copy(), sim.steps.copy(), sim.outcome.copy())
        obs_before, done_before, gens_before = sim.observe(), sim.done, _generator_states(sim)
        out = sim.step(actions, active=active)
        assert _generator_states(sim) == gens_before
        for k in range(b):
            if active[k]:
                ref = solo[k].step(actions[k : k + 1])
                for got, want in zip(_fields(out), _fields(ref), strict=True):
                    np.testing.assert_array_equal(got[k : k + 1], want)
                for name in ("pos", "vel", "alive", "steps", "outcome"):
                    np.testing.assert_array_equal(getattr(sim, name)[k], getattr(solo[k], name)[0])
                assert sim.done[k] == solo[k].done[0]
            else:
                for got, was in zip(
                    (sim.pos, sim.vel, sim.alive, sim.steps, sim.outcome), before, strict=True
                ):
                    np.testing.assert_array_equal(got[k], was[k])
                np.testing.assert_array_equal(out.obs[k], obs_before[k])
                assert out.outcome[k] == before[4][k] and sim.done[k] == done_before[k]
                assert (out.rewards[k] == 0.0).all()
                for flags in (out.terminated, out.truncated, out.acted, *out.events):
                    assert not flags[k].any()
    assert seen_finished_inactive


def test_step_with_all_true_mask_equals_the_plain_step() -> None:
    a, b = BatchedODG(ODGConfig(), 3), BatchedODG(ODGConfig(), 3)
    a.reset(seed=5)
    b.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(5):
        actions = rng.uniform(-1, 1, (3, 6, 2))
        for x, y in zip(
            _fields(a.step(actions)), _fields(b.step(actions, active=np.ones(3, bool))), strict=True
        ):
            np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.pos, b.pos)


def test_bad_active_masks() -> None:
    sim = BatchedODG(ODGConfig(max_cycles=1), 3)
    sim.reset(seed=0)
    zeros = np.zeros((3, 6, 2))
    for bad in (np.ones(2, bool), np.ones((3, 1), bool), np.array([1, 0, 1]), [1.0, 0.0, 1.0]):
        with pytest.raises(ValueError, match="active"):
            sim.step(zeros, active=bad)
    nan = zeros.copy()
    nan[2, 0, 1] = np.nan
    with pytest.raises(ValueError, match="defender_0 in world 2"):
        sim.step(nan, active=np.array([False, True, True]))
    sim.step(zeros, active=np.array([True, True, False]))  # max_cycles=1: worlds 0 and 1 end
    with pytest.raises(RuntimeError, match=r"\[1\]"):
        sim.step(zeros, active=np.array([False, True, True]))
    sim.step(zeros, active=np.array([False, False, True]))  # finished worlds may stay inactive
    assert sim.done.all()


@pytest.mark.parametrize("num_worlds", [1, 5])
def test_get_and_set_state_continue_identically(num_worlds):
    cfg = ODGConfig(n_defenders=3, n_attackers=4)
    a = BatchedODG(cfg, num_worlds)
    a.reset(seed=9)
    rng = np.random.default_rng(1)
    for _ in range(13):
        a.step(rng.uniform(-1, 1, (num_worlds, 7, 2)))
        a.reset(mask=a.done)
    snapshot = a.get_state()
    assert not np.shares_memory(snapshot["pos"], a.pos) and not np.shares_memory(snapshot["alive"], a.alive)
    b = BatchedODG(cfg, num_worlds)
    b.set_state(snapshot)
    for _ in range(60):
        acts = rng.uniform(-1, 1, (num_worlds, 7, 2))
        ra, rb = a.step(acts), b.step(acts)
        np.testing.assert_array_equal(ra.obs, rb.obs)
        np.testing.assert_array_equal(ra.rewards, rb.rewards)
        a.reset(mask=a.done)  # resets draw from each world's restored generator
        b.reset(mask=b.done)
    np.testing.assert_array_equal(a.state(), b.state())


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_non_finite_actions_are_refused_and_huge_finite_ones_are_not(backend: str) -> None:
    """Only a non-finite action is refused, naming it, whatever the sum of the others (which a check
    may use as a shortcut: huge finite actions overflow it)."""
    if backend == "torch":
        pytest.importorskip("torch")
    sim = BatchedODG(ODGConfig(), 3, backend=backend)
    sim.reset(seed=0)
    for value, world, agent in ((np.nan, 2, 5), (np.inf, 0, 0), (-np.inf, 1, 3)):
        actions = np.zeros((3, 6, 2))
        actions[world, agent, 1] = value
        name = sim.config.agent_names[agent]
        for given in (actions, sim.backend.asarray(actions)):  # a host array, and one of the backend
            with pytest.raises(ValueError, match=f"action of {name} in world {world} is not finite"):
                sim.step(given)
        # With inactive worlds the actions are checked one by one (the active ones only).
        for given in (actions, sim.backend.asarray(actions)):
            with pytest.raises(ValueError, match=f"action of {name} in world {world} is not finite"):
                sim.step(given, active=np.ones(3, dtype=bool))
            sim.step(given, active=np.arange(3) != world)  # the world of the bad action sits out
    huge = np.full((3, 6, 2), 1e308)  # finite, but their sum is not (and beyond float32's range)
    givens: list = [huge]
    if backend == "torch":  # a float64 tensor too, into the float32 simulator
        import torch

        givens.append(torch.from_numpy(huge))
        bad = torch.zeros((3, 6, 2), dtype=torch.bfloat16)  # (a dtype numpy lacks, in the message)
        bad[1, 4, 0] = float("nan")
        with pytest.raises(ValueError, match=r"action of attacker_1 in world 1 is not finite: \[nan, 0.0\]"):
            sim.step(bad)
    for given, active in [(g, None) for g in givens] + [(huge, np.ones(3, dtype=bool))]:
        again = BatchedODG(ODGConfig(), 3, backend=backend)
        again.set_state(sim.get_state())
        before = sim.backend.to_numpy(sim.pos).copy()
        out = sim.step(given, active=active)
        assert sim.backend.to_numpy(out.acted).all()  # accepted and clipped like any action
        ones = again.step(np.ones((3, 6, 2)))  # the same as actions of 1
        for got, want in ((out.obs, ones.obs), (out.rewards, ones.rewards), (sim.pos, again.pos)):
            np.testing.assert_array_equal(sim.backend.to_numpy(got), again.backend.to_numpy(want))
        assert not np.array_equal(sim.backend.to_numpy(sim.pos), before)  # they pushed the agents


def test_set_state_refuses_bad_states():
    sim = BatchedODG(ODGConfig(), 2)
    sim.reset(seed=0)
    good = sim.get_state()
    with pytest.raises(ValueError, match="lacks"):
        sim.set_state({k: v for k, v in good.items() if k != "vel"})
    with pytest.raises(ValueError, match="'pos' has shape"):
        sim.set_state({**good, "pos": np.zeros((3, 6, 2))})
    with pytest.raises(ValueError, match="not finite"):
        sim.set_state({**good, "vel": np.full((2, 6, 2), np.nan)})
    with pytest.raises(ValueError, match="generator"):
        sim.set_state({**good, "rngs": [{"bit_generator": "Nope"}] * 2})
    # A frozen agent stands still (the documented state): one that moves is no state of the game.
    alive, vel = np.array(good["alive"]), np.array(good["vel"])
    alive[1, 4] = False
    sim.set_state({**good, "alive": alive})  # frozen where it stands: accepted
    vel[1, 4] = (0.0, 0.3)
    with pytest.raises(ValueError, match=r"frozen agents .*attacker_1 of world 1 has \[0\.0, 0\.3\]"):
        sim.set_state({**good, "alive": alive, "vel": vel})


@pytest.mark.parametrize(
    "cfg",
    [
        ODGConfig(),
        ODGConfig(n_defenders=10, n_attackers=10, random_target=True),
        ODGConfig(n_defenders=50, n_attackers=50),  # crowded: exercises the extra draws
    ],
)
def test_one_world_spawn_equals_the_batched_spawn(cfg):
    from odg_env.sim.spawn import spawn

    radii = BatchedODG(cfg, 1).radius
    args = (radii, cfg.target_radius, cfg.target_position, cfg.random_target, cfg.canvas)
    # Every world of a batch, and of a pair, is placed as alone: in a crowded game the worlds whose
    # first candidate overlaps differ from one batch to another.
    batch = spawn([np.random.default_rng(seed) for seed in range(40)], *args)
    for seed in range(40):
        one = spawn([np.random.default_rng(seed)], *args)
        two = spawn([np.random.default_rng(seed), np.random.default_rng(seed + 1)], *args)
        for pos, target in ((two[0][0], two[1][0]), (batch[0][seed], batch[1][seed])):
            np.testing.assert_array_equal(one[0][0], pos)
            np.testing.assert_array_equal(one[1][0], target)
    none = spawn([], *args)  # no world to place
    assert none[0].shape == (0, cfg.n_agents, 2) and none[1].shape == (0, 2)


@pytest.mark.parametrize(
    "cfg",
    [
        ODGConfig(n_defenders=3, n_attackers=3),
        ODGConfig(n_defenders=3, n_attackers=2, crash_mode="continue", crash_pairs=("defender-defender",)),
    ],
    ids=["freeze", "continue-teammates"],
)
def test_collisions_are_the_row_sums_of_the_contacts(cfg):
    """``Events.collisions`` counts each agent's contacts, in plain and masked steps alike."""
    sim = BatchedODG(cfg, 64)
    sim.reset(seed=5)
    rng = np.random.default_rng(5)
    seen = 0
    for t in range(40):
        active = rng.random(64) < 0.7 if t % 2 else None
        out = sim.step(rng.uniform(-1, 1, (64, cfg.n_agents, 2)), active=active)
        contacts = out.events.contacts
        assert contacts.dtype == bool and np.array_equal(contacts, contacts.transpose(0, 2, 1))
        want = [[sum(bool(c) for c in row) for row in world] for world in contacts]
        assert out.events.collisions.tolist() == want
        if active is not None:
            assert not contacts[~active].any()
        seen += int(contacts.sum())
        if sim.done.any():
            sim.reset(mask=sim.done)
    assert seen > 0  # the run had contacts to count


def _play(sim: BatchedODG, steps: int, seed: int) -> list[list[NDArray[Any]]]:
    """Every output of ``steps`` random steps (a third of them on half the worlds), with resets by mask."""
    rng = np.random.default_rng(seed)
    b, n = sim.num_worlds, sim.n_agents
    trace = [[np.asarray(sim.reset(seed=seed))]]
    for t in range(steps):
        actions = rng.uniform(-1.3, 1.3, (b, n, 2))
        active = rng.random(b) < 0.5 if t % 3 == 2 else None
        out = sim.step(actions, active=active)
        ev = out.events
        trace.append(
            [np.asarray(x) for x in (*out[:5], out.outcome, ev.contacts, ev.collisions, *list(ev)[1:])]
            + [np.asarray(x) for x in (sim.pos, sim.vel, sim.alive, sim.steps, sim.outcome, sim.state())]
        )
        ended = np.asarray(out.outcome) != 0
        if ended.any():
            sim.reset(mask=ended)
    return trace


@pytest.mark.parametrize(
    "config",
    [
        ODGConfig(),
        ODGConfig(n_defenders=7, n_attackers=5, crash_mode="continue"),
        ODGConfig(n_defenders=4, n_attackers=9),
    ],
)
def test_stepping_in_chunks_of_worlds_changes_no_bit(config: ODGConfig) -> None:
    whole = _play(BatchedODG(config, 45, chunk_worlds=45), 40, seed=3)
    for chunk in (1, 7, 16, 44):
        sim = BatchedODG(config, 45, chunk_worlds=chunk)
        assert sim.chunk_worlds == chunk
        chunked = _play(sim, 40, seed=3)
        for t, (a, b) in enumerate(zip(whole, chunked, strict=True)):
            for x, y in zip(a, b, strict=True):
                assert x.dtype == y.dtype and np.array_equal(x, y), (chunk, t)


@pytest.mark.parametrize(
    "config", [ODGConfig(), ODGConfig(n_defenders=7, n_attackers=5, crash_mode="continue")]
)
def test_padding_a_batch_against_4k_aliasing_changes_no_bit(
    config: ODGConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """numpy steps a batch (or chunk) whose agents times worlds is a multiple of ``ALIASED_ENTRIES`` with
    one world more, a copy of its last world, and drops it: every output, the state after masked and
    plain steps and resets included, is bit for bit what the batch gives unpadded."""
    from odg_env.sim import batched, kernels

    monkeypatch.setattr(batched, "ALIASED_ENTRIES", 10**9)  # (no batch is ever padded)
    plain = _play(BatchedODG(config, 32), 40, seed=4)
    plain_chunked = _play(BatchedODG(config, 32, chunk_worlds=16), 40, seed=4)
    monkeypatch.setattr(batched, "ALIASED_ENTRIES", 16 * config.n_agents)
    widths: list[int] = []
    step = kernels.step

    def spy(p: Any, s: Any, a: Any) -> Any:
        widths.append(int(s.steps.shape[0]))
        return step(p, s, a)

    monkeypatch.setattr(kernels, "step", spy)
    padded = _play(BatchedODG(config, 32), 40, seed=4)
    assert set(widths) == {33}  # the batch of 32 ran as 33 worlds
    widths.clear()
    padded_chunked = _play(BatchedODG(config, 32, chunk_worlds=16), 40, seed=4)
    assert set(widths) == {17}  # each chunk of 16 as 17
    for want, got in ((plain, padded), (plain_chunked, padded_chunked), (plain, padded_chunked)):
        for t, (a, b) in enumerate(zip(want, got, strict=True)):
            for x, y in zip(a, b, strict=True):
                assert x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y), t


@pytest.mark.parametrize(
    "config", [ODGConfig(), ODGConfig(n_defenders=6, n_attackers=8, crash_mode="continue")]
)
def test_contact_forces_of_the_near_pairs_alone_equal_those_of_every_pair(config: ODGConfig) -> None:
    """On the CPU the contact force is evaluated only for pairs within reach: bit for bit the sums of
    the dense form that a GPU evaluates."""
    from odg_env.sim import kernels

    sim = BatchedODG(config, 400)
    p, xp, n = sim.params, sim.params.backend.xp, config.n_agents
    rng = np.random.default_rng(5)
    # Crowded worlds: agents within a few radii of each other and of the target, some frozen.
    pos = rng.uniform(-0.3, 0.3, (2, n, 400))
    target = rng.uniform(-0.05, 0.05, (2, 400))
    alive = rng.random((n, 400)) < 0.85
    k = p.push_valid.shape[0]
    bodies = np.concatenate([pos, target[:, None, :]], axis=1)
    delta = pos[:, None] - kernels.partners(xp, bodies, p.push, k)
    on = p.push_valid & alive & kernels.partners(xp, alive, p.push_alive, k)
    sparse = kernels.partner_forces(p, delta, alive)
    per_pair = kernels.contact_force(p, delta, kernels.norm(xp, delta), p.push_dist, on)
    pushing = np.abs(per_pair).sum(axis=0) > 0
    assert 50 < pushing.sum() < on.sum() / 2  # many pairs push, and most in play are out of reach
    gpu_like = copy.copy(p.backend)
    object.__setattr__(gpu_like, "on_gpu", True)  # the GPU's form of the kernel, run on numpy
    dense_p = dataclasses.replace(p, backend=gpu_like)
    dense = kernels.partner_forces(dense_p, delta, alive)
    assert not np.array_equal(dense, 0.0) and dense.shape == (2, n, 400)
    np.testing.assert_array_equal(sparse, dense)
    # Nobody in play: no force at all (the CPU kernel says so with None: the caller then adds nothing).
    nobody = np.zeros_like(alive)
    np.testing.assert_array_equal(kernels.partner_forces(dense_p, delta, nobody), 0.0)
    assert kernels.partner_forces(p, delta, nobody) is None
    # Every pair just beyond the softplus cutoff: within reach (Params.push_reach_sq keeps 0.1% to spare)
    # and in play, but pushing with an exactly-zero force, which sums to exact zeros on the CPU too.
    beyond = p.push_dist - SOFTPLUS_CUTOFF * config.contact_margin * 1.0002  # (K, N, 1) distances
    unit = delta / np.maximum(kernels.norm(xp, delta), 1e-12)
    grazing = unit * beyond
    assert (kernels.norm(xp, grazing) ** 2 < p.push_reach_sq)[p.push_valid[..., 0]].all()
    everyone = np.ones_like(alive)
    near_but_zero = kernels.partner_forces(p, grazing, everyone)
    assert near_but_zero is not None
    np.testing.assert_array_equal(near_but_zero, 0.0)
    np.testing.assert_array_equal(kernels.partner_forces(dense_p, grazing, everyone), 0.0)


def test_the_default_chunk_keeps_a_steps_pairwise_arrays_near_the_budget() -> None:
    from odg_env.sim.batched import CHUNK_BUDGET, MIN_CHUNK, PAIR_BYTES, TORCH_CPU_CHUNK_BUDGET

    def partners(sim: BatchedODG) -> int:
        return max(sim.params.push_valid.shape[0], sim.params.touch_valid.shape[0])

    def pair_bytes(sim: BatchedODG, worlds: int) -> int:  # a chunk's (2, K, N, W) float64 vectors
        return 2 * partners(sim) * sim.n_agents * worlds * 8

    for config, b in (
        (ODGConfig(), 4096),
        (ODGConfig(), 5000),
        (ODGConfig(), 65536),
        (ODGConfig(n_defenders=20, n_attackers=20), 1024),
        (ODGConfig(n_defenders=50, n_attackers=50), 1024),
    ):
        sim = BatchedODG(config, b)
        most = min(CHUNK_BUDGET // partners(sim), PAIR_BYTES // pair_bytes(sim, 1))
        chunks = -(-b // sim.chunk_worlds)
        assert sim.chunk_worlds <= most and chunks == -(-b // most)  # as few chunks as the budgets allow
        assert chunks * sim.chunk_worlds - b < chunks  # of (nearly) equal size
        assert pair_bytes(sim, sim.chunk_worlds) <= PAIR_BYTES
    assert BatchedODG(ODGConfig(n_defenders=20, n_attackers=20), 1024).chunk_worlds == 205  # partner budget
    assert BatchedODG(ODGConfig(n_defenders=50, n_attackers=50), 1024).chunk_worlds == 52  # bytes budget
    assert BatchedODG(ODGConfig(), 1000).chunk_worlds == 1000  # a batch within the budget: one call
    crowded = BatchedODG(ODGConfig(n_defenders=3, n_attackers=200, agent_radius=0.02), 4096)
    assert partners(crowded) * MIN_CHUNK > CHUNK_BUDGET and crowded.chunk_worlds == MIN_CHUNK
    if importlib.util.find_spec("torch") is not None:
        on_torch = BatchedODG(ODGConfig(), 65536, backend="torch")
        most = TORCH_CPU_CHUNK_BUDGET // partners(on_torch)
        assert most // 2 < on_torch.chunk_worlds <= most
    assert BatchedODG(ODGConfig(), 10, chunk_worlds=64).chunk_worlds == 10
    for bad in (0, -3, 2.5, True, "8"):
        with pytest.raises(ValueError, match="chunk_worlds"):
            BatchedODG(ODGConfig(), 4, chunk_worlds=bad)  # type: ignore[arg-type]


def test_chunk_tuner_candidates_and_choice() -> None:
    from odg_env.sim.batched import TUNE_ROUNDS, ChunkTuner

    # The default size, the sizes of half and a quarter as many (equal) chunks and one call, within
    # ``most``.
    assert ChunkTuner.for_batch(4096, 1366, 10**6).candidates == [1366, 2048, 4096]
    assert ChunkTuner.for_batch(65536, 1366, 10**6).candidates == [1366, 2731, 5462, 65536]
    assert ChunkTuner.for_batch(65536, 1366, 65535).candidates == [1366, 2731, 5462]
    assert ChunkTuner.for_batch(65536, 13108, 65536).candidates == [13108, 21846, 32768, 65536]
    # torch on the CPU at 3v3 tries one call of B = 65536 too (its 18 MiB of pairwise vectors are within
    # TORCH_TUNE_PAIR_BYTES); numpy keeps to chunks within PAIR_BYTES.
    if importlib.util.find_spec("torch") is not None:
        big = BatchedODG(ODGConfig(), 65536, backend="torch")
        assert big._tuner is not None and big._tuner.candidates == [13108, 21846, 32768, 65536]
    tuner = BatchedODG(ODGConfig(), 65536)._tuner
    assert tuner is not None and tuner.candidates == [1639, 3277, 6554]  # (40 equal chunks of <= 1,666)
    assert ChunkTuner.for_batch(3000, 1666, 10**6).candidates == [1500, 3000]
    assert ChunkTuner.for_batch(4096, 1366, 3000).candidates == [1366, 2048]
    assert ChunkTuner.for_batch(4096, 1366, 1366) is None  # nothing larger allowed
    assert ChunkTuner.for_batch(1000, 1000, 10**6) is None  # one call already: nothing to choose

    def trial(candidates: list[int], times: dict[int, list[float]]) -> int:
        tuner, chosen = ChunkTuner(candidates), []
        for r in range(TUNE_ROUNDS):
            for size in candidates:
                assert tuner.next() == size  # the steps cycle through the candidates
                chosen.append(tuner.record(times[size][r]))
        assert chosen[:-1] == [None] * (len(chosen) - 1)
        return chosen[-1]

    # The least median of the timed rounds wins; the first round's times do not count (counted, 2048's
    # 0.1 would make its median 2.3, less than 4096's 2.4), nor does a fast outlier (by the least time,
    # 2048 would win).
    times = {1366: [1.0, 3.0, 3.0, 3.0], 2048: [0.1, 2.0, 2.6, 9.0], 4096: [99.0, 2.4, 2.4, 2.4]}
    assert trial([1366, 2048, 4096], times) == 4096
    # Another size replaces the default only if at least TUNE_MARGIN faster.
    assert trial([1000, 2000], {1000: [1.0] * 4, 2000: [0.97] * 4}) == 1000
    assert trial([1000, 2000], {1000: [1.0] * 4, 2000: [0.9] * 4}) == 2000


def test_an_automatic_chunk_size_is_chosen_at_the_first_steps_and_changes_no_bit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from odg_env.sim import batched
    from odg_env.sim.batched import TUNE_ROUNDS

    config = ODGConfig()
    auto = BatchedODG(config, 2000)  # 3v3: at most 1,666 worlds a chunk, so 2 of 1,000, or one call
    assert auto.chunk_worlds == 1000 and auto.tuning
    # A clock that makes one call of 2,000 worlds twice as fast as two chunks of 1,000.
    clock, sizes = [0.0], []
    step = auto._chunked_step

    def timed(state: Any, actions: Any, c: int) -> Any:
        sizes.append(c)
        clock[0] += {1000: 2.0, 2000: 1.0}[c]
        return step(state, actions, c)

    monkeypatch.setattr(auto, "_chunked_step", timed)
    monkeypatch.setattr(batched.time, "perf_counter", lambda: clock[0])
    trace = _play(auto, 2 * TUNE_ROUNDS + 4, seed=6)
    assert sizes == [1000, 2000] * TUNE_ROUNDS + [2000] * 4
    assert not auto.tuning and auto.chunk_worlds == 2000
    fixed = _play(BatchedODG(config, 2000, chunk_worlds=2000), 2 * TUNE_ROUNDS + 4, seed=6)
    for t, (a, b) in enumerate(zip(fixed, trace, strict=True)):
        for x, y in zip(a, b, strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y), t
    # No trial: a size given, tune_chunks=False, or a size set during the trial (which ends it).
    assert not BatchedODG(config, 2000, chunk_worlds=1000).tuning
    kept = BatchedODG(config, 2000, tune_chunks=False)
    assert not kept.tuning and kept.chunk_worlds == 1000
    chosen = BatchedODG(config, 2000)
    chosen.chunk_worlds = 500
    assert not chosen.tuning and chosen.chunk_worlds == 500
    with pytest.raises(ValueError, match="chunk_worlds"):
        chosen.chunk_worlds = 0
    with pytest.raises(TypeError, match="tune_chunks"):
        BatchedODG(config, 2000, tune_chunks="yes")  # type: ignore[arg-type]
    # The candidates keep the pairwise vectors within PAIR_BYTES on numpy: a 50v50 game, whose default
    # chunk that budget sets, has none; torch's CPU tries larger sizes of small games.
    assert not BatchedODG(ODGConfig(n_defenders=50, n_attackers=50), 1024).tuning
    if importlib.util.find_spec("torch") is not None:
        on_torch = BatchedODG(config, 30000, backend="torch")
        assert on_torch._tuner is not None and on_torch._tuner.candidates == [10000, 15000, 30000]


def test_a_chunk_size_that_fails_ends_the_trial() -> None:
    sim = BatchedODG(ODGConfig(), 2000)
    sim.reset(seed=0)
    step = sim._chunked_step

    def failing(state: Any, actions: Any, c: int) -> Any:
        if c == 2000:
            raise MemoryError("no room for 2,000 worlds at once")
        return step(state, actions, c)

    sim._chunked_step = failing  # type: ignore[method-assign]
    actions = np.zeros((2000, 6, 2))
    sim.step(actions)  # the default size, 1,000
    with pytest.raises(MemoryError):
        sim.step(actions)  # the candidate 2,000 fails: the trial ends, nothing was advanced
    assert not sim.tuning and sim.chunk_worlds == 1000
    assert int(sim.steps.max()) == 1
    sim.step(actions)
    assert int(sim.steps.max()) == 2


def test_torch_in_chunks_of_worlds_equals_numpy_in_one() -> None:
    pytest.importorskip("torch")
    config = ODGConfig(n_defenders=4, n_attackers=3)
    whole = _play(BatchedODG(config, 30), 30, seed=5)
    sim = BatchedODG(config, 30, backend="torch", dtype="float64", chunk_worlds=8)
    assert BatchedODG(config, 30, backend="torch").chunk_worlds == 30  # torch: one call by default
    for t, (a, b) in enumerate(zip(whole, _play(sim, 30, seed=5), strict=True)):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-12, err_msg=str(t))
