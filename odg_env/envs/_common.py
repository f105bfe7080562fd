"""What the env shells share: the render-mode check, the single-team setup and the opponent seed.

The single-team Gymnasium env (:mod:`odg_env.envs.team`) and its native vector env
(:mod:`odg_env.envs.team_vector`) take the same arguments and must agree on them exactly (sub-env ``k``
of the vector env *is* a scalar env seeded ``seed + k``), so both validate them with :class:`TeamShell`,
check actions with :func:`check_team_actions` and reseed their opponent with :func:`reseed_opponent`
(the SB3 team env of ``baselines`` too). The two one-world shells (the PettingZoo env and the
single-team Gymnasium env) take ``world``, ``render`` and ``close`` from :class:`OneWorldShell`.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig, make_config
from odg_env.eval.policy import (
    Policy,
    PolicySpec,
    Team,
    check_policy_output,
    check_team,
    other_team,
    resolve_policy,
    team_rows,
)
from odg_env.eval.scripted import team_sizes
from odg_env.render.renderer import RENDER_MODES, LazyRenderer
from odg_env.sim import BatchedODG, WorldView
from odg_env.sim.backend import Array, Backend

#: ``spawn_key`` of the opponent's seed sequence: keeps its stream apart from the worlds'
#: (``SeedSequence(seed)``).
OPPONENT_SPAWN_KEY: tuple[int, ...] = (0x0D6,)


def check_render_mode(render_mode: str | None) -> str | None:
    """Validate ``render_mode``: ``None`` or one of :data:`~odg_env.render.renderer.RENDER_MODES`."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be one of {list(RENDER_MODES)} or None, got {render_mode!r}")
    return render_mode


def opponent_seed(seed: int | Sequence[int | None] | None) -> int | None:
    """The seed an env gives its opponent policy's ``reset`` after ``reset(seed)``: the one derivation.

    ``SeedSequence(entropy, spawn_key=OPPONENT_SPAWN_KEY)``, where ``entropy`` is ``[seed]`` (or the
    vector env's per-sub-env seeds, ``None`` read as 0), and the first 63 bits of its state. The worlds
    draw from ``SeedSequence(seed)`` itself, so the two streams are independent, and one reset seed gives
    one episode, opponent included. ``None`` stays ``None`` (the opponent keeps its generator).
    """
    if seed is None:
        return None
    entropy = (
        [int(seed)] if isinstance(seed, int | np.integer) else [0 if s is None else int(s) for s in seed]
    )
    state = np.random.SeedSequence(entropy, spawn_key=OPPONENT_SPAWN_KEY).generate_state(2, np.uint64)
    return int(state[0] >> 1)


def check_seed(seed: object) -> int | None:
    """Validate a one-world env's reset seed: ``None`` or a non-negative int (numpy ints included).

    Raises:
        TypeError: for anything else (a float, a bool, a string, a list), naming ``seed``.
        ValueError: for a negative int.
    """
    if seed is None:
        return None
    if isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer):
        raise TypeError(f"seed must be a non-negative int or None, got {seed!r}")
    if seed < 0:
        raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")
    return int(seed)


#: Array kinds accepted as actions: floats, signed and unsigned ints (not bools, complex, strings,
#: bytes or objects).
REAL_KINDS = "fiu"


def check_team_actions(
    actions: object, shape: tuple[int, ...], name: str, agents: Sequence[str] | None = None
) -> NDArray[np.float64]:
    """Validate the learner team's actions: real numbers, of ``shape`` (``(..., n_team, 2)``), finite.

    Args:
        actions: What the user passed to ``step``.
        shape: The expected shape: ``(n_team, 2)``, or ``(num_envs, n_team, 2)`` for the vector env.
        name: The argument's name in the messages (``"action"``, ``"actions"``).
        agents: The team's agent names, for the messages (default: the agent's index in the team).

    Raises:
        TypeError: for actions that are not real numbers (bools, strings, complex numbers, objects),
            naming the agent (and the sub-env).
        ValueError: for a ragged or wrong shape, or a NaN or infinite action (naming the agent and the
            sub-env).
    """
    try:
        raw = np.asarray(actions)
    except (TypeError, ValueError):  # ragged nested sequences
        raw = None
    if raw is None:
        raise ValueError(f"{name} must be an array of shape {shape}, got a ragged {type(actions).__name__}")
    if raw.dtype.kind not in REAL_KINDS:
        if raw.shape != shape:
            raise TypeError(
                f"{name} must be an array of real numbers of shape {shape}, got {raw.dtype} of shape "
                f"{raw.shape}"
            )
        bad = np.zeros(shape, dtype=bool)
        # Find the first entry that is not a real number (a list mixing numbers and strings became a
        # string array: look at its entries as they were given).
        obj = raw if raw.dtype.kind == "O" or isinstance(actions, np.ndarray) else None
        if obj is None:
            try:
                obj = np.asarray(actions, dtype=object)
            except (TypeError, ValueError):
                obj = None
        if obj is not None and obj.dtype.kind == "O" and obj.shape == shape:
            bad = np.vectorize(_not_real, otypes=[bool])(obj)
        if not bad.any():
            bad = np.ones(shape, dtype=bool)
        *env, agent = (int(i) for i in np.argwhere(bad.any(axis=-1))[0])
        raise TypeError(
            f"{name} must be real numbers: the action of {_who(agent, env, agents)} is "
            f"{raw[(*env, agent)].tolist()!r} ({raw.dtype})"
        )
    if raw.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {raw.shape}")
    a = raw.astype(np.float64, copy=False)
    if not np.isfinite(a).all():
        *env, agent = (int(i) for i in np.argwhere(~np.isfinite(a).all(axis=-1))[0])
        raise ValueError(
            f"{name} must be finite: the action of {_who(agent, env, agents)} is {a[(*env, agent)].tolist()}"
        )
    return a


