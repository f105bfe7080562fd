"""Dense reference kernels of the batched simulator, over all ``N x N`` pairs, world-major ``(B, N, 2)``.

These are the plain forms of what :mod:`odg_env.physics`, :mod:`odg_env.rules` and
:mod:`odg_env.observations` compute with precomputed pair tables, world-minor layouts and (for one
world) Python floats. :func:`dense_step` chains them into one step; ``tests/test_kernels.py`` checks
that :meth:`odg_env.BatchedODG.step` agrees with it bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig
from odg_env.core import Layout
from odg_env.observations import observe
from odg_env.rules import ATTACKERS_WIN, DEFENDERS_WIN, RUNNING, TIMEOUT, Events

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


# ---------------------------------------------------------------------------------------- physics
def pairwise_offsets(pos: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(B, N, N, 2)`` offsets ``pos_i - pos_j`` and ``(B, N, N)`` centre distances of ``(B, N, 2)``."""
    delta = pos[:, :, None, :] - pos[:, None, :, :]
    dist = np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2)
    return delta, dist


def soft_contact(
    delta: FloatArray, dist: FloatArray, dist_min: FloatArray, stiffness: float, margin: float
) -> FloatArray:
    """MPE's soft contact force ``stiffness * delta / dist * softplus(-(dist - dist_min) / margin) * margin``.

    A pair at the same centre (``dist == 0``) gets no force rather than a NaN.
    """
    penetration = np.logaddexp(0.0, -(dist - dist_min) / margin) * margin
    scale = stiffness * penetration / np.where(dist > 0.0, dist, np.inf)
    return delta * scale[..., None]


def contact_forces(
    delta: FloatArray,
    dist: FloatArray,
    alive: BoolArray,
    soft_pairs: BoolArray,
    radius_sum: FloatArray,
    stiffness: float,
    margin: float,
) -> FloatArray:
    """``(B, N, 2)`` net soft contact force on every agent from every live agent it may touch softly."""
    pair_force = soft_contact(delta, dist, radius_sum, stiffness, margin)
    active = soft_pairs[None] & alive[:, :, None] & alive[:, None, :]
    return np.einsum("bij,bijk->bik", active.astype(np.float64), pair_force)


def integrate(
    pos: FloatArray,
    vel: FloatArray,
    force: FloatArray,
    movable: BoolArray,
    inv_mass: FloatArray,
    max_speed: FloatArray,
    dt: float,
    damping: float,
) -> tuple[FloatArray, FloatArray]:
    """One semi-implicit Euler step with MPE's damping and speed clipping; immovable agents stay put."""
    new_vel = vel * (1.0 - damping) + force * (inv_mass[:, None] * dt)
    speed = np.sqrt(new_vel[..., 0] ** 2 + new_vel[..., 1] ** 2)
    factor = np.minimum(1.0, max_speed / np.where(speed > 0.0, speed, np.inf))
    new_vel *= factor[..., None]
    keep = ~movable[..., None]
    new_pos = np.where(keep, pos, pos + new_vel * dt)
    return new_pos, np.where(keep, vel, new_vel)


# ---------------------------------------------------------------------------------------- rules
def detect_events(
    dist: FloatArray,
    target_dist: FloatArray,
    alive0: BoolArray,
    is_attacker: BoolArray,
    radius_sum: FloatArray,
    hit_radius: FloatArray,
    opponents: BoolArray,
    crash_pairs: BoolArray,
    freeze: bool,
) -> Events:
    """Contacts and their consequences at the post-step distances, among agents alive at the start."""
    live_pair = alive0[:, :, None] & alive0[:, None, :]
    touching = (dist < radius_sum[None]) & live_pair
    duel = touching & opponents[None]
    crash = touching & crash_pairs[None]
    contacts = duel | crash
    crashed = np.asarray(crash.any(axis=2)) if freeze else np.zeros_like(alive0)
    hit_target = alive0 & is_attacker[None] & (target_dist < hit_radius[None])
    hit_any = duel.any(axis=2)
    return Events(
        contacts=contacts,
        crashed=crashed,
        hit_target=hit_target,
        intercepted=hit_any & is_attacker[None],
        defender_hit=hit_any & ~is_attacker[None],
    )


