"""Validated, frozen configuration of the offensive-defensive game.

Every parameter of the game lives in :class:`ODGConfig`. It is a frozen dataclass: it is checked once,
in ``__post_init__``, and never changes afterwards, so the batched core, the PettingZoo and Gymnasium
adapters and the trainers can share one instance safely.

Per-team physics parameters (``agent_radius``, ``mass``, ``max_force``, ``max_speed``) accept either
one number for both teams or a ``(defenders, attackers)`` pair, so heterogeneous teams need no code
change.

Every number must lie in a documented range (:data:`RANGES`, :data:`COUNT_RANGES`; listed in the
:class:`ODGConfig` docstring), chosen so that every derived quantity of the game (``dt / mass``, contact
forces, distances, float32 observations, rewards summed over an episode) stays finite on either backend
and in float32. A value outside its range raises a ``ValueError`` naming the field, a value of the
wrong type a ``TypeError`` naming it, an unknown keyword a ``TypeError`` (Python's convention for an
unexpected keyword argument).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

CrashMode = Literal["freeze", "continue"]
CRASH_MODES: tuple[str, ...] = ("freeze", "continue")

#: The pair kinds that can be declared crashing in ``crash_pairs``.
PAIR_KINDS: tuple[str, ...] = ("defender-attacker", "defender-defender", "attacker-attacker")

#: The paper's Table 2 scenarios, ``name -> (n_defenders, n_attackers)``.
PRESETS: dict[str, tuple[int, int]] = {
    "3v3": (3, 3),
    "3v4": (3, 4),
    "3v5": (3, 5),
    "4v3": (4, 3),
}

TeamValue = float | tuple[float, float]

#: ``field -> (low, high)``, inclusive, of every real-valued field (a coordinate's absolute value for
#: ``target_position`` and ``sentinel``; each entry of a per-team pair). The game's natural unit is the
#: default canvas half-width 1; the ranges leave several orders of magnitude either side of every default
#: while keeping the worst case (the largest force over the smallest mass, the longest episode at the
#: highest speed) finite in float32.
RANGES: dict[str, tuple[float, float]] = {
    "agent_radius": (1e-4, 1e3),
    "target_radius": (1e-4, 1e3),
    "canvas": (1e-3, 1e4),
    "mass": (1e-3, 1e3),
    "max_force": (1e-6, 1e4),
    "max_speed": (1e-6, 1e4),
    "dt": (1e-4, 10.0),
    "contact_force": (1e-6, 1e6),
    "contact_margin": (1e-6, 1e2),
    "target_position": (0.0, 1e4),
    "sentinel": (0.0, 1e4),
    "target_hit_reward": (-1e6, 1e6),
    "intercept_penalty": (-1e6, 1e6),
    "defender_target_penalty": (-1e6, 1e6),
    "defender_collision_penalty": (-1e6, 1e6),
}

#: ``field -> (low, high)``, inclusive, of the integer fields. Steps cost ``O(N^2)`` in the number of
#: agents ``N``: a few hundred agents per world are slow (see the env docs), and the simulator refuses a
#: batch whose memory estimate exceeds the memory available.
COUNT_RANGES: dict[str, tuple[int, int]] = {
    "n_defenders": (1, 1000),
    "n_attackers": (1, 1000),
    "max_cycles": (1, 1_000_000),
}


def _real(name: str, value: Any, what: str, shown: Any) -> float:
    """``value`` as a finite float, or a ``TypeError``/``ValueError`` naming ``name`` and ``shown``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be {what}, got {shown!r}")
    try:
        v = float(value)
    except OverflowError:  # an int too large for a float
        raise ValueError(f"{name} must be finite, got {shown!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {shown!r}")
    return v


def _in_range(name: str, v: float, shown: Any, *, magnitude: bool = False) -> float:
    lo, hi = RANGES[name]
    x = abs(v) if magnitude else v
    if not lo <= x <= hi:
        where = f"|{name}| entries" if magnitude else name
        raise ValueError(f"{where} must be in [{lo:g}, {hi:g}], got {shown!r}")
    return v


