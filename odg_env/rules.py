"""Batched game rules: contacts, crashes, target hits, the paper's rewards and the episode end.

Everything here is evaluated at the positions *after* the step's integration (the MPE convention:
rewards are computed after ``world.step()``), over the agents that were alive at the *start* of the
step (``alive0``). Frozen agents take part in nothing.

:func:`judge` (with a :class:`RulePlan`) is what the simulator runs on batches: only the pairs the
rules need, world-minor; :func:`judge_world` is the same on Python floats for one world. Both agree bit
for bit with the dense reference forms over all ``N x N`` pairs (``detect_events``, ``rewards`` and
``outcome`` in ``tests/dense_kernels.py``; ``tests/test_kernels.py`` checks the equality): sums keep
numpy's summation order, see :func:`row_sum`.

The rules, for agents alive at the start of the step: two agents touch when their centre distance is
below the sum of their radii; defender-attacker contacts score (and crash, if declared in
``crash_pairs``), same-team contacts crash only if declared; an attacker hits the target below its
radius plus the target radius. Rewards are the paper's equations (5), (6) and (7): attacker ``i`` gets
``-d(i, target) + min_j d(i, defender_j) + 5 [i hits target] - 5 [i intercepted]``; defender ``i`` gets
``min_j d(target, attacker_j) - 5 [any attacker hits target] - sum_j d(i, attacker_j) - 1 [i hits an
attacker]``, averaged over the live defenders with ``shared_defender_reward`` (eq. 7); a minimum or sum
over no live opponent contributes 0 and frozen agents get 0. A target hit wins for the attackers, else
no live attacker after the crashes wins for the defenders, else ``steps >= max_cycles`` is a timeout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]

#: Outcome codes of a world, ``OUTCOMES[code]`` is its name.
RUNNING, ATTACKERS_WIN, DEFENDERS_WIN, TIMEOUT = 0, 1, 2, 3
OUTCOMES: tuple[str, ...] = ("running", "attackers_win", "defenders_win", "timeout")
_RUNNING8, _TIMEOUT8 = np.int8(RUNNING), np.int8(TIMEOUT)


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
    radius_da_list: list[list[float]] = field(default_factory=list)
    hit_radius_list: list[float] = field(default_factory=list)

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
            radius_da_list=radius_sum[:nd, nd:].tolist(),
            hit_radius_list=hit_radius[nd:].tolist(),
        )


def row_sum(terms: list[FloatArray | None]) -> FloatArray:
    """The sum of ``terms`` (``None`` is an exact zero) in the order of numpy's ``np.add.reduce``.

    numpy sums a contiguous row of ``n`` floats with its pairwise scheme: sequentially when
    ``n < 8``, else in eight interleaved partial sums combined as a tree, halving blocks longer than
    128. Reproducing that order on whole arrays keeps the world-minor kernels bitwise equal to
    ``x.sum(axis=-1)`` over rows laid out like ``terms``.
    """
    return np.asarray(_pairwise_sum(terms, np.zeros(())))


def _pairwise_sum(terms: Sequence[Any], zero: Any) -> Any:
    """numpy's pairwise summation order over arrays or Python floats; ``zero`` stands for an all-``None`` block."""
    n = len(terms)
    if n < 8:
        total = None
        for t in terms:
            if t is not None:
                total = t if total is None else total + t
        return zero if total is None else total
    if n <= 128:
        acc = list(terms[:8])
        i = 8
        while i < n - n % 8:
            for j in range(8):
                acc[j] = _add(acc[j], terms[i + j])
            i += 8
        res = _add(
            _add(_add(acc[0], acc[1]), _add(acc[2], acc[3])), _add(_add(acc[4], acc[5]), _add(acc[6], acc[7]))
        )
        for t in terms[i:]:
            res = _add(res, t)
        return zero if res is None else res
    half = n // 2
    half -= half % 8
    return _pairwise_sum(terms[:half], zero) + _pairwise_sum(terms[half:], zero)


def _add(a: Any, b: Any) -> Any:
    if a is None:
        return b
    if b is None:
        return a
    return a + b


