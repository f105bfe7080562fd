"""The simulator's data: the :class:`State` of ``B`` worlds, the config's derived :class:`Params`, and
what one step returns (:class:`StepResult`, :class:`Events`).

Every array has a leading world axis ``B`` and, per agent, the global agent order (defenders, then
attackers). The arrays belong to one backend (:mod:`odg_env.sim.backend`): numpy arrays, or torch
tensors on one device.

Room for what comes next, by design:

* per-agent constants: :class:`Params` holds radius, mass, force and speed limits and the team of each
  agent, not of each team, so agents of several types are a change of :meth:`Params.build` only;
* reinforcements: ``State.alive`` is the one mask of agents in play that every kernel reads; a maximum
  roster with agents joining mid-episode adds a ``present`` mask beside it and ANDs the two where the
  kernels read ``alive``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from odg_env.config import ODGConfig
from odg_env.sim.backend import Array, Backend

#: Outcome codes of a world, ``OUTCOMES[code]`` is its name.
RUNNING, ATTACKERS_WIN, DEFENDERS_WIN, TIMEOUT = 0, 1, 2, 3
OUTCOMES: tuple[str, ...] = ("running", "attackers_win", "defenders_win", "timeout")

DEFENDER, ATTACKER = 0, 1

#: The contact softplus is taken as 0 below this argument, where it is below ``exp(-50) = 2e-22``: two
#: bodies more than 50 contact margins apart (0.05 with MPE's margin) push each other with a force
#: under ``1e-20``, which moves nothing in a float64 episode and lets the kernel skip the far pairs.
SOFTPLUS_CUTOFF = -50.0


@dataclass(frozen=True)
class State:
    """The state of ``B`` worlds (immutable: a step returns a new one).

    Attributes:
        pos: ``(B, N, 2)`` absolute positions.
        vel: ``(B, N, 2)`` velocities.
        alive: ``(B, N)`` bool, false for frozen (crashed) agents.
        target: ``(B, 2)`` target positions.
        steps: ``(B,)`` int64, steps taken this episode.
        outcome: ``(B,)`` int8 outcome codes (:data:`OUTCOMES`), ``RUNNING`` while a world runs.
    """

    pos: Array
    vel: Array
    alive: Array
    target: Array
    steps: Array
    outcome: Array

    def __init__(
        self, pos: Array, vel: Array, alive: Array, target: Array, steps: Array, outcome: Array
    ) -> None:
        # (The generated __init__ of a frozen dataclass sets each field through object.__setattr__, a
        # large part of a one-world step's bookkeeping; the fields go into the instance dict at once.)
        self.__dict__.update(pos=pos, vel=vel, alive=alive, target=target, steps=steps, outcome=outcome)


class Events:
    """What happened in one step, per world.

    Attributes:
        contacts: ``(B, N, N)`` symmetric; pairs of agents alive at the start of the step that touch
            after it and either crash together or score a collision reward (defender-attacker pairs).
            Built on first use (most callers never read it), then kept.
        crashed: ``(B, N)`` agents that crashed this step (always false in ``"continue"`` mode).
        hit_target: ``(B, N)`` attackers that touch the target after the step.
        intercepted: ``(B, N)`` attackers touching at least one defender.
        defender_hit: ``(B, N)`` defenders touching at least one attacker.
        collisions: ``(B, N)`` int64, each agent's number of contacts (the row sums of ``contacts``;
            not one of the fields below). Built on first use, then kept.

    ``contacts`` and ``collisions`` may be given as arrays or as functions of no arguments that return
    them (``collisions`` by default from ``contacts``). Events unpack, index and iterate as the named
    tuple ``(contacts, crashed, hit_target, intercepted, defender_hit)`` they were.
    """

    __slots__ = ("_collisions", "_contacts", "crashed", "defender_hit", "hit_target", "intercepted")
    _fields = ("contacts", "crashed", "hit_target", "intercepted", "defender_hit")

    def __init__(
        self,
        contacts: Array | Callable[[], Array],
        crashed: Array,
        hit_target: Array,
        intercepted: Array,
        defender_hit: Array,
        collisions: Array | Callable[[], Array] | None = None,
    ) -> None:
        self._contacts = contacts
        self._collisions = collisions
        self.crashed = crashed
        self.hit_target = hit_target
        self.intercepted = intercepted
        self.defender_hit = defender_hit

    @property
    def contacts(self) -> Array:
        c = self._contacts
        if callable(c):  # arrays are not callable: a builder, run once
            c = self._contacts = c()
        return c

    @property
    def collisions(self) -> Array:
        c = self._collisions
        if c is None:
            c = self._collisions = self.contacts.sum(2)  # (numpy and torch: int64 counts)
        elif callable(c):
            c = self._collisions = c()
        return c

    def _asdict(self) -> dict[str, Array]:
        return {k: getattr(self, k) for k in self._fields}

    # Iterable, indexable and sized like the named tuple it was (in ``_fields`` order).
    def __iter__(self) -> Iterator[Array]:
        return (getattr(self, k) for k in self._fields)

    def __getitem__(self, index: int | slice) -> Any:
        if isinstance(index, slice):
            return tuple(getattr(self, k) for k in self._fields[index])
        return getattr(self, self._fields[index])

    def __len__(self) -> int:
        return len(self._fields)

    def __repr__(self) -> str:
        return "Events(" + ", ".join(f"{k}={v!r}" for k, v in self._asdict().items()) + ")"


class StepResult(NamedTuple):
    """Everything one step returns, as arrays of the simulator's backend.

    Attributes:
        obs: ``(B, N, obs_dim)`` float32 observations after the step.
        rewards: ``(B, N)`` rewards; 0 for agents frozen before the step.
        terminated: ``(B, N)`` agents that crashed or whose world ended by a win this step.
        truncated: ``(B, N)`` agents whose world hit ``max_cycles`` this step without a win.
        acted: ``(B, N)`` agents alive at the start of the step (those the step concerned).
        events: contacts, crashes and target hits of this step.
        outcome: ``(B,)`` int8 outcome codes (:data:`OUTCOMES`); ``RUNNING`` while running.
    """

    obs: Array
    rewards: Array
    terminated: Array
    truncated: Array
    acted: Array
    events: Events
    outcome: Array


def observation_order(n_defenders: int, n_attackers: int) -> np.ndarray:
    """``(N, N - 1)`` global indices of the other agents in agent ``i``'s observation.

    Teammates in index order (skipping ``i``), then opponents in index order.
    """
    defenders = list(range(n_defenders))
    attackers = list(range(n_defenders, n_defenders + n_attackers))
    rows = []
    for i in defenders + attackers:
        mates, foes = (defenders, attackers) if i < n_defenders else (attackers, defenders)
        rows.append([j for j in mates if j != i] + foes)
    return np.asarray(rows, dtype=np.int64).reshape(n_defenders + n_attackers, -1)


def partner_table(allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(N, K)`` partner indices and validity of each row of an ``(N, M)`` bool relation.

    Row ``i`` lists, in ascending order, the ``j`` with ``allowed[i, j]``, padded to the longest row
    (``K >= 1``) with ``i`` itself, marked invalid. (:class:`Params` stores the tables transposed,
    ``(K, N)``, partner axis first, as the agent-major kernels use them.)
    """
    n = allowed.shape[0]
    rows = [np.flatnonzero(allowed[i]).tolist() for i in range(n)]
    width = max(1, max((len(r) for r in rows), default=0))
    index = np.array([r + [i] * (width - len(r)) for i, r in enumerate(rows)], dtype=np.int64)
    valid = np.array([[True] * len(r) + [False] * (width - len(r)) for r in rows], dtype=bool)
    return index.reshape(n, width), valid.reshape(n, width)


