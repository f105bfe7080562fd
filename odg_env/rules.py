"""Batched game rules: contacts, crashes, target hits, the paper's rewards and the episode end.

Everything here is evaluated at the positions *after* the step's integration (the MPE convention:
rewards are computed after ``world.step()``), over the agents that were alive at the *start* of the
step (``alive0``). Frozen agents take part in nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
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


# ---------------------------------------------------------------------------------------- fast path
@dataclass(frozen=True)
class RulePlan:
    """Per-layout constants of :func:`judge`, built once by :meth:`build`.

    Only the pairs the rules can see are evaluated: the ``n_defenders x n_attackers`` opponent block
    and, when such contacts crash, the same-team blocks.

    Attributes:
        n_defenders: Defenders come first in the global agent order.
        radius_da: ``(nd, na)`` sums of radii of defender-attacker pairs.
        hit_radius: ``(na,)`` attacker radius plus target radius.
        crash_da: Whether defender-attacker contacts crash (else they only score).
        radius_dd, radius_aa: ``(nd, nd)`` / ``(na, na)`` sums of radii of same-team pairs that crash on
            contact, ``None`` when they do not crash; the diagonal is ``-inf`` (an agent never touches
            itself).
        freeze: Whether contacts crash agents at all.
    """

    n_defenders: int
    radius_da: FloatArray
    hit_radius: FloatArray
    crash_da: bool
    radius_dd: FloatArray | None
    radius_aa: FloatArray | None
    freeze: bool

    @classmethod
    def build(
        cls,
        radius_sum: FloatArray,
        hit_radius: FloatArray,
        crash_pairs: BoolArray,
        n_defenders: int,
        freeze: bool,
    ) -> RulePlan:
        """From the layout's ``(N, N)`` radius sums and crash pairs and ``(N,)`` hit radii."""
        nd = n_defenders

        def same_team(block: slice) -> FloatArray | None:
            crash = crash_pairs[block, block]
            if not crash.any():
                return None
            return np.where(crash, radius_sum[block, block], -np.inf)

        return cls(
            n_defenders=nd,
            radius_da=radius_sum[:nd, nd:].copy(),
            hit_radius=hit_radius[nd:].copy(),
            crash_da=bool(crash_pairs[:nd, nd:].any()),
            radius_dd=same_team(slice(0, nd)),
            radius_aa=same_team(slice(nd, None)),
            freeze=freeze,
        )


def _block_dist(a: FloatArray, b: FloatArray) -> FloatArray:
    """``(B, n, m)`` centre distances between ``(B, n, 2)`` and ``(B, m, 2)`` positions."""
    delta = a[:, :, None, :] - b[:, None, :, :]
    np.multiply(delta, delta, out=delta)
    dist = delta[..., 0] + delta[..., 1]
    return np.sqrt(dist, out=dist)


def _same_team_touch(pos: FloatArray, alive: BoolArray, radius: FloatArray) -> BoolArray:
    touch = _block_dist(pos, pos) < radius
    touch &= alive[:, :, None]
    touch &= alive[:, None, :]
    return touch


