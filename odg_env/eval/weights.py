"""A pickle-free file format for trained team policies: MLP weights in a numpy ``.npz``.

Loading a pickle (an SB3 zip, a ``torch.save`` checkpoint) can run any code the file's author wrote,
so submissions to the leaderboard and policies passed to ``odg-env evaluate`` should be in this format,
which holds only numbers and a JSON text:

* ``architecture``: a JSON object (a 0-d unicode array), ``{"format": "odg-mlp-policy-v1", "team",
  "obs_dim", "action_dim": 2, "hidden": [h_1, ...], "activation": "tanh" | "relu" | "identity",
  "config": {...}}``, optionally ``"agent_id": true``, and any metadata under ``"meta"``;
* ``w0, b0, ..., wK, bK``: float arrays, ``w_i`` of shape ``(out, in)`` (PyTorch's ``Linear``
  layout), the last layer mapping to the 2 action components.

With ``"agent_id": true`` (absent means false) the input of every agent's row is its observation followed
by the one-hot of the agent's index in its team (``n_team`` entries), so ``w0`` has ``obs_dim + n_team``
columns: a parameter-shared actor can then give each teammate its own role. Files without the key are
read exactly as before.

The policy computes, for every agent's observation row, ``a = clip(W_K f(... f(W_0 o + b_0) ...) + b_K,
-1, 1)`` with ``f`` the activation: the deterministic action of an SB3 ``MlpPolicy`` actor, for
instance (:meth:`odg_baselines.sb3_ippo.SB3TeamPolicy.save_weights` writes one). The file is read with
``numpy.load(..., allow_pickle=False)``, and every array's declared shape and dtype is checked against
the architecture before its data is read, so a malformed file is a ``ValueError``, not a huge
allocation.

>>> from odg_env.eval.weights import load_mlp_policy
>>> policy = load_mlp_policy("runs/ippo_attacker.npz")  # doctest: +SKIP
>>> policy.act(obs)  # (B, n_team, obs_dim) -> (B, n_team, 2)  # doctest: +SKIP

``odg-env evaluate --attackers runs/ippo_attacker.npz`` and ``odg-env leaderboard --submit
mine=runs/ippo_attacker.npz`` take such a file as a policy spec.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig
from odg_env.eval.policy import Team, check_team, team_rows
from odg_env.io import atomic_path

#: ``format`` of the architecture record.
WEIGHTS_FORMAT = "odg-mlp-policy-v1"
ACTIVATIONS: tuple[str, ...] = ("tanh", "relu", "identity")
#: Bounds on what a file may declare: layers and the width of each.
MAX_LAYERS = 16
MAX_WIDTH = 4096


def _activate(name: str, x: NDArray[np.float32]) -> NDArray[np.float32]:
    if name == "tanh":
        return np.tanh(x)
    if name == "relu":
        return np.maximum(x, 0.0)
    return x


class MLPPolicy:
    """A team policy from MLP weights (the :mod:`odg_env.eval.policy` protocol), pure numpy.

    Args:
        weights: ``[(W_0, b_0), ..., (W_K, b_K)]``, ``W_i`` of shape ``(out, in)``.
        activation: Of every hidden layer: ``"tanh"``, ``"relu"`` or ``"identity"``.
        team: The team it plays.
        config: The game it was trained on (its ``obs_dim`` must be ``W_0``'s input size).
        meta: Metadata kept in the file.
        agent_id: Append the one-hot of each agent's index in its team to its observation (``W_0`` then
            has ``obs_dim + n_team`` inputs).
    """

    def __init__(
        self,
        weights: Sequence[tuple[NDArray[Any], NDArray[Any]]],
        activation: str,
        team: Team,
        config: ODGConfig,
        meta: dict[str, Any] | None = None,
        agent_id: bool = False,
    ) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {activation!r}")
        if not isinstance(config, ODGConfig):
            raise TypeError(f"config must be an ODGConfig, got {type(config).__name__}")
        self.team: Team = check_team(team)
        self.config = config
        self.activation = activation
        self.meta: dict[str, Any] = dict(meta or {})
        if not isinstance(agent_id, bool):
            raise TypeError(f"agent_id must be a bool, got {agent_id!r}")
        self.agent_id = agent_id
        rows = team_rows(config, self.team)
        self.n_team = rows.stop - rows.start
        layers = [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in weights]
        if not layers:
            raise ValueError("an MLP policy needs at least one layer")
        width = config.obs_dim + (self.n_team if agent_id else 0)
        for i, (w, b) in enumerate(layers):
            if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
                raise ValueError(
                    f"layer {i} has weight {w.shape} and bias {b.shape}; expected ({'out'}, {width}) and (out,)"
                )
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise ValueError(f"layer {i} holds non-finite weights")
            width = w.shape[0]
        if width != 2:
            raise ValueError(f"the last layer must give 2 action components, gives {width}")
        self.layers = layers

    def __repr__(self) -> str:
        hidden = [w.shape[0] for w, _ in self.layers[:-1]]
        ident = ", agent_id=True" if self.agent_id else ""
        return f"MLPPolicy(team={self.team!r}, hidden={hidden}, activation={self.activation!r}{ident})"

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy is deterministic and keeps no state."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim != 3 or x.shape[2] != self.config.obs_dim:
            raise ValueError(
                f"MLPPolicy expects observations of shape (B, n_team, {self.config.obs_dim}), got {x.shape}"
            )
        h = x
        if self.agent_id:
            if x.shape[1] != self.n_team:
                raise ValueError(
                    f"an agent_id policy needs the whole team ({self.n_team} rows), got {x.shape[1]}"
                )
            ident = np.broadcast_to(
                np.eye(self.n_team, dtype=np.float32), (x.shape[0], self.n_team, self.n_team)
            )
            h = np.concatenate([x, ident], axis=-1)
        for w, b in self.layers[:-1]:
            h = _activate(self.activation, h @ w.T + b)
        w, b = self.layers[-1]
        return np.clip(h @ w.T + b, -1.0, 1.0).astype(np.float32, copy=False)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the policy as an ``.npz`` of this format (atomically); returns the path."""
        return save_mlp_policy(
            path,
            self.layers,
            activation=self.activation,
            team=self.team,
            config=self.config,
            meta=self.meta,
            agent_id=self.agent_id,
        )


