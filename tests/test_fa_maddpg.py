"""Unit tests of fa_maddpg: config, stacked networks, storage rules, buffer, batched updates."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from fa_maddpg.buffer import DEAD_OBS, ReplayBuffer, insert_step, storage_rule
from fa_maddpg.config import TrainConfig
from fa_maddpg.maddpg import (
    MADDPG,
    TensorBatch,
    actor_update,
    clip_grad_per_agent,
    critic_input,
    critic_targets,
    soft_update,
    update,
)
from fa_maddpg.networks import StackedMLP
from odg_env import BatchedODG, ODGConfig

sys.path.insert(0, str(Path(__file__).parent))
from maddpg_looped import LoopedMADDPG, looped_update, restack, unstack

N, D = 4, 10  # agents, obs dim of a 2v2 game


def make_learner(seed: int = 0, n: int = N, d: int = D) -> MADDPG:
    return MADDPG.create(n, d, hidden=16, layers=2, lr_actor=0.01, lr_critic=0.01,
                         generator=torch.Generator().manual_seed(seed))  # fmt: skip


def random_batch(
    rng: np.random.Generator, rows: int = 32, n: int = N, d: int = D, masks: bool = False
) -> TensorBatch:
    alive = rng.random((rows, n)) < 0.7 if masks else np.ones((rows, n), dtype=bool)
    next_alive = alive & (rng.random((rows, n)) < 0.8) if masks else np.ones((rows, n), dtype=bool)
    return TensorBatch(
        obs=torch.tensor(rng.normal(size=(rows, n, d)), dtype=torch.float32),
        act=torch.tensor(rng.uniform(-1, 1, (rows, n, 2)), dtype=torch.float32),
        rew=torch.tensor(rng.normal(size=(rows, n)), dtype=torch.float32),
        next_obs=torch.tensor(rng.normal(size=(rows, n, d)), dtype=torch.float32),
        done=torch.tensor(rng.random((rows, n)) < 0.2, dtype=torch.float32),
        alive=torch.tensor(alive, dtype=torch.float32),
        next_alive=torch.tensor(next_alive, dtype=torch.float32),
    )


# ---------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"algorithm": "ddpg"}, "algorithm"),
        ({"scenario": "2v2"}, "scenario"),
        ({"lr_actor": 0.0}, "lr_actor"),
        ({"tau": 1.5}, "tau"),
        ({"gamma": -0.1}, "gamma"),
        ({"batch_size": 0}, "batch_size"),
        ({"num_envs": 0}, "num_envs"),
        ({"noise_sigma": float("nan")}, "noise_sigma"),
        ({"env": {"crash_mode": "continue"}}, "crash_mode"),
        ({"env": {"max_cycles": 0}}, "max_cycles"),
        ({"device": "tpu"}, "device"),
    ],
)
def test_config_rejects_bad_values_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        TrainConfig(**kwargs)


def test_config_rejects_an_unknown_env_field_naming_it():
    # ODGConfig's convention for an unknown keyword: a TypeError, as Python's own.
    with pytest.raises(TypeError, match="no_such_field"):
        TrainConfig(env={"no_such_field": 1})


def test_config_defaults_are_the_papers_and_round_trip():
    c = TrainConfig()
    assert (c.lr_actor, c.lr_critic, c.tau, c.gamma) == (0.01, 0.01, 0.01, 0.95)
    assert (c.buffer_size, c.batch_size, c.update_every, c.hidden, c.layers, c.episodes) == (
        1_000_000, 1024, 100, 64, 2, 8000,
    )  # fmt: skip
    assert c.start_size == 1024 * 25 and c.grad_clip == 0.5
    assert TrainConfig.from_dict(c.to_dict()) == c
    assert c.train_crash_mode == "freeze"
    assert c.replace(algorithm="maddpg").env_config().crash_mode == "continue"
    with pytest.raises(ValueError, match="bogus"):
        TrainConfig.from_dict({**c.to_dict(), "bogus": 1})


def _opponents_after_contact(cfg: ODGConfig) -> tuple[bool, np.ndarray]:
    """Put a defender and an attacker in contact, step once: (intercepted, their velocities)."""
    sim = BatchedODG(cfg, 1)
    sim.reset(seed=0)
    sim.pos[0] = [[0.3, 0.0], [0.38, 0.0]]
    sim.vel[0] = 0.0
    out = sim.step(np.zeros((1, 2, 2)))
    return bool(out.events.intercepted[0, 1]), np.array(sim.vel[0])


def test_continue_contact_bounce_pushes_opponents_apart_in_training_only():
    kw = {"algorithm": "maddpg", "scenario": "3v3"}
    one_v_one = {"n_defenders": 1, "n_attackers": 1}
    for contact, pushed in (("pass", False), ("bounce", True)):
        c = TrainConfig(continue_contact=contact, **kw)  # type: ignore[arg-type]
        train_cfg = c.env_config().replace(**one_v_one)
        hit, vel = _opponents_after_contact(train_cfg)
        assert (vel[0, 0] < -1e-6 and vel[1, 0] > 1e-6) == pushed
        # passing through, they overlap after the step and score the collision; bounced apart, they don't
        assert hit != pushed
        # the execution game (freeze) is the default one: the opponents crash there
        assert c.env_config("freeze") == TrainConfig(**kw).env_config("freeze")
        assert c.env_config("freeze").crash_pairs == ("defender-attacker",)
    with pytest.raises(ValueError, match="continue_contact"):
        TrainConfig(continue_contact="bounce")  # FA-MADDPG trains in freeze mode
    with pytest.raises(ValueError, match="continue_contact"):
        TrainConfig(algorithm="maddpg", continue_contact="elastic")  # type: ignore[arg-type]


# ---------------------------------------------------------------- networks
def test_stacked_mlp_equals_per_agent_linear_networks():
    m = StackedMLP(3, 5, 2, 8, 2, torch.Generator().manual_seed(1))
    x = torch.randn(3, 7, 5, generator=torch.Generator().manual_seed(2))
    nets = unstack(m)
    expected = torch.stack([nets[i](x[i]) for i in range(3)])
    torch.testing.assert_close(m(x), expected)
    # a 2-D input is shared by every stacked network
    torch.testing.assert_close(m(x[0]), torch.stack([nets[i](x[0]) for i in range(3)]))
    # initialisation within nn.Linear's bounds, and seeded
    assert m.weights[0].abs().max() <= 1 / np.sqrt(5)
    m2 = StackedMLP(3, 5, 2, 8, 2, torch.Generator().manual_seed(1))
    assert all(torch.equal(a, b) for a, b in zip(m.parameters(), m2.parameters(), strict=True))


def test_numpy_rollout_actions_equal_torch_actors():
    m = make_learner()
    obs = np.random.default_rng(0).normal(size=(3, N, D)).astype(np.float32)
    with torch.no_grad():
        expected = torch.tanh(m.actors(torch.from_numpy(obs).transpose(0, 1))).transpose(0, 1).numpy()
    np.testing.assert_allclose(m.act(obs), expected, rtol=1e-5, atol=1e-6)
    # the numpy views follow optimiser steps
    actor_update(m, random_batch(np.random.default_rng(1)), grad_clip=0.5)
    with torch.no_grad():
        expected = torch.tanh(m.actors(torch.from_numpy(obs).transpose(0, 1))).transpose(0, 1).numpy()
    np.testing.assert_allclose(m.act(obs), expected, rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------- updates
@pytest.mark.parametrize(("masked", "actor_reg"), [(False, 0.0), (True, 0.0), (False, 1e-3)])
def test_batched_update_equals_per_agent_loop(masked, actor_reg):
    rng = np.random.default_rng(3)
    m = make_learner(seed=4)
    # make the targets differ from the online networks, so that mixing them up would show
    with torch.no_grad():
        for p in (*m.target_actors.parameters(), *m.target_critics.parameters()):
            p.add_(0.1 * torch.randn(p.shape, generator=torch.Generator().manual_seed(p.numel())))
    lm = LoopedMADDPG.from_batched(m, 0.01, 0.01)
    for _ in range(3):
        b = random_batch(rng, masks=masked)
        update(m, b, gamma=0.95, tau=0.01, grad_clip=0.5, actor_reg=actor_reg, masked=masked)
        looped_update(lm, b, gamma=0.95, tau=0.01, grad_clip=0.5, actor_reg=actor_reg, masked=masked)
    for batched, looped in (
        (m.actors, lm.actors), (m.critics, lm.critics),
        (m.target_actors, lm.target_actors), (m.target_critics, lm.target_critics),
    ):  # fmt: skip
        for got, want in zip(batched.parameters(), restack(looped), strict=True):
            torch.testing.assert_close(got.detach(), want, rtol=1e-4, atol=1e-5)


def test_critic_targets_use_target_actors_and_target_critics():
    rng = np.random.default_rng(5)
    m = make_learner()
    b = random_batch(rng)
    y = critic_targets(m, b, gamma=0.9, masked=False)
    # independent computation from the per-agent target networks
    ta, tc = unstack(m.target_actors), unstack(m.target_critics)
    next_act = torch.stack([torch.tanh(ta[j](b.next_obs[:, j])) for j in range(N)], dim=1)
    x = torch.cat([b.next_obs.flatten(1), next_act.flatten(1)], dim=1)
    want = torch.stack([b.rew[:, i] + 0.9 * (1 - b.done[:, i]) * tc[i](x).squeeze(-1) for i in range(N)])
    torch.testing.assert_close(y, want, rtol=1e-5, atol=1e-5)
    # changing the online networks does not change the targets; changing the target actors does
    with torch.no_grad():
        for p in (*m.actors.parameters(), *m.critics.parameters()):
            p.mul_(-3.0)
    torch.testing.assert_close(critic_targets(m, b, 0.9, False), y)
    with torch.no_grad():
        m.target_actors.weights[-1].mul_(-3.0)
    assert not torch.allclose(critic_targets(m, b, 0.9, False), y)
    # done rows do not bootstrap
    done = b.done.bool().T
    torch.testing.assert_close(y[done], b.rew.T[done])


def test_masked_targets_zero_the_actions_of_frozen_agents():
    rng = np.random.default_rng(6)
    m = make_learner()
    b = random_batch(rng, masks=True)
    y = critic_targets(m, b, 0.95, masked=True)
    with torch.no_grad():
        next_act = (
            torch.tanh(m.target_actors(b.next_obs.transpose(0, 1))).transpose(0, 1) * b.next_alive[..., None]
        )
        want = b.rew.T + 0.95 * (1 - b.done.T) * m.target_critics(critic_input(b.next_obs, next_act)).squeeze(
            -1
        )
    torch.testing.assert_close(y, want)


def test_soft_update_is_polyak_averaging():
    g = torch.Generator().manual_seed(0)
    src, tgt = StackedMLP(2, 3, 2, 4, 1, g), StackedMLP(2, 3, 2, 4, 1, g)
    before = [p.detach().clone() for p in tgt.parameters()]
    soft_update(tgt, src, tau=0.25)
    for t, s, old in zip(tgt.parameters(), src.parameters(), before, strict=True):
        torch.testing.assert_close(t.detach(), 0.25 * s.detach() + 0.75 * old)
    soft_update(tgt, src, tau=1.0)
    for t, s in zip(tgt.parameters(), src.parameters(), strict=True):
        torch.testing.assert_close(t, s)


def test_gradient_clipping_is_per_agent_and_per_tensor():
    p = torch.nn.Parameter(torch.zeros(3, 4, 5))
    p.grad = torch.zeros(3, 4, 5)
    p.grad[0] = 10.0  # norm 10 * sqrt(20)
    p.grad[1] = 0.01  # norm well below the clip
    q = torch.nn.Parameter(torch.zeros(3, 1, 2))
    q.grad = torch.full((3, 1, 2), 3.0)  # norm 3 sqrt(2) per agent
    small = p.grad[1].clone()
    clip_grad_per_agent([p, q], 0.5)
    norms = p.grad.flatten(1).norm(dim=1)
    assert norms[0] == pytest.approx(0.5, rel=1e-6)
    torch.testing.assert_close(p.grad[1], small)  # untouched: agents are clipped independently
    assert norms[2] == 0.0
    torch.testing.assert_close(q.grad.flatten(1).norm(dim=1), torch.full((3,), 0.5))
    # direction is kept
    torch.testing.assert_close(p.grad[0] / p.grad[0].norm(), torch.full((4, 5), 1 / np.sqrt(20)))


def test_critic_update_reduces_td_error_on_a_fixed_batch():
    rng = np.random.default_rng(7)
    m = make_learner()
    b = random_batch(rng, rows=64)
    from fa_maddpg.maddpg import critic_update

    first = critic_update(m, b, 0.95, grad_clip=0.0)
    for _ in range(100):
        last = critic_update(m, b, 0.95, grad_clip=0.0)
    assert (last < 0.5 * first).all()


# ---------------------------------------------------------------- storage rules
def test_fa_keeps_crash_transition_with_every_agent_done_then_closes():
    acted = np.ones((3, 4), dtype=bool)
    crashed = np.array([[0, 0, 0, 0], [1, 0, 1, 0], [0, 0, 0, 0]], dtype=bool)
    term = crashed.copy()
    open_ = np.array([True, True, False])
    rows = storage_rule("fa_maddpg", open_, acted, crashed, term)
    np.testing.assert_array_equal(rows.keep, [True, True, False])
    np.testing.assert_array_equal(rows.done[1], [True] * 4)  # survivors of the crash step do not bootstrap
    np.testing.assert_array_equal(rows.done[0], [False] * 4)
    np.testing.assert_array_equal(rows.open_next, [True, False, False])
    strict = storage_rule("fa_maddpg", open_, acted, crashed, term, strict=True)
    np.testing.assert_array_equal(strict.keep, [True, False, False])
    # a win terminates every agent: done without a crash
    won = np.zeros((1, 4), dtype=bool)
    assert storage_rule("fa_maddpg", np.ones(1, bool), acted[:1], won, ~won).done.all()


def test_maddpg_and_masked_rules_keep_everything():
    acted = np.array([[1, 1, 0, 1]], dtype=bool)
    crashed = np.array([[1, 0, 0, 0]], dtype=bool)
    m = storage_rule("maddpg", np.zeros(1, bool), acted, np.zeros_like(crashed), np.zeros_like(crashed))
    assert m.keep.all() and not m.done.any()
    k = storage_rule("masked", np.zeros(1, bool), acted, crashed, crashed)
    assert k.keep.all()
    np.testing.assert_array_equal(k.done[0], [True, False, True, False])  # crashed, alive, frozen, alive
    with pytest.raises(ValueError, match="algorithm"):
        storage_rule("ddpg", np.ones(1, bool), acted, crashed, crashed)


def test_masked_insert_replaces_frozen_agents_by_the_sentinel():
    buf = ReplayBuffer(10, 3, 2)
    obs = np.arange(6, dtype=np.float32).reshape(1, 3, 2) + 10
    nxt = obs + 1
    act = np.full((1, 3, 2), 0.5, dtype=np.float32)
    acted = np.array([[True, True, False]])
    crashed = np.array([[False, True, False]])
    insert_step(buf, "masked", np.ones(1, bool), obs, act, np.zeros((1, 3)), nxt, acted, crashed, crashed)
    b = buf.get(np.array([0]))
    np.testing.assert_array_equal(b.obs[0, 2], [DEAD_OBS] * 2)
    np.testing.assert_array_equal(b.obs[0, :2], obs[0, :2])
    np.testing.assert_array_equal(b.next_obs[0, 1:], [[DEAD_OBS] * 2] * 2)
    np.testing.assert_array_equal(b.act[0, 2], [0, 0])
    np.testing.assert_array_equal(b.alive[0], [1, 1, 0])
    np.testing.assert_array_equal(b.next_alive[0], [1, 0, 0])


def test_ring_buffer_wraps_and_round_trips():
    buf = ReplayBuffer(5, 2, 3)
    for k in range(7):
        buf.add(np.full((1, 2, 3), k, np.float32), np.zeros((1, 2, 2), np.float32), np.full((1, 2), k),
                np.zeros((1, 2, 3), np.float32), np.zeros((1, 2), bool), np.ones((1, 2), bool),
                np.ones((1, 2), bool))  # fmt: skip
    assert len(buf) == 5 and buf.pos == 2
    assert sorted(buf.rew[:, 0].tolist()) == [2, 3, 4, 5, 6]
    other = ReplayBuffer(5, 2, 3)
    other.load_state_dict(buf.state_dict())
    np.testing.assert_array_equal(other.obs, buf.obs)
    assert (other.pos, other.size) == (buf.pos, buf.size)
    with pytest.raises(ValueError):
        ReplayBuffer(0, 2, 3)


SENTINEL = -99.0  # unreachable, so a sentinel in stored data is detectable by value


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    worlds=st.integers(1, 4),
    strict=st.booleans(),
    preset=st.sampled_from(["3v3", "3v5", "4v3"]),
    batch=st.integers(1, 64),
)
def test_fa_buffer_never_yields_post_crash_or_sentinel_data(seed, worlds, strict, preset, batch):
    """Drive the real game with random actions through the FA storage rule; inspect what sampling yields."""
    cfg = ODGConfig.from_kwargs(preset=preset, sentinel=(SENTINEL, SENTINEL), agent_radius=0.15, canvas=0.8)
    sim = BatchedODG(cfg, num_worlds=worlds)
    rng = np.random.default_rng(seed)
    buf = ReplayBuffer(2000, cfg.n_agents, cfg.obs_dim)
    open_ = np.ones(worlds, dtype=bool)
    obs = sim.reset(seed=seed)
    crashes_seen = 0
    for _ in range(150):
        act = rng.uniform(-1, 1, (worlds, cfg.n_agents, 2)).astype(np.float32)
        res = sim.step(act)
        crashes_seen += int(res.events.crashed.any())
        open_ = insert_step(buf, "fa_maddpg", open_, obs, act, res.rewards, res.obs, res.acted,
                            res.events.crashed, res.terminated, strict).open_next  # fmt: skip
        ended = res.outcome != 0
        if ended.any():
            open_[ended] = True
            obs = sim.reset(mask=ended)
        else:
            obs = res.obs
    if len(buf) == 0:
        return
    b = buf.sample(rng, batch)
    # every sampled x has every agent alive and no sentinel
    assert b.alive.all()
    assert not (b.obs == SENTINEL).any()
    # x' may hold the sentinel only in crash transitions, where no agent bootstraps
    has_sentinel = (b.next_obs == SENTINEL).any(axis=(1, 2))
    assert b.done[has_sentinel].all()
    assert b.done[b.next_alive.min(axis=1) < 1].all()
    if strict:
        assert not has_sentinel.any() and b.next_alive.all()
    # the whole buffer, not just the sample
    assert not (buf.obs[: len(buf)] == SENTINEL).any()
    if crashes_seen and not strict:  # the crash transitions are there, with their collision rewards
        assert (buf.next_alive[: len(buf)] < 1).any()