def _team_pair(name: str, value: Any) -> tuple[float, float]:
    """Normalise a per-team parameter to a ``(defenders, attackers)`` pair of floats in range."""
    what = "a number or a (defenders, attackers) pair"
    if isinstance(value, bool):
        raise TypeError(f"{name} must be {what}, got {value!r}")
    if isinstance(value, int | float | np.integer | np.floating):
        pair: tuple[Any, ...] = (value, value)
    elif isinstance(value, tuple | list) and len(value) == 2:
        pair = tuple(value)
    else:
        raise TypeError(f"{name} must be {what}, got {value!r}")
    out = []
    for v in pair:
        x = _real(name, v, "a number or a pair of numbers", value)
        if x <= 0.0:
            raise ValueError(f"{name} must be positive, got {value!r}")
        out.append(_in_range(name, x, value))
    return out[0], out[1]


def _finite(name: str, value: Any, *, positive: bool = False) -> float:
    v = _real(name, value, "a number", value)
    if positive and v <= 0.0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return _in_range(name, v, value) if name in RANGES else v


def _count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    lo, hi = COUNT_RANGES[name]
    if int(value) < lo:
        raise ValueError(f"{name} must be >= {lo}, got {value!r}")
    if int(value) > hi:
        raise ValueError(f"{name} must be <= {hi}, got {value!r}")
    return int(value)


def _point(name: str, value: Any) -> tuple[float, float]:
    if (
        not isinstance(value, tuple | list | np.ndarray)
        or (isinstance(value, np.ndarray) and value.ndim != 1)
        or len(value) != 2
    ):
        raise TypeError(f"{name} must be a pair of numbers, got {value!r}")
    out = []
    for v in value:
        x = _real(name, v, "a pair of numbers", tuple(value))
        out.append(_in_range(name, x, tuple(value), magnitude=True))
    return out[0], out[1]


