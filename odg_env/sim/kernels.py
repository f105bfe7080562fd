"""The game's rules, once: dynamics, contacts, crashes, rewards and the episode end, as pure kernels.

:func:`step` is a pure function of a :class:`~odg_env.sim.state.State` of ``B`` worlds, the actions
and the config's derived :class:`~odg_env.sim.state.Params`, returning the new state and the step's
results. Everything is written against the Python array API standard, so the same source runs on numpy
and on torch (:mod:`odg_env.sim.backend`); ``xp`` always comes from the params. Comparisons are spelled
as the standard's functions (``xp.less(a, b)`` rather than ``a < b``), so that a backend can pick their
loop (torch's CPU comparisons are several times slower than numpy's over the same memory). The order of
a step is the game's documented one (:mod:`odg_env.envs.parallel`):

1. ``force = clip(action, -1, 1) * max_force`` for each live agent;
2. plus the MPE soft contact force between live agents of a pair kind that does not crash and between
   the target and the agents that bounce off it, at the positions *before* the step;
3. ``v <- v (1 - damping) + force / mass * dt``, ``|v|`` clipped to ``max_speed``; ``p <- p + v dt``;
4. contacts, crashes, target hits and rewards at the positions *after* the step, among the agents
   alive at its start; crashed agents freeze (``"freeze"`` mode) with zero velocity;
5. the outcome: a target hit wins for the attackers, else no live attacker wins for the defenders,
   else ``max_cycles`` steps is a timeout;
6. the observations of the new state (:mod:`odg_env.sim.observations`).

Layout. The state is world-major (``(B, N, 2)``). Inside a step the kernels put the world axis last:
per-agent values are ``(N, B)``, vectors ``(2, N, B)`` (x and y planes), pairwise terms ``(K, N, B)``
where ``K`` runs over an agent's partners in a partner table of :class:`~odg_env.sim.state.Params`
(only the pairs a rule concerns, not all ``N x N``), pairwise vectors ``(2, K, N, B)``. Every
elementwise loop, broadcast and reduction then runs over long contiguous rows of worlds (numpy handles
a short trailing axis such as ``(..., 2)`` tens of times slower); :func:`step` converts on the way in
and out, and a state that came out of a step converts back for free (it is a view).

The per-agent reference implementation in ``tests/reference.py``, written from the documentation
alone, is the independent check of these kernels (``tests/test_parity.py``).
"""

from __future__ import annotations

from typing import Any

from odg_env.sim.backend import Array, world_last
from odg_env.sim.observations import observation_rows
from odg_env.sim.state import (
    RUNNING,
    Events,
    Params,
    State,
    StepResult,
)


def norm(xp: Any, v: Array) -> Array:
    """Euclidean norm of ``(2, ...)`` vectors (x and y planes first): ``sqrt(x * x + y * y)``."""
    square = v * v  # both planes in one call
    return xp.sqrt(square[0] + square[1])


def ordered_sum(x: Array, axis: int) -> Array:
    """The sum over ``axis``, term after term in index order.

    Library reductions pick their summation order from the shape and memory layout (numpy sums a
    contiguous run of 8 or more pairwise), so ``xp.sum`` could round world ``k`` of a batch differently
    from the same world alone; a fixed order keeps every world's result independent of the batch size
    and the backend.
    """
    if axis:  # the terms along a later axis are x[:, ..., k]
        x = [x[(*(slice(None),) * axis, k)] for k in range(x.shape[axis])]
    if len(x) == 1:
        return x[0]
    total = x[0] + x[1]
    for k in range(2, len(x)):
        total += x[k]  # in place: one temporary for the whole sum
    return total


def partners(xp: Any, x: Array, table: Array, width: int) -> Array:
    """Each agent's partners in ``x``: ``(M, B)`` to ``(width, N, B)``, ``(2, M, B)`` to ``(2, width, N, B)``.

    ``table`` is a flat partner table of :class:`~odg_env.sim.state.Params` (entry ``k * N + i`` is
    agent ``i``'s ``k``-th partner, an index along the agent axis of ``x``).
    """
    axis = x.ndim - 2
    taken = xp.take(x, table, axis=axis)
    return xp.reshape(taken, (*x.shape[:axis], width, -1, x.shape[-1]))


def softplus_where(p: Params, x: Array, on: Array) -> Array:
    """``log(1 + exp(x))`` where ``on`` and ``x > SOFTPLUS_CUTOFF``, ``0`` elsewhere."""
    xp, k = p.backend.xp, p.lit
    return xp.where(on & xp.greater(x, k.softplus_cutoff), xp.logaddexp(k.zero, x), k.zero)