def judge(
    plan: RulePlan,
    pt: FloatArray,
    target: FloatArray,
    alive0: BoolArray,
    config: ODGConfig,
) -> tuple[Events, FloatArray, BoolArray, BoolArray]:
    """The step's events, rewards and the inputs of :func:`outcome_codes` in one pass.

    Only the pairs the rules need are evaluated, laid out world-minor (``(.., B)``) so that every
    operation runs over long contiguous rows. Bitwise equal to the dense kernels of
    ``tests/dense_kernels.py``: the same operations in the same order on the same values (sums follow
    :func:`row_sum`).

    Args:
        plan: Constants from :meth:`RulePlan.build`.
        pt: ``(2, N, B)`` positions after the step (world-minor); target: ``(B, 2)``.
        alive0: ``(B, N)`` agents alive at the start of the step.

    Returns:
        The step's events, ``(B, N)`` rewards, ``(B,)`` worlds where an attacker hit the target and
        ``(B,)`` worlds with a live attacker after the step's crashes.
    """
    b, n = alive0.shape
    nd = plan.n_defenders
    na = n - nd
    at = np.ascontiguousarray(alive0.T)  # (N, B)
    def0, att0 = at[:nd], at[nd:]
    delta = pt[:, :nd, None, :] - pt[:, None, nd:, :]  # (2, nd, na, B)
    np.multiply(delta, delta, out=delta)
    dist = np.add(delta[0], delta[1], out=delta[0])
    np.sqrt(dist, out=dist)  # (nd, na, B)
    duel = dist < plan.radius_da[:, :, None]
    duel &= def0[:, None, :]
    duel &= att0[None, :, :]
    contacts = np.zeros((b, n, n), dtype=bool)
    # Per-agent events, world-minor (N, B); transposed once at the end.
    crashed = np.zeros((n, b), dtype=bool)
    hit_any = np.zeros((n, b), dtype=bool)  # defender_hit for defenders, intercepted for attackers
    any_duel = bool(duel.any())
    any_crash = False
    if any_duel:
        contacts[:, :nd, nd:] = duel.transpose(2, 0, 1)
        contacts[:, nd:, :nd] = duel.transpose(2, 1, 0)
        np.logical_or.reduce(duel, axis=1, out=hit_any[:nd])
        np.logical_or.reduce(duel, axis=0, out=hit_any[nd:])
        if plan.freeze and plan.crash_da:
            crashed[...] = hit_any
            any_crash = True
    for block, radius in ((slice(0, nd), plan.radius_dd), (slice(nd, n), plan.radius_aa)):
        if radius is not None:
            p = pt[:, block]
            d2 = p[:, :, None, :] - p[:, None, :, :]
            np.multiply(d2, d2, out=d2)
            same = np.add(d2[0], d2[1], out=d2[0])
            np.sqrt(same, out=same)
            touch = same < radius[:, :, None]
            touch &= at[block, None, :]
            touch &= at[None, block, :]
            if touch.any():
                contacts[:, block, block] = touch.transpose(2, 0, 1)
                if plan.freeze:
                    crashed[block] |= touch.any(axis=1)
                    any_crash = True
    rel = pt[:, nd:] - target.T[:, None, :]  # (2, na, B)
    np.multiply(rel, rel, out=rel)
    target_dist = np.add(rel[0], rel[1], out=rel[0])
    np.sqrt(target_dist, out=target_dist)  # (na, B)
    hit = target_dist < plan.hit_radius[:, None]
    hit &= att0
    any_hit = np.logical_or.reduce(hit, axis=0)  # (B,)
    hit_target = np.zeros((b, n), dtype=bool)
    if any_hit.any():
        hit_target[:, nd:] = hit.T
    intercepted = np.zeros((b, n), dtype=bool)
    defender_hit = np.zeros((b, n), dtype=bool)
    if any_duel:
        defender_hit[:, :nd] = hit_any[:nd].T
        intercepted[:, nd:] = hit_any[nd:].T
    events = Events(
        contacts, np.ascontiguousarray(crashed.T) if any_crash else np.zeros((b, n), dtype=bool),
        hit_target, intercepted, defender_hit,
    )  # fmt: skip

    # Attackers: -d(i, target) + min over live defenders + hit bonus - interception penalty.
    to_def = np.where(def0[:, None, :], dist, np.inf).min(axis=0)  # (na, B)
    np.copyto(to_def, 0.0, where=to_def == np.inf)
    r_att = np.negative(target_dist)
    r_att += to_def
    r_att += config.target_hit_reward * hit
    if any_duel:
        r_att -= config.intercept_penalty * hit_any[nd:]
    # Defenders: nearest attacker's distance to the target, penalties, distances to live attackers
    # summed over a row of all N agents with zeros for defenders (as the dense rewards does).
    nearest_att = np.where(att0, target_dist, np.inf).min(axis=0)  # (B,)
    np.copyto(nearest_att, 0.0, where=nearest_att == np.inf)
    masked = np.where(att0[None, :, :], dist, 0.0)  # (nd, na, B)
    # numpy sums rows shorter than 8 sequentially; longer ones follow row_sum.
    short = n < 8
    if short:
        sum_att = masked[:, 0].copy()
        for a in range(1, na):
            sum_att += masked[:, a]
    else:
        sum_att = row_sum([None] * nd + list(masked.transpose(1, 0, 2)))
    r_def = nearest_att - config.defender_target_penalty * any_hit
    r_def = r_def - sum_att
    if any_duel:
        r_def -= config.defender_collision_penalty * hit_any[:nd]
    out = np.empty((b, n))
    if config.shared_defender_reward:
        kept = np.where(def0, r_def, 0.0)
        if short:
            total = kept[0].copy()
            for i in range(1, nd):
                total += kept[i]
        else:
            total = row_sum(list(kept) + [None] * na)
        n_def = np.count_nonzero(def0, axis=0)
        out[:, :nd] = (total / np.maximum(n_def, 1))[:, None]
    else:
        out[:, :nd] = r_def.T
    out[:, nd:] = r_att.T
    np.copyto(out, 0.0, where=~alive0)
    if any_crash:
        alive_att = att0 & ~crashed[nd:]
        attackers_left: BoolArray = np.logical_or.reduce(alive_att, axis=0)
    else:
        attackers_left = np.logical_or.reduce(att0, axis=0)
    return events, out, any_hit, attackers_left


