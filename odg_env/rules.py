"""Batched game rules: contacts, crashes, target hits, the paper's rewards and the episode end.

Everything here is evaluated at the positions *after* the step's integration (the MPE convention:
rewards are computed after ``world.step()``), over the agents that were alive at the *start* of the
step (``alive0``). Frozen agents take part in nothing.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]

#: Outcome codes of a world, ``OUTCOMES[code]`` is its name.
RUNNING, ATTACKERS_WIN, DEFENDERS_WIN, TIMEOUT = 0, 1, 2, 3
OUTCOMES: tuple[str, ...] = ("running", "attackers_win", "defenders_win", "timeout")


class Events(NamedTuple):
    """What happened in one step, per world.

    Attributes:
        contacts: ``(B, N, N)`` symmetric; pairs of agents alive at the start of the step that touch
            after it and either crash together or score a collision reward (defender-attacker pairs).
        crashed: ``(B, N)`` agents that crashed this step (always false in ``"continue"`` mode).
        hit_target: ``(B, N)`` attackers that touch the target after the step.
        intercepted: ``(B, N)`` attackers touching at least one defender.
        defender_hit: ``(B, N)`` defenders touching at least one attacker.
    """

    contacts: BoolArray
    crashed: BoolArray
    hit_target: BoolArray
    intercepted: BoolArray
    defender_hit: BoolArray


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
    """Contacts and their consequences.

    Args:
        dist: ``(B, N, N)`` centre distances after the step.
        target_dist: ``(B, N)`` distances to the target after the step.
        alive0: ``(B, N)`` agents alive at the start of the step.
        is_attacker: ``(N,)``.
        radius_sum: ``(N, N)`` sums of radii; touching means ``dist < radius_sum``.
        hit_radius: ``(N,)`` agent radius plus target radius.
        opponents: ``(N, N)`` defender-attacker pairs.
        crash_pairs: ``(N, N)`` pairs that crash on contact (in ``"freeze"`` mode).
        freeze: whether contacts crash agents.
    """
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
    """The paper's equations (5), (6) and (7), batched.

    Attacker ``i``: ``-d(i, target) + min_j d(i, defender_j) + 5 [i hits target] - 5 [i intercepted]``.
    Defender ``i``: ``min_j d(target, attacker_j) - 5 [any attacker hits target]
    - sum_j d(i, attacker_j) - 1 [i hits an attacker]``; with ``shared_defender_reward`` every defender
    gets the mean over the defenders alive at the start of the step (eq. 7).

    ``j`` runs over the opponents alive at the start of the step. A minimum or sum over an empty set
    contributes 0 (only reachable for the attackers' defender term, once every defender has crashed).
    Agents that were already frozen get 0.

    Returns:
        ``(B, N)`` rewards.
    """
    is_defender = ~is_attacker
    att0 = alive0 & is_attacker[None]  # (B, N)
    def0 = alive0 & is_defender[None]
    # Attackers: distance to the nearest live defender (0 if none).
    to_def = np.where(def0[:, None, :], dist, np.inf).min(axis=2)
    to_def = np.where(np.isfinite(to_def), to_def, 0.0)
    r_att = (
        -target_dist
        + to_def
        + config.target_hit_reward * events.hit_target
        - config.intercept_penalty * events.intercepted
    )
    # Defenders.
    nearest_att = np.where(att0, target_dist, np.inf).min(axis=1, keepdims=True)  # (B, 1)
    nearest_att = np.where(np.isfinite(nearest_att), nearest_att, 0.0)
    any_hit = events.hit_target.any(axis=1, keepdims=True)
    sum_att = np.where(att0[:, None, :], dist, 0.0).sum(axis=2)  # (B, N)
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
    """Outcome code of every world after the step.

    A target hit wins for the attackers (even if the hitting attacker is intercepted in the same step);
    otherwise every attacker frozen wins for the defenders; otherwise ``steps >= max_cycles`` is a
    timeout; otherwise the world runs on.

    Args:
        alive1: ``(B, N)`` alive flags after this step's crashes.
        steps: ``(B,)`` steps taken, this one included.
    """
    code = np.full(alive1.shape[0], RUNNING, dtype=np.int8)
    code[steps >= max_cycles] = TIMEOUT
    code[~(alive1 & is_attacker[None]).any(axis=1)] = DEFENDERS_WIN
    code[events.hit_target.any(axis=1)] = ATTACKERS_WIN
    return code
