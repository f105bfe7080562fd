"""Trained actors as team policies (the shared protocol of :mod:`odg_env.policy`).

A checkpoint holds one actor per agent; :func:`load_policy` takes those of one team and wraps them in a
:class:`ActorPolicy` with ``act(obs (B, n_team, obs_dim)) -> (B, n_team, 2)``, deterministic (no
exploration noise), in numpy. It needs no torch at ``act`` time and can be pickled.

Example::

    from fa_maddpg.policy import load_policy
    defenders = load_policy("results/runs/3v3/fa_maddpg/seed0", team="defender")
    actions = defenders.act(obs[:, :3])      # obs: (B, N, obs_dim) of a BatchedODG, defenders first
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fa_maddpg.common.checkpoint import MANIFEST, atomic_savez, load_checkpoint
from fa_maddpg.common.run_dir import POLICY, RunDir
from fa_maddpg.config import TrainConfig
from odg_env.config import ODGConfig
from odg_env.eval.policy import check_team


class ActorPolicy:
    """Deterministic stacked actors ``a_i = tanh(MLP_i(o_i))`` of ``n`` agents, in numpy.

    Args:
        weights: Per layer ``(n, in, out)`` weight arrays.
        biases: Per layer ``(n, 1, out)`` bias arrays.
        obs_dim: Expected observation length.
        name: For error messages and leaderboards.
    """

    def __init__(
        self,
        weights: list[NDArray[np.float32]],
        biases: list[NDArray[np.float32]],
        obs_dim: int,
        name: str = "actor",
    ) -> None:
        if len(weights) != len(biases) or not weights:
            raise ValueError("weights and biases must be non-empty lists of the same length")
        self.weights = [np.ascontiguousarray(w, dtype=np.float32) for w in weights]
        self.biases = [np.ascontiguousarray(b, dtype=np.float32) for b in biases]
        self.n_agents = self.weights[0].shape[0]
        self.obs_dim = obs_dim
        self.name = name

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim != 3 or x.shape[1:] != (self.n_agents, self.obs_dim):
            raise ValueError(
                f"{self.name}: obs must have shape (B, {self.n_agents}, {self.obs_dim}), got {x.shape}"
            )
        h = x.transpose(1, 0, 2)
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            h = np.maximum(h @ w + b, 0.0)
        out = np.tanh(h @ self.weights[-1] + self.biases[-1])
        return np.ascontiguousarray(out.transpose(1, 0, 2), dtype=np.float32)

    def reset(self, seed: int | None = None) -> None:
        """Stateless and deterministic: nothing to reset."""


#: The file name of an exported policy in a run directory.
POLICY_FILE = POLICY


def export_policy(run: str | os.PathLike[str], path: str | os.PathLike[str] | None = None) -> Path:
    """Write the actors of a checkpoint (no critics, no optimiser state) to a small ``policy.npz``.

    Args:
        run: A run directory, a checkpoint folder or a (legacy) ``checkpoint.pt``.
        path: Destination; default ``<run dir>/policy.npz``.
    """
    state = load_checkpoint(run)
    config = TrainConfig.from_dict(state["config"])
    actors = state["learner"]["actors"]
    arrays: dict[str, Any] = {k: v.numpy() for k, v in actors.items()}
    arrays["config_json"] = np.array(json.dumps(config.to_dict()))
    arrays["episode"] = np.array(int(state["episode"]))
    run_path = Path(run)
    dest = (
        Path(path) if path is not None else (run_path if run_path.is_dir() else run_path.parent) / POLICY_FILE
    )
    atomic_savez(dest, arrays)
    return dest


def _load_actor_arrays(path: str | os.PathLike[str]) -> tuple[TrainConfig, dict[str, NDArray[np.float32]]]:
    p = Path(path)
    if (
        p.is_dir()
        and not (p / MANIFEST).exists()
        and not RunDir(p).can_resume()
        and (p / POLICY_FILE).exists()
    ):
        p = p / POLICY_FILE
    if p.suffix == ".npz":
        with np.load(p, allow_pickle=False) as z:
            config = TrainConfig.from_dict(json.loads(str(z["config_json"])))
            return config, {k: z[k] for k in z.files if k[0] in "wb" and k[1:].isdigit()}
    state = load_checkpoint(p)
    config = TrainConfig.from_dict(state["config"])
    return config, {k: v.numpy() for k, v in state["learner"]["actors"].items()}


def load_policy(path: str | os.PathLike[str], team: str = "all") -> ActorPolicy:
    """The trained actors of ``team`` (``"defender"``, ``"attacker"`` or ``"all"``).

    Args:
        path: A run directory (its checkpoint, else its ``policy.npz``), a checkpoint folder or a
            ``policy.npz`` written by :func:`export_policy`.
        team: Which agents; ``"all"`` gives every agent in global order (defenders first).
    """
    config, actors = _load_actor_arrays(path)
    env_cfg = config.env_config()
    nd = env_cfg.n_defenders
    sl = slice(None) if team == "all" else slice(0, nd) if check_team(team) == "defender" else slice(nd, None)
    weights = [actors[f"w{k}"][sl] for k in range(config.layers + 1)]
    biases = [actors[f"b{k}"][sl] for k in range(config.layers + 1)]
    name = f"{config.algorithm}-{config.scenario}-seed{config.seed}-{team}"
    return ActorPolicy(weights, biases, env_cfg.obs_dim, name=name)


#: Environment variable naming the checkpoint that :func:`checkpoint_policy` loads.
CHECKPOINT_ENV = "FA_MADDPG_CHECKPOINT"


def checkpoint_policy(config: ODGConfig, team: str) -> ActorPolicy:
    """A policy factory ``(config, team) -> Policy`` for ``odg_env.eval.runner.evaluate`` and the leaderboard.

    Loads the run named by the environment variable ``FA_MADDPG_CHECKPOINT``, for example::

        FA_MADDPG_CHECKPOINT=results/runs/3v3/fa_maddpg/seed0 \\
            odg-env leaderboard --team defender --submit fa=fa_maddpg.policy:checkpoint_policy

    Raises:
        ValueError: if the variable is unset or the game's team sizes differ from the run's.
    """
    path = os.environ.get(CHECKPOINT_ENV)
    if not path:
        raise ValueError(f"set {CHECKPOINT_ENV} to a run directory or checkpoint.pt")
    run = _load_actor_arrays(path)[0].env_config()
    if (run.n_defenders, run.n_attackers) != (
        config.n_defenders,
        config.n_attackers,
    ) or run.obs_dim != config.obs_dim:
        raise ValueError(
            f"{path} was trained for {run.n_defenders}v{run.n_attackers} (obs_dim {run.obs_dim}), "
            f"the game is {config.n_defenders}v{config.n_attackers} (obs_dim {config.obs_dim})"
        )
    return load_policy(path, team)
