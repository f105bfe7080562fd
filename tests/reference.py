"""A slow, per-agent reference implementation of one ODG world, written from the documentation only.

This module re-implements the game as the module docstring of :mod:`odg_env.env` documents it, one
:class:`Agent` object per agent and plain Python floats, with no code shared with the batched core
(only :class:`odg_env.ODGConfig` for the parameters). ``tests/test_parity.py`` runs it side by side
with :class:`odg_env.BatchedODG` and :class:`odg_env.ODGParallelEnv`; a mismatch means either a bug in
the core or a gap in the documentation.

Every step follows the documented order:

1. ``force = clip(action, -1, 1) * max_force`` for each live agent;
2. plus the MPE soft contact force between live agents of a pair kind that does not crash (not in
   ``crash_pairs``, in both crash modes) and between defenders and the target when
   ``target_collides``, at the pre-step positions;
3. ``v <- v (1 - damping) + force / mass * dt``, then ``|v|`` clipped to ``max_speed``;
4. ``p <- p + v dt``;

then contacts, crashes, hits, rewards (paper eqs. 5-7), observations and the episode end are
evaluated at the new positions among the agents alive at the start of the step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odg_env.config import ODGConfig

DEFENDER = 0
ATTACKER = 1
OUTCOME_NAMES: tuple[str, ...] = ("running", "attackers_win", "defenders_win", "timeout")


def softplus(x: float) -> float:
    """``log(1 + exp(x))`` computed like ``np.logaddexp(0, x)``, without overflow."""
    return max(x, 0.0) + math.log1p(math.exp(-abs(x)))


def spawn(config: ODGConfig, rng: np.random.Generator) -> tuple[list[list[float]], list[float]]:
    """One world's initial agent positions and target, drawn as ``odg_env.sim.spawn`` documents it:
    the target (when random), then every agent in global order, each at the first candidate of its
    block that overlaps nothing placed before it; all first blocks drawn at once, further blocks for an
    entity whose block overlaps entirely."""
    candidates, canvas = 8, config.canvas
    radii = [float(config.agent_radius[0 if i < config.n_defenders else 1]) for i in range(config.n_agents)]  # type: ignore[index]
    entities = ([config.target_radius] if config.random_target else []) + radii
    first_blocks = rng.random((len(entities), candidates, 2)).tolist()
    placed: list[tuple[float, float, float]] = []  # x, y, radius
    if not config.random_target:
        placed.append(
            (float(config.target_position[0]), float(config.target_position[1]), config.target_radius)
        )
    for e, radius in enumerate(entities):
        block = [
            (-canvas + (canvas - -canvas) * u, -canvas + (canvas - -canvas) * v) for u, v in first_blocks[e]
        ]
        while True:
            fits = [
                (x, y)
                for x, y in block
                if all(
                    math.sqrt((x - px) * (x - px) + (y - py) * (y - py)) >= pr + radius
                    for px, py, pr in placed
                )
            ]
            if fits:
                placed.append((*fits[0], radius))
                break
            block = [tuple(c) for c in rng.uniform(-canvas, canvas, (candidates, 2)).tolist()]
    target = placed[0][:2]
    return [[x, y] for x, y, _ in placed[1:]], [target[0], target[1]]


def pair_kind(team_a: int, team_b: int) -> str:
    """The :data:`odg_env.PAIR_KINDS` name of a pair of teams."""
    if team_a != team_b:
        return "defender-attacker"
    return "defender-defender" if team_a == DEFENDER else "attacker-attacker"


@dataclass
class Agent:
    """One agent: constants of its team and its mutable state (Python floats)."""

    index: int
    name: str
    team: int
    radius: float
    mass: float
    max_force: float
    max_speed: float
    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    alive: bool = True

    @property
    def is_attacker(self) -> bool:
        return self.team == ATTACKER


@dataclass
class RefStep:
    """What one reference step returns; every list is indexed by the global agent index.

    Attributes:
        obs: Observation of every agent after the step (float32); ``None`` for agents that were
            already frozen at the start of the step (they get no observation).
        rewards: Reward of every agent (0 for agents frozen before the step).
        terminated: Per agent.
        truncated: Per agent.
        acted: Alive at the start of the step.
        crashed: Crashed in this step.
        hit_target: Attacker hit the target in this step.
        intercepted: Attacker touched a defender in this step.
        defender_hit: Defender touched an attacker in this step.
        contacts: ``contacts[i][j]`` true when ``i`` and ``j`` touched in a crashing or scoring contact.
        outcome: One of :data:`OUTCOME_NAMES`.
        soft_contacts: Number of soft-contact pairs (agent pairs or defender-target) that overlapped at
            the pre-step positions (for test coverage counts).
    """

    obs: list[NDArray[np.float32] | None]
    rewards: list[float]
    terminated: list[bool]
    truncated: list[bool]
    acted: list[bool]
    crashed: list[bool]
    hit_target: list[bool]
    intercepted: list[bool]
    defender_hit: list[bool]
    contacts: list[list[bool]]
    outcome: str
    soft_contacts: int = 0


@dataclass
class ReferenceWorld:
    """One ODG world stepped agent by agent.

    Args:
        config: The game parameters.
        positions: ``(N, 2)`` initial absolute positions in global order (defenders, then attackers).
        target: ``(2,)`` target position.
    """

    config: ODGConfig
    positions: ArrayLike
    target: ArrayLike
    agents: list[Agent] = field(init=False)
    tx: float = field(init=False)
    ty: float = field(init=False)
    steps: int = field(init=False, default=0)
    outcome: str = field(init=False, default="running")

    def __post_init__(self) -> None:
        c = self.config
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.shape != (c.n_agents, 2):
            raise ValueError(f"positions must have shape {(c.n_agents, 2)}, got {pos.shape}")
        tgt = np.asarray(self.target, dtype=np.float64)
        if tgt.shape != (2,):
            raise ValueError(f"target must have shape (2,), got {tgt.shape}")
        self.tx, self.ty = float(tgt[0]), float(tgt[1])
        self.agents = []
        for i, name in enumerate(c.agent_names):
            team = DEFENDER if i < c.n_defenders else ATTACKER
            self.agents.append(
                Agent(
                    index=i,
                    name=name,
                    team=team,
                    radius=float(c.agent_radius[team]),  # type: ignore[index]
                    mass=float(c.mass[team]),  # type: ignore[index]
                    max_force=float(c.max_force[team]),  # type: ignore[index]
                    max_speed=float(c.max_speed[team]),  # type: ignore[index]
                    x=float(pos[i, 0]),
                    y=float(pos[i, 1]),
                )
            )

    # ------------------------------------------------------------------ read-out
    @property
    def n(self) -> int:
        return len(self.agents)

    @property
    def pos(self) -> NDArray[np.float64]:
        """``(N, 2)`` absolute positions."""
        return np.array([[a.x, a.y] for a in self.agents], dtype=np.float64)

    @property
    def vel(self) -> NDArray[np.float64]:
        """``(N, 2)`` velocities."""
        return np.array([[a.vx, a.vy] for a in self.agents], dtype=np.float64)

    @property
    def alive(self) -> NDArray[np.bool_]:
        """``(N,)`` alive flags."""
        return np.array([a.alive for a in self.agents], dtype=bool)

    @property
    def done(self) -> bool:
        return self.outcome != "running"

    def others(self, i: int) -> list[Agent]:
        """The other agents in observation order: teammates in index order, then opponents."""
        me = self.agents[i]
        mates = [a for a in self.agents if a.team == me.team and a.index != i]
        opponents = [a for a in self.agents if a.team != me.team]
        return mates + opponents

    def observe_agent(self, i: int) -> NDArray[np.float32]:
        """Observation of agent ``i`` at the current state."""
        c = self.config
        me = self.agents[i]
        values = [me.x - self.tx, me.y - self.ty, me.vx, me.vy]
        others = self.others(i)
        for o in others:
            if o.alive:
                values += [o.x - self.tx, o.y - self.ty]
            else:
                values += [c.sentinel[0], c.sentinel[1]]
        if c.alive_flags:
            values += [1.0 if o.alive else 0.0 for o in others]
        return np.array(values, dtype=np.float64).astype(np.float32)

    def observe(self) -> list[NDArray[np.float32]]:
        """Observations of every agent (live or not) at the current state."""
        return [self.observe_agent(i) for i in range(self.n)]

    def state(self) -> NDArray[np.float32]:
        """``(x, y, vx, vy, alive)`` of every agent, then the target's ``(x, y)``, as float32."""
        values: list[float] = []
        for a in self.agents:
            values += [a.x, a.y, a.vx, a.vy, 1.0 if a.alive else 0.0]
        values += [self.tx, self.ty]
        return np.array(values, dtype=np.float64).astype(np.float32)

    # ------------------------------------------------------------------ helpers
    def _soft_pair(self, a: Agent, b: Agent) -> bool:
        """Whether two agents push each other with the soft contact force.

        Only pair kinds that do not crash push, in both crash modes: in ``"continue"`` mode a pair that
        would crash passes through (and keeps scoring while it overlaps).
        """
        return pair_kind(a.team, b.team) not in self.config.crash_pairs

    def _contact_force(
        self, ax: float, ay: float, bx: float, by: float, r_sum: float
    ) -> tuple[float, float, bool]:
        """MPE soft contact force on the body at ``a`` from the body at ``b``; also whether they overlap."""
        c = self.config
        dx, dy = ax - bx, ay - by
        dist = math.sqrt(dx * dx + dy * dy)
        if dist == 0.0:
            return 0.0, 0.0, True
        penetration = softplus(-(dist - r_sum) / c.contact_margin) * c.contact_margin
        scale = c.contact_force * penetration / dist
        return scale * dx, scale * dy, dist < r_sum

    @staticmethod
    def _dist(ax: float, ay: float, bx: float, by: float) -> float:
        return math.sqrt((ax - bx) ** 2 + (ay - by) ** 2)

    def _parse_actions(
        self, actions: Mapping[str, ArrayLike] | Sequence[ArrayLike] | NDArray[np.floating]
    ) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for a in self.agents:
            if isinstance(actions, Mapping):
                if a.name not in actions:
                    if a.alive:
                        raise ValueError(f"no action given for live agent {a.name}")
                    out.append((0.0, 0.0))
                    continue
                act = np.asarray(actions[a.name], dtype=np.float64)
            else:
                act = np.asarray(actions[a.index], dtype=np.float64)
            if act.shape != (2,):
                raise ValueError(f"action of {a.name} must have shape (2,), got {act.shape}")
            out.append((float(act[0]), float(act[1])))
        return out

    # ------------------------------------------------------------------ step
    def step(self, actions: Mapping[str, ArrayLike] | Sequence[ArrayLike] | NDArray[np.floating]) -> RefStep:
        """Advance the world by one step.

        Args:
            actions: Per-agent actions: a dict from agent name to ``(2,)`` action (frozen agents may be
                left out) or an ``(N, 2)`` sequence in global order. Frozen agents' actions are ignored.

        Returns:
            The :class:`RefStep` of this step.

        Raises:
            RuntimeError: If the episode has already ended.
        """
        if self.done:
            raise RuntimeError("the episode has ended")
        c = self.config
        acts = self._parse_actions(actions)
        n = self.n
        acted = [a.alive for a in self.agents]
        live = [a for a in self.agents if a.alive]

        # 1-2. forces at the pre-step positions.
        soft_contacts = 0
        forces: dict[int, list[float]] = {}
        for a in live:
            ux = min(max(acts[a.index][0], -1.0), 1.0)
            uy = min(max(acts[a.index][1], -1.0), 1.0)
            forces[a.index] = [ux * a.max_force, uy * a.max_force]
        for a in live:
            for b in live:
                if b.index == a.index or not self._soft_pair(a, b):
                    continue
                fx, fy, overlap = self._contact_force(a.x, a.y, b.x, b.y, a.radius + b.radius)
                forces[a.index][0] += fx
                forces[a.index][1] += fy
                if overlap and a.index < b.index:
                    soft_contacts += 1
            if c.target_collides and a.team == DEFENDER:
                fx, fy, overlap = self._contact_force(a.x, a.y, self.tx, self.ty, a.radius + c.target_radius)
                forces[a.index][0] += fx
                forces[a.index][1] += fy
                soft_contacts += int(overlap)

        # 3-4. semi-implicit Euler with damping, speed clip, then the position update.
        for a in live:
            fx, fy = forces[a.index]
            vx = a.vx * (1.0 - c.damping) + fx / a.mass * c.dt
            vy = a.vy * (1.0 - c.damping) + fy / a.mass * c.dt
            speed = math.sqrt(vx * vx + vy * vy)
            if speed > a.max_speed:
                vx = vx / speed * a.max_speed
                vy = vy / speed * a.max_speed
            a.vx, a.vy = vx, vy
            a.x += vx * c.dt
            a.y += vy * c.dt

        # Contacts at the new positions among the agents alive at the start of the step.
        touching = [[False] * n for _ in range(n)]
        for a in live:
            for b in live:
                if a.index != b.index:
                    dist = self._dist(a.x, a.y, b.x, b.y)
                    touching[a.index][b.index] = dist < a.radius + b.radius
        contacts = [[False] * n for _ in range(n)]
        crashed = [False] * n
        intercepted = [False] * n
        defender_hit = [False] * n
        hit_target = [False] * n
        for a in live:
            for b in live:
                if not touching[a.index][b.index]:
                    continue
                kind = pair_kind(a.team, b.team)
                crashing = kind in c.crash_pairs
                scoring = kind == "defender-attacker"
                if crashing or scoring:
                    contacts[a.index][b.index] = True
                if crashing and c.freeze:
                    crashed[a.index] = True
                if scoring:
                    if a.team == ATTACKER:
                        intercepted[a.index] = True
                    else:
                        defender_hit[a.index] = True
            if a.team == ATTACKER:
                hit_target[a.index] = self._dist(a.x, a.y, self.tx, self.ty) < a.radius + c.target_radius
        any_hit = any(hit_target)

        # Rewards, paper eqs. (5)-(7); opponents j are those alive at the start of the step.
        live_def: list[Agent] = [a for a in live if a.team == DEFENDER]
        live_att: list[Agent] = [a for a in live if a.team == ATTACKER]
        rewards = [0.0] * n
        for a in live:
            if a.team == ATTACKER:
                r = -self._dist(a.x, a.y, self.tx, self.ty)
                if live_def:
                    r += min(self._dist(a.x, a.y, b.x, b.y) for b in live_def)
                if hit_target[a.index]:
                    r += c.target_hit_reward
                if intercepted[a.index]:
                    r -= c.intercept_penalty
            else:
                r = 0.0
                if live_att:
                    r += min(self._dist(self.tx, self.ty, t.x, t.y) for t in live_att)
                if any_hit:
                    r -= c.defender_target_penalty
                r -= sum(self._dist(a.x, a.y, t.x, t.y) for t in live_att)
                if defender_hit[a.index]:
                    r -= c.defender_collision_penalty
            rewards[a.index] = r
        if c.shared_defender_reward and live_def:
            mean = sum(rewards[b.index] for b in live_def) / len(live_def)
            for b in live_def:
                rewards[b.index] = mean

        # Freeze the crashed agents where they are.
        for a in live:
            if crashed[a.index]:
                a.alive = False
                a.vx = a.vy = 0.0

        # Episode end: a hit wins over everything, then all attackers crashed, then the time limit.
        self.steps += 1
        terminated = [crashed[i] for i in range(n)]
        truncated = [False] * n
        if any_hit:
            self.outcome = "attackers_win"
        elif not any(a.alive for a in self.agents if a.team == ATTACKER):
            self.outcome = "defenders_win"
        elif self.steps >= c.max_cycles:
            self.outcome = "timeout"
        if self.outcome in ("attackers_win", "defenders_win"):
            terminated = acted[:]
        elif self.outcome == "timeout":
            truncated = [acted[i] and not terminated[i] for i in range(n)]

        obs: list[NDArray[np.float32] | None] = [
            self.observe_agent(i) if acted[i] else None for i in range(n)
        ]
        return RefStep(
            obs=obs,
            rewards=rewards,
            terminated=terminated,
            truncated=truncated,
            acted=acted,
            crashed=crashed,
            hit_target=hit_target,
            intercepted=intercepted,
            defender_hit=defender_hit,
            contacts=contacts,
            outcome=self.outcome,
            soft_contacts=soft_contacts,
        )