def outcome_codes(
    any_hit: BoolArray, attackers_left: BoolArray, steps: NDArray[np.int64], max_cycles: int
) -> NDArray[np.int8]:
    """``(B,)`` outcome codes from ``(B,)`` target hits and live attackers (from :func:`judge`).

    A target hit wins for the attackers (even if the hitting attacker is intercepted in the same step);
    otherwise no live attacker wins for the defenders; otherwise ``steps >= max_cycles`` (``steps``
    counting this one) is a timeout; otherwise the world runs on.
    """
    code = np.where(steps >= max_cycles, _TIMEOUT8, _RUNNING8)
    code[~attackers_left] = DEFENDERS_WIN
    code[any_hit] = ATTACKERS_WIN
    return code


# ---------------------------------------------------------------------------------------- one world
def _float_row_sum(terms: Sequence[float | None]) -> float:
    """:func:`row_sum` on Python floats."""
    return float(_pairwise_sum(terms, 0.0))


class WorldRules(NamedTuple):
    """What :func:`judge_world` finds in one world, as Python values."""

    contacts: list[tuple[int, int]]  # touching pairs (i, j), both orders
    crashed: list[bool]
    hit_target: list[bool]
    intercepted: list[bool]
    defender_hit: list[bool]
    rewards: list[float]
    any_hit: bool
    attackers_left: bool


