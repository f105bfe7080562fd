"""The batched simulator: ``B`` independent offensive-defensive games advanced by one call.

:class:`BatchedODG` is a thin stateful shell around the pure kernels of :mod:`odg_env.physics`,
:mod:`odg_env.rules`, :mod:`odg_env.observations` and :mod:`odg_env.spawn`. Its state is a handful of
arrays with a leading batch axis; every API of the package (PettingZoo, Gymnasium, vector env) and every
trainer drives this class.

``step`` runs the batched pair-table kernels for ``B > 1`` and their Python-float forms for ``B = 1``;
both are bitwise equal to the dense all-pairs reference step of ``tests/dense_kernels.py``
(``tests/test_kernels.py`` checks it on random configs and states).

Example:
    >>> import numpy as np
    >>> from odg_env import BatchedODG, ODGConfig
    >>> sim = BatchedODG(ODGConfig(n_defenders=3, n_attackers=3), num_worlds=4)
    >>> obs = sim.reset(seed=0)
    >>> obs.shape
    (4, 6, 14)
    >>> out = sim.step(np.zeros((4, 6, 2)))
    >>> out.rewards.shape, out.terminated.shape
    ((4, 6), (4, 6))
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odg_env import physics, rules
from odg_env.config import ODGConfig
from odg_env.observations import ObservationPlan, global_state, observation_order
from odg_env.rules import OUTCOMES, RUNNING, Events
from odg_env.spawn import spawn

DEFENDER, ATTACKER = 0, 1


@dataclass(frozen=True)
class Layout:
    """Per-agent constants derived once from a config (global agent order: defenders, then attackers)."""

    team: NDArray[np.int8]  # (N,) 0 defender, 1 attacker
    is_attacker: NDArray[np.bool_]  # (N,)
    radius: NDArray[np.float64]  # (N,)
    inv_mass: NDArray[np.float64]  # (N,)
    max_force: NDArray[np.float64]  # (N,)
    max_speed: NDArray[np.float64]  # (N,)
    radius_sum: NDArray[np.float64]  # (N, N)
    hit_radius: NDArray[np.float64]  # (N,) radius + target radius
    opponents: NDArray[np.bool_]  # (N, N) defender-attacker pairs
    crash_pairs: NDArray[np.bool_]  # (N, N) pairs that crash on contact (freeze mode)
    soft_pairs: NDArray[np.bool_]  # (N, N) pairs that push each other apart
    target_soft: NDArray[np.bool_]  # (N,) agents that bounce off the target
    obs_order: NDArray[np.intp]  # (N, N-1)
    sentinel: NDArray[np.float64]  # (2,)

    @classmethod
    def from_config(cls, c: ODGConfig) -> Layout:
        nd, na = c.n_defenders, c.n_attackers
        n = nd + na
        team = np.array([DEFENDER] * nd + [ATTACKER] * na, dtype=np.int8)
        is_att = team == ATTACKER

        def per_team(pair: tuple[float, float] | float) -> NDArray[np.float64]:
            d, a = pair if isinstance(pair, tuple) else (pair, pair)
            return np.where(is_att, float(a), float(d))

        radius = per_team(c.agent_radius)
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
        return cls(
            team=team,
            is_attacker=is_att,
            radius=radius,
            inv_mass=1.0 / per_team(c.mass),
            max_force=per_team(c.max_force),
            max_speed=per_team(c.max_speed),
            radius_sum=radius[:, None] + radius[None, :],
            hit_radius=radius + c.target_radius,
            opponents=opponents,
            crash_pairs=crash,
            soft_pairs=soft,
            target_soft=~is_att & c.target_collides,
            obs_order=observation_order(nd, na),
            sentinel=np.asarray(c.sentinel, dtype=np.float64),
        )


class StepResult(NamedTuple):
    """Everything one :meth:`BatchedODG.step` returns.

    Attributes:
        obs: ``(B, N, obs_dim)`` float32 observations after the step.
        rewards: ``(B, N)`` rewards; 0 for agents frozen before the step.
        terminated: ``(B, N)`` agents that crashed or whose world ended by a win this step.
        truncated: ``(B, N)`` agents whose world hit ``max_cycles`` this step without a win.
        acted: ``(B, N)`` agents alive at the start of the step (those the step concerned).
        events: contacts, crashes and target hits of this step.
        outcome: ``(B,)`` outcome codes (:data:`odg_env.rules.OUTCOMES`); ``0`` while running.
    """

    obs: NDArray[np.float32]
    rewards: NDArray[np.float64]
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    acted: NDArray[np.bool_]
    events: Events
    outcome: NDArray[np.int8]


class _Advance(NamedTuple):
    """One step's result and the new state of the worlds it advanced."""

    result: StepResult
    pos: NDArray[np.float64]
    vel: NDArray[np.float64]
    alive: NDArray[np.bool_]
    steps: NDArray[np.int64]
    ended: NDArray[np.bool_]  # worlds whose episode ended this step