def contact_force(p: Params, delta: Array, dist: Array, dist_min: Array, on: Array) -> Array:
    """MPE's soft contact force ``k * delta / |delta| * softplus((dist_min - |delta|) / margin) * margin``.

    Args:
        delta: ``(2, ...)`` offsets pointing away from the other body; dist: ``(...)`` their norms.
        dist_min: touching distance, broadcast against ``dist``.
        on: where the force acts (elsewhere it is exactly 0; so is it for two bodies at one centre).

    Returns:
        ``(2, ...)`` forces.
    """
    xp, k = p.backend.xp, p.lit
    penetration = softplus_where(p, (dist_min - dist) / k.contact_margin, on) * k.contact_margin
    scale = k.contact_force * penetration / xp.where(xp.greater(dist, k.zero), dist, k.inf)
    return delta * scale


def forces(p: Params, pos: Array, target: Array, alive: Array, actions: Array) -> Array:
    """``(2, N, B)`` net force on every agent: its action plus the soft contacts at ``pos``.

    Agent ``i`` is pushed by each live soft partner ``j`` of ``Params.push`` (entity ``N`` is the
    target) with :func:`contact_force` of the offset ``pos_i - pos_j``. Frozen agents exert and receive
    nothing (a frozen agent's own force is never used: it does not move).

    Args:
        pos: ``(2, N, B)``; target: ``(2, B)``; alive: ``(N, B)``; actions: ``(2, N, B)``.
    """
    xp = p.backend.xp
    k = p.push_valid.shape[0]
    bodies = xp.concat([pos, target[:, None, :]], axis=1)  # (2, N + 1, B)
    delta = pos[:, None] - partners(xp, bodies, p.push, k)  # (2, K, N, B)
    force = xp.clip(actions, p.lit.minus_one, p.lit.one) * p.max_force
    push = partner_forces(p, delta, alive)
    return force if push is None else force + push


