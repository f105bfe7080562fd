"""Native batched Gymnasium ``VectorEnv`` of the single-team ODG, on one :class:`~odg_env.BatchedODG`.

``gymnasium.make_vec("odg_env/ODG-Defense-v0", num_envs=B, vectorization_mode="vector_entry_point")``
returns an :class:`ODGTeamVectorEnv`: ``B`` worlds advanced by one numpy call per step, no subprocesses
and no copies of a scalar env. Sub-env ``k`` behaves exactly like an :class:`~odg_env.envs.team.ODGTeamEnv`
seeded with ``seed + k`` (given a deterministic opponent such as the scripted default). With
``backend="torch", device="cuda"`` the batch lives on a GPU and the env takes and returns torch tensors
there.

Example:
    >>> import gymnasium
    >>> import numpy as np
    >>> import odg_env  # registers the ids
    >>> envs = gymnasium.make_vec("odg_env/ODG-Attack-v0", num_envs=8, vectorization_mode="vector_entry_point")
    >>> obs, infos = envs.reset(seed=0)
    >>> obs.shape
    (8, 3, 14)
    >>> obs, rewards, terminated, truncated, infos = envs.step(np.zeros((8, 3, 2), np.float32))
    >>> rewards.shape, terminated.dtype
    ((8,), dtype('bool'))
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import ArrayLike, NDArray

from odg_env.config import ODGConfig
from odg_env.envs._common import (
    TeamShell,
    check_team_actions,
    check_tensor_actions,
    check_tensor_policy_output,
    is_tensor,
    reseed_opponent,
)
from odg_env.eval.policy import PolicySpec, accepts_tensors, check_policy_output
from odg_env.render.renderer import RENDER_MODES, LazyRenderer
from odg_env.sim import BatchedODG, WorldView
from odg_env.sim.state import OUTCOMES, RUNNING, TIMEOUT

_OUTCOME_NAMES = np.asarray(OUTCOMES, dtype=object)


def _copy(a: Any) -> Any:
    """A copy of a numpy array or a torch tensor (on its device)."""
    return a.clone() if is_tensor(a) else np.array(a, copy=True)


class ODGTeamVectorEnv(TeamShell, VectorEnv[Any, Any, Any]):
    """``num_envs`` single-team ODG envs (see :class:`~odg_env.envs.team.ODGTeamEnv`) in one batched world.

    Spaces are the scalar env's batched with :func:`gymnasium.vector.utils.batch_space`: observations
    ``(num_envs, n_team, obs_dim)``, actions ``Box(-1, 1, (num_envs, n_team, 2))``; rewards, terminations
    and truncations are ``(num_envs,)`` arrays, with the scalar env's meaning per sub-env.

    Autoreset: ``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP`` (Gymnasium's default). The step
    on which sub-env ``k`` terminates or truncates returns its last observation; on the next ``step`` it
    is reset (by mask, with its own generator) and that step returns its first observation, reward 0,
    ``terminated = truncated = False``, and ignores its action: the simulator does not advance it
    (``BatchedODG.step(..., active=...)``). The opponent policy is still called on the whole batch that
    step, so it sees the reset sub-envs' first observations; their opponent actions are ignored too.

    ``autoreset_mode=AutoresetMode.SAME_STEP`` (or ``"same-step"``; numpy backend only): the step on
    which sub-env ``k`` ends resets it at once (with its own generator) and returns its *first*
    observation, with that step's reward and flags; ``infos["final_obs"][k]`` holds its last observation
    and ``infos["final_info"][k]`` the dict of its last step's infos (object arrays, ``None`` elsewhere,
    masks ``_final_obs`` and ``_final_info``: Gymnasium's ``SyncVectorEnv`` convention), while the other
    ``infos`` of ``k`` describe the new episode (``step`` 0, no crash, ``agent_rewards`` 0). Each
    sub-env's episodes, and the draws of its generator, are the same in both modes; Stable-Baselines3's
    auto-reset has this meaning (``odg_baselines.vec_env`` builds on it).

    Seeding: ``reset(seed=s)`` seeds sub-env ``k`` with ``s + k`` (``reset(seed=[s_0, ...])`` with
    ``s_k``), exactly as a scalar env seeded with ``s + k``; ``reset()`` and the autoresets continue each
    sub-env's own generator. The opponent policy is called once per step on the whole batch and reseeded
    (when it has ``reset``) only by ``reset``; a random opponent therefore draws for all sub-envs from one
    generator, so only deterministic opponents reproduce the scalar envs' trajectories exactly.

    ``infos`` hold, per sub-env (each with an all-true ``_key`` mask, the Gymnasium vector convention),
    the scalar env's ``outcome`` (strings), ``step``, ``alive``, ``opponent_alive``, ``crashed``,
    ``hit_target`` and ``agent_rewards``.

    Torch backend: with ``backend="torch"`` (``device="cpu"`` or ``"cuda[:i]"``, ``dtype="float64"`` or
    ``"float32"``, defaults as :class:`~odg_env.BatchedODG`'s: float32 on every device) the
    worlds are simulated by torch on that device, and, as with Gymnasium's ``NumpyToTorch`` wrapper, the
    env speaks torch: observations (float32), rewards (the simulator's float dtype), terminations and
    truncations (bool) come back as ``torch.Tensor`` on the device, and so do the numeric ``infos``
    values (``step``, ``alive``, ``opponent_alive``, ``crashed``, ``hit_target``, ``agent_rewards``);
    ``outcome`` stays a numpy array of strings and the ``_key`` masks numpy bools. Actions may be a tensor
    (on any device; checked there) or anything numpy accepts. The spaces stay Gymnasium ``Box`` es
    (describing shapes and bounds; ``space.contains`` wants numpy). Per step, the host sees only small
    flags: the finiteness checks of the actions, the ``(B,)`` outcome codes (done mask, ``infos``) and
    the ``(B,)`` mask of the sub-envs being autoreset. The opponent policy gets a host numpy copy of its
    observations and its actions are copied to the device, unless it declares ``accepts_tensors = True``
    (:func:`odg_env.eval.policy.accepts_tensors`): then it gets tensors on the device. The scalar
    Gymnasium env and the PettingZoo env are numpy only.

    Args:
        num_envs: Number of sub-envs ``B``.
        team: The learner team, ``"defender"`` or ``"attacker"``.
        opponent: ``"scripted"``, ``"random"``, ``"zero"``, ``"module:attr"`` or a policy object (see
            :func:`odg_env.eval.policy.resolve_policy`), called on ``(B, n_opponents, obs_dim)``
            observations.
        config: An :class:`~odg_env.ODGConfig`; or its fields as keywords.
        render_mode: ``None``, ``"rgb_array"`` (``render()`` returns one frame per sub-env) or
            ``"human"`` (shows sub-env 0).
        backend: ``"numpy"`` (default) or ``"torch"``.
        device: For torch, ``"cpu"`` (default) or a CUDA device (``"cuda"``, ``"cuda:1"``).
        dtype: For torch, ``"float64"`` or ``"float32"`` (``None``: the simulator's default).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``AutoresetMode.SAME_STEP`` (numpy only).

    Raises:
        ValueError: a bad ``num_envs``, config field, opponent, backend, device (``"cuda"`` without
            CUDA) or dtype.
    """

    # Gymnasium declares `metadata` as an instance attribute, so no ClassVar (mypy would refuse it).
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": list(RENDER_MODES),
        "render_fps": 10,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        team: str = "defender",
        opponent: PolicySpec = "scripted",
        config: ODGConfig | None = None,
        render_mode: str | None = None,
        *,
        backend: str = "numpy",
        device: Any = None,
        dtype: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
        mode = next((m for m in modes if autoreset_mode in (m, m.value)), None)
        if mode is None:
            raise ValueError(
                f"autoreset_mode must be one of {[m.value for m in modes]} (or AutoresetMode), got {autoreset_mode!r}"
            )
        if mode == AutoresetMode.SAME_STEP and backend != "numpy":
            raise ValueError(f"autoreset_mode='same-step' needs backend='numpy', got backend={backend!r}")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.num_envs = int(num_envs)
        self._set_team(team, opponent, config, render_mode, kwargs)
        self.sim = BatchedODG(
            self.config, num_worlds=self.num_envs, backend=backend, device=device, dtype=dtype
        )
        be = self.sim.backend
        #: Whether the opponent policy is called with tensors on the device (see the class docstring).
        self.opponent_on_device = not be.is_numpy and accepts_tensors(self.opponent)
        b, obs_dim = self.num_envs, self.config.obs_dim
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.n_team, obs_dim), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.n_team, 2), np.float32)
        self.observation_space = batch_space(self.single_observation_space, b)
        self.action_space = batch_space(self.single_action_space, b)
        xp, dev = be.xp, be.device
        self._obs = xp.zeros((b, self.n_team, obs_dim), dtype=xp.float32, device=dev)
        self._full_obs = xp.zeros((b, self.config.n_agents, obs_dim), dtype=xp.float32, device=dev)
        self._actions = xp.zeros((b, self.config.n_agents, 2), dtype=be.float_dtype, device=dev)
        self._prev_done = np.zeros(b, dtype=bool)  # host: the sub-envs to autoreset on the next step
        self._started = False
        self._renderer = LazyRenderer(
            self.config, render_mode, self.metadata["render_fps"], "to gymnasium.make_vec"
        )

    # ------------------------------------------------------------------ API
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        elif seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, Sequence):
                raise TypeError(f"seed must be an int, a sequence of ints or None, got {seed!r}")
            seed = list(seed)
        self._full_obs = self.sim.reset(seed=seed)
        reseed_opponent(self.opponent, seed)
        self._obs = _copy(self._full_obs[:, self._mine])
        self._prev_done[:] = False
        self._started = True
        be, shape = self.sim.backend, (self.num_envs, self.n_team)
        no = be.xp.zeros(shape, dtype=be.xp.bool, device=be.device)
        info = self._info(no, _copy(no), be.xp.zeros(shape, dtype=be.float_dtype, device=be.device))
        if self.render_mode == "human":
            self.render()
        return _copy(self._obs), info

    def step(self, actions: ArrayLike) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        be = self.sim.backend
        if be.is_numpy:
            return self._step_numpy(actions)
        xp, shape = be.xp, (self.num_envs, self.n_team, 2)
        if is_tensor(actions):
            mine = check_tensor_actions(actions, shape, "actions", be)
        else:
            mine = be.from_actions(check_team_actions(actions, shape, "actions"))
        resetting = self._prev_done
        any_resetting = bool(resetting.any())
        if any_resetting:  # NEXT_STEP autoreset, as in _step_numpy
            self._full_obs = self.sim.reset(mask=resetting)
        theirs_obs = self._full_obs[:, self._theirs]
        opp_shape = (self.num_envs, self.n_opponents, 2)
        if self.opponent_on_device:
            theirs = check_tensor_policy_output(
                self.opponent.act(theirs_obs), opp_shape, "opponent policy", be
            )
        else:  # a numpy policy: its observations go to the host, its actions come back
            host = check_policy_output(
                self.opponent.act(be.to_numpy(theirs_obs)), opp_shape, "opponent policy"
            )
            theirs = be.from_actions(host)
        self._actions[:, self._mine] = mine
        self._actions[:, self._theirs] = theirs
        out = self.sim.step(self._actions, active=~resetting if any_resetting else None)
        self._full_obs = out.obs

        acted = out.acted[:, self._mine]
        keep = ~acted
        if any_resetting:
            keep = keep & ~be.asarray(resetting, dtype=xp.bool)[:, None]
        self._obs = xp.where(keep[..., None], self._obs, out.obs[:, self._mine])
        agent_rewards = out.rewards[:, self._mine]
        rewards = xp.where(acted, agent_rewards, 0.0).sum(1) / acted.sum(1).clip(1)
        code = out.outcome
        terminated = (code != RUNNING) & (code != TIMEOUT)
        truncated = code == TIMEOUT
        self._prev_done = self.sim.done  # host: the simulator synced the outcome codes already
        info = self._info(
            out.events.crashed[:, self._mine], out.events.hit_target[:, self._mine], agent_rewards
        )
        if self.render_mode == "human":
            self.render()
        return _copy(self._obs), rewards, terminated, truncated, info

    def _step_numpy(
        self, actions: ArrayLike
    ) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]
    ]:
        mine = check_team_actions(actions, (self.num_envs, self.n_team, 2), "actions")
        resetting = self._prev_done
        any_resetting = bool(resetting.any())
        if any_resetting:
            # NEXT_STEP autoreset: the sub-envs that finished last step start afresh (each with its own
            # generator) and sit this step out; the opponent still sees their first observations.
            self._full_obs = self.sim.reset(mask=resetting)
        theirs = check_policy_output(
            self.opponent.act(self._full_obs[:, self._theirs]),
            (self.num_envs, self.n_opponents, 2),
            "opponent policy",
        )
        self._actions[:, self._mine] = mine
        self._actions[:, self._theirs] = theirs
        # Inactive (resetting) worlds come back untouched: first observation, reward 0, no flags.
        out = self.sim.step(self._actions, active=~resetting if any_resetting else None)
        full_obs = out.obs
        self._full_obs = full_obs

        acted = out.acted[:, self._mine]  # (B, n_team)
        new_obs = full_obs[:, self._mine]
        # Frozen agents keep the observation of the step they crashed; reset sub-envs start afresh.
        keep = ~acted & ~resetting[:, None]
        self._obs = np.where(keep[..., None], self._obs, new_obs)
        agent_rewards = out.rewards[:, self._mine]
        n_acted = acted.sum(axis=1)
        rewards = np.where(acted, agent_rewards, 0.0).sum(axis=1) / np.maximum(n_acted, 1)
        code = out.outcome
        terminated = (code != RUNNING) & (code != TIMEOUT)
        truncated = code == TIMEOUT
        self._prev_done = terminated | truncated

        crashed = out.events.crashed[:, self._mine].copy()
        hit = out.events.hit_target[:, self._mine].copy()
        info = self._info(crashed, hit, agent_rewards)
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP and self._prev_done.any():
            info = self._reset_same_step(info, crashed, hit, agent_rewards)
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), rewards, terminated, truncated, info

    def _reset_same_step(
        self, info: dict[str, Any], crashed: NDArray[np.bool_], hit: NDArray[np.bool_], agent_rewards: Any
    ) -> dict[str, Any]:
        """SAME_STEP autoreset of the sub-envs that just ended: the infos of the new episodes, the final
        observations and infos aside (see the class docstring)."""
        done = self._prev_done
        self._prev_done = np.zeros(self.num_envs, dtype=bool)
        final_obs = np.full(self.num_envs, None, dtype=object)
        final_info = np.full(self.num_envs, None, dtype=object)
        keys = [k for k in info if not k.startswith("_")]
        for k in np.flatnonzero(done):
            final_obs[k] = self._obs[k].copy()
            final_info[k] = {key: info[key][k] for key in keys}
        self._full_obs = self.sim.reset(mask=done)
        self._obs[done] = self._full_obs[done][:, self._mine]
        crashed[done] = False
        hit[done] = False
        agent_rewards = np.where(done[:, None], 0.0, agent_rewards)
        info = self._info(crashed, hit, agent_rewards)
        info["final_obs"], info["_final_obs"] = final_obs, done.copy()
        info["final_info"], info["_final_info"] = final_info, done.copy()
        return info

    def _info(self, crashed: Any, hit: Any, agent_rewards: Any) -> dict[str, Any]:
        """The infos of a step: numpy values on the numpy backend, device tensors (but ``outcome``) on torch."""
        sim = self.sim
        alive = sim.alive
        values: dict[str, Any] = {
            "outcome": _OUTCOME_NAMES[sim.backend.to_numpy(sim.outcome)],
            "step": _copy(sim.steps),
            "alive": _copy(alive[:, self._mine]),
            "opponent_alive": _copy(alive[:, self._theirs]),
            "crashed": crashed,
            "hit_target": hit,
            "agent_rewards": agent_rewards,
        }
        info: dict[str, Any] = {}
        for key, value in values.items():
            info[key] = value
            info[f"_{key}"] = np.ones(self.num_envs, dtype=bool)
        return info

    # ------------------------------------------------------------------ views
    @property
    def world(self) -> tuple[WorldView, ...]:
        """Read-only arrays of every sub-env's current world: ``world[k]`` is sub-env ``k``'s.

        The scalar envs' ``world`` property, batched like ``render()``: one snapshot per sub-env, taken
        on each access (so it costs ``num_envs`` copies; hold on to the tuple rather than indexing
        ``envs.world`` in a loop).
        """
        return tuple(WorldView.from_sim(self.sim, k) for k in range(self.num_envs))

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        if self.render_mode != "rgb_array":  # "human" shows sub-env 0; None warns
            self._renderer.frame(WorldView.from_sim(self.sim, 0))
            return None
        frames = [self._renderer.frame(view) for view in self.world]
        return tuple(f for f in frames if f is not None)

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer.close()