@dataclass(frozen=True)
class ODGConfig:
    """All parameters of one offensive-defensive game.

    Defaults follow Li et al. (2023) where the paper fixes a value and the MPE conventions
    (``simple_tag``) where it is silent; the env module docstring lists which is which.

    Attributes:
        n_defenders: Number of defending agents (``>= 1``).
        n_attackers: Number of attacking agents (``>= 1``).
        max_cycles: Steps before the episode is truncated (MPE's default 25).
        crash_mode: ``"freeze"`` (crashed agents are frozen and removed, the paper's frozen agent) or
            ``"continue"`` (collisions give their rewards but nobody crashes).
        crash_pairs: Which kinds of contact crash both agents; any of :data:`PAIR_KINDS`.
            Pairs that do not crash push each other apart with an MPE soft contact force.
        agent_radius: Agent radius; a number or a ``(defenders, attackers)`` pair.
        target_radius: Radius of the target.
        mass: Agent mass (paper: the same ``m`` for every agent).
        max_force: Force applied by an action of magnitude 1 on one axis (MPE's ``accel``).
        max_speed: Speed is clipped to this after every integration step.
        dt: Integration time step.
        damping: Fraction of the velocity lost every step (MPE's linear damping).
        contact_force: Stiffness of the soft contact force (MPE: ``1e2``).
        contact_margin: Softness of the contact force (MPE: ``1e-3``).
        target_collides: Whether defenders bounce off the target with a contact force (MPE landmark
            convention). Attackers never bounce off it: touching it is a hit.
        target_position: Where the target sits when ``random_target`` is false.
        random_target: Place the target uniformly in the canvas at every reset.
        canvas: Half-width of the square ``[-canvas, canvas]^2`` in which everything spawns.
        sentinel: Observation value that replaces a crashed agent's relative position (paper:
            ``(-1, -1)``).
        alive_flags: Append one alive bit per other agent to every observation.
        shared_defender_reward: Give every defender the mean defender reward (paper eq. 7).
        target_hit_reward: Attacker bonus for hitting the target (paper: +5).
        intercept_penalty: Attacker penalty when intercepted by a defender (paper: 5, applied as -5).
        defender_target_penalty: Defender penalty when an attacker hits the target (paper: 5).
        defender_collision_penalty: Defender penalty for hitting an attacker (paper: 1).

    Ranges (inclusive; :data:`RANGES` and :data:`COUNT_RANGES`), chosen so that every derived quantity
    (``dt / mass``, contact forces, distances, float32 observations, rewards summed over an episode)
    stays finite:

    ======================================  ===========================
    ``n_defenders``, ``n_attackers``        1 to 1000 each
    ``max_cycles``                          1 to 1,000,000
    ``agent_radius``, ``target_radius``     1e-4 to 1e3
    ``canvas``                              1e-3 to 1e4
    ``mass``                                1e-3 to 1e3
    ``max_force``, ``max_speed``            1e-6 to 1e4
    ``dt``                                  1e-4 to 10
    ``damping``                             0 to 1 (1 excluded)
    ``contact_force``                       1e-6 to 1e6
    ``contact_margin``                      1e-6 to 1e2
    ``target_position``, ``sentinel``       each coordinate in [-1e4, 1e4]
    ``target_hit_reward``,                  -1e6 to 1e6
    ``intercept_penalty``,
    ``defender_target_penalty``,
    ``defender_collision_penalty``
    ======================================  ===========================

    Besides, the agents and the target may cover at most 40% of the canvas (else they cannot be
    spawned without overlap). A step costs ``O(N^2)`` in the number of agents ``N``: past a few hundred
    agents a world steps slowly, and :class:`~odg_env.BatchedODG` refuses a batch whose memory estimate
    exceeds the memory available. A value out of range raises a ``ValueError`` naming the field, a value
    of the wrong type (a string, a bool for a number, a list for a preset) a ``TypeError`` naming it.
    """

    n_defenders: int = 3
    n_attackers: int = 3
    max_cycles: int = 25
    crash_mode: CrashMode = "freeze"
    crash_pairs: tuple[str, ...] = ("defender-attacker",)
    agent_radius: TeamValue = 0.05
    target_radius: float = 0.1
    mass: TeamValue = 1.0
    max_force: TeamValue = 3.0
    max_speed: TeamValue = 1.0
    dt: float = 0.1
    damping: float = 0.25
    contact_force: float = 100.0
    contact_margin: float = 1e-3
    target_collides: bool = True
    target_position: tuple[float, float] = (0.0, 0.0)
    random_target: bool = False
    canvas: float = 1.0
    sentinel: tuple[float, float] = (-1.0, -1.0)
    alive_flags: bool = False
    shared_defender_reward: bool = True
    target_hit_reward: float = 5.0
    intercept_penalty: float = 5.0
    defender_target_penalty: float = 5.0
    defender_collision_penalty: float = 1.0

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "n_defenders", _count("n_defenders", self.n_defenders))
        s(self, "n_attackers", _count("n_attackers", self.n_attackers))
        s(self, "max_cycles", _count("max_cycles", self.max_cycles))
        if not isinstance(self.crash_mode, str):
            raise TypeError(f"crash_mode must be a string, one of {CRASH_MODES}, got {self.crash_mode!r}")
        if self.crash_mode not in CRASH_MODES:
            raise ValueError(f"crash_mode must be one of {CRASH_MODES}, got {self.crash_mode!r}")
        pairs = self.crash_pairs
        if isinstance(pairs, str):
            pairs = (pairs,)
        if not isinstance(pairs, tuple | list | frozenset | set):
            raise TypeError(f"crash_pairs must be a tuple of pair kinds, got {self.crash_pairs!r}")
        for p in pairs:
            if not isinstance(p, str):
                raise TypeError(
                    f"crash_pairs entries must be strings in {PAIR_KINDS}, got {p!r} in {self.crash_pairs!r}"
                )
            if p not in PAIR_KINDS:
                raise ValueError(
                    f"crash_pairs entries must be in {PAIR_KINDS}, got {p!r} in {self.crash_pairs!r}"
                )
        s(self, "crash_pairs", tuple(k for k in PAIR_KINDS if k in set(pairs)))
        for name in ("agent_radius", "mass", "max_force", "max_speed"):
            s(self, name, _team_pair(name, getattr(self, name)))
        for name in ("target_radius", "dt", "contact_force", "contact_margin", "canvas"):
            s(self, name, _finite(name, getattr(self, name), positive=True))
        damping = _finite("damping", self.damping)
        if not 0.0 <= damping < 1.0:
            raise ValueError(f"damping must be in [0, 1), got {self.damping!r}")
        s(self, "damping", damping)
        for name in (
            "target_hit_reward",
            "intercept_penalty",
            "defender_target_penalty",
            "defender_collision_penalty",
        ):
            s(self, name, _finite(name, getattr(self, name)))
        s(self, "target_position", _point("target_position", self.target_position))
        s(self, "sentinel", _point("sentinel", self.sentinel))
        for name in ("target_collides", "random_target", "alive_flags", "shared_defender_reward"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
            s(self, name, bool(getattr(self, name)))
        self._check_spawnable()

    def _check_spawnable(self) -> None:
        """Refuse configs whose entities cannot be placed without overlap in the canvas."""
        rd, ra = self.agent_radius  # type: ignore[misc]
        area = math.pi * (self.n_defenders * rd**2 + self.n_attackers * ra**2 + self.target_radius**2)
        canvas_area = (2.0 * self.canvas) ** 2
        # Random sequential placement jams near 55% coverage; stay well below it.
        if area > 0.4 * canvas_area:
            raise ValueError(
                f"{self.n_defenders} defenders and {self.n_attackers} attackers of radius "
                f"{self.agent_radius} cover {area / canvas_area:.0%} of the canvas (canvas={self.canvas}); "
                "at most 40% can be spawned without overlap"
            )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> ODGConfig:
        """Build a config from keyword arguments.

        ``preset="3v4"`` sets ``n_defenders`` and ``n_attackers`` from :data:`PRESETS`.

        Raises:
            TypeError: for an unknown keyword (Python's ``got an unexpected keyword argument 'name'``,
                which wrappers such as TorchRL's ``GymEnv`` rely on) or a value of the wrong type.
            ValueError: for a bad value, an unknown preset or one that contradicts the team sizes.
        """
        kwargs = dict(kwargs)
        preset = kwargs.pop("preset", None)
        if preset is not None:
            if not isinstance(preset, str):
                raise TypeError(f"preset must be a string, one of {sorted(PRESETS)}, got {preset!r}")
            if preset not in PRESETS:
                raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
            nd, na = PRESETS[preset]
            for key, val in (("n_defenders", nd), ("n_attackers", na)):
                if key in kwargs and kwargs[key] != val:
                    raise ValueError(f"preset {preset!r} sets {key}={val}, got {key}={kwargs[key]!r}")
                kwargs[key] = val
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(kwargs) - names)
        if unknown:
            args = ", ".join(repr(u) for u in unknown)
            plural = "s" if len(unknown) > 1 else ""
            raise TypeError(
                f"ODGConfig got an unexpected keyword argument{plural} {args}; "
                f"valid fields are {sorted(names)} and 'preset'"
            )
        return cls(**kwargs)

    def replace(self, **changes: Any) -> ODGConfig:
        """A copy with some fields changed, validated like a new config."""
        current = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        current.update(changes)
        return ODGConfig.from_kwargs(**current)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly dict of every public field."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    # ------------------------------------------------------------------ derived layout
    @property
    def n_agents(self) -> int:
        return self.n_defenders + self.n_attackers

    @property
    def freeze(self) -> bool:
        return self.crash_mode == "freeze"

    @property
    def obs_dim(self) -> int:
        """Length of every agent's observation vector."""
        others = self.n_agents - 1
        return 4 + 2 * others + (others if self.alive_flags else 0)

    @property
    def state_dim(self) -> int:
        """Length of the global state: ``(x, y, vx, vy, alive)`` per agent, then the target's ``(x, y)``."""
        return 5 * self.n_agents + 2

    @property
    def agent_names(self) -> list[str]:
        """``defender_0 ... defender_{n-1}, attacker_0 ... attacker_{m-1}``: the global agent order."""
        return [f"defender_{i}" for i in range(self.n_defenders)] + [
            f"attacker_{i}" for i in range(self.n_attackers)
        ]


def make_config(config: ODGConfig | None = None, **overrides: Any) -> ODGConfig:
    """The config every env, evaluation and GIF runs: an optional base config plus keyword overrides.

    This is the one merge of a ``config=`` argument with game keyword arguments in the project.

    Args:
        config: The base config; ``None`` starts from the defaults.
        **overrides: :class:`ODGConfig` fields (and ``preset``) that replace the base's.

    Returns:
        ``config`` itself when there is nothing to override, else a new validated config.

    Raises:
        TypeError: if ``config`` is neither None nor an :class:`ODGConfig`.
        ValueError: for an unknown field name or a bad value (named in the message).
    """
    if config is None:
        return ODGConfig.from_kwargs(**overrides)
    if not isinstance(config, ODGConfig):
        raise TypeError(f"config must be an ODGConfig or None, got {type(config).__name__}")
    return config.replace(**overrides) if overrides else config
