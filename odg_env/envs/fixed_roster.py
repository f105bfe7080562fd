"""A fixed-roster view of the ODG for libraries that need a constant set of agents.

Stable-Baselines3 through SuperSuit's ``pettingzoo_env_to_vec_env_v1`` treats every agent as one slot of a
vector env and requires ``agents == possible_agents`` after every step. In the ODG (``crash_mode="freeze"``)
a crashed agent leaves ``agents``. :func:`fixed_roster` wraps a
:class:`~odg_env.envs.parallel.ODGParallelEnv` so that:

- ``agents`` always equals ``possible_agents`` from ``reset()`` until the episode ends, and is empty after;
- a crashed agent is *down*: it keeps its slot, its reward is 0 from the step after its crash on (the crash
  step itself pays the real reward, collision penalty included), its actions are ignored (and may be
  omitted), and its ``infos[agent]["down"]`` is ``True`` (``False`` for live agents). Its observation is
  described below;
- every info holds the keys of the raw env (:data:`~odg_env.envs.parallel.INFO_KEYS`) plus ``down``
  (``bool``) and ``crash_observation`` (the agent's observation of its crash step, float32 zeros until it
  crashes), at reset and at every step, numbers only;
- the episode ends for everyone together: on the step the game ends every agent, down or not, reports
  ``terminated=True`` if it ended by a win (``attackers_win`` or ``defenders_win``) or ``truncated=True`` if
  it ended by the ``max_cycles`` timeout, and every info's ``outcome`` is the outcome's code (0,
  ``running``, before). Before that step every agent reports ``terminated=truncated=False``, even on the
  step it crashes (``infos[agent]["crashed"]`` says so).

Through SuperSuit's ``pettingzoo_env_to_vec_env_v1`` the vec env resets a game on its last step and
merges the reset infos over that step's infos; since they have the same keys, the infos SB3 sees on a
``done`` step are the new episode's (``step`` 0, ``outcome`` 0), with the last observation in
``terminal_observation``. Read outcomes from the env itself, or evaluate with :mod:`odg_env.eval`.

Observation of a down agent
---------------------------

``down_observation="zeros"`` (default): a vector of zeros, from the crash step on. Zeros is SuperSuit's
``black_death`` convention and, in the ODG, a point no live agent sees (its own position exactly on the
target centre, at rest, with every other agent there too), so a parameter-shared value function can learn
that it is worth 0, which is what a down agent gets until the end. The crash-step observation in
``infos[agent]["crash_observation"]`` keeps what the agent saw when it crashed.

``down_observation="last"``: the agent's observation of its crash step, repeated unchanged. Use it when
a policy should see where it froze; its rows are then indistinguishable from a live agent's observation
(the ODG observation has no own-alive bit), so mask them with ``infos[agent]["down"]``.

Why not SuperSuit's ``black_death_v3``
--------------------------------------

SuperSuit 3.11's ``black_death_par.step`` computes ``env_is_done = (terminations & truncations).all()``:
an episode is "done" only if every agent is terminated *and* truncated on the same step, which the ODG
(like any PettingZoo env) reports only when every agent still present crashes on the ``max_cycles``
step. So ``black_death_v3(parallel_env())`` never says done, neither at
a ``max_cycles`` timeout nor at a win; ``pettingzoo_env_to_vec_env_v1`` never resets it, and the next step
raises ``RuntimeError`` from the ended game (``tests/test_fixed_roster.py`` demonstrates both); the ODG
env notices that SuperSuit's black death stepped it after the end and raises
:class:`NeedsFixedRosterError` (a ``RuntimeError``) naming ``fixed_roster``. The raw env given straight
to ``pettingzoo_env_to_vec_env_v1`` raises that error at its first crash, where SuperSuit would fail
with an ``AssertionError`` pointing to ``black_death``. Use ``fixed_roster`` instead::

    import supersuit as ss
    import odg_env
    from odg_env.envs.fixed_roster import fixed_roster

    vec = ss.pettingzoo_env_to_vec_env_v1(fixed_roster(odg_env.parallel_env(preset="3v3")))
    vec = ss.concat_vec_envs_v1(vec, 4, base_class="stable_baselines3")
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from pettingzoo.utils.wrappers import BaseParallelWrapper

from odg_env.envs._supersuit import NeedsFixedRosterError
from odg_env.envs.parallel import AgentID, ODGParallelEnv, ParallelStep
from odg_env.sim.state import ATTACKERS_WIN, DEFENDERS_WIN, RUNNING

__all__ = ["DOWN_OBSERVATIONS", "FixedRosterParallelEnv", "NeedsFixedRosterError", "fixed_roster"]

DownObservation = Literal["zeros", "last"]
DOWN_OBSERVATIONS: tuple[str, ...] = ("zeros", "last")


class FixedRosterParallelEnv(BaseParallelWrapper[AgentID, NDArray[np.float32], NDArray[np.float32]]):
    """An ODG ``ParallelEnv`` whose ``agents`` never shrink during an episode; see the module docstring.

    Args:
        env: The ODG parallel env to wrap (``odg_env.parallel_env(...)``), any crash mode.
        down_observation: ``"zeros"`` or ``"last"``: what a crashed agent observes.
    """

    def __init__(self, env: ODGParallelEnv, down_observation: DownObservation = "zeros") -> None:
        if not isinstance(env, ODGParallelEnv):
            raise TypeError(f"fixed_roster wraps an ODGParallelEnv, got {type(env).__name__}")
        if down_observation not in DOWN_OBSERVATIONS:
            raise ValueError(f"down_observation must be one of {DOWN_OBSERVATIONS}, got {down_observation!r}")
        super().__init__(env)
        self.down_observation = down_observation
        self.metadata = {**env.metadata, "name": f"{env.metadata['name']}_fixed_roster"}
        self.possible_agents: list[AgentID] = list(env.possible_agents)
        self.agents: list[AgentID] = []
        self.render_mode = env.render_mode
        self._down_obs: dict[AgentID, NDArray[np.float32]] = {}
        self._crash_obs: dict[AgentID, NDArray[np.float32]] = {}
        self._obs_dim = env.config.obs_dim

    @property
    def down(self) -> list[AgentID]:
        """The agents that have crashed in this episode (in global order)."""
        return [a for a in self.possible_agents if a in self._down_obs]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[AgentID, NDArray[np.float32]], dict[AgentID, dict[str, Any]]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self._down_obs = {}
        self._crash_obs = {}
        self.agents = self.possible_agents[:]
        for info in infos.values():
            info["down"] = False
            info["crash_observation"] = np.zeros(self._obs_dim, np.float32)
        return obs, infos

    def step(self, actions: dict[AgentID, Any]) -> ParallelStep:
        if not self.agents:
            raise RuntimeError("the episode has ended (or reset() was never called); call reset() first")
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict from agent name to action, got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self.agents]
        if unknown:
            raise ValueError(f"actions given for unknown agents {unknown}; agents are {self.possible_agents}")
        live = self.env.agents
        obs, rew, _, _, infos = self.env.step({a: actions[a] for a in live if a in actions})
        # The game has ended exactly when the outcome code is no longer RUNNING (every info has it).
        first = infos[live[0]]
        outcome, step = first["outcome"], first["step"]
        ended = outcome != RUNNING

        observations: dict[AgentID, NDArray[np.float32]] = {}
        rewards: dict[AgentID, float] = {}
        infos_out: dict[AgentID, dict[str, Any]] = {}
        for a in self.possible_agents:
            if a in live:
                info = infos[a]
                rewards[a] = rew[a]
                if info["crashed"]:
                    self._crash_obs[a] = obs[a]
                    self._down_obs[a] = np.zeros_like(obs[a]) if self.down_observation == "zeros" else obs[a]
                observations[a] = self._down_obs.get(a, obs[a])
                info["down"] = a in self._down_obs
            else:
                observations[a] = self._down_obs[a]
                rewards[a] = 0.0
                info = {
                    "step": step,
                    "crashed": False,
                    "hit_target": False,
                    "collisions": 0,
                    "outcome": outcome,
                    "down": True,
                }
            crash_obs = self._crash_obs.get(a)
            info["crash_observation"] = (
                np.zeros(self._obs_dim, np.float32) if crash_obs is None else crash_obs.copy()
            )
            infos_out[a] = info

        win = outcome in (ATTACKERS_WIN, DEFENDERS_WIN)
        terminations = dict.fromkeys(self.possible_agents, win)
        truncations = dict.fromkeys(self.possible_agents, ended and not win)
        if ended:
            self.agents = []
        return observations, rewards, terminations, truncations, infos_out


def fixed_roster(env: ODGParallelEnv, down_observation: DownObservation = "zeros") -> FixedRosterParallelEnv:
    """Wrap an ODG parallel env so that crashed agents keep their slot (see the module docstring)."""
    return FixedRosterParallelEnv(env, down_observation=down_observation)
