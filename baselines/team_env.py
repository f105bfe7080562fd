"""One team of the ODG as a PettingZoo ParallelEnv, and the SuperSuit vector env SB3 trains on.

:class:`TeamParallelEnv` wraps the fixed-roster ODG (:mod:`odg_env.envs.fixed_roster`) and keeps only the
learner team's agents; the opponent team is driven inside the env by a fixed team policy (any spec of
:func:`odg_env.eval.policy.resolve_policy`: an anchor name, ``"module:attr"`` or a policy object), reseeded
on ``reset(seed)`` exactly as the Gymnasium envs reseed theirs (``odg_env.envs._common.reseed_opponent``). The
opponent sees the real observations of its whole team (frozen agents included, as the policy protocol
says); the learners see what the fixed-roster env gives them (zeros for crashed agents).

:func:`make_team_vec_env` turns it into an SB3 ``VecEnv`` with SuperSuit: ``pettingzoo_env_to_vec_env_v1``
makes every learner agent one slot (so one SB3 policy is shared by the team: independent learners with
parameter sharing), ``concat_vec_envs_v1`` stacks ``num_copies`` games, and two small SB3 wrappers
finish the job: :class:`SeedableVecEnv` (SuperSuit's ``ConcatVecEnv`` has no ``seed`` method, which SB3
calls when an algorithm gets a ``seed``) and SB3's ``VecMonitor`` (episode returns and lengths per slot).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pettingzoo.utils.wrappers import BaseParallelWrapper

from odg_env._extras import raise_missing_extra
from odg_env.config import ODGConfig, make_config
from odg_env.envs._common import reseed_opponent
from odg_env.envs.fixed_roster import FixedRosterParallelEnv, fixed_roster
from odg_env.envs.parallel import AgentID, ParallelStep, parallel_env
from odg_env.eval.policy import (
    PolicySpec,
    Team,
    check_policy_output,
    check_team,
    other_team,
    resolve_policy,
    team_rows,
)

try:  # the baselines extra
    import supersuit as ss
    from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor
except ModuleNotFoundError as err:
    raise_missing_extra(err, "baselines", "odg_baselines")


class TeamParallelEnv(BaseParallelWrapper[AgentID, NDArray[np.float32], NDArray[np.float32]]):
    """The learner team's agents of a fixed-roster ODG, the other team played by ``opponent``.

    Args:
        env: A fixed-roster ODG env (``fixed_roster(odg_env.parallel_env(...))``).
        team: The learner team, ``"defender"`` or ``"attacker"``.
        opponent: The opponent's policy: ``"random"``, ``"scripted"``, ``"zero"``, ``"module:attr"`` or a
            policy object.
        seed: Seed of a random opponent's generator; a ``reset(seed)`` reseeds it from the reset seed.
    """

    def __init__(
        self,
        env: FixedRosterParallelEnv,
        team: Team,
        opponent: PolicySpec = "scripted",
        seed: int | None = None,
    ) -> None:
        if not isinstance(env, FixedRosterParallelEnv):
            raise TypeError(f"env must be a FixedRosterParallelEnv, got {type(env).__name__}")
        super().__init__(env)
        self.team: Team = check_team(team)
        self.config: ODGConfig = env.unwrapped.config
        opp = other_team(self.team)
        self.opponent = resolve_policy(opponent, self.config, opp, seed=seed, who="opponent")
        self._rows = team_rows(self.config, self.team)
        self._opp_rows = team_rows(self.config, opp)
        names = self.config.agent_names
        self.possible_agents: list[AgentID] = names[self._rows]
        self.opponent_agents: list[AgentID] = names[self._opp_rows]
        self.agents: list[AgentID] = []
        self.metadata = {**env.metadata, "name": f"{env.metadata['name']}_{self.team}"}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[AgentID, NDArray[np.float32]], dict[AgentID, dict[str, Any]]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        reseed_opponent(self.opponent, seed)  # as the Gymnasium envs do: a stream apart from the world's
        self.agents = self.possible_agents[:]
        return {a: obs[a] for a in self.agents}, {a: infos[a] for a in self.agents}

    def step(self, actions: dict[AgentID, Any]) -> ParallelStep:
        if not self.agents:
            raise RuntimeError("the episode has ended (or reset() was never called); call reset() first")
        unknown = [a for a in actions if a not in self.agents]
        if unknown:
            raise ValueError(f"actions given for agents outside the {self.team} team: {unknown}")
        opp_obs = self.env.unwrapped.sim.observe()[:, self._opp_rows]  # (1, n_opp, obs_dim), frozen rows too
        n_opp = len(self.opponent_agents)
        opp_act = check_policy_output(self.opponent.act(opp_obs), (1, n_opp, 2), "opponent policy")[0]
        joint = {**dict(zip(self.opponent_agents, opp_act, strict=True)), **actions}
        obs, rew, term, trunc, infos = self.env.step(joint)
        keep = self.possible_agents
        if not self.env.agents:
            self.agents = []
        return (
            {a: obs[a] for a in keep},
            {a: rew[a] for a in keep},
            {a: term[a] for a in keep},
            {a: trunc[a] for a in keep},
            {a: infos[a] for a in keep},
        )

    def observation_space(self, agent: AgentID) -> Any:
        return self.env.observation_space(agent)

    def action_space(self, agent: AgentID) -> Any:
        return self.env.action_space(agent)


def team_parallel_env(
    team: Team,
    opponent: PolicySpec = "scripted",
    *,
    config: ODGConfig | None = None,
    seed: int | None = None,
    **config_kwargs: Any,
) -> TeamParallelEnv:
    """:class:`TeamParallelEnv` over a new fixed-roster ODG; keyword arguments are config fields."""
    cfg = make_config(config, **config_kwargs)
    return TeamParallelEnv(fixed_roster(parallel_env(config=cfg)), team, opponent, seed=seed)


class SeedableVecEnv(VecEnvWrapper):
    """SuperSuit's SB3 vec env with a working ``seed``.

    SB3 algorithms given a ``seed`` call ``env.seed(seed)``, which SuperSuit forwards to its
    ``ConcatVecEnv``, which has no ``seed`` (``AttributeError``). Here ``seed(s)`` is kept for the next
    ``reset()``, which then resets game ``i`` with ``s + i`` (each game then keeps its own generator).
    """

    def __init__(self, venv: Any) -> None:
        self._supersuit: Any = venv  # SuperSuit's SB3VecEnvWrapper around its ConcatVecEnv
        self._pending_seed: int | None = None
        super().__init__(venv)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        # SuperSuit's ConcatVecEnv has no get_attr; SB3 asks for render_mode when it wraps an env.
        if attr_name == "render_mode":
            return [self._supersuit.render_mode] * self.num_envs
        return list(self.venv.get_attr(attr_name, indices))

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        self._pending_seed = None if seed is None else int(seed)
        return [None if seed is None else int(seed) + i for i in range(self.num_envs)]

    def reset(self) -> Any:
        if self._pending_seed is not None:
            obs, infos = self._supersuit.venv.reset(seed=self._pending_seed)
            self._pending_seed = None
            self._supersuit.reset_infos = infos
        else:
            obs = self._supersuit.reset()
        self.reset_infos = self._supersuit.reset_infos
        return obs

    def step_wait(self) -> Any:
        return self.venv.step_wait()


def make_team_vec_env(
    team: Team,
    opponent: PolicySpec = "scripted",
    *,
    config: ODGConfig | None = None,
    num_copies: int = 4,
    seed: int | None = 0,
    monitor: bool = True,
    **config_kwargs: Any,
) -> Any:
    """An SB3 ``VecEnv`` with one slot per learner agent per game copy.

    Args:
        team: The learner team.
        opponent: The fixed opponent policy (name or object).
        config: The game; keyword arguments override its fields.
        num_copies: Games run side by side (``num_envs = num_copies * n_team``).
        seed: Seed of the first reset (game ``i`` gets ``seed + i``); ``None`` for fresh entropy.
        monitor: Wrap in SB3's ``VecMonitor`` (episode statistics in ``infos``).
    """
    if isinstance(num_copies, bool) or not isinstance(num_copies, int) or num_copies < 1:
        raise ValueError(f"num_copies must be a positive int, got {num_copies!r}")
    par = team_parallel_env(team, opponent, config=config, seed=seed, **config_kwargs)
    vec = ss.pettingzoo_env_to_vec_env_v1(par)
    vec = ss.concat_vec_envs_v1(vec, num_copies, num_cpus=0, base_class="stable_baselines3")
    out: Any = SeedableVecEnv(vec)
    out.seed(seed)
    if monitor:
        out = VecMonitor(out)
    return out