class Literals(NamedTuple):
    """The numbers the kernels write literally, as 0-d arrays of the backend (:attr:`Params.lit`).

    numpy converts a Python number into an array for every operation it takes part in, about a quarter
    of the cost of an operation on the few values of one world; a 0-d array of the operation's dtype
    it takes as it is, with the same result (and so does torch). Floats are in the state's float dtype,
    ``max_cycles`` and ``one_step`` int64 like the step counters, the outcome codes int8.

    Attributes:
        zero, one, minus_one, inf: ``0``, ``1``, ``-1`` and infinity.
        keep: ``1 - damping``, the fraction of the velocity kept from one step to the next.
        dt, contact_margin, contact_force, target_hit_reward, defender_target_penalty: the config's.
        softplus_cutoff: :data:`SOFTPLUS_CUTOFF`.
        max_cycles: the config's; one_step: ``1``.
        running, attackers_win, defenders_win, timeout: the outcome codes (:data:`OUTCOMES`).
    """

    zero: Array
    one: Array
    minus_one: Array
    inf: Array
    keep: Array
    dt: Array
    contact_margin: Array
    contact_force: Array
    softplus_cutoff: Array
    target_hit_reward: Array
    defender_target_penalty: Array
    max_cycles: Array
    one_step: Array
    running: Array
    attackers_win: Array
    defenders_win: Array
    timeout: Array

    @classmethod
    def build(cls, c: ODGConfig, backend: Backend) -> Literals:
        xp = backend.xp
        floats = [0.0, 1.0, -1.0, np.inf, 1.0 - c.damping, c.dt, c.contact_margin, c.contact_force,
                  SOFTPLUS_CUTOFF, c.target_hit_reward, c.defender_target_penalty]  # fmt: skip
        return cls(
            *(backend.asarray(float(v)) for v in floats),
            *(backend.asarray(v, dtype=xp.int64) for v in (c.max_cycles, 1)),
            *(backend.asarray(v, dtype=xp.int8) for v in (RUNNING, ATTACKERS_WIN, DEFENDERS_WIN, TIMEOUT)),
        )


