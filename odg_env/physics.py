"""Batched dynamics kernels: soft contact forces and semi-implicit Euler integration.

All functions are pure and work on arrays with a leading batch axis ``B`` (worlds) and an agent axis
``N``. They follow the MPE physics (``mpe2/_mpe_utils/core.py``) exactly, in this order within one step:

1. ``force = clip(action, -1, 1) * max_force`` for every live agent (zero for frozen ones);
2. ``force += contact forces`` computed at the positions *before* the step;
3. ``v <- v * (1 - damping)``; ``v <- v + force / mass * dt``; ``v`` clipped to ``max_speed``;
4. ``p <- p + v * dt`` (semi-implicit: the new velocity moves the agent).

Two forms are provided, bitwise identical to each other and to the dense reference kernels over all
``N x N`` pairs, world-major ``(B, N, 2)`` (``pairwise_offsets``, ``soft_contact``,
``contact_forces``, ``integrate`` in ``tests/dense_kernels.py``; ``tests/test_kernels.py`` checks the
equality on random configs and states):

* :class:`ContactPlan` with :func:`plan_forces` and :func:`integrate_into`: what the simulator runs on
  batches. The dense arithmetic, operation for operation, on the unordered pairs that can touch softly
  (each computed once) plus the agent-target pairs, in a world-minor ``(2, N, B)`` layout so that every
  numpy operation runs over long contiguous rows;
* :func:`world_step`: the same operations on Python floats for a single world, where the fixed cost
  of each numpy call would dominate.

They agree bit for bit because every pair force is computed with the same IEEE operations in the same
order (MPE's ``stiffness * delta / dist * softplus(-(dist - dist_min) / margin) * margin``, no force for
a pair at the same centre), ``f_ji = -f_ij`` exactly, and each agent's forces are summed in the same
order (partners in ascending index, as the dense ``einsum`` does); adding exact zeros for pairs that do
not push changes nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


# ---------------------------------------------------------------------------------------- fast path
#: ``np.logaddexp(0, x)`` is exactly ``0.0`` for ``x <= UNDERFLOW``: ``exp(x)`` rounds to zero below
#: ``log(2**-1075) = -745.133``, and ``log1p(0) = 0``.
UNDERFLOW = -745.2


def softplus(x: FloatArray, out: FloatArray) -> FloatArray:
    """``np.logaddexp(0, x, out=out)``, bit for bit, skipping the elements where it is exactly 0.

    ``np.logaddexp`` costs ~20 ns an element (two libm calls, slower still where ``exp`` is
    subnormal); in the contact force about half the pairs are so far apart that it underflows to 0.
    ``x`` and ``out`` are C-contiguous and may be the same array.
    """
    flat = x.reshape(-1)
    live = np.flatnonzero(flat > UNDERFLOW)
    values = np.logaddexp(0.0, flat[live])
    out.fill(0.0)
    out.reshape(-1)[live] = values
    return out


@dataclass(frozen=True)
class ContactPlan:
    """Index tables for the soft contacts of one agent layout, built once by :meth:`build`.

    The ``Q = P + T`` contact "pairs" are the ``P`` unordered agent pairs ``i < j`` that push each other
    followed by the ``T`` agents that bounce off the target. Positions and the target are stacked into
    one ``(B, N + 1, 2)`` array (the target is entity ``N``) and each pair's offset is
    ``entity[first] - entity[second]``.

    Attributes:
        first, second: ``(Q,)`` entity indices of the pairs (``first < second``).
        dist_min: ``(Q,)`` sums of radii (agent radius plus target radius for target pairs).
        n_pairs: ``P``, the number of agent-agent pairs.
        partner: ``(N, K)`` for agent ``i``, its ``k``-th soft partner (ascending partner order) as an
            index into the signed pair forces ``[+f_0 .. +f_{P-1}, -f_0 .. -f_{P-1}, 0]``: ``k`` where
            ``i`` is the pair's first member, ``P + k`` where it is the second; rows with fewer partners
            are padded with ``2 P``, a zero force.
        target_agents: ``(T,)`` agents that bounce off the target.
    """

    first: IntArray
    second: IntArray
    dist_min: FloatArray
    n_pairs: int
    partner: IntArray
    target_agents: IntArray
    # The same tables as Python lists, for world_step: per pair (x offset of first, x offset of second,
    # agent index of first, of second, dist_min), offsets into the flat [x0, y0, .., target x, y]
    # list and the agent twice for a target pair; per agent its partner row; per target pair
    # (x offset of the agent, pair index).
    pair_list: list[tuple[int, int, int, int, float]] = field(default_factory=list)
    partner_list: list[list[int]] = field(default_factory=list)
    target_list: list[tuple[int, int]] = field(default_factory=list)

    @classmethod
    def build(
        cls,
        soft_pairs: BoolArray,
        radius_sum: FloatArray,
        target_soft: BoolArray,
        hit_radius: FloatArray,
    ) -> ContactPlan:
        """Tables for ``soft_pairs`` ``(N, N)`` and the agents ``target_soft`` ``(N,)``."""
        n = soft_pairs.shape[0]
        first, second = (v.astype(np.intp) for v in np.nonzero(np.triu(soft_pairs, k=1)))
        target_agents = np.flatnonzero(target_soft).astype(np.intp)
        p = len(first)
        rows: list[list[tuple[int, int]]] = [[] for _ in range(n)]
        for k, (i, j) in enumerate(zip(first.tolist(), second.tolist(), strict=True)):
            rows[i].append((j, k))
            rows[j].append((i, k))
        width = max(1, max(len(r) for r in rows))
        partner = np.full((n, width), 2 * p, dtype=np.intp)
        for i, r in enumerate(rows):
            for slot, (j, k) in enumerate(sorted(r)):
                partner[i, slot] = k if i < j else p + k
        all_first = np.concatenate([first, target_agents])
        all_second = np.concatenate([second, np.full(len(target_agents), n, dtype=np.intp)])
        dist_min = np.concatenate([radius_sum[first, second], hit_radius[target_agents]])
        return cls(
            first=all_first,
            second=all_second,
            dist_min=dist_min,
            n_pairs=p,
            partner=partner,
            target_agents=target_agents,
            pair_list=[
                (2 * i, 2 * j, i, j if k < p else i, d)
                for k, (i, j, d) in enumerate(
                    zip(all_first.tolist(), all_second.tolist(), dist_min.tolist(), strict=True)
                )
            ],
            partner_list=partner.tolist(),
            target_list=[(2 * i, p + k) for k, i in enumerate(target_agents.tolist())],
        )


def plan_forces(
    plan: ContactPlan,
    entities: FloatArray,
    alive: BoolArray | None,
    force: FloatArray,
    stiffness: float,
    margin: float,
) -> FloatArray:
    """Add the soft contact forces, then the target contact forces, to ``force`` in place.

    Everything is laid out world-minor (``(2, N, B)``: coordinate, agent, world) so that every
    operation runs over long contiguous rows whatever ``N``. Bitwise equal to the dense kernels'
    ``force + contact_forces(...)`` followed by ``+ target force`` (``tests/dense_kernels.py``) for
    every live agent (frozen agents' forces are left unspecified: they do not move).

    Args:
        plan: Tables from :meth:`ContactPlan.build`.
        entities: ``(2, N + 1, B)`` positions before the step, the target as entity ``N``.
        alive: ``(N, B)`` live agents, or ``None`` when every agent is alive.
        force: ``(2, N, B)`` action forces, updated in place and returned.
    """
    p, q = plan.n_pairs, len(plan.dist_min)
    if q == 0:
        return force
    b = entities.shape[2]
    # mode="clip" skips the bounds checks (the tables are valid by construction).
    delta = np.take(entities, plan.first, axis=1, mode="clip")
    delta -= np.take(entities, plan.second, axis=1, mode="clip")  # (2, Q, B)
    sq = delta * delta
    dist = np.add(sq[0], sq[1], out=sq[0])  # (Q, B)
    np.sqrt(dist, out=dist)
    # penetration = logaddexp(0, -(dist - dist_min) / margin) * margin, as in the dense soft_contact
    # (-(a - b) is exactly b - a in IEEE arithmetic).
    x = np.subtract(plan.dist_min[:, None], dist)
    x /= margin
    softplus(x, out=x)
    x *= margin
    x *= stiffness
    np.copyto(dist, np.inf, where=dist <= 0.0)
    x /= dist  # scale
    if alive is not None and p:
        x[:p] *= np.take(alive, plan.first[:p], axis=0) & np.take(alive, plan.second[:p], axis=0)
    if p:
        # [+f | -f | 0]: each agent gathers its partners' forces with the right sign.
        signed = np.empty((2, 2 * p + 1, b))
        np.multiply(delta[:, :p], x[:p], out=signed[:, :p])
        np.negative(signed[:, :p], out=signed[:, p : 2 * p])
        signed[:, 2 * p] = 0.0
        width = plan.partner.shape[1]
        if width <= 4:  # few partners: one gather
            each = np.take(signed, plan.partner, axis=1, mode="clip")  # (2, N, K, B)
            total = each[:, :, 0]
            for k in range(1, width):
                total += each[:, :, k]
        else:  # many partners: one cache-sized gather per partner slot
            total = np.take(signed, plan.partner[:, 0], axis=1, mode="clip")  # (2, N, B)
            part = np.empty_like(total)
            for k in range(1, width):
                total += np.take(signed, plan.partner[:, k], axis=1, out=part, mode="clip")
        force += total
    if q > p:
        t_force = delta[:, p:]
        t_force *= x[p:]
        ta = plan.target_agents
        if ta[-1] - ta[0] == len(ta) - 1:  # a contiguous range (the defenders): a cheap slice
            force[:, ta[0] : ta[-1] + 1] += t_force
        else:
            force[:, ta] += t_force
    return force


def integrate_into(
    pos: FloatArray,
    vel: FloatArray,
    force: FloatArray,
    frozen: BoolArray | None,
    vel_scale: float,
    force_scale: FloatArray,
    max_speed: FloatArray,
    dt: float,
) -> tuple[FloatArray, FloatArray]:
    """The dense ``integrate`` on world-minor arrays, with its constants folded; ``force`` is scratch space.

    Args:
        pos, vel: ``(2, N, B)``, left unchanged.
        force: ``(2, N, B)``, overwritten.
        frozen: ``(N, B)`` agents that keep their position and velocity, or ``None`` for none.
        vel_scale: ``1 - damping``.
        force_scale: ``(N, 1)`` ``inv_mass * dt``.
        max_speed: ``(N, 1)``.

    Returns:
        New ``(pos, vel)`` arrays, ``(2, N, B)``, bitwise equal to the dense ``integrate``'s.
    """
    new_vel = vel * vel_scale
    force *= force_scale
    new_vel += force
    sq = np.multiply(new_vel, new_vel, out=force)
    speed = np.add(sq[0], sq[1], out=sq[0])
    np.sqrt(speed, out=speed)
    np.copyto(speed, np.inf, where=speed <= 0.0)
    np.divide(max_speed, speed, out=speed)
    np.minimum(speed, 1.0, out=speed)
    new_vel *= speed
    new_pos = new_vel * dt
    new_pos += pos
    if frozen is not None:
        np.copyto(new_pos, pos, where=frozen)
        np.copyto(new_vel, vel, where=frozen)
    return new_pos, new_vel


# ---------------------------------------------------------------------------------------- one world
_LOGE2 = 0.693147180559945309417232121458176568  # NPY_LOGE2


def world_step(
    plan: ContactPlan,
    pos: list[float],
    vel: list[float],
    alive: list[bool],
    target: list[float],
    force: list[float],
    stiffness: float,
    margin: float,
    vel_scale: float,
    force_scale: list[float],
    max_speed: list[float],
    dt: float,
) -> tuple[list[float], list[float]]:
    """:func:`plan_forces` then :func:`integrate_into` for one world, on Python floats.

    The same IEEE operations in the same order as the array kernels, so the result is bitwise equal;
    for one world it avoids the fixed cost of ~40 numpy calls (the PettingZoo env steps one world).
    Coordinates are flat lists ``[x0, y0, x1, y1, ...]`` (what ``array.ravel().tolist()`` gives), so
    that the caller converts each state array once.

    Args:
        pos, vel: ``2 N`` floats; alive: ``N`` flags; target: ``[x, y]``.
        force: ``2 N`` action forces (``clip(a) * max_force``), overwritten.
        force_scale, max_speed: per-agent ``inv_mass * dt`` and ``max_speed``.

    Returns:
        New flat ``(pos, vel)`` lists.
    """
    p = plan.n_pairs
    if plan.pair_list:
        every_alive = all(alive)
        ent = pos + target
        fx: list[float] = []
        fy: list[float] = []
        sqrt, inf, log1p, exp = math.sqrt, math.inf, math.log1p, math.exp
        for xi, xj, i, j, d_min in plan.pair_list:
            dx = ent[xi] - ent[xj]
            dy = ent[xi + 1] - ent[xj + 1]
            if not every_alive and not (alive[i] and alive[j]):
                # A pair with a frozen agent pushes with the finite scale times 0.0, i.e. +0.0 (and a
                # frozen agent's own target force is never used).
                fx.append(dx * 0.0)
                fy.append(dy * 0.0)
                continue
            d = sqrt(dx * dx + dy * dy)
            # np.logaddexp(0.0, v) bit for bit: numpy's npy_logaddexp with libm's exp and log1p.
            v = (d_min - d) / margin
            if v <= UNDERFLOW:
                # Most pairs are far apart: logaddexp is exactly 0, so is the scale (d > 0 here), and
                # dx * 0.0 keeps the sign of zero the full formula gives.
                fx.append(dx * 0.0)
                fy.append(dy * 0.0)
                continue
            if v < 0.0:
                s = 0.0 + log1p(exp(v))
            elif v > 0.0:
                s = v + log1p(exp(-v))
            else:
                s = _LOGE2
            s = s * margin * stiffness
            s /= d if d > 0.0 else inf
            fx.append(dx * s)
            fy.append(dy * s)
        if p:
            sx = fx[:p] + [-f for f in fx[:p]] + [0.0]
            sy = fy[:p] + [-f for f in fy[:p]] + [0.0]
            x = 0
            for row in plan.partner_list:
                ax = sx[row[0]]
                ay = sy[row[0]]
                for k in row[1:]:
                    ax += sx[k]
                    ay += sy[k]
                force[x] += ax
                force[x + 1] += ay
                x += 2
        for x, q in plan.target_list:
            force[x] += fx[q]
            force[x + 1] += fy[q]
    new_pos: list[float] = []
    new_vel: list[float] = []
    sqrt = math.sqrt
    x = 0
    for al, fs, top in zip(alive, force_scale, max_speed, strict=True):
        if not al:
            new_pos += pos[x : x + 2]
            new_vel += vel[x : x + 2]
            x += 2
            continue
        wx = vel[x] * vel_scale + force[x] * fs
        wy = vel[x + 1] * vel_scale + force[x + 1] * fs
        speed = sqrt(wx * wx + wy * wy)
        r = top / (speed if speed > 0.0 else math.inf)
        if r > 1.0:  # min(r, 1.0)
            r = 1.0
        wx *= r
        wy *= r
        new_pos += (wx * dt + pos[x], wy * dt + pos[x + 1])
        new_vel += (wx, wy)
        x += 2
    return new_pos, new_vel
