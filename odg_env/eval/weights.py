"""A pickle-free file format for trained team policies: MLP weights in a numpy ``.npz``.

Loading a pickle (an SB3 zip, a ``torch.save`` checkpoint) can run any code the file's author wrote,
so submissions to the leaderboard and policies passed to ``odg-env evaluate`` should be in this format,
which holds only numbers and a JSON text:

* ``architecture``: a JSON object (a 0-d unicode array), ``{"format": "odg-mlp-policy-v1", "team",
  "obs_dim", "action_dim": 2, "hidden": [h_1, ...], "activation": "tanh" | "relu" | "identity",
  "config": {...}}`` and any metadata under ``"meta"``;
* ``w0, b0, ..., wK, bK``: float arrays, ``w_i`` of shape ``(out, in)`` (PyTorch's ``Linear``
  layout), the last layer mapping to the 2 action components;
* optionally ``"per_agent": true`` in the architecture: one MLP per agent of the team (the actors of
  MADDPG-style trainers), ``w_i`` of shape ``(n_team, out, in)`` and ``b_i`` of ``(n_team, out)``, agent
  ``j`` of the team (in global order) using ``w_i[j]``; and ``"output": "tanh"`` (default ``"clip"``);
* optionally ``"joint": true``: one MLP for the whole team (a team-level controller such as an SB3
  model trained on the native vector env, :mod:`odg_baselines.sb3_team`), fed the team's observations
  flattened in agent order (``n_team * obs_dim`` inputs) and giving the team's actions flattened
  (``n_team * 2`` outputs, agent ``j``'s at ``2j, 2j + 1``);
* optionally ``"residual": "scripted"``: the MLP's output is added to the action of the team's scripted
  policy (:func:`odg_env.eval.scripted.scripted_policy`) before the output map, ``a = g(s(o) + MLP(o))``
  (a residual policy on top of the heuristic, as :mod:`odg_baselines.ppo` trains with ``residual``). The
  file names the base policy; it holds no code.

The policy computes, for every agent's observation row, ``a = g(W_K f(... f(W_0 o + b_0) ...) + b_K)``
with ``f`` the activation and ``g`` the output map, ``clip(., -1, 1)`` or ``tanh``: the deterministic action of an SB3 ``MlpPolicy`` actor, for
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
from odg_env.eval.policy import Policy, Team, check_team, team_rows
from odg_env.eval.scripted import scripted_policy
from odg_env.io import atomic_path

#: ``format`` of the architecture record.
WEIGHTS_FORMAT = "odg-mlp-policy-v1"
ACTIVATIONS: tuple[str, ...] = ("tanh", "relu", "identity")
OUTPUTS: tuple[str, ...] = ("clip", "tanh")
#: Base policies a ``residual`` MLP may be added to.
RESIDUALS: tuple[str, ...] = ("scripted",)
#: Bounds on what a file may declare: layers and the width of each.
MAX_LAYERS = 16
MAX_WIDTH = 4096


def _activate(name: str, x: NDArray[Any]) -> NDArray[Any]:
    """The activation, in place on ``x`` (a fresh intermediate)."""
    if name == "tanh":
        return np.tanh(x, out=x)
    if name == "relu":
        return np.maximum(x, 0.0, out=x)
    return x


class MLPPolicy:
    """A team policy from MLP weights (the :mod:`odg_env.eval.policy` protocol), pure numpy.

    Args:
        weights: ``[(W_0, b_0), ..., (W_K, b_K)]``, ``W_i`` of shape ``(out, in)``.
        activation: Of every hidden layer: ``"tanh"``, ``"relu"`` or ``"identity"``.
        team: The team it plays.
        config: The game it was trained on (its ``obs_dim`` must be ``W_0``'s input size).
        meta: Metadata kept in the file.
        per_agent: One MLP per agent of the team: ``W_i`` of shape ``(n_team, out, in)``, ``b_i`` of
            ``(n_team, out)``.
        output: The output map, ``"clip"`` (to ``[-1, 1]``) or ``"tanh"``.
        joint: One MLP of the whole team: ``W_0`` takes the ``n_team * obs_dim`` flattened team
            observation and the last layer gives ``n_team * 2`` actions.
        residual: ``"scripted"``: the MLP's output is added to the team's scripted action before the
            output map; ``None`` (the default): the MLP alone.
    """

    def __init__(
        self,
        weights: Sequence[tuple[NDArray[Any], NDArray[Any]]],
        activation: str,
        team: Team,
        config: ODGConfig,
        meta: dict[str, Any] | None = None,
        *,
        per_agent: bool = False,
        output: str = "clip",
        joint: bool = False,
        residual: str | None = None,
    ) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {activation!r}")
        if output not in OUTPUTS:
            raise ValueError(f"output must be one of {OUTPUTS}, got {output!r}")
        if residual is not None and residual not in RESIDUALS:
            raise ValueError(f"residual must be None or one of {RESIDUALS}, got {residual!r}")
        if not isinstance(config, ODGConfig):
            raise TypeError(f"config must be an ODGConfig, got {type(config).__name__}")
        self.team: Team = check_team(team)
        self.residual = residual
        self._base: Policy | None = scripted_policy(config, self.team) if residual else None
        self.config = config
        self.activation = activation
        self.meta: dict[str, Any] = dict(meta or {})
        self.per_agent = bool(per_agent)
        self.joint = bool(joint)
        if self.per_agent and self.joint:
            raise ValueError("a policy is either per_agent or joint, not both")
        self.output = output
        layers = [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in weights]
        if not layers:
            raise ValueError("an MLP policy needs at least one layer")
        rows = team_rows(config, self.team)
        self.n_team = rows.stop - rows.start
        lead: tuple[int, ...] = (self.n_team,) if self.per_agent else ()
        width = config.obs_dim * (self.n_team if self.joint else 1)
        for i, (w, b) in enumerate(layers):
            if (
                w.ndim != 2 + len(lead)
                or w.shape[:-2] != lead
                or w.shape[-1] != width
                or b.shape
                != (
                    *lead,
                    w.shape[-2],
                )
            ):
                raise ValueError(
                    f"layer {i} has weight {w.shape} and bias {b.shape}; expected {(*lead, 'out', width)} "
                    f"and {(*lead, 'out')}"
                )
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise ValueError(f"layer {i} holds non-finite weights")
            width = w.shape[-2]
        n_out = 2 * self.n_team if self.joint else 2
        if width != n_out:
            raise ValueError(f"the last layer must give {n_out} action components, gives {width}")
        self.layers = layers
        # per agent: (n, in, out) weights and (n, 1, out) biases for batched matmuls over agents
        f64 = np.float64
        if self.per_agent:
            self._stacked = [
                (np.ascontiguousarray(w.transpose(0, 2, 1), f64), b[:, None, :].astype(f64))
                for w, b in layers
            ]
        else:
            self._shared = [(np.ascontiguousarray(w.T, f64), b.astype(f64)) for w, b in layers]

    def __repr__(self) -> str:
        hidden = [w.shape[-2] for w, _ in self.layers[:-1]]
        extra = ", per_agent=True" if self.per_agent else ", joint=True" if self.joint else ""
        extra += f", residual={self.residual!r}" if self.residual else ""
        return (
            f"MLPPolicy(team={self.team!r}, hidden={hidden}, activation={self.activation!r}, "
            f"output={self.output!r}{extra})"
        )

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy is deterministic and keeps no state."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim != 3 or x.shape[2] != self.config.obs_dim:
            raise ValueError(
                f"MLPPolicy expects observations of shape (B, n_team, {self.config.obs_dim}), got {x.shape}"
            )
        # In float64, rounded to float32 once at the end: BLAS picks its kernels by the batch size, and
        # their float32 roundings would make a world's actions depend on the batch it is played in.
        if (self.per_agent or self.joint) and x.shape[1] != self.n_team:
            raise ValueError(f"MLPPolicy expects {self.n_team} agents per world, got {x.shape[1]}")
        if self.per_agent:
            h = x.transpose(1, 0, 2).astype(np.float64)  # (n, B, obs_dim)
            for w, b in self._stacked[:-1]:
                h = h @ w
                h += b
                h = _activate(self.activation, h)
            w, b = self._stacked[-1]
            y = (h @ w + b).transpose(1, 0, 2)
        else:
            h = (x.reshape(x.shape[0], -1) if self.joint else x).astype(np.float64)
            for w, b in self._shared[:-1]:
                h = h @ w
                h += b
                h = _activate(self.activation, h)
            w, b = self._shared[-1]
            y = h @ w + b
            if self.joint:
                y = y.reshape(x.shape[0], self.n_team, 2)
        if self._base is not None:
            y = y + self._base.act(x)
        out = np.tanh(y) if self.output == "tanh" else np.clip(y, -1.0, 1.0)
        return np.ascontiguousarray(out, dtype=np.float32)

    def save(self, path: str | os.PathLike[str], *, compress: bool = False) -> Path:
        """Write the policy as an ``.npz`` of this format (atomically); returns the path."""
        return save_mlp_policy(
            path,
            self.layers,
            activation=self.activation,
            team=self.team,
            config=self.config,
            meta=self.meta,
            per_agent=self.per_agent,
            output=self.output,
            joint=self.joint,
            residual=self.residual,
            compress=compress,
        )


def save_mlp_policy(
    path: str | os.PathLike[str],
    weights: Sequence[tuple[NDArray[Any], NDArray[Any]]],
    *,
    activation: str,
    team: Team,
    config: ODGConfig,
    meta: dict[str, Any] | None = None,
    per_agent: bool = False,
    output: str = "clip",
    joint: bool = False,
    residual: str | None = None,
    compress: bool = False,
) -> Path:
    """Write MLP weights and their architecture as a pickle-free ``.npz`` (``.npz`` appended if missing).

    ``per_agent``, ``output``, ``joint`` and ``residual`` are those of :class:`MLPPolicy`; ``compress``
    deflates the arrays.
    """
    policy = MLPPolicy(
        weights,
        activation,
        team,
        config,
        meta,
        per_agent=per_agent,
        output=output,
        joint=joint,
        residual=residual,
    )
    out = Path(path)
    if out.suffix != ".npz":
        out = out.with_name(out.name + ".npz")
    arch = {
        "format": WEIGHTS_FORMAT,
        "team": policy.team,
        "obs_dim": config.obs_dim,
        "action_dim": 2,
        "hidden": [int(w.shape[-2]) for w, _ in policy.layers[:-1]],
        "activation": activation,
        "config": config.to_dict(),
        "meta": policy.meta,
    }
    if per_agent:
        arch["per_agent"] = True
    if joint:
        arch["joint"] = True
    if output != "clip":
        arch["output"] = output
    if residual is not None:
        arch["residual"] = residual
    arrays: dict[str, NDArray[Any]] = {"architecture": np.array(json.dumps(arch))}
    for i, (w, b) in enumerate(policy.layers):
        arrays[f"w{i}"], arrays[f"b{i}"] = w, b
    with atomic_path(out, suffix=".npz") as tmp, open(tmp, "wb") as f:
        (np.savez_compressed if compress else np.savez)(f, **arrays)  # type: ignore[operator, arg-type]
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
            per_agent = arch.get("per_agent", False)
            if not isinstance(per_agent, bool):
                raise ValueError(f"{p}: per_agent must be true or false, got {per_agent!r}")
            file_team_ = arch.get("team")
            if file_team_ not in ("defender", "attacker"):
                raise ValueError(f"{p}: team must be 'defender' or 'attacker', got {file_team_!r}")
            joint = arch.get("joint", False)
            if not isinstance(joint, bool) or (joint and per_agent):
                raise ValueError(f"{p}: joint must be true or false, and not with per_agent, got {joint!r}")
            rows = team_rows(file_config, file_team_)
            n_file_team = rows.stop - rows.start
            lead: tuple[int, ...] = (n_file_team,) if per_agent else ()
            k = n_file_team if joint else 1
            widths = [file_config.obs_dim * k, *hidden, 2 * k]
            expect = {"architecture"}
            for i in range(len(widths) - 1):
                expect |= {f"w{i}", f"b{i}"}
                for key, want in (
                    (f"w{i}", (*lead, widths[i + 1], widths[i])),
                    (f"b{i}", (*lead, widths[i + 1])),
                ):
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
    file_team = arch.get("team")
    if file_team not in ("defender", "attacker"):
        raise ValueError(f"{p}: team must be 'defender' or 'attacker', got {file_team!r}")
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
    output = arch.get("output", "clip")
    if output not in OUTPUTS:
        raise ValueError(f"{p}: output must be one of {OUTPUTS}, got {output!r}")
    residual = arch.get("residual")
    if residual is not None and residual not in RESIDUALS:
        raise ValueError(f"{p}: residual must be one of {RESIDUALS} or absent, got {residual!r}")
    if (per_agent or joint) and (game.n_defenders, game.n_attackers) != (
        file_config.n_defenders,
        file_config.n_attackers,
    ):
        raise ValueError(
            f"{p} holds {'a team MLP' if joint else 'one MLP per agent'} of a "
            f"{file_config.n_defenders}v{file_config.n_attackers} game; "
            f"this game is {game.n_defenders}v{game.n_attackers}"
        )
    meta = arch.get("meta") if isinstance(arch.get("meta"), dict) else {}
    return MLPPolicy(
        layers,
        activation,
        file_team,
        game,
        meta,
        per_agent=per_agent,
        output=output,
        joint=joint,
        residual=residual,
    )
