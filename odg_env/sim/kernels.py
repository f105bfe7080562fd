"""The game's rules, once: dynamics, contacts, crashes, rewards and the episode end, as pure kernels.

Every function here is a pure function of arrays with a leading world axis ``B`` (positions
``(B, N, 2)``, masks ``(B, N)``, pairwise terms ``(B, N, N)`` broadcasts) and of the config's derived
:class:`~odg_env.sim.state.Params`. They are written against the Python array API standard, so the
same source runs on numpy and on torch (:mod:`odg_env.sim.backend`); ``xp`` always comes from the
params. :func:`step` chains them in the order of the game's documentation (:mod:`odg_env.envs`):

1. ``force = clip(action, -1, 1) * max_force`` for each live agent;
2. plus the MPE soft contact force between live agents of a pair kind that does not crash and between
   the agents that bounce off the target, at the positions *before* the step;
3. ``v <- v (1 - damping) + force / mass * dt``, ``|v|`` clipped to ``max_speed``; ``p <- p + v dt``;
4. contacts, crashes, target hits and rewards at the positions *after* the step, among the agents
   alive at its start; crashed agents freeze (``"freeze"`` mode) with zero velocity;
5. the outcome: a target hit wins for the attackers, else no live attacker wins for the defenders,
   else ``max_cycles`` steps is a timeout;
6. the observations of the new state (:mod:`odg_env.sim.observations`).

The per-agent reference implementation in ``tests/reference.py``, written from the documentation
alone, is the independent check of these kernels (``tests/test_parity.py``).
"""

from __future__ import annotations

import math
from typing import Any

from odg_env.sim.backend import Array
from odg_env.sim.observations import observe
from odg_env.sim.state import (
    ATTACKERS_WIN,
    DEFENDERS_WIN,
    RUNNING,
    TIMEOUT,
    Events,
    Params,
    State,
    StepResult,
)

#: ``logaddexp(0, x)`` is exactly 0 for ``x`` below this: ``exp(x)`` underflows to zero in float64
#: below ``log(2**-1075) = -745.13`` (float32 underflows earlier, and is exactly 0 there too).
UNDERFLOW = -745.2

#: Above this many pair terms, the softplus is evaluated only where it is non-zero.
_SPARSE_SOFTPLUS = 4096


def norm(xp: Any, v: Array) -> Array:
    """Euclidean norm over the last axis of length 2."""
    return xp.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])


def partners(xp: Any, x: Array, table: Array, width: int) -> Array:
    """``x[:, table]`` reshaped to ``(B, N, width, ...)``: each agent's partners' rows of ``(B, M, ...)`` ``x``."""
    taken = xp.take(x, table, axis=1)
    return xp.reshape(taken, (x.shape[0], -1, width, *x.shape[2:]))


def softplus_where(xp: Any, x: Array, on: Array) -> Array:
    """``log(1 + exp(x))`` where ``on``, ``0`` elsewhere.

    On large arrays only the elements where it is non-zero are evaluated (most pairs of agents are far
    apart, where it underflows to exactly 0); the values are the same either way.
    """
    need = on & (x > UNDERFLOW)
    if math.prod(x.shape) <= _SPARSE_SOFTPLUS:
        return xp.where(need, xp.logaddexp(xp.zeros_like(x), x), 0.0)
    out = xp.zeros_like(x)
    picked = x[need]
    out[need] = xp.logaddexp(xp.zeros_like(picked), picked)
    return out


def contact_force(p: Params, delta: Array, dist: Array, dist_min: Array, on: Array) -> Array:
    """MPE's soft contact force ``k * delta / |delta| * softplus((dist_min - |delta|) / margin) * margin``.

    Args:
        delta: ``(..., 2)`` offsets pointing away from the other body; dist: ``(...)`` their norms.
        dist_min: touching distance, broadcast against ``dist``.
        on: where the force acts (elsewhere it is exactly 0; so is it for two bodies at one centre).

    Returns:
        ``(..., 2)`` forces.
    """
    xp = p.backend.xp
    c = p.config
    penetration = softplus_where(xp, (dist_min - dist) / c.contact_margin, on) * c.contact_margin
    scale = c.contact_force * penetration / xp.where(dist > 0.0, dist, xp.inf)
    return delta * scale[..., None]