def save_mlp_policy(
    path: str | os.PathLike[str],
    weights: Sequence[tuple[NDArray[Any], NDArray[Any]]],
    *,
    activation: str,
    team: Team,
    config: ODGConfig,
    meta: dict[str, Any] | None = None,
    agent_id: bool = False,
) -> Path:
    """Write MLP weights and their architecture as a pickle-free ``.npz`` (``.npz`` appended if missing).

    ``agent_id``: the first layer also takes the one-hot of the agent's index in its team (see
    :class:`MLPPolicy`); recorded as ``"agent_id": true`` in the architecture.
    """
    policy = MLPPolicy(weights, activation, team, config, meta, agent_id=agent_id)  # validates
    out = Path(path)
    if out.suffix != ".npz":
        out = out.with_name(out.name + ".npz")
    arch = {
        "format": WEIGHTS_FORMAT,
        "team": policy.team,
        "obs_dim": config.obs_dim,
        "action_dim": 2,
        "hidden": [int(w.shape[0]) for w, _ in policy.layers[:-1]],
        "activation": activation,
        "config": config.to_dict(),
        "meta": policy.meta,
    }
    if agent_id:
        arch["agent_id"] = True
    arrays: dict[str, NDArray[Any]] = {"architecture": np.array(json.dumps(arch))}
    for i, (w, b) in enumerate(policy.layers):
        arrays[f"w{i}"], arrays[f"b{i}"] = w, b
    with atomic_path(out, suffix=".npz") as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)  # type: ignore[arg-type]
    return out


def _member_header(zf: zipfile.ZipFile, name: str) -> tuple[tuple[int, ...], np.dtype[Any]]:
    with zf.open(name) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise ValueError(f"unsupported .npy version {version} in {name!r}")
    return tuple(shape), dtype


