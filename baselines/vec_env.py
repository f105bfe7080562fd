"""Stable-Baselines3 ``VecEnv`` over the native vector env: many worlds in one numpy simulator.

:class:`ODGVecEnv` exposes :class:`~odg_env.envs.team_vector.ODGTeamVectorEnv` (what
``gymnasium.make_vec(id, num_envs, vectorization_mode="vector_entry_point")`` returns) as an SB3
``VecEnv``, so that SB3 steps ``num_envs`` worlds with one call of the batched simulator instead of
``DummyVecEnv`` looping over ``num_envs`` scalar envs. Each sub-env is one single-team game (the learner
team's agents share the action ``(n_team, 2)`` and the team reward, as in the scalar Gymnasium env).

Auto-reset: SB3 resets a finished sub-env on the step it finishes, returns the new episode's first
observation, and keeps the last one in ``infos[k]["terminal_observation"]``. Gymnasium's default
(``NEXT_STEP``, the native env's default) resets on the following step instead; the adapter builds the
native env with ``autoreset_mode=AutoresetMode.SAME_STEP``, which has SB3's meaning, and maps its
``final_obs`` and ``final_info`` onto SB3's infos: on a ``done`` step ``infos[k]`` is the *last* step's
info of sub-env ``k`` (its outcome, ``alive``, ``agent_rewards``, ...) with ``terminal_observation`` and
``TimeLimit.truncated`` (``truncated and not terminated``, which SB3's on-policy and off-policy algorithms
read to bootstrap), and ``reset_infos[k]`` the new episode's, exactly as ``DummyVecEnv`` over scalar
envs returns them. Sub-env ``k`` seeded with ``seed + k`` (``seed(s)`` then ``reset()``, as SB3 does)
plays the same episodes as a scalar ``ODGTeamEnv`` seeded ``seed + k`` in ``DummyVecEnv``, given a
deterministic opponent (``tests/test_sb3_vec_env.py`` checks it step by step).

The sub-envs are rows of one simulator, not objects: ``get_attr``, ``set_attr`` and ``env_method`` act on
the native vector env and return its answer once per index, and ``env_is_wrapped`` is ``False`` for every
index (no Gymnasium wrapper is involved; wrap the adapter in SB3's ``VecMonitor`` for episode statistics).

Example::

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor
    from odg_baselines.vec_env import make_sb3_vec_env

    venv = VecMonitor(make_sb3_vec_env("odg_env/ODG-Defense-v0", num_envs=64, seed=0, preset="3v3"))
    PPO("MlpPolicy", venv, n_steps=64).learn(20_000)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

import odg_env  # noqa: F401  (registers the ids)
from odg_env._extras import raise_missing_extra
from odg_env.envs.team_vector import ODGTeamVectorEnv

try:  # the baselines extra
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn
except ModuleNotFoundError as err:
    raise_missing_extra(err, "baselines", "odg_baselines")


class ODGVecEnv(VecEnv):
    """An SB3 ``VecEnv`` of ``venv.num_envs`` single-team ODG games; see the module docstring.

    Args:
        venv: A native vector env built with ``autoreset_mode=AutoresetMode.SAME_STEP`` on the numpy
            backend (:func:`make_sb3_vec_env` builds one).

    Raises:
        TypeError: ``venv`` is not an :class:`~odg_env.envs.team_vector.ODGTeamVectorEnv`.
        ValueError: its autoreset mode is not ``SAME_STEP`` (then it runs on numpy already).
    """

    def __init__(self, venv: ODGTeamVectorEnv) -> None:
        if not isinstance(venv, ODGTeamVectorEnv):
            raise TypeError(f"venv must be an ODGTeamVectorEnv, got {type(venv).__name__}")
        if venv.metadata["autoreset_mode"] != AutoresetMode.SAME_STEP:
            raise ValueError(
                "venv must be built with autoreset_mode=AutoresetMode.SAME_STEP (SB3's auto-reset), got "
                f"{venv.metadata['autoreset_mode']!r}; make_sb3_vec_env builds it so"
            )
        self.venv = venv
        self.render_mode = venv.render_mode
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: Any = None

    # ------------------------------------------------------------------ stepping
    def reset(self) -> NDArray[np.float32]:
        seeds = self._seeds
        seed: list[int | None] | None = None if all(s is None for s in seeds) else list(seeds)
        obs, info = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = _split(info, self.num_envs)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos = _split(info, self.num_envs)
        if dones.any():
            final_obs, final_info = info["final_obs"], info["final_info"]
            for k in np.flatnonzero(dones):
                self.reset_infos[k] = infos[k]
                last = dict(final_info[k])
                last["terminal_observation"] = final_obs[k]
                last["TimeLimit.truncated"] = bool(truncated[k] and not terminated[k])
                infos[k] = last
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # ------------------------------------------------------------------ attributes
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render() if self.render_mode == "rgb_array" else None
        return list(frames) if frames is not None else [None] * self.num_envs


def _split(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Gymnasium's vector infos (arrays with ``_key`` masks) as SB3's list of one dict per sub-env."""
    keys = [k for k in info if not k.startswith("_") and k not in ("final_obs", "final_info")]
    columns = [(k, info[k]) for k in keys]
    return [{k: v[i] for k, v in columns} for i in range(n)]


def make_sb3_vec_env(
    env_id: str = "odg_env/ODG-Defense-v0", num_envs: int = 64, seed: int | None = None, **kwargs: Any
) -> ODGVecEnv:
    """``gymnasium.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point")`` as an SB3 VecEnv.

    Args:
        env_id: ``"odg_env/ODG-Defense-v0"`` (the learner controls the defenders) or
            ``"odg_env/ODG-Attack-v0"``.
        num_envs: Sub-envs (worlds) simulated together.
        seed: Seed of the first ``reset()``: sub-env ``k`` gets ``seed + k`` (``None``: fresh entropy).
        **kwargs: The native vector env's arguments: ``opponent``, ``config``, ``render_mode`` and any
            :class:`~odg_env.ODGConfig` field.
    """
    venv = gymnasium.make_vec(
        env_id,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
        **kwargs,
    )
    out = ODGVecEnv(venv.unwrapped)  # type: ignore[arg-type]
    if seed is not None:
        out.seed(seed)
    return out