def partner_forces(p: Params, delta: Array, alive: Array) -> Array | None:
    """``(2, N, B)`` each agent's sum of :func:`contact_force` over its partners of ``Params.push``, or
    ``None`` where no pair is close enough to push (every force is then exactly 0).

    Args:
        delta: ``(2, K, N, B)`` offsets from each partner; alive: ``(N, B)`` agents in play (a pair
            pushes when both are; ``Params.push_valid`` says which entries are real partners).

    On the CPU the force is evaluated only for the pairs in play closer than ``Params.push_reach_sq``
    (most pairs of agents are far apart, and their force is exactly 0), with the same values and the
    same sums (up to the sign of a zero sum), and which pairs are in play is looked up for the close
    ones alone; on a GPU every pair is evaluated, which needs no round trip to the host.
    """
    xp = p.backend.xp
    k = p.push_valid.shape[0]
    # Both agents in play (the target always is: Params.push_alive names the agent itself in its place).
    if p.backend.on_gpu:
        on = xp.logical_and(alive & partners(xp, alive, p.push_alive, k), p.push_valid)
        return ordered_sum(contact_force(p, delta, norm(xp, delta), p.push_dist, on), axis=1)
    square = delta * delta
    # (push_reach_sq is -inf for the padding entries of the table: they are never near.)
    near = xp.reshape(xp.less(square[0] + square[1], p.push_reach_sq), (-1,))
    (j,) = xp.nonzero(near)  # flat (K, N, B) indices, in order
    if j.shape[0]:  # of those, the pairs in play (most steps of few worlds have no pair near)
        j = j[xp.take(xp.reshape(alive & partners(xp, alive, p.push_alive, k), (-1,)), j)]
    if not j.shape[0]:
        return None
    d = xp.take(xp.reshape(delta, (2, -1)), j, axis=1)
    dist_min = xp.take(xp.reshape(p.push_dist, (-1,)), j // alive.shape[-1])
    f = contact_force(p, d, norm(xp, d), dist_min, True)  # (2, J)
    # Each agent's sum over its partners: j runs k-major, so an agent's terms come in partner order,
    # and added from 0 one after the other they are ordered_sum's over all K (the far pairs' terms are
    # 0), but for the sign of a zero sum: +0 here where every partner is near and pushes with -0.
    agents = delta.shape[2] * delta.shape[3]  # N * B
    at = j % agents
    push = p.backend.sum_at(xp.concat([at, at + agents]), xp.reshape(f, (-1,)), 2 * agents)
    return xp.reshape(push, delta.shape[:1] + delta.shape[2:])


def integrate(p: Params, pos: Array, vel: Array, force: Array, alive: Array) -> tuple[Array, Array]:
    """One semi-implicit Euler step with MPE's damping and speed clipping; frozen agents stay put.

    Args:
        pos, vel, force: ``(2, N, B)``; alive: ``(N, B)``.

    Returns:
        The new ``(2, N, B)`` positions, and the new velocities of the live agents (the frozen agents'
        entries are meaningless: :func:`step` gives every frozen agent zero velocity).
    """
    xp, k = p.backend.xp, p.lit
    new_vel = vel * k.keep + force * p.inv_mass_dt  # (keep: 1 - damping)
    # |v| clipped to max_speed: v * max_speed / |v| above the limit, v * 1.0 (exactly v) within it.
    new_vel = new_vel * (p.max_speed / xp.maximum(norm(xp, new_vel), p.max_speed))
    return xp.where(alive, pos + new_vel * k.dt, pos), new_vel


class Touch:
    """Post-step distances over the pairs that can score or crash (``Params.touch``).

    Attributes:
        dist: ``(M, N, B)`` distance from agent ``i`` to its ``m``-th touch partner.
        live: ``(M, N, B)`` both agents alive at the start of the step (a padding entry of the table
            never touches: its ``Params.touch_dist`` is ``-inf``).
        opponent: ``(M, N, B)`` partners that are opponents alive at the start of the step.
    """

    def __init__(self, p: Params, pos: Array, alive: Array) -> None:
        xp = p.backend.xp
        m = p.touch_valid.shape[0]
        other_alive = partners(xp, alive, p.touch, m)
        self.dist = norm(xp, pos[:, None] - partners(xp, pos, p.touch, m))
        self.live = alive & other_alive
        self.opponent = xp.logical_and(p.touch_opponent, other_alive)


def detect_events(p: Params, touch: Touch, target_dist: Array, alive: Array) -> Events:
    """Contacts and their consequences after the step, among the agents ``alive`` at its start.

    Args:
        touch: the post-step distances of the pairs that score or crash.
        target_dist: ``(N, B)`` distances to the target.
        alive: ``(N, B)`` agents alive at the start of the step.

    Returns:
        The events world-last: ``(N, B)`` flags and ``(N, N, B)`` contacts.
    """
    xp = p.backend.xp
    touching = xp.less(touch.dist, p.touch_dist) & touch.live
    # The consequences in one reduction: touching a partner that crashes the agent, an attacker touching
    # an opponent (intercepted), a defender touching one (Params.touch_consequences).
    crashed, intercepted, defender_hit = xp.any(xp.logical_and(touching, p.touch_consequences), axis=1)
    return Events(
        contacts=lambda: contact_matrix(p, touching),
        collisions=lambda: xp.sum(touching, axis=0),
        crashed=crashed,
        hit_target=alive & xp.less(target_dist, p.hit_radius),  # (-inf for defenders: they never hit)
        intercepted=intercepted,
        defender_hit=defender_hit,
    )


def contact_matrix(p: Params, touching: Array) -> Array:
    """``(N, N, B)`` contacts from the ``(M, N, B)`` touching pairs of the touch table (its entries are
    the pairs that score or crash, so every touching pair is a contact)."""
    xp = p.backend.xp
    n, b = touching.shape[1:]
    contacts = xp.zeros((n, n, b), dtype=xp.bool, device=p.backend.device)
    contacts[p.touch_row, p.touch] = xp.reshape(touching, (-1, b))
    return contacts


def rewards(
    p: Params, touch: Touch, target_dist: Array, alive: Array, events: Events, target_hit: Array
) -> Array:
    """The paper's equations (5), (6) and (7): ``(N, B)`` rewards, 0 for agents frozen before the step.

    ``j`` runs over the opponents alive at the start of the step; a minimum or sum over no live
    opponent contributes 0; each collision term is paid once per step. Defenders are the agents
    ``[:n_defenders]``, attackers the rest; ``target_hit`` ``(B,)`` says whether an attacker hit the
    target (``any`` of ``events.hit_target``).
    """
    xp, c, k = p.backend.xp, p.config, p.lit
    d, a = slice(0, c.n_defenders), slice(c.n_defenders, None)
    # Attackers: -d(i, target) + min_j d(i, defender_j) + hit bonus - interception penalty (below).
    to_def = xp.min(xp.where(touch.opponent[:, a], touch.dist[:, a], k.inf), axis=0)
    r_att = (
        xp.where(xp.less(to_def, k.inf), to_def, k.zero)
        - target_dist[a]
        + xp.where(events.hit_target[a], k.target_hit_reward, k.zero)
    )
    # Defenders: min_j d(target, attacker_j) - target penalty - sum_j d(i, attacker_j) - collision (below).
    nearest = xp.min(xp.where(alive[a], target_dist[a], k.inf), axis=0)
    r_def = (
        xp.where(xp.less(nearest, k.inf), nearest, k.zero)
        - xp.where(target_hit, k.defender_target_penalty, k.zero)
        - ordered_sum(xp.where(touch.opponent[:, d], touch.dist[:, d], k.zero), axis=0)
    )
    # The collision term of both teams at once: an agent touching an opponent pays its team's penalty
    # (``Params.collision_penalty``: the interception penalty of attackers, the defenders' own).
    touched = events.intercepted | events.defender_hit
    r = xp.concat([r_def, r_att], axis=0) - xp.where(touched, p.collision_penalty, k.zero)
    r = xp.where(alive, r, k.zero)  # 0 for the agents frozen before the step
    if c.shared_defender_reward:  # eq. (7): the mean over the defenders alive at the start
        n_live = xp.sum(alive[d], axis=0, dtype=p.backend.float_dtype)  # an exact count
        mean = ordered_sum(r[d], axis=0) / xp.maximum(n_live, k.one)  # (the frozen ones' 0s add nothing)
        r = xp.where(xp.logical_and(p.is_defender, alive), mean, r)
    return r


def outcome(p: Params, target_hit: Array, defeated: Array, steps: Array) -> Array:
    """``(B,)`` int8 outcome codes from ``(B,)`` flags: an attacker hit the target, no attacker is alive
    after the step's crashes; ``steps`` counts the step."""
    xp, k = p.backend.xp, p.lit
    code = xp.where(xp.greater_equal(steps, k.max_cycles), k.timeout, k.running)  # (int8 codes, Params.lit)
    code = xp.where(defeated, k.defenders_win, code)
    return xp.where(target_hit, k.attackers_win, code)


def step(p: Params, s: State, actions: Array) -> tuple[State, StepResult]:
    """One step of every world of ``s`` (all running) with ``(B, N, 2)`` finite actions.

    Returns:
        The new state and the step's results (world-major, like the state).
    """
    be, xp = p.backend, p.backend.xp
    wl = be.world_last  # (B, N, 2) <-> (2, N, B)
    pos, vel = be.worlds_inner(wl(s.pos)), be.worlds_inner(wl(s.vel))
    alive, target = be.worlds_inner(wl(s.alive)), be.worlds_inner(wl(s.target))
    force = forces(p, pos, target, alive, wl(actions))
    pos1, vel1 = integrate(p, pos, vel, force, alive)

    touch = Touch(p, pos1, alive)
    rel = pos1 - target[:, None, :]  # (2, N, B) offsets from the target: distances and observations
    target_dist = norm(xp, rel)
    ev = detect_events(p, touch, target_dist, alive)
    target_hit = xp.any(ev.hit_target, axis=0)
    rew = rewards(p, touch, target_dist, alive, ev, target_hit)
    alive1 = alive ^ ev.crashed  # (only agents alive at the start crash)
    vel1 = xp.where(alive1, vel1, p.lit.zero)  # frozen agents, those that crash now too, stand still
    steps1 = s.steps + p.lit.one_step
    defeated = ~xp.any(alive1[p.config.n_defenders :], axis=0)
    code = outcome(p, target_hit, defeated, steps1)

    won = target_hit | defeated  # the codes ATTACKERS_WIN and DEFENDERS_WIN
    terminated = alive & (ev.crashed | won)
    truncated = alive1 & xp.equal(code, p.lit.timeout)  # a timeout is no win: the live agents not crashed
    new = State(
        pos=wl(pos1),
        vel=wl(vel1),
        alive=wl(alive1),
        target=s.target,
        steps=steps1,
        outcome=code,
    )
    events = Events(
        contacts=lambda: xp.permute_dims(ev.contacts, (2, 0, 1)),
        collisions=lambda: wl(ev.collisions),
        crashed=wl(ev.crashed),
        hit_target=wl(ev.hit_target),
        intercepted=wl(ev.intercepted),
        defender_hit=wl(ev.defender_hit),
    )
    result = StepResult(
        obs=observation_rows(p, rel, vel1, alive1, new.alive),
        rewards=wl(rew),
        terminated=wl(terminated),
        truncated=wl(truncated),
        acted=s.alive,
        events=events,
        outcome=code,
    )
    return new, result


__all__ = [
    "RUNNING",
    "Touch",
    "contact_force",
    "contact_matrix",
    "detect_events",
    "forces",
    "integrate",
    "norm",
    "ordered_sum",
    "outcome",
    "partner_forces",
    "partners",
    "rewards",
    "softplus_where",
    "step",
    "world_last",
]