def forces(p: Params, s: State, actions: Array, alive: Array) -> Array:
    """``(B, N, 2)`` net force on every agent: its action plus the soft contacts at the state ``s``.

    Agent ``i`` is pushed by each live soft partner ``j`` (``Params.push``; the target is entity ``N``)
    with :func:`contact_force` of the offset ``pos_i - pos_j``. Frozen agents exert and receive nothing
    (a frozen agent's own force is never used: it does not move).
    """
    xp = p.backend.xp
    b, n = alive.shape
    k = p.push_valid.shape[1]
    bodies = xp.concat([s.pos, s.target[:, None, :]], axis=1)  # (B, N + 1, 2)
    in_play = xp.concat([alive, xp.ones((b, 1), dtype=xp.bool, device=p.backend.device)], axis=1)
    delta = s.pos[:, :, None, :] - partners(xp, bodies, p.push, k)  # (B, N, K, 2)
    on = p.push_valid & alive[:, :, None] & partners(xp, in_play, p.push, k)
    push = contact_force(p, delta, norm(xp, delta), p.push_dist, on)
    return xp.clip(actions, -1.0, 1.0) * p.max_force + xp.sum(push, axis=2)


def integrate(p: Params, s: State, force: Array, alive: Array) -> tuple[Array, Array]:
    """One semi-implicit Euler step with MPE's damping and speed clipping; frozen agents stay put.

    Returns:
        The new ``(B, N, 2)`` positions and velocities.
    """
    xp = p.backend.xp
    c = p.config
    vel = s.vel * (1.0 - c.damping) + force * p.inv_mass_dt
    speed = norm(xp, vel)
    vel = vel * xp.clip(p.max_speed / xp.where(speed > 0.0, speed, xp.inf), max=1.0)[..., None]
    live = alive[..., None]
    pos = xp.where(live, s.pos + vel * c.dt, s.pos)
    return pos, xp.where(live, vel, s.vel)


class Touch:
    """Agent-agent distances after the step over the pairs that can score or crash (``Params.touch``).

    Attributes:
        dist: ``(B, N, M)`` distance from agent ``i`` to its ``m``-th touch partner.
        live: ``(B, N, M)`` the partner is a real one and both were alive at the start of the step.
        opponent: ``(B, N, M)`` live entries that are opponents.
    """

    def __init__(self, p: Params, pos: Array, alive: Array) -> None:
        xp = p.backend.xp
        m = p.touch_valid.shape[1]
        other_alive = partners(xp, alive, p.touch, m)
        self.dist = norm(xp, pos[:, :, None, :] - partners(xp, pos, p.touch, m))
        self.live = p.touch_valid & alive[:, :, None] & other_alive
        self.opponent = p.touch_opponent & other_alive


def detect_events(p: Params, touch: Touch, target_dist: Array, alive: Array) -> Events:
    """Contacts and their consequences after the step, among the agents ``alive`` at its start.

    Args:
        touch: the post-step distances of the pairs that score or crash.
        target_dist: ``(B, N)`` distances to the target.
        alive: ``(B, N)`` agents alive at the start of the step.
    """
    xp = p.backend.xp
    b, n = alive.shape
    touching = (touch.dist < p.touch_dist) & touch.live
    duel = touching & p.touch_opponent
    crash = touching & p.touch_crash
    crashed = xp.any(crash, axis=2) if p.config.freeze else xp.zeros_like(alive)
    hit_any = xp.any(duel, axis=2)
    contacts = xp.zeros((b, n, n), dtype=xp.bool, device=p.backend.device)
    contacts[:, p.touch_row, p.touch] = xp.reshape(duel | crash, (b, -1))
    return Events(
        contacts=contacts,
        crashed=crashed,
        hit_target=alive & p.is_attacker & (target_dist < p.hit_radius),
        intercepted=hit_any & p.is_attacker,
        defender_hit=hit_any & ~p.is_attacker,
    )