def is_tensor(value: object) -> bool:
    """Whether ``value`` is a torch tensor (without importing torch when it is not loaded)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(value, torch.Tensor)


def check_tensor_actions(actions: Any, shape: tuple[int, ...], name: str, backend: Backend) -> Array:
    """:func:`check_team_actions` of a torch tensor: the same checks and messages, kept on the device.

    Returns the actions as a tensor of ``backend``'s float dtype on its device (a copy when ``actions``
    has another dtype or device). One host sync: the all-finite flag.

    Raises:
        TypeError: for a complex or bool tensor.
        ValueError: for a wrong shape, or a NaN or infinite action (naming the agent and the sub-env).
    """
    if actions.is_complex() or actions.dtype == backend.xp.bool:
        raise TypeError(f"{name} must be a real tensor of shape {shape}, got dtype {actions.dtype}")
    if tuple(actions.shape) != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {tuple(actions.shape)}")
    xp = backend.xp
    if not bool(xp.all(xp.isfinite(actions))):  # (as given: before the simulator's dtype)
        check_team_actions(actions.detach().cpu().double().numpy(), shape, name)  # raises, naming it
    return backend.from_actions(actions)


def check_tensor_policy_output(
    actions: Any, shape: tuple[int, int, int], who: str, backend: Backend
) -> Array:
    """:func:`odg_env.eval.policy.check_policy_output` of a tensor-policy's actions, on ``backend``.

    A tensor is checked on the device (one host sync, the all-finite flag); anything else is checked as
    numpy and copied to the device.
    """
    if not is_tensor(actions):
        return backend.from_actions(check_policy_output(actions, shape, who))
    if actions.is_complex() or actions.dtype == backend.xp.bool:
        raise TypeError(f"{who} returned non-numeric actions: a {actions.dtype} tensor")
    if tuple(actions.shape) != shape:
        raise ValueError(f"{who} returned actions of shape {tuple(actions.shape)}, expected {shape}")
    if not bool(backend.xp.all(backend.xp.isfinite(actions))):  # (as given: before the simulator's dtype)
        raise ValueError(f"{who} returned non-finite actions")
    return backend.from_actions(actions)


def _not_real(x: object) -> bool:
    return isinstance(x, bool | np.bool_) or not isinstance(x, int | float | np.integer | np.floating)


def _who(agent: int, env: list[int], agents: Sequence[str] | None) -> str:
    who = agents[agent] if agents is not None else f"agent {agent}"
    return who + (f" in sub-env {env[0]}" if env else "")


def reseed_opponent(opponent: Policy, seed: int | Sequence[int | None] | None) -> None:
    """Reseed ``opponent`` (when it has ``reset``) with :func:`opponent_seed` of an env's reset seed."""
    reset = getattr(opponent, "reset", None)
    if callable(reset):
        reset(opponent_seed(seed))


class TeamShell:
    """The arguments of a single-team env, validated once for the scalar env and its vector env.

    Attributes:
        team: The learner team.
        config: The game.
        render_mode: ``None``, ``"human"`` or ``"rgb_array"``.
        opponent: The other team's policy.
        n_team: Agents of the learner team.
        n_opponents: Agents of the other team.
    """

    team: Team
    config: ODGConfig
    render_mode: str | None
    opponent: Policy
    n_team: int
    n_opponents: int
    _mine: slice  # the learner team's rows in the global agent order
    _theirs: slice  # the other team's rows

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None) -> Any:
        """Gymnasium's ``reset`` (next in the method order of both envs), after :func:`check_seed`.

        Both envs hand an int seed on to Gymnasium's seeding, whose error for a negative or non-int
        seed is neither a ``ValueError`` nor a ``TypeError``; this check comes first.
        """
        return super().reset(seed=check_seed(seed), options=options)  # type: ignore[misc]

    def _set_team(
        self,
        team: str,
        opponent: PolicySpec,
        config: ODGConfig | None,
        render_mode: str | None,
        overrides: dict[str, Any],
    ) -> None:
        """Validate and resolve the arguments (``overrides`` are config fields) into the attributes."""
        self.team = check_team(team)
        self.config = make_config(config, **overrides)
        self.render_mode = check_render_mode(render_mode)
        self.opponent = resolve_policy(opponent, self.config, other_team(self.team), who="opponent")
        self.n_team, self.n_opponents = team_sizes(self.config, self.team)
        self._mine = team_rows(self.config, self.team)
        self._theirs = team_rows(self.config, other_team(self.team))


class OneWorldShell:
    """``world``, ``render`` and ``close`` of an env that runs world 0 of ``self.sim``.

    Mixed in (first) by the envs that hold one world: they set ``sim`` and ``_renderer`` in ``__init__``.
    """

    sim: BatchedODG
    _renderer: LazyRenderer

    @property
    def world(self) -> WorldView:
        """Read-only arrays of the current world (positions, velocities, alive, team, target, step)."""
        return WorldView.from_sim(self.sim, 0)

    def render(self) -> NDArray[np.uint8] | None:
        """The current frame: an RGB array in ``"rgb_array"`` mode, else None (``"human"`` draws a window)."""
        return self._renderer.frame(self.world)

    def close(self) -> None:
        """Close the renderer's window, if any."""
        self._renderer.close()
