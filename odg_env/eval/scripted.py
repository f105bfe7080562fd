"""Scripted reference policies: opponents and fixed leaderboard anchors that need no training.

Every policy here implements the team-policy protocol of :mod:`odg_env.eval.policy`: it is built for one
:class:`~odg_env.ODGConfig` and one team, and maps a batch of that team's observations
``(B, n_team, obs_dim)`` to actions ``(B, n_team, 2)`` in ``[-1, 1]``, fully vectorised over worlds.

| name          | class                      | behaviour                                                      |
|---------------|----------------------------|----------------------------------------------------------------|
| ``"random"``  | :class:`RandomPolicy`      | uniform actions in ``[-1, 1]^2`` from its own generator        |
| ``"zero"``    | :class:`ZeroPolicy`        | no force: agents coast to a stop                               |
| ``"scripted"``| attackers: :class:`HeadForTargetAttackers`; defenders: :class:`InterceptDefenders` |  |

The scripted policies read **observations only** (the layout of :mod:`odg_env.envs.parallel`: own
position relative to the target, own velocity, the others' positions relative to the target, teammates
then opponents), so they play either side of any config and need no access to the simulator. A frozen
agent is detected from the alive bits when the config has ``alive_flags``, else from the sentinel (an
entry exactly equal to ``config.sentinel``; a live agent lands on that float32 value with probability
zero).

All positions in an observation are relative to the target, so every agent of a world shares one frame
with the target at the origin; a policy can rebuild its whole team from any row.

Steering: a policy picks a goal point per agent and asks for the velocity ``max_speed * unit(goal - p)``;
the force is the one that reaches that velocity in one step under the game's damping
(``F = m (v_des - (1 - damping) v) / dt``), scaled down (direction kept) to fit the action box.

Example:
    >>> import numpy as np
    >>> from odg_env import BatchedODG, ODGConfig
    >>> from odg_env.eval.scripted import make_policy
    >>> config = ODGConfig()
    >>> sim = BatchedODG(config, num_worlds=8)
    >>> obs = sim.reset(seed=0)
    >>> defenders = make_policy("scripted", config, "defender")
    >>> defenders.act(obs[:, : config.n_defenders]).shape
    (8, 3, 2)
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig
from odg_env.eval.policy import Policy, Team, check_team

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Names accepted by :func:`make_policy`.
POLICY_NAMES: tuple[str, ...] = ("random", "scripted", "zero")

Assignment = Literal["nearest", "assigned"]
ASSIGNMENTS: tuple[str, ...] = ("nearest", "assigned")


class TeamView(NamedTuple):
    """One team's observations unpacked (every position relative to the target).

    Attributes:
        pos: ``(B, n, 2)`` own positions.
        vel: ``(B, n, 2)`` own velocities.
        mates: ``(B, n, n - 1, 2)`` teammates' positions (in index order, skipping the row's agent).
        mates_alive: ``(B, n, n - 1)``.
        foes: ``(B, n, m, 2)`` opponents' positions.
        foes_alive: ``(B, n, m)``.
    """

    pos: FloatArray
    vel: FloatArray
    mates: FloatArray
    mates_alive: BoolArray
    foes: FloatArray
    foes_alive: BoolArray


def team_sizes(config: ODGConfig, team: Team) -> tuple[int, int]:
    """``(n_team, n_opponents)`` of ``team`` in ``config``."""
    if team == "defender":
        return config.n_defenders, config.n_attackers
    return config.n_attackers, config.n_defenders


class TeamPolicyBase:
    """Shared shape checks and observation parsing for the policies of one team of one config.

    Args:
        config: The game the policy plays.
        team: ``"defender"`` or ``"attacker"``.
    """

    def __init__(self, config: ODGConfig, team: Team) -> None:
        if not isinstance(config, ODGConfig):
            raise TypeError(f"config must be an ODGConfig, got {type(config).__name__}")
        self.config = config
        self.team: Team = check_team(team)
        self.n_team, self.n_opponents = team_sizes(config, self.team)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(team={self.team!r}, n_team={self.n_team})"

    def reset(self, seed: int | None = None) -> None:
        """Stateless policies have nothing to reset."""

    def _check_obs(self, obs: object) -> NDArray[np.float32]:
        a = np.asarray(obs)
        if a.ndim != 3 or a.shape[1:] != (self.n_team, self.config.obs_dim):
            raise ValueError(
                f"{type(self).__name__} expects observations of shape (B, {self.n_team}, "
                f"{self.config.obs_dim}), got {a.shape}"
            )
        return a.astype(np.float32, copy=False)

    def parse(self, obs: NDArray[np.float32]) -> TeamView:
        """Unpack ``(B, n_team, obs_dim)`` observations into a :class:`TeamView`."""
        obs = self._check_obs(obs)
        b, n = obs.shape[:2]
        others_n = self.config.n_agents - 1
        others = obs[..., 4 : 4 + 2 * others_n].reshape(b, n, others_n, 2)
        if self.config.alive_flags:
            alive = obs[..., 4 + 2 * others_n :] > 0.5
        else:
            sentinel = np.asarray(self.config.sentinel, dtype=np.float32)
            alive = ~(others == sentinel).all(axis=-1)
        k = self.n_team - 1
        return TeamView(
            pos=obs[..., 0:2].astype(np.float64),
            vel=obs[..., 2:4].astype(np.float64),
            mates=others[:, :, :k].astype(np.float64),
            mates_alive=alive[:, :, :k],
            foes=others[:, :, k:].astype(np.float64),
            foes_alive=alive[:, :, k:],
        )

    def _physics(self, team: Team) -> tuple[float, float, float]:
        """``(max_speed, max_force, mass)`` of ``team``."""
        i = 0 if team == "defender" else 1
        pair = self.config.max_speed, self.config.max_force, self.config.mass
        return tuple(float(p[i]) if isinstance(p, tuple) else float(p) for p in pair)  # type: ignore[return-value]

    def steer(self, view: TeamView, goal: FloatArray) -> NDArray[np.float32]:
        """Actions that drive each agent at full speed towards ``goal`` ``(B, n, 2)``."""
        speed, force, mass = self._physics(self.team)
        c = self.config
        delta = goal - view.pos
        dist = np.linalg.norm(delta, axis=-1, keepdims=True)
        desired = speed * delta / np.maximum(dist, 1e-9)
        f = mass * (desired - (1.0 - c.damping) * view.vel) / c.dt
        a = f / force
        scale = np.maximum(1.0, np.abs(a).max(axis=-1, keepdims=True))
        return (a / scale).astype(np.float32)


class RandomPolicy(TeamPolicyBase):
    """Uniform random actions in ``[-1, 1]^2`` for every agent, from the policy's own generator.

    Args:
        config: The game.
        team: The team it plays.
        seed: Seed of its generator (``None``: fresh entropy).
    """

    def __init__(self, config: ODGConfig, team: Team, seed: int | None = None) -> None:
        super().__init__(config, team)
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Reseed the generator with an int seed; ``None`` keeps the current generator."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        b = self._check_obs(obs).shape[0]
        return self.rng.uniform(-1.0, 1.0, size=(b, self.n_team, 2)).astype(np.float32)


class ZeroPolicy(TeamPolicyBase):
    """No force at all: a team of sitting ducks (useful as the weakest anchor and in tests)."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        b = self._check_obs(obs).shape[0]
        return np.zeros((b, self.n_team, 2), dtype=np.float32)


