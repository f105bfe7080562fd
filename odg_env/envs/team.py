"""Single-team Gymnasium view of the ODG: one team learns, the other runs a fixed policy.

Registered on ``import odg_env`` as ``odg_env/ODG-Defense-v0`` (the learner is the defending team) and
``odg_env/ODG-Attack-v0`` (the attacking team); see :class:`ODGTeamEnv` for the documentation and
:mod:`odg_env.envs.team_vector` for the native batched version.

Example:
    >>> import gymnasium
    >>> import numpy as np
    >>> import odg_env  # registers the ids
    >>> env = gymnasium.make("odg_env/ODG-Defense-v0", preset="4v3", opponent="scripted")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.action_space.shape
    ((4, 16), (4, 2))
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros((4, 2), np.float32))
    >>> info["outcome"], info["step"]
    ('running', 1)
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from odg_env.config import ODGConfig
from odg_env.envs._common import (
    OneWorldShell,
    TeamShell,
    check_seed,
    check_team_actions,
    reseed_opponent,
)
from odg_env.eval.policy import PolicySpec, check_policy_output
from odg_env.render.renderer import RENDER_MODES, LazyRenderer
from odg_env.sim import BatchedODG
from odg_env.sim.state import OUTCOMES, RUNNING, TIMEOUT


class ODGTeamEnv(OneWorldShell, TeamShell, gymnasium.Env[NDArray[np.float32], NDArray[np.float32]]):
    """The ODG as a single-agent Gymnasium env: one team is the learner, the other a fixed policy.

    ## Description

    The crash-tolerant offensive-defensive game of Li et al. (2023) (the full rules are the docstring of
    :mod:`odg_env.envs.parallel`) seen by one team. ``team="defender"`` (``odg_env/ODG-Defense-v0``) lets the
    learner control all ``n_defenders`` defenders against ``opponent`` attackers; ``team="attacker"``
    (``odg_env/ODG-Attack-v0``) the reverse. The opponent is scripted by default
    (:mod:`odg_env.eval.scripted`), or ``"random"``, ``"zero"``, or any object with an ``act`` method of the
    :mod:`odg_env.eval.policy` protocol (a trained actor, for instance). One world of
    :class:`~odg_env.BatchedODG` runs underneath.

    ## Action Space

    ``Box(-1, 1, (n_team, 2), float32)``: row ``i`` is the force ``(F_x, F_y)``, as a fraction of
    ``max_force``, of the learner team's ``i``-th agent (team order: ``defender_0 ...`` or
    ``attacker_0 ...``). Values outside ``[-1, 1]`` are clipped; actions that are not real numbers
    (bools, strings, complex numbers, object arrays) raise a ``TypeError`` naming the agent, a wrong
    shape or a NaN or infinite action a ``ValueError`` (naming the agent). Rows of frozen (crashed)
    agents are ignored.

    ## Observation Space

    ``Box(-inf, inf, (n_team, obs_dim), float32)``: row ``i`` is the observation of the team's ``i``-th
    agent, with the layout of :mod:`odg_env.envs.parallel` (own position relative to the target, own
    velocity, the other agents' positions relative to the target, teammates first, the sentinel for
    frozen agents, alive bits with ``alive_flags``); ``obs_dim = 4 + 2 (N - 1)`` (``+ N - 1`` with
    ``alive_flags``).
    The row of a frozen agent keeps showing the observation of the step it crashed.

    ## Rewards

    The mean of the paper's per-agent rewards (equations 5-7) over the learner team's agents that acted
    this step (alive at its start); 0 when none did (every learner agent frozen while the world goes
    on). With the default ``shared_defender_reward=True`` every defender gets the same eq. (7) value, so
    the defenders' team reward is exactly eq. (7).

    ## Starting State

    Target fixed at ``target_position`` (or uniform in the canvas with ``random_target``), every agent
    uniform in ``[-canvas, canvas]^2`` without overlap, zero velocities (see :mod:`odg_env.envs.parallel`).

    ## Episode End

    * Termination: the world ends by a win, an attacker hits the target (``attackers_win``) or every
      attacker has crashed (``defenders_win``).
    * Truncation: ``max_cycles`` steps (default 25) without a win (``timeout``). The env truncates on its
      own, so the ids are registered without ``max_episode_steps`` (no ``TimeLimit`` wrapper).

    A learner agent that crashes is not an episode end: the episode goes on with its teammates.
    ``info`` holds ``outcome`` (``"running"``, ``"attackers_win"``, ``"defenders_win"``,
    ``"timeout"``), ``step``, ``alive`` (``(n_team,)`` bool after the step), ``crashed`` (``(n_team,)``,
    crashed this step), ``hit_target`` (``(n_team,)``, attackers that hit the target this step),
    ``opponent_alive`` (``(n_opponents,)``) and ``agent_rewards`` (``(n_team,)`` per-agent rewards).

    ## Arguments

    ```python
    import gymnasium
    import odg_env  # registers the ids

    env = gymnasium.make("odg_env/ODG-Defense-v0", opponent="scripted", n_defenders=4, crash_mode="continue")
    env = gymnasium.make("odg_env:odg_env/ODG-Attack-v0", preset="3v5")  # imports odg_env first
    ```

    * ``team``: ``"defender"`` or ``"attacker"`` (fixed by the id).
    * ``opponent``: the other team's policy, any spec of :func:`odg_env.eval.policy.resolve_policy`:
      ``"scripted"`` (default), ``"random"``, ``"zero"``, ``"module:attr"`` or a policy object. Its
      randomness is seeded from ``reset(seed)``, so one seed gives one episode.
    * ``config``: an :class:`~odg_env.ODGConfig`; any :class:`~odg_env.ODGConfig` field (``preset``,
      ``n_defenders``, ``n_attackers``, ``crash_mode``, ``max_cycles``, ...) as a keyword, validated
      against the documented ranges of :class:`~odg_env.ODGConfig` (a bad value raises a ``ValueError``
      naming the field; a wrong type or an unknown name a ``TypeError``).
    * ``render_mode``: ``None``, ``"human"`` or ``"rgb_array"`` (needs the ``render`` extra).

    Seeding only through ``reset(seed=...)``, with a non-negative int (numpy ints too) or ``None``
    (anything else raises a ``TypeError`` naming ``seed``, a negative int a ``ValueError``): it seeds ``self.np_random``, which is the world's generator
    itself (spawns draw from it), and reseeds the opponent (when it has ``reset``) with
    :func:`odg_env.envs._common.opponent_seed` of it, a stream independent of the world's.

    ## Version History

    * v0: Initial release (odg-env 0.1.0).
    """

    # Gymnasium declares `metadata` as an instance attribute, so no ClassVar (mypy would refuse it).
    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        team: str = "defender",
        opponent: PolicySpec = "scripted",
        config: ODGConfig | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        self._set_team(team, opponent, config, render_mode, kwargs)
        self.sim = BatchedODG(self.config, num_worlds=1)
        obs_dim = self.config.obs_dim
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.n_team, obs_dim), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (self.n_team, 2), np.float32)
        self._obs = np.zeros((self.n_team, obs_dim), dtype=np.float32)
        self._agent_names = self.config.agent_names[self._mine]
        self._full_obs = np.zeros((1, self.config.n_agents, obs_dim), dtype=np.float32)
        self._actions = np.zeros((1, self.config.n_agents, 2))
        self._renderer = LazyRenderer(
            self.config, render_mode, self.metadata["render_fps"], "to gymnasium.make"
        )

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        seed = check_seed(seed)  # before Gymnasium's own check, whose error is not a TypeError
        super().reset(seed=seed)
        # The world draws its spawns from the env's own generator: one stream per env.
        self._full_obs = self.sim.reset(generators=[self.np_random])
        reseed_opponent(self.opponent, seed)
        self._obs = self._full_obs[0, self._mine].copy()
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), self._info(None)

    def step(self, action: ArrayLike) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self.sim.done[0]:
            raise RuntimeError("the episode has ended (or reset() was never called); call reset() first")
        mine = check_team_actions(action, (self.n_team, 2), "action", self._agent_names)
        theirs = check_policy_output(
            self.opponent.act(self._full_obs[:, self._theirs]), (1, self.n_opponents, 2), "opponent policy"
        )
        self._actions[0, self._mine] = mine
        self._actions[:, self._theirs] = theirs
        out = self.sim.step(self._actions)
        self._full_obs = out.obs
        acted = out.acted[0, self._mine]
        # Frozen agents keep the observation of the step they crashed.
        self._obs = np.where(acted[:, None], out.obs[0, self._mine], self._obs)
        rewards = out.rewards[0, self._mine]
        reward = float(rewards[acted].mean()) if acted.any() else 0.0
        code = int(out.outcome[0])
        terminated = code not in (RUNNING, TIMEOUT)
        truncated = code == TIMEOUT
        info = self._info(out)
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), reward, terminated, truncated, info

    def _info(self, out: Any) -> dict[str, Any]:
        alive = self.sim.alive[0]
        info: dict[str, Any] = {
            "outcome": OUTCOMES[int(self.sim.outcome[0])],
            "step": int(self.sim.steps[0]),
            "alive": alive[self._mine].copy(),
            "opponent_alive": alive[self._theirs].copy(),
        }
        if out is None:
            info["crashed"] = np.zeros(self.n_team, dtype=bool)
            info["hit_target"] = np.zeros(self.n_team, dtype=bool)
            info["agent_rewards"] = np.zeros(self.n_team)
        else:
            info["crashed"] = out.events.crashed[0, self._mine].copy()
            info["hit_target"] = out.events.hit_target[0, self._mine].copy()
            info["agent_rewards"] = out.rewards[0, self._mine].copy()
        return info