def judge(
    plan: RulePlan,
    pos: FloatArray,
    rel: FloatArray,
    alive0: BoolArray,
    config: ODGConfig,
) -> tuple[Events, FloatArray]:
    """:func:`detect_events` and :func:`rewards` in one pass over the pairs the rules need.

    Bitwise equal to the dense kernels (the same operations in the same order on the same values;
    sums over opponents run over the same zero-padded rows).

    Args:
        plan: Constants from :meth:`RulePlan.build`.
        pos: ``(B, N, 2)`` positions after the step.
        rel: ``(B, N, 2)`` positions after the step relative to the target.
        alive0: ``(B, N)`` agents alive at the start of the step.

    Returns:
        The step's events and ``(B, N)`` rewards.
    """
    b, n = alive0.shape
    nd = plan.n_defenders
    def0, att0 = alive0[:, :nd], alive0[:, nd:]
    dist = _block_dist(pos[:, :nd], pos[:, nd:])  # (B, nd, na)
    duel = dist < plan.radius_da
    duel &= def0[:, :, None]
    duel &= att0[:, None, :]
    contacts = np.zeros((b, n, n), dtype=bool)
    contacts[:, :nd, nd:] = duel
    contacts[:, nd:, :nd] = duel.transpose(0, 2, 1)
    def_hit = duel.any(axis=2)  # (B, nd)
    att_hit = duel.any(axis=1)  # (B, na)
    crashed = np.zeros((b, n), dtype=bool)
    if plan.freeze and plan.crash_da:
        crashed[:, :nd] = def_hit
        crashed[:, nd:] = att_hit
    for block, radius in ((slice(0, nd), plan.radius_dd), (slice(nd, n), plan.radius_aa)):
        if radius is not None:
            touch = _same_team_touch(pos[:, block], alive0[:, block], radius)
            contacts[:, block, block] = touch
            if plan.freeze:
                crashed[:, block] |= touch.any(axis=2)
    sq = rel[:, nd:] * rel[:, nd:]
    target_dist = sq[..., 0] + sq[..., 1]  # (B, na), attackers only
    np.sqrt(target_dist, out=target_dist)
    hit = target_dist < plan.hit_radius
    hit &= att0
    hit_target = np.zeros((b, n), dtype=bool)
    hit_target[:, nd:] = hit
    intercepted = np.zeros((b, n), dtype=bool)
    intercepted[:, nd:] = att_hit
    defender_hit = np.zeros((b, n), dtype=bool)
    defender_hit[:, :nd] = def_hit
    events = Events(contacts, crashed, hit_target, intercepted, defender_hit)

    # Attackers: -d(i, target) + min over live defenders + hit bonus - interception penalty.
    to_def = np.where(def0[:, :, None], dist, np.inf).min(axis=1)  # (B, na)
    np.copyto(to_def, 0.0, where=to_def == np.inf)
    r_att = np.negative(target_dist)
    r_att += to_def
    r_att += config.target_hit_reward * hit
    r_att -= config.intercept_penalty * att_hit
    # Defenders.
    nearest_att = np.where(att0, target_dist, np.inf).min(axis=1, keepdims=True)  # (B, 1)
    np.copyto(nearest_att, 0.0, where=nearest_att == np.inf)
    # sum_j d(i, attacker_j) over a row of all N agents with zeros for defenders, like rewards().
    padded = np.zeros((b, nd, n))
    np.copyto(padded[:, :, nd:], dist, where=att0[:, None, :])
    sum_att = padded.sum(axis=2)  # (B, nd)
    r_def = nearest_att - config.defender_target_penalty * hit.any(axis=1, keepdims=True)
    r_def = r_def - sum_att
    r_def -= config.defender_collision_penalty * def_hit
    out = np.zeros((b, n))
    if config.shared_defender_reward:
        np.copyto(out[:, :nd], r_def, where=def0)
        n_def = def0.sum(axis=1, keepdims=True)
        out[:, :nd] = out.sum(axis=1, keepdims=True) / np.maximum(n_def, 1)
    else:
        out[:, :nd] = r_def
    out[:, nd:] = r_att
    np.copyto(out, 0.0, where=~alive0)
    return events, out


def outcome_codes(
    hit_target: BoolArray, alive1: BoolArray, n_defenders: int, steps: NDArray[np.int64], max_cycles: int
) -> NDArray[np.int8]:
    """:func:`outcome` for a layout whose attackers are the agents from ``n_defenders`` on."""
    code = np.where(steps >= max_cycles, np.int8(TIMEOUT), np.int8(RUNNING))
    code[~alive1[:, n_defenders:].any(axis=1)] = DEFENDERS_WIN
    code[hit_target.any(axis=1)] = ATTACKERS_WIN
    return code