class HeadForTargetAttackers(TeamPolicyBase):
    """Attackers that fly straight at the target and sidestep defenders in their way.

    Each attacker's desired direction is the unit vector to the target plus, for every live defender
    closer than ``avoid_radius``, a push away from it and sideways around it (to the side that still
    leads towards the target), weighted by ``((avoid_radius - d) / avoid_radius)^2``. Once the target is
    closer than the defender (by ``commit_margin``), the attacker ignores it and goes for the hit.

    Args:
        config: The game.
        avoid_radius: Distance at which a defender starts to repel.
        avoid_gain: Strength of the avoidance relative to the pull of the target.
        commit_margin: Ignore defenders farther away than the target minus this margin.
    """

    def __init__(
        self,
        config: ODGConfig,
        avoid_radius: float = 0.45,
        avoid_gain: float = 2.5,
        commit_margin: float = 0.0,
    ) -> None:
        super().__init__(config, "attacker")
        for name, v in (("avoid_radius", avoid_radius), ("avoid_gain", avoid_gain)):
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a non-negative number, got {v!r}")
        self.avoid_radius = float(avoid_radius)
        self.avoid_gain = float(avoid_gain)
        self.commit_margin = float(commit_margin)

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        v = self.parse(obs)
        to_target = -v.pos  # the target is the origin
        t_dist = np.linalg.norm(to_target, axis=-1, keepdims=True)
        goal_dir = to_target / np.maximum(t_dist, 1e-9)  # (B, n, 2)
        d = v.foes - v.pos[:, :, None, :]  # (B, n, m, 2) attacker -> defender
        dist = np.linalg.norm(d, axis=-1)  # (B, n, m)
        away = -d / np.maximum(dist, 1e-9)[..., None]
        perp = np.stack([-away[..., 1], away[..., 0]], axis=-1)
        side = np.where((perp * goal_dir[:, :, None, :]).sum(-1, keepdims=True) >= 0.0, 1.0, -1.0)
        ahead = (d * goal_dir[:, :, None, :]).sum(-1) > 0.0
        threat = v.foes_alive & (dist < self.avoid_radius) & ahead
        threat &= dist < t_dist - self.commit_margin
        w = np.where(threat, ((self.avoid_radius - dist) / max(self.avoid_radius, 1e-9)) ** 2, 0.0)
        push = (w[..., None] * (0.5 * away + side * perp)).sum(axis=2)
        direction = goal_dir + self.avoid_gain * push
        return self.steer(v, v.pos + direction)