def load_mlp_policy(
    path: str | os.PathLike[str], config: ODGConfig | None = None, team: Team | None = None
) -> MLPPolicy:
    """Read a policy written by :func:`save_mlp_policy`, without unpickling anything.

    Args:
        path: The ``.npz`` file.
        config: The game to play; by default the one in the file. Its ``obs_dim`` must match the file's.
        team: The team to play; by default the file's. It must match the file's.

    Raises:
        FileNotFoundError: when there is no file.
        ValueError: for a file that is not of this format, a bad architecture or bad arrays, or a game
            or team that does not fit the policy.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no policy weights at {p}")
    try:
        with zipfile.ZipFile(p) as zf:
            names = {n.removesuffix(".npy") for n in zf.namelist()}
            if "architecture" not in names:
                raise ValueError(f"{p} holds no 'architecture' entry: not an {WEIGHTS_FORMAT} file")
            shape, dtype = _member_header(zf, "architecture.npy")
            if shape != () or dtype.kind != "U" or dtype.itemsize > 4 * 2**20:
                raise ValueError(f"{p}: 'architecture' must be a JSON string")
            with np.load(p, allow_pickle=False) as npz:
                arch = json.loads(str(npz["architecture"]))
            if not isinstance(arch, dict) or arch.get("format") != WEIGHTS_FORMAT:
                raise ValueError(f"{p} is not an {WEIGHTS_FORMAT} file")
            hidden = arch.get("hidden")
            if (
                not isinstance(hidden, list)
                or len(hidden) > MAX_LAYERS
                or not all(
                    isinstance(h, int) and not isinstance(h, bool) and 1 <= h <= MAX_WIDTH for h in hidden
                )
            ):
                raise ValueError(
                    f"{p}: hidden must be a list of at most {MAX_LAYERS} widths in [1, {MAX_WIDTH}], got {hidden!r}"
                )
            obs_dim = arch.get("obs_dim")
            cfg_dict = arch.get("config")
            if not isinstance(cfg_dict, dict):
                raise ValueError(f"{p}: the architecture holds no game config")
            file_config = ODGConfig.from_kwargs(
                **{k: tuple(v) if isinstance(v, list) else v for k, v in cfg_dict.items()}
            )
            if obs_dim != file_config.obs_dim or arch.get("action_dim") != 2:
                raise ValueError(f"{p}: obs_dim {obs_dim!r} and action_dim must match the game's")
            agent_id = arch.get("agent_id", False)
            if not isinstance(agent_id, bool):
                raise ValueError(f"{p}: agent_id must be true or false, got {agent_id!r}")
            file_team = arch.get("team")
            if file_team not in ("defender", "attacker"):
                raise ValueError(f"{p}: team must be 'defender' or 'attacker', got {file_team!r}")
            rows = team_rows(file_config, file_team)
            n_ident = rows.stop - rows.start if agent_id else 0
            widths = [file_config.obs_dim + n_ident, *hidden, 2]
            expect = {"architecture"}
            for i in range(len(widths) - 1):
                expect |= {f"w{i}", f"b{i}"}
                for key, want in ((f"w{i}", (widths[i + 1], widths[i])), (f"b{i}", (widths[i + 1],))):
                    if key not in names:
                        raise ValueError(f"{p} lacks the array {key!r}")
                    shape, dtype = _member_header(zf, f"{key}.npy")
                    if shape != want or dtype.kind != "f" or dtype.itemsize > 8:
                        raise ValueError(f"{p}: {key} is {dtype} {shape}, expected float {want}")
            if names != expect:
                raise ValueError(f"{p} holds unexpected entries {sorted(names - expect)}")
            with np.load(p, allow_pickle=False) as npz:
                layers = [(npz[f"w{i}"], npz[f"b{i}"]) for i in range(len(widths) - 1)]
    except (zipfile.BadZipFile, json.JSONDecodeError, TypeError, KeyError, OSError) as err:
        if isinstance(err, FileNotFoundError):
            raise
        raise ValueError(f"{p} is not a readable {WEIGHTS_FORMAT} file: {err}") from None
    if team is not None and check_team(team) != file_team:
        raise ValueError(f"{p} holds a {file_team} policy, asked to play the {team}s")
    game = config if config is not None else file_config
    if game.obs_dim != file_config.obs_dim:
        raise ValueError(
            f"{p} was trained on observations of size {file_config.obs_dim}; this game gives {game.obs_dim}"
        )
    activation = arch.get("activation")
    if activation not in ACTIVATIONS:
        raise ValueError(f"{p}: activation must be one of {ACTIVATIONS}, got {activation!r}")
    meta = arch.get("meta") if isinstance(arch.get("meta"), dict) else {}
    game_rows = team_rows(game, file_team)
    if agent_id and game_rows.stop - game_rows.start != n_ident:
        raise ValueError(f"{p} takes the agent index of a {file_team} team of {n_ident}; this game's differs")
    return MLPPolicy(layers, activation, file_team, game, meta, agent_id=agent_id)