def rewards(
    dist: FloatArray,
    target_dist: FloatArray,
    alive0: BoolArray,
    is_attacker: BoolArray,
    events: Events,
    config: ODGConfig,
) -> FloatArray:
    """The paper's equations (5), (6) and (7): ``(B, N)`` rewards, 0 for agents already frozen.

    A minimum or sum over an empty set of live opponents contributes 0.
    """
    is_defender = ~is_attacker
    att0 = alive0 & is_attacker[None]
    def0 = alive0 & is_defender[None]
    to_def = np.where(def0[:, None, :], dist, np.inf).min(axis=2)
    to_def = np.where(np.isfinite(to_def), to_def, 0.0)
    r_att = (
        -target_dist
        + to_def
        + config.target_hit_reward * events.hit_target
        - config.intercept_penalty * events.intercepted
    )
    nearest_att = np.where(att0, target_dist, np.inf).min(axis=1, keepdims=True)
    nearest_att = np.where(np.isfinite(nearest_att), nearest_att, 0.0)
    any_hit = events.hit_target.any(axis=1, keepdims=True)
    sum_att = np.where(att0[:, None, :], dist, 0.0).sum(axis=2)
    r_def = (
        nearest_att
        - config.defender_target_penalty * any_hit
        - sum_att
        - config.defender_collision_penalty * events.defender_hit
    )
    if config.shared_defender_reward:
        n_def = def0.sum(axis=1, keepdims=True)
        mean_def = np.where(def0, r_def, 0.0).sum(axis=1, keepdims=True) / np.maximum(n_def, 1)
        r_def = np.broadcast_to(mean_def, r_def.shape)
    out = np.where(is_attacker[None], r_att, r_def)
    return np.where(alive0, out, 0.0)


def outcome(
    events: Events, alive1: BoolArray, is_attacker: BoolArray, steps: NDArray[np.int64], max_cycles: int
) -> NDArray[np.int8]:
    """``(B,)`` outcome codes: a target hit, else no live attacker, else ``steps >= max_cycles``."""
    code = np.full(alive1.shape[0], RUNNING, dtype=np.int8)
    code[steps >= max_cycles] = TIMEOUT
    code[~(alive1 & is_attacker[None]).any(axis=1)] = DEFENDERS_WIN
    code[events.hit_target.any(axis=1)] = ATTACKERS_WIN
    return code


# ---------------------------------------------------------------------------------------- one step
class DenseStep(NamedTuple):
    """The state after one :func:`dense_step` and what the step returned."""

    pos: FloatArray  # (B, N, 2)
    vel: FloatArray  # (B, N, 2)
    alive: BoolArray  # (B, N)
    steps: NDArray[np.int64]  # (B,)
    events: Events
    rewards: FloatArray  # (B, N)
    terminated: BoolArray  # (B, N)
    truncated: BoolArray  # (B, N)
    outcome: NDArray[np.int8]  # (B,)
    obs: NDArray[np.float32]  # (B, N, obs_dim)


def dense_step(
    config: ODGConfig,
    pos: FloatArray,
    vel: FloatArray,
    alive: BoolArray,
    target: FloatArray,
    steps: NDArray[np.int64],
    actions: FloatArray,
) -> DenseStep:
    """One step of ``B`` running worlds with the dense kernels (the order of ``odg_env.env``'s docstring).

    Args:
        config: The game.
        pos, vel: ``(B, N, 2)`` before the step; alive: ``(B, N)``; target: ``(B, 2)``.
        steps: ``(B,)`` steps taken before this one.
        actions: ``(B, N, 2)`` finite actions (clipped to ``[-1, 1]`` here).
    """
    c, lay = config, Layout.from_config(config)
    a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    alive0 = alive.copy()

    # Forces at the positions before the step.
    delta, dist = pairwise_offsets(pos)
    force = a * (lay.max_force[None, :, None] * alive0[..., None])
    force += contact_forces(
        delta, dist, alive0, lay.soft_pairs, lay.radius_sum, c.contact_force, c.contact_margin
    )
    if c.target_collides:
        t_delta = pos - target[:, None, :]
        t_dist = np.sqrt(t_delta[..., 0] ** 2 + t_delta[..., 1] ** 2)
        t_force = soft_contact(
            t_delta, t_dist, lay.radius + c.target_radius, c.contact_force, c.contact_margin
        )
        force += t_force * (lay.target_soft[None, :] & alive0)[..., None]
    pos1, vel1 = integrate(pos, vel, force, alive0, lay.inv_mass, lay.max_speed, c.dt, c.damping)

    # Rules at the positions after the step.
    _, dist1 = pairwise_offsets(pos1)
    t_delta1 = pos1 - target[:, None, :]
    target_dist = np.sqrt(t_delta1[..., 0] ** 2 + t_delta1[..., 1] ** 2)
    events = detect_events(
        dist1, target_dist, alive0, lay.is_attacker, lay.radius_sum, lay.hit_radius,
        lay.opponents, lay.crash_pairs, c.freeze,
    )  # fmt: skip
    rew = rewards(dist1, target_dist, alive0, lay.is_attacker, events, c)
    alive1 = alive0 & ~events.crashed
    vel1[events.crashed] = 0.0
    steps1 = steps + 1
    code = outcome(events, alive1, lay.is_attacker, steps1, c.max_cycles)
    won = (code != RUNNING) & (code != TIMEOUT)
    terminated = alive0 & (events.crashed | won[:, None])
    truncated = alive0 & ~terminated & (code == TIMEOUT)[:, None]
    obs = observe(pos1, vel1, alive1, target, lay.obs_order, lay.sentinel, c.alive_flags)
    return DenseStep(pos1, vel1, alive1, steps1, events, rew, terminated, truncated, code, obs)