def _one_world_obs_columns(
    order: list[list[int]], alive_flags: bool, alive: tuple[bool, ...]
) -> NDArray[np.intp]:
    """``(1, N, obs_dim)`` indices into the one-world observation source row, for one alive pattern.

    The source row is ``rel (2N) | vel (2N) | sentinel (2) | 0.0 | 1.0``; agent ``i`` observes its own
    ``rel`` and ``vel``, then for each agent ``j`` in ``order[i]`` its ``rel`` (the sentinel if ``j``
    is frozen), then (with ``alive_flags``) their alive bits: the layout of
    :func:`odg_env.observations.observe`.
    """
    n = len(order)
    sentinel, zero, one = 4 * n, 4 * n + 2, 4 * n + 3
    rows = []
    for i, others in enumerate(order):
        row = [2 * i, 2 * i + 1, 2 * n + 2 * i, 2 * n + 2 * i + 1]
        for j in others:
            row += [2 * j, 2 * j + 1] if alive[j] else [sentinel, sentinel + 1]
        if alive_flags:
            row += [one if alive[j] else zero for j in others]
        rows.append(row)
    return np.array([rows], dtype=np.intp)


def _as_rngs(seed: int | Sequence[int | None] | None, count: int) -> list[np.random.Generator]:
    if seed is None or isinstance(seed, int | np.integer):
        if seed is not None and isinstance(seed, bool):
            raise TypeError(f"seed must be an int, a sequence of ints or None, got {seed!r}")
        if seed is None:
            return [np.random.default_rng() for _ in range(count)]
        if int(seed) < 0:
            raise ValueError(f"seed must be non-negative, got {seed!r}")
        return [np.random.default_rng(int(seed) + k) for k in range(count)]
    seeds = list(seed)
    if len(seeds) != count:
        raise ValueError(f"got {len(seeds)} seeds for {count} worlds")
    out = []
    for s in seeds:
        if s is not None and (isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0):
            raise ValueError(f"seeds must be non-negative ints or None, got {s!r}")
        out.append(np.random.default_rng(None if s is None else int(s)))
    return out