def rewards(p: Params, touch: Touch, target_dist: Array, alive: Array, events: Events) -> Array:
    """The paper's equations (5), (6) and (7): ``(B, N)`` rewards, 0 for agents frozen before the step.

    ``j`` runs over the opponents alive at the start of the step; a minimum or sum over no live
    opponent contributes 0; each collision term is paid once per step.
    """
    xp = p.backend.xp
    c = p.config
    fdt = p.backend.float_dtype
    is_att = p.is_attacker
    # Attackers: -d(i, target) + min_j d(i, defender_j) + hit bonus - interception penalty.
    to_def = xp.min(xp.where(touch.opponent, touch.dist, xp.inf), axis=2)
    to_def = xp.where(to_def < xp.inf, to_def, 0.0)
    r_att = (
        to_def
        - target_dist
        + c.target_hit_reward * xp.astype(events.hit_target, fdt)
        - c.intercept_penalty * xp.astype(events.intercepted, fdt)
    )
    # Defenders: min_j d(target, attacker_j) - target penalty - sum_j d(i, attacker_j) - collision.
    nearest = xp.min(xp.where(alive & is_att, target_dist, xp.inf), axis=1, keepdims=True)
    nearest = xp.where(nearest < xp.inf, nearest, 0.0)
    any_hit = xp.any(events.hit_target, axis=1, keepdims=True)
    r_def = (
        nearest
        - c.defender_target_penalty * xp.astype(any_hit, fdt)
        - xp.sum(xp.where(touch.opponent, touch.dist, 0.0), axis=2)
        - c.defender_collision_penalty * xp.astype(events.defender_hit, fdt)
    )
    if c.shared_defender_reward:
        def0 = alive & ~is_att
        n_def = xp.sum(xp.astype(def0, fdt), axis=1, keepdims=True)
        total = xp.sum(xp.where(def0, r_def, 0.0), axis=1, keepdims=True)
        r_def = xp.broadcast_to(total / xp.clip(n_def, min=1.0), r_def.shape)
    return xp.where(alive, xp.where(is_att, r_att, r_def), 0.0)


def outcome(p: Params, events: Events, alive: Array, steps: Array) -> Array:
    """``(B,)`` int8 outcome codes after a step; ``alive`` is after its crashes, ``steps`` counts it."""
    xp = p.backend.xp
    code = xp.where(steps >= p.config.max_cycles, TIMEOUT, RUNNING)
    code = xp.where(xp.any(alive & p.is_attacker, axis=1), code, DEFENDERS_WIN)
    code = xp.where(xp.any(events.hit_target, axis=1), ATTACKERS_WIN, code)
    return xp.astype(code, xp.int8)


def step(p: Params, s: State, actions: Array) -> tuple[State, StepResult]:
    """One step of every world of ``s`` (all running), with ``(B, N, 2)`` finite actions.

    Returns:
        The new state and the step's results.
    """
    xp = p.backend.xp
    alive0 = s.alive
    pos1, vel1 = integrate(p, s, forces(p, s, actions, alive0), alive0)

    touch = Touch(p, pos1, alive0)
    target_dist = norm(xp, pos1 - s.target[:, None, :])
    events = detect_events(p, touch, target_dist, alive0)
    rew = rewards(p, touch, target_dist, alive0, events)
    alive1 = alive0 & ~events.crashed
    vel1 = xp.where(events.crashed[..., None], 0.0, vel1)
    steps1 = s.steps + 1
    code = outcome(p, events, alive1, steps1)

    won = (code == ATTACKERS_WIN) | (code == DEFENDERS_WIN)
    terminated = alive0 & (events.crashed | won[:, None])
    truncated = alive0 & ~terminated & (code == TIMEOUT)[:, None]
    new = State(pos=pos1, vel=vel1, alive=alive1, target=s.target, steps=steps1, outcome=code)
    result = StepResult(
        obs=observe(p, new),
        rewards=rew,
        terminated=terminated,
        truncated=truncated,
        acted=alive0,
        events=events,
        outcome=code,
    )
    return new, result


__all__ = [
    "RUNNING",
    "Touch",
    "contact_force",
    "detect_events",
    "forces",
    "integrate",
    "norm",
    "outcome",
    "partners",
    "rewards",
    "softplus_where",
    "step",
]