def judge_world(
    plan: RulePlan,
    pos: list[float],
    target: list[float],
    alive0: list[bool],
    config: ODGConfig,
) -> WorldRules:
    """:func:`judge` for one world on Python floats, bitwise equal (same operations, same order).

    ``pos`` is flat, ``[x0, y0, x1, y1, ...]`` (as :func:`odg_env.physics.world_step` returns it).
    """
    n = len(alive0)
    nd = plan.n_defenders
    na = n - nd
    sqrt, inf = math.sqrt, math.inf
    rs = plan.radius_da_list
    contacts: list[tuple[int, int]] = []
    crashed = [False] * n
    intercepted = [False] * n
    defender_hit = [False] * n
    crash_da = plan.freeze and plan.crash_da
    short = n < 8  # rows shorter than 8 are summed sequentially (see row_sum)
    to_def = [inf] * na
    sum_att: list[float] = []
    rows: list[list[float]] = []
    att_xy = pos[2 * nd :]
    att_alive = alive0[nd:]
    for i in range(nd):
        xi = pos[2 * i]
        yi = pos[2 * i + 1]
        live_i = alive0[i]
        rs_i = rs[i]
        row: list[float] = []
        x = 0
        for a, live_j in enumerate(att_alive):
            dx = xi - att_xy[x]
            dy = yi - att_xy[x + 1]
            x += 2
            d = sqrt(dx * dx + dy * dy)
            row.append(d if live_j else 0.0)
            if live_i:
                if d < to_def[a]:
                    to_def[a] = d
                if live_j and d < rs_i[a]:
                    j = nd + a
                    contacts.append((i, j))
                    contacts.append((j, i))
                    defender_hit[i] = intercepted[j] = True
                    if crash_da:
                        crashed[i] = crashed[j] = True
        if short:
            # Sequential, as numpy sums short rows; starting from 0.0 changes nothing since every
            # term is +0.0 or positive.
            total = 0.0
            for term in row:
                total += term
            sum_att.append(total)
        else:
            rows.append(row)
    if not short:
        pad: list[float | None] = [None] * nd
        sum_att = [_float_row_sum(pad + list(row)) for row in rows]
    for lo, radius in ((0, plan.radius_dd), (nd, plan.radius_aa)):
        if radius is None:
            continue
        rl = radius.tolist()
        m = len(rl)
        for u in range(m):
            for v in range(m):
                i, j = lo + u, lo + v
                dx = pos[2 * i] - pos[2 * j]
                dy = pos[2 * i + 1] - pos[2 * j + 1]
                if sqrt(dx * dx + dy * dy) < rl[u][v] and alive0[i] and alive0[j]:
                    contacts.append((i, j))
                    if plan.freeze:
                        crashed[i] = True
    hit_target = [False] * n
    target_dist = []
    tx, ty = target
    hit_radius = plan.hit_radius_list
    any_hit = False
    for a in range(na):
        rx = att_xy[2 * a] - tx
        ry = att_xy[2 * a + 1] - ty
        td = sqrt(rx * rx + ry * ry)
        target_dist.append(td)
        if td < hit_radius[a] and att_alive[a]:
            hit_target[nd + a] = any_hit = True

    c = config
    rewards = [0.0] * n
    hit_reward, penalty = c.target_hit_reward, c.intercept_penalty
    nearest = inf
    for a in range(na):
        j = nd + a
        td = target_dist[a]
        r = -td
        r += to_def[a] if to_def[a] != inf else 0.0
        r += hit_reward * float(hit_target[j])
        r -= penalty * float(intercepted[j])
        rewards[j] = r
        if att_alive[a] and td < nearest:
            nearest = td
    if nearest == inf:
        nearest = 0.0
    base = nearest - c.defender_target_penalty * float(any_hit)
    collision = c.defender_collision_penalty
    r_def = [base - sum_att[i] - collision * float(defender_hit[i]) for i in range(nd)]
    if c.shared_defender_reward:
        kept = [r if alive0[i] else 0.0 for i, r in enumerate(r_def)]
        if short:  # sequential, as _float_row_sum sums short rows
            total = kept[0]
            for r in kept[1:]:
                total += r
        else:
            total = _float_row_sum([*kept] + [None] * na)
        mean = total / max(sum(alive0[:nd]), 1)
        r_def = [mean] * nd
    rewards[:nd] = r_def
    if not all(alive0):
        for i in range(n):
            if not alive0[i]:
                rewards[i] = 0.0
    if True in crashed:
        attackers_left = any(alive and not crashed[j] for j, alive in enumerate(att_alive, start=nd))
    else:
        attackers_left = True in att_alive
    return WorldRules(
        contacts, crashed, hit_target, intercepted, defender_hit, rewards, any_hit, attackers_left
    )