class BatchedODG:
    """``num_worlds`` independent games with the same config, advanced together.

    State (read it, do not write it; every array has a leading world axis):
        ``pos``, ``vel``: ``(B, N, 2)``; ``alive``: ``(B, N)``; ``target``: ``(B, 2)``;
        ``steps``: ``(B,)`` steps taken this episode; ``outcome``: ``(B,)`` codes, non-zero once a world
        has ended. ``team``: ``(B, N)`` (0 defender, 1 attacker), a broadcast view.

    Every world owns one :class:`numpy.random.Generator` (``rngs[k]``), created by :meth:`reset` from
    ``seed + k`` (or from ``seed[k]`` when a sequence is given), so world ``k`` behaves exactly like a
    single-world simulator seeded with ``seed + k``.
    """

    def __init__(self, config: ODGConfig, num_worlds: int = 1) -> None:
        if not isinstance(config, ODGConfig):
            raise TypeError(f"config must be an ODGConfig, got {type(config).__name__}")
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, int | np.integer) or num_worlds < 1:
            raise ValueError(f"num_worlds must be a positive int, got {num_worlds!r}")
        self.config = config
        self.num_worlds = int(num_worlds)
        self.layout = Layout.from_config(config)
        b, n = self.num_worlds, config.n_agents
        self.pos = np.zeros((b, n, 2))
        self.vel = np.zeros((b, n, 2))
        self.alive = np.ones((b, n), dtype=bool)
        self.target = np.tile(np.asarray(config.target_position, dtype=np.float64), (b, 1))
        self.steps = np.zeros(b, dtype=np.int64)
        self.outcome = np.zeros(b, dtype=np.int8)
        self.rngs: list[np.random.Generator] = _as_rngs(None, b)
        self._needs_reset = np.ones(b, dtype=bool)
        # Precomputed tables and constants of the step kernels.
        lay = self.layout
        self._action_shape = (b, n, 2)
        self._force_col = lay.max_force[:, None]
        self._force_scale = lay.inv_mass[:, None] * config.dt
        self._max_speed = lay.max_speed[:, None]
        # Constants of the one-world step, as Python values.
        self._n = n
        self._freeze = config.freeze
        self._vel_scale = 1.0 - config.damping
        self._no_flags = [False] * n
        self._max_force_pairs = np.repeat(lay.max_force, 2).tolist()
        self._force_scale_list = self._force_scale[:, 0].tolist()
        self._max_speed_list = lay.max_speed.tolist()
        self._order_list = lay.obs_order.tolist()
        self._obs_tail = [*lay.sentinel.tolist(), 0.0, 1.0]
        # Observation gathers by alive pattern, built on first use (few patterns occur in practice).
        self._obs_take: dict[tuple[bool, ...], NDArray[np.intp]] = {}
        self._contacts = physics.ContactPlan.build(
            lay.soft_pairs, lay.radius_sum, lay.target_soft, lay.hit_radius
        )
        self._rules = rules.RulePlan.build(
            lay.radius_sum, lay.hit_radius, lay.crash_pairs, config.n_defenders, config.freeze
        )
        self._observe = ObservationPlan(lay.obs_order, lay.sentinel, config.alive_flags)

    # ------------------------------------------------------------------ properties
    @property
    def n_agents(self) -> int:
        return self.config.n_agents

    @property
    def team(self) -> NDArray[np.int8]:
        return np.broadcast_to(self.layout.team, self.alive.shape)

    @property
    def done(self) -> NDArray[np.bool_]:
        """``(B,)`` worlds whose episode has ended (or that were never reset)."""
        return self._needs_reset.copy()

    def outcome_names(self) -> list[str]:
        return [OUTCOMES[c] for c in self.outcome]

    # ------------------------------------------------------------------ state save / restore
    def get_state(self) -> dict[str, Any]:
        """A copy of the whole simulator state, for checkpoints.

        Returns:
            ``{"pos", "vel", "alive", "target", "steps", "outcome", "done"}`` as numpy arrays, and
            ``"rngs"``: each world's ``bit_generator.state`` (plain dicts of ints and strings). Nothing in it
            needs unpickling: store the arrays as tensors or ``.npz`` and the generator states as JSON.
        """
        return {
            "pos": self.pos.copy(),
            "vel": self.vel.copy(),
            "alive": self.alive.copy(),
            "target": self.target.copy(),
            "steps": self.steps.copy(),
            "outcome": self.outcome.copy(),
            "done": self._needs_reset.copy(),
            "rngs": [r.bit_generator.state for r in self.rngs],
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`get_state` returned (arrays may be anything ``np.asarray`` accepts).

        Raises:
            ValueError: if a key is missing or an array has the wrong shape, or values are not finite.
        """
        b, n = self.num_worlds, self.n_agents
        spec: dict[str, tuple[tuple[int, ...], type]] = {
            "pos": ((b, n, 2), np.float64),
            "vel": ((b, n, 2), np.float64),
            "alive": ((b, n), np.bool_),
            "target": ((b, 2), np.float64),
            "steps": ((b,), np.int64),
            "outcome": ((b,), np.int8),
            "done": ((b,), np.bool_),
        }
        missing = sorted(set(spec) - set(state)) + ([] if "rngs" in state else ["rngs"])
        if missing:
            raise ValueError(f"simulator state lacks {missing}")
        arrays = {}
        for key, (shape, dtype) in spec.items():
            a: NDArray[Any] = np.array(state[key], dtype=dtype, copy=True)
            if a.shape != shape:
                raise ValueError(f"simulator state {key!r} has shape {a.shape}, expected {shape}")
            if a.dtype.kind == "f" and not np.isfinite(a).all():
                raise ValueError(f"simulator state {key!r} is not finite")
            arrays[key] = a
        if len(state["rngs"]) != b:
            raise ValueError(f"simulator state has {len(state['rngs'])} generator states for {b} worlds")
        rngs = []
        for k, rs in enumerate(state["rngs"]):
            name = rs.get("bit_generator") if isinstance(rs, dict) else None
            bitgen = getattr(np.random, str(name), None)
            if not isinstance(bitgen, type) or not issubclass(bitgen, np.random.BitGenerator):
                raise ValueError(f"generator state {k} names no numpy bit generator: {name!r}")
            g = bitgen()
            g.state = rs
            rngs.append(np.random.Generator(g))
        self.pos, self.vel, self.alive = arrays["pos"], arrays["vel"], arrays["alive"]
        self.target, self.steps, self.outcome = arrays["target"], arrays["steps"], arrays["outcome"]
        self._needs_reset = arrays["done"]
        self.rngs = rngs

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        seed: int | Sequence[int | None] | None = None,
        mask: ArrayLike | None = None,
    ) -> NDArray[np.float32]:
        """Start new episodes in the worlds selected by ``mask`` (all by default).

        Args:
            seed: ``None`` keeps each selected world's generator (fresh entropy on the first reset);
                an int seeds selected world ``k`` (in batch order) with ``seed + k``; a sequence gives
                one seed (or ``None``) per selected world.
            mask: ``(B,)`` bool selecting the worlds to reset.

        Returns:
            ``(B, N, obs_dim)`` observations of all worlds.
        """
        if mask is None:
            idx = np.arange(self.num_worlds)
        else:
            m = np.asarray(mask)
            if m.shape != (self.num_worlds,) or m.dtype != bool:
                raise ValueError(
                    f"mask must be a bool array of shape ({self.num_worlds},), got {m.dtype} {m.shape}"
                )
            idx = np.flatnonzero(m)
        if seed is not None:
            for k, rng in zip(idx, _as_rngs(seed, len(idx)), strict=True):
                self.rngs[k] = rng
        if len(idx):
            c = self.config
            pos, target = spawn(
                [self.rngs[k] for k in idx],
                self.layout.radius,
                c.target_radius,
                c.target_position,
                c.random_target,
                c.canvas,
            )
            self.pos[idx] = pos
            self.target[idx] = target
            self.vel[idx] = 0.0
            self.alive[idx] = True
            self.steps[idx] = 0
            self.outcome[idx] = RUNNING
            self._needs_reset[idx] = False
        return self.observe()

    # ------------------------------------------------------------------ step
    def check_actions(self, actions: ArrayLike) -> NDArray[np.float64]:
        """Validate ``(B, N, 2)`` actions: right shape, numeric, finite. Returns them clipped to [-1, 1]."""
        a = np.asarray(actions)
        shape = (self.num_worlds, self.n_agents, 2)
        if a.shape != shape:
            raise ValueError(f"actions must have shape {shape}, got {a.shape}")
        if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
            raise TypeError(f"actions must be numeric, got dtype {a.dtype}")
        a = a.astype(np.float64, copy=False)
        if not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a).all(axis=2))
            world, agent = (int(v) for v in bad[0])
            name = self.config.agent_names[agent]
            raise ValueError(f"action of {name} in world {world} is not finite: {a[world, agent]}")
        return np.clip(a, -1.0, 1.0)

    def step(self, actions: ArrayLike, active: ArrayLike | None = None) -> StepResult:
        """Advance every world (or the worlds selected by ``active``) by one step.

        Args:
            actions: ``(B, N, 2)`` forces in ``[-1, 1]`` (values outside are clipped; frozen agents'
                actions and inactive worlds' actions are ignored, the latter need not be finite).
            active: ``(B,)`` bool selecting the worlds to advance; ``None`` (the default, at no extra
                cost) advances all. An inactive world is not touched at all (positions, velocities,
                alive flags, ``steps``, ``outcome`` and its generator stay as they are, a finished world
                stays finished); its row of the result is its current observation, the current
                ``outcome``, reward 0 and all-false ``terminated``, ``truncated``, ``acted`` and
                ``events``. Only the active worlds must be running.

        Raises:
            RuntimeError: if a world to advance has ended and was not reset.
            ValueError: if ``active`` is not a ``(B,)`` bool array.
        """
        if active is not None:
            return self._step_masked(actions, active)
        one = self.num_worlds == 1
        # (ndarray.any costs more than the whole check at B = 1.)
        if self._needs_reset[0] if one else self._needs_reset.any():
            worlds = np.flatnonzero(self._needs_reset)[:8].tolist()
            raise RuntimeError(f"worlds {worlds} have ended (or were never reset); call reset first")
        a = np.asarray(actions)
        if a.shape != self._action_shape or a.dtype.kind not in "fiu":
            self.check_actions(a)  # raises the precise error
        if one:
            adv = self._advance_one(a, self.pos, self.vel, self.alive, self.target, self.steps)
        else:
            if not np.isfinite(a).all():
                self.check_actions(a)
            adv = self._advance(a, self.pos, self.vel, self.alive, self.target, self.steps)
        self.pos, self.vel, self.alive, self.steps, self._needs_reset = adv[1:]
        self.outcome = adv.result.outcome.copy()
        return adv.result

    def _step_masked(self, actions: ArrayLike, active: ArrayLike) -> StepResult:
        """:meth:`step` with an ``active`` mask: the selected worlds advance as a sub-batch."""
        m = np.asarray(active)
        if m.shape != (self.num_worlds,) or m.dtype != bool:
            raise ValueError(
                f"active must be a bool array of shape ({self.num_worlds},), got {m.dtype} {m.shape}"
            )
        blocked = self._needs_reset & m
        if blocked.any():
            worlds = np.flatnonzero(blocked)[:8].tolist()
            raise RuntimeError(f"worlds {worlds} have ended (or were never reset); call reset first")
        a = np.asarray(actions)
        if a.shape != self._action_shape or a.dtype.kind not in "fiu":
            self.check_actions(a)  # raises the precise error
        idx = np.flatnonzero(m)
        if len(idx) == self.num_worlds:
            return self.step(a)
        b, n = self._action_shape[:2]
        obs = np.empty((b, n, self.config.obs_dim), dtype=np.float32)
        rest = np.flatnonzero(~m)  # inactive worlds: their current observations
        rel_t = self.pos[rest].transpose(2, 1, 0) - self.target[rest].T[:, None, :]
        obs[rest] = self._observe(rel_t.transpose(2, 1, 0), self.vel[rest], self.alive[rest])
        rewards = np.zeros((b, n))
        flags = np.zeros((7, b, n), dtype=bool)
        contacts = np.zeros((b, n, n), dtype=bool)
        code = self.outcome.copy()
        if len(idx):
            sub = a[idx]
            if not np.isfinite(sub).all():
                self.check_actions(np.where(m[:, None, None], a, 0))  # names the world in the batch
            state = (self.pos[idx], self.vel[idx], self.alive[idx], self.target[idx], self.steps[idx])
            adv = self._advance_one(sub, *state) if len(idx) == 1 else self._advance(sub, *state)
            r = adv.result
            # New arrays rather than writes into the old ones, as the unmasked step does.
            pos, vel, alive, steps = self.pos.copy(), self.vel.copy(), self.alive.copy(), self.steps.copy()
            pos[idx], vel[idx], alive[idx], steps[idx] = adv.pos, adv.vel, adv.alive, adv.steps
            self.pos, self.vel, self.alive, self.steps = pos, vel, alive, steps
            code[idx] = r.outcome
            self.outcome = code.copy()
            self._needs_reset = self._needs_reset.copy()
            self._needs_reset[idx] = adv.ended
            obs[idx] = r.obs
            rewards[idx] = r.rewards
            ev = r.events
            flags[:, idx] = (
                r.terminated,
                r.truncated,
                r.acted,
                ev.crashed,
                ev.hit_target,
                ev.intercepted,
                ev.defender_hit,
            )
            contacts[idx] = ev.contacts
        return StepResult(
            obs=obs,
            rewards=rewards,
            terminated=flags[0],
            truncated=flags[1],
            acted=flags[2],
            events=Events(contacts, flags[3], flags[4], flags[5], flags[6]),
            outcome=code,
        )

    def _advance(
        self,
        a: NDArray[Any],
        pos: NDArray[np.float64],
        vel: NDArray[np.float64],
        alive: NDArray[np.bool_],
        target: NDArray[np.float64],
        steps: NDArray[np.int64],
    ) -> _Advance:
        """One step of the running worlds whose state is given (``b`` of them), on batched kernels.

        ``a`` is ``(b, N, 2)``, numeric and finite (clipped here). The state arrays are left unchanged.
        """
        c = self.config
        b, n = alive.shape
        alive0 = alive.copy()
        all_alive = bool(alive0.all())
        alive_t = alive0.T
        frozen = None if all_alive else ~alive_t

        # World-minor working copies: (2, N, B), the target as entity N.
        entities = np.empty((2, n + 1, b))
        pos_t = entities[:, :n]
        pos_t[...] = pos.transpose(2, 1, 0)
        entities[:, n] = target.T
        vel_t = np.ascontiguousarray(vel.transpose(2, 1, 0))

        # Forces at the positions before the step (frozen agents' forces are never used).
        force = np.empty((2, n, b))
        np.maximum(a.transpose(2, 1, 0), -1.0, out=force)
        np.minimum(force, 1.0, out=force)
        force *= self._force_col
        physics.plan_forces(
            self._contacts,
            entities,
            None if all_alive else alive_t,
            force,
            c.contact_force,
            c.contact_margin,
        )
        pos1, vel1 = physics.integrate_into(
            pos_t, vel_t, force, frozen, 1.0 - c.damping, self._force_scale, self._max_speed, c.dt
        )

        # Rules at the positions after the step.
        events, rew, any_hit, attackers_left = rules.judge(self._rules, pos1, target, alive0, c)
        crashed = events.crashed
        if c.freeze:
            alive1 = alive0 & ~crashed
            np.copyto(vel1, 0.0, where=crashed.T)
        else:
            alive1 = alive0.copy()
        steps1 = steps + 1
        code = rules.outcome_codes(any_hit, attackers_left, steps1, c.max_cycles)
        rel1 = pos1 - target.T[:, None, :]
        pos1 = np.ascontiguousarray(pos1.transpose(2, 1, 0))
        vel1 = np.ascontiguousarray(vel1.transpose(2, 1, 0))

        ended = code != RUNNING
        won = ended & (code != rules.TIMEOUT)
        terminated = crashed | won[:, None]
        terminated &= alive0
        truncated = (code == rules.TIMEOUT)[:, None] & alive0
        truncated &= ~terminated

        result = StepResult(
            obs=self._observe(rel1.transpose(2, 1, 0), vel1, alive1),
            rewards=rew,
            terminated=terminated,
            truncated=truncated,
            acted=alive0,
            events=events,
            outcome=code,
        )
        return _Advance(result, pos1, vel1, alive1, steps1, ended)

    def _advance_one(
        self,
        a: NDArray[Any],
        pos: NDArray[np.float64],
        vel: NDArray[np.float64],
        alive: NDArray[np.bool_],
        target: NDArray[np.float64],
        steps: NDArray[np.int64],
    ) -> _Advance:
        """:meth:`_advance` for a single world on Python floats (bitwise the same; ~3x faster at b = 1).

        ``a`` is ``(1, N, 2)`` and numeric; non-finite actions raise here. Each state array is turned
        into a flat Python list once and each result array is built by one ``np.array`` call, since at
        b = 1 the fixed cost of numpy calls, not the arithmetic, is what takes the time.
        """
        c = self.config
        n = self._n
        flat = a.ravel().tolist()
        if not all(map(math.isfinite, flat)):
            self.check_actions(a)  # raises the precise error
        alive0 = alive[0].tolist()
        target_xy = target[0].tolist()
        # clip(a, -1, 1) * max_force (the batched kernel's maximum, then minimum).
        force = [
            (-1.0 if f < -1.0 else 1.0 if f > 1.0 else f) * m
            for f, m in zip(flat, self._max_force_pairs, strict=True)
        ]
        pos1, vel1 = physics.world_step(
            self._contacts,
            pos[0].ravel().tolist(),
            vel[0].ravel().tolist(),
            alive0,
            target_xy,
            force,
            c.contact_force,
            c.contact_margin,
            self._vel_scale,
            self._force_scale_list,
            self._max_speed_list,
            c.dt,
        )
        w = rules.judge_world(self._rules, pos1, target_xy, alive0, c)
        crashed = w.crashed
        any_crash = self._freeze and any(crashed)
        if any_crash:
            alive1 = [al and not cr for al, cr in zip(alive0, crashed, strict=True)]
            for i, cr in enumerate(crashed):
                if cr:
                    vel1[2 * i] = vel1[2 * i + 1] = 0.0
        else:
            alive1 = alive0
        steps1 = int(steps[0]) + 1
        if w.any_hit:
            code = rules.ATTACKERS_WIN
        elif not w.attackers_left:
            code = rules.DEFENDERS_WIN
        elif steps1 >= c.max_cycles:
            code = rules.TIMEOUT
        else:
            code = RUNNING
        # terminated = alive0 & (crashed | won); truncated = alive0 & ~terminated & timeout.
        no_flags = self._no_flags
        if code == rules.ATTACKERS_WIN or code == rules.DEFENDERS_WIN:
            terminated = alive0
        elif any_crash:
            terminated = [al and cr for al, cr in zip(alive0, crashed, strict=True)]
        else:
            terminated = no_flags
        if code == rules.TIMEOUT:
            truncated = [al and not te for al, te in zip(alive0, terminated, strict=True)]
        else:
            truncated = no_flags

        # Observations: one float32 source row (rel | vel | sentinel | 0 | 1) and one precomputed
        # gather for the alive pattern (the same values the batched ObservationPlan picks).
        rel = [v - t for v, t in zip(pos1, target_xy * n, strict=True)]
        pattern = tuple(alive1)
        take = self._obs_take.get(pattern)
        if take is None:
            if len(self._obs_take) >= 1024:  # bound the cache for large teams
                self._obs_take.clear()
            take = _one_world_obs_columns(self._order_list, c.alive_flags, pattern)
            self._obs_take[pattern] = take
        obs = np.array(rel + vel1 + self._obs_tail, dtype=np.float32)[take]

        contacts = np.zeros((1, n, n), dtype=bool)
        for i, j in w.contacts:
            contacts[0, i, j] = True
        # One allocation for the per-agent flags and one for the new state; every returned array is
        # a separate row of them.
        flags = np.array(
            [
                *crashed, *w.hit_target, *w.intercepted, *w.defender_hit,
                *terminated, *truncated, *alive0, *alive1,
            ],
            dtype=bool,
        ).reshape(8, 1, n)  # fmt: skip
        # (Unpacking iterates the rows in C, cheaper than indexing them one by one.)
        crashed_a, hit_a, intercepted_a, defender_hit_a, term_a, trunc_a, acted_a, alive_a = flags
        new_pos, new_vel = np.array(pos1 + vel1).reshape(2, 1, n, 2)
        result = StepResult(
            obs=obs,
            rewards=np.array([w.rewards]),
            terminated=term_a,
            truncated=trunc_a,
            acted=acted_a,
            events=Events(contacts, crashed_a, hit_a, intercepted_a, defender_hit_a),
            outcome=np.array([code], dtype=np.int8),
        )
        steps_arr = np.array([steps1], dtype=np.int64)
        ended = np.array([code != RUNNING])
        return _Advance(result, new_pos, new_vel, alive_a, steps_arr, ended)

    # ------------------------------------------------------------------ views
    def observe(self) -> NDArray[np.float32]:
        """``(B, N, obs_dim)`` observations of the current state."""
        rel_t = self.pos.transpose(2, 1, 0) - self.target.T[:, None, :]
        return self._observe(rel_t.transpose(2, 1, 0), self.vel, self.alive)

    def state(self) -> NDArray[np.float32]:
        """``(B, state_dim)`` global states (see :func:`odg_env.observations.global_state`)."""
        return global_state(self.pos, self.vel, self.alive, self.target)