@dataclass(frozen=True)
class Params:
    """The config's derived constants, as arrays of one backend, built once by :meth:`build`.

    Every field of the game is stored once, in :attr:`config`; the arrays here are derived from it
    (:attr:`lit` holds the scalars the kernels compute with, as 0-d arrays).

    Pairwise rules run over *partner tables* rather than all ``N x N`` pairs: row ``i`` of a table
    lists the bodies agent ``i`` can interact with in one way (padded, with a validity mask), so the
    work is proportional to the pairs that matter. Entity ``N`` is the target. Per-agent arrays are
    shaped to broadcast against the kernels' world-last ``(N, B)`` and ``(2, N, B)`` arrays, partner
    tables against ``(K, N, B)``.

    Attributes:
        config: The game.
        backend: Namespace, device and float dtype of every array here and of the state.
        team: ``(N,)`` 0 for defenders, 1 for attackers (host numpy, for the adapters).
        radius: ``(N,)`` agent radii (host numpy, for spawning and rendering).
        is_defender: ``(N, 1)`` bool, the agents ``[:n_defenders]``.
        inv_mass_dt: ``(N, 1)`` ``dt / mass``.
        max_force: ``(N, 1)`` force of an action of magnitude 1 on one axis.
        max_speed: ``(N, 1)`` speed limit.
        hit_radius: ``(N, 1)`` an attacker's hitting distance, its radius plus the target's; ``-inf``
            for defenders (they never hit the target).
        collision_penalty: ``(N, 1)`` the penalty of touching an opponent (the interception penalty for
            attackers, the defender collision penalty for defenders).
        push: ``(K * N,)`` the soft-contact partners of each agent (other agents of a pair kind that
            does not crash; the target, entity ``N``, for the agents that bounce off it): entry
            ``k * N + i`` is agent ``i``'s ``k``-th partner.
        push_alive: ``(K * N,)`` like ``push`` with the target replaced by the agent itself (whose
            ``alive`` is the pair's: the target is always in play).
        push_valid: ``(K, N, 1)`` which entries of ``push`` are real partners.
        push_dist: ``(K, N, 1)`` touching distance of each partner (sum of radii).
        push_reach_sq: ``(K, N, 1)`` a bound on the squared distance within which a partner can push
            (``push_dist`` plus ``-SOFTPLUS_CUTOFF`` contact margins, with 0.1% to spare for rounding):
            every pair farther apart exerts exactly no force. ``-inf`` for the padding entries.
        touch: ``(M * N,)`` the agents each agent can touch in a contact that scores or crashes
            (opponents, and teammates of a crashing pair kind), laid out like ``push``.
        touch_valid: ``(M, N, 1)`` real entries of ``touch``.
        touch_dist: ``(M, N, 1)`` touching distances; ``-inf`` for the padding entries (never touching).
        touch_opponent: ``(M, N, 1)`` entries that are opponents (their contacts score).
        touch_crash: ``(M, N, 1)`` entries whose contact crashes both agents (in ``"freeze"`` mode).
        touch_consequences: ``(3, M, N, 1)`` the entries whose contact crashes the agent (``touch_crash``
            in ``"freeze"`` mode, none in ``"continue"`` mode), the opponents of an attacker (its
            interceptions), the opponents of a defender (its hits): ``touch_opponent`` split by team.
        touch_row: ``(M * N,)`` the agent of each entry of ``touch`` (to lay contacts out as ``N x N``).
        obs_order: ``(N * (N - 1),)`` int64, the rows of :func:`observation_order` laid end to end.
        obs_columns: ``(N * (N + 1),)`` int64, for each agent the rows of ``rel | vel | seen`` (``3 N``
            rows of 2) its observation is made of: its own ``rel`` and ``vel``, then ``seen`` of the
            others in :func:`observation_order`.
        sentinel: ``(2, 1, 1)`` the observed relative position of a frozen agent, in the float dtype
            (the observations round it to float32 once, like every other value).
        lit: The numbers the kernels use, as 0-d arrays (:class:`Literals`).
    """

    config: ODGConfig
    backend: Backend
    team: np.ndarray
    radius: np.ndarray
    is_defender: Array
    inv_mass_dt: Array
    max_force: Array
    max_speed: Array
    hit_radius: Array
    collision_penalty: Array
    push: Array
    push_alive: Array
    push_valid: Array
    push_dist: Array
    push_reach_sq: Array
    touch: Array
    touch_valid: Array
    touch_dist: Array
    touch_opponent: Array
    touch_crash: Array
    touch_consequences: Array
    touch_row: Array
    obs_order: Array
    obs_columns: Array
    sentinel: Array
    lit: Literals

    @classmethod
    def build(cls, config: ODGConfig, backend: Backend) -> Params:
        """Derive every constant of ``config`` on ``backend``."""
        c = config
        nd, na = c.n_defenders, c.n_attackers
        n = nd + na
        team = np.array([DEFENDER] * nd + [ATTACKER] * na, dtype=np.int8)
        is_att = team == ATTACKER

        def per_agent(pair: Any) -> np.ndarray:
            d, a = pair
            return np.where(is_att, float(a), float(d))

        radius = per_agent(c.agent_radius)
        same = team[:, None] == team[None, :]
        off_diag = ~np.eye(n, dtype=bool)
        opponents = ~same
        crash = np.zeros((n, n), dtype=bool)
        if "defender-attacker" in c.crash_pairs:
            crash |= opponents
        if "defender-defender" in c.crash_pairs:
            crash |= same & ~is_att[:, None]
        if "attacker-attacker" in c.crash_pairs:
            crash |= same & is_att[:, None]
        crash &= off_diag
        # Crashing pairs never push each other: in "freeze" mode they crash, in "continue" mode they
        # pass through each other (the agents "run normally" after the collision), so the two modes
        # share one physics and differ only in the freezing.
        soft = off_diag & ~crash
        # Soft partners: agents, then the target (entity n) for the agents that bounce off it.
        bounce = ~is_att & c.target_collides
        push_rel = np.concatenate([soft, bounce[:, None]], axis=1)
        push, push_valid = partner_table(push_rel)
        ext_radius = np.concatenate([radius, [c.target_radius]])
        push_dist = radius[:, None] + ext_radius[push]
        reach_sq = ((push_dist - SOFTPLUS_CUTOFF * c.contact_margin) * 1.001) ** 2
        touch, touch_valid = partner_table(opponents | crash)
        touch_opp = touch_valid & np.take_along_axis(opponents, touch, 1)
        touch_crash = touch_valid & np.take_along_axis(crash, touch, 1)

        def table(t: np.ndarray) -> np.ndarray:  # (N, K) -> (K, N, 1), partner axis first
            return np.ascontiguousarray(t.T[:, :, None])  # (C order, like the kernels' (K, N, B) arrays)

        order = observation_order(nd, na)
        own = np.arange(n)[:, None]
        columns = np.concatenate([own, n + own, 2 * n + order], axis=1)
        b = backend
        xp = b.xp
        return cls(
            config=c,
            backend=b,
            team=team,
            radius=radius,
            is_defender=b.asarray(~is_att[:, None], dtype=xp.bool),
            inv_mass_dt=b.asarray((c.dt / per_agent(c.mass))[:, None]),
            max_force=b.asarray(per_agent(c.max_force)[:, None]),
            max_speed=b.asarray(per_agent(c.max_speed)[:, None]),
            hit_radius=b.asarray(np.where(is_att, radius + c.target_radius, -np.inf)[:, None]),
            collision_penalty=b.asarray(
                np.where(is_att, float(c.intercept_penalty), float(c.defender_collision_penalty))[:, None]
            ),
            push=b.asarray(push.T.reshape(-1), dtype=xp.int64),
            push_alive=b.asarray(
                np.where(push == n, np.arange(n)[:, None], push).T.reshape(-1), dtype=xp.int64
            ),
            push_valid=b.asarray(table(push_valid), dtype=xp.bool),
            push_dist=b.asarray(table(push_dist)),
            push_reach_sq=b.asarray(table(np.where(push_valid, reach_sq, -np.inf))),
            touch=b.asarray(touch.T.reshape(-1), dtype=xp.int64),
            touch_valid=b.asarray(table(touch_valid), dtype=xp.bool),
            touch_dist=b.asarray(table(np.where(touch_valid, radius[:, None] + radius[touch], -np.inf))),
            touch_opponent=b.asarray(table(touch_opp), dtype=xp.bool),
            touch_crash=b.asarray(table(touch_crash), dtype=xp.bool),
            touch_consequences=b.asarray(
                np.stack(
                    [
                        table(touch_crash & c.freeze),
                        table(touch_opp & is_att[:, None]),
                        table(touch_opp & ~is_att[:, None]),
                    ]
                ),
                dtype=xp.bool,
            ),
            touch_row=b.asarray(np.tile(np.arange(n), touch.shape[1]), dtype=xp.int64),
            obs_order=b.asarray(order.reshape(-1), dtype=xp.int64),
            obs_columns=b.asarray(columns.reshape(-1), dtype=xp.int64),
            sentinel=b.asarray(np.asarray(c.sentinel).reshape(2, 1, 1)),
            lit=Literals.build(c, b),
        )