class InterceptDefenders(TeamPolicyBase):
    """Defenders that intercept attackers, leading their motion.

    Velocity is not observed for other agents, so the lead is geometric and stateless (hence safe under
    batched autoreset): every attacker is assumed to fly straight at the target at its ``max_speed``.
    For each defender-attacker pair the policy finds the earliest time ``t`` (on a grid of ``horizon``
    steps) at which the defender, flying at its ``max_speed``, can reach the attacker's predicted position
    (within the capture distance) before the attacker reaches the target; it aims at that point. When no
    such time exists, it aims at the last point of the attacker's path before the hit, between the
    attacker and the target.

    ``assignment="nearest"``: every defender chases the live attacker it can intercept soonest (several
    may chase the same one). ``assignment="assigned"``: attackers are shared out by a greedy matching on
    the intercept times (the earliest pair first, each attacker taken at most once until every live
    attacker has a defender), so the defenders spread over the attackers. With no live attacker a
    defender returns to the target.

    Args:
        config: The game.
        assignment: ``"nearest"`` or ``"assigned"``.
        horizon: Number of game steps looked ahead.
    """

    def __init__(self, config: ODGConfig, assignment: Assignment = "assigned", horizon: int = 40) -> None:
        super().__init__(config, "defender")
        if assignment not in ASSIGNMENTS:
            raise ValueError(f"assignment must be one of {ASSIGNMENTS}, got {assignment!r}")
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise ValueError(f"horizon must be a positive int, got {horizon!r}")
        self.assignment: Assignment = assignment
        self.horizon = horizon

    def __repr__(self) -> str:
        return f"InterceptDefenders(assignment={self.assignment!r}, n_team={self.n_team})"

    def _team_positions(self, v: TeamView) -> tuple[FloatArray, BoolArray, FloatArray, BoolArray]:
        """Per world: defender positions ``(B, n, 2)``, defenders alive ``(B, n)``, attackers, alive."""
        n = self.n_team
        b = v.pos.shape[0]
        alive = np.ones((b, n), dtype=bool)
        if n > 1:
            # Row 0 sees defenders 1..n-1, row 1 sees defender 0 (first in its teammate list).
            alive[:, 1:] = v.mates_alive[:, 0]
            alive[:, 0] = v.mates_alive[:, 1, 0]
        return v.pos, alive, v.foes[:, 0], v.foes_alive[:, 0]

    def intercepts(self, v: TeamView) -> tuple[FloatArray, FloatArray]:
        """Intercept times ``(B, n, m)`` (in steps, ``inf`` for dead attackers) and aim points ``(B, n, m, 2)``."""
        c = self.config
        vd, _, _ = self._physics("defender")
        va, _, _ = self._physics("attacker")
        rd, ra = c.agent_radius  # type: ignore[misc]
        capture = rd + ra
        hit = ra + c.target_radius
        d_pos, _, a_pos, a_alive = self._team_positions(v)
        a_dist = np.linalg.norm(a_pos, axis=-1)  # (B, m)
        a_dir = -a_pos / np.maximum(a_dist, 1e-9)[..., None]
        # Time (in steps) until the attacker would hit the target flying straight at it.
        t_hit = np.maximum(a_dist - hit, 0.0) / (va * c.dt)  # (B, m)
        ts = np.arange(self.horizon + 1, dtype=np.float64)  # (K,)
        # The attacker's predicted path, one array per coordinate: (B, m, K) each.
        run = va * c.dt * np.minimum(ts[None, None, :], t_hit[..., None])
        path_x = a_pos[..., 0, None] + a_dir[..., 0, None] * run
        path_y = a_pos[..., 1, None] + a_dir[..., 1, None] * run
        # Distance from each defender to each point of each path: (B, n, m, K). Computed per coordinate
        # (sqrt(dx * dx + dy * dy), the same floats as a norm over a trailing axis of 2, at a fraction of
        # the cost of the 5-d arrays).
        dx = path_x[:, None] - d_pos[:, :, 0, None, None]
        dy = path_y[:, None] - d_pos[:, :, 1, None, None]
        dx *= dx
        dy *= dy
        dx += dy
        gap = np.sqrt(dx, out=dx)
        reach = vd * c.dt * ts + capture
        ok = gap <= reach
        ok &= (ts <= t_hit[..., None] + 1.0)[:, None]
        found = ok.any(axis=-1)  # (B, n, m)
        first = np.where(found, ok.argmax(axis=-1), self.horizon)  # (B, n, m)
        k_aim = np.where(found, first, np.minimum(np.ceil(t_hit), self.horizon)[:, None, :])
        k_aim = k_aim.astype(np.intp)
        b, _, m = first.shape
        w_idx = np.arange(b)[:, None, None]
        m_idx = np.arange(m)[None, None, :]
        aim = np.stack([path_x[w_idx, m_idx, k_aim], path_y[w_idx, m_idx, k_aim]], axis=-1)
        times = np.where(found, first.astype(np.float64), self.horizon + gap[..., -1])
        times = np.where(a_alive[:, None, :], times, np.inf)
        return times, aim

    def choose(self, times: FloatArray, d_alive: BoolArray) -> NDArray[np.intp]:
        """Attacker index chosen by each defender ``(B, n)`` from intercept times ``(B, n, m)``."""
        if self.assignment == "nearest":
            return np.asarray(times.argmin(axis=-1), dtype=np.intp)
        b, n, m = times.shape
        rows = np.arange(b)
        choice = np.asarray(times.argmin(axis=-1), dtype=np.intp)  # fallback for dead defenders
        free = d_alive.copy()  # defenders still to assign
        load = np.zeros((b, m), dtype=np.int64)
        a_live = np.isfinite(times).any(axis=1)  # (B, m)
        for _ in range(n):
            if not free.any():
                break
            big = np.iinfo(np.int64).max
            min_load = np.where(a_live, load, big).min(axis=1, keepdims=True)
            open_cols = a_live & (load == min_load)
            cost = np.where(free[:, :, None] & open_cols[:, None, :], times, np.inf)
            flat = cost.reshape(b, -1).argmin(axis=1)
            valid = np.isfinite(cost.reshape(b, -1)[rows, flat])
            di, ai = np.divmod(flat, m)
            w = rows[valid]
            choice[w, di[valid]] = ai[valid]
            free[w, di[valid]] = False
            load[w, ai[valid]] += 1
        return choice

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        v = self.parse(obs)
        times, aim = self.intercepts(v)
        _, d_alive, _, a_alive = self._team_positions(v)
        choice = self.choose(times, d_alive)  # (B, n)
        goal = np.take_along_axis(aim, choice[:, :, None, None], axis=2)[:, :, 0]  # (B, n, 2)
        # No live attacker (only between the last crash and the reset): go home.
        any_live = np.asarray(a_alive.any(axis=1))
        goal = np.where(any_live[:, None, None], goal, 0.0)
        return self.steer(v, goal)


def scripted_policy(config: ODGConfig, team: Team) -> Policy:
    """The team's scripted default: :class:`InterceptDefenders` or :class:`HeadForTargetAttackers`."""
    if check_team(team) == "defender":
        return InterceptDefenders(config)
    return HeadForTargetAttackers(config)


def make_policy(name: str, config: ODGConfig, team: Team, seed: int | None = None) -> Policy:
    """A reference policy by name.

    Args:
        name: ``"random"``, ``"scripted"`` (the team's scripted default) or ``"zero"``.
        config: The game.
        team: ``"defender"`` or ``"attacker"``.
        seed: Seed of the random policy's generator (ignored by the deterministic ones).
    """
    check_team(team)
    if name == "random":
        return RandomPolicy(config, team, seed=seed)
    if name == "scripted":
        return scripted_policy(config, team)
    if name == "zero":
        return ZeroPolicy(config, team)
    raise ValueError(f"policy name must be one of {POLICY_NAMES}, got {name!r}")
