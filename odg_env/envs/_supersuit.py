"""The error that names ``fixed_roster`` when the raw ODG env is wired into SuperSuit.

SuperSuit's ``pettingzoo_env_to_vec_env_v1`` (its ``MarkovVectorEnv``) needs every agent at every step,
and its ``black_death_v3`` never reports the end of an ODG episode (it waits for every agent to be
terminated *and* truncated on one step), so the raw parallel env fails inside SuperSuit at the first crash
or at the first episode end, with messages that point elsewhere (``black_death``, or "the episode has
ended"). :func:`check_supersuit_driver` looks, only when agents leave the game, at who called ``step``: it
finds the nearest SuperSuit ``MarkovVectorEnv`` or ``black_death_par`` up the call stack (through any
wrappers in between) and raises :class:`NeedsFixedRosterError` exactly where SuperSuit would fail:

- a ``MarkovVectorEnv`` whose env has lost agents while the episode goes on (it would assert next);
- a ``black_death_par`` that steps the env after the episode has ended (it missed the end).

A wrapper that keeps the roster (``fixed_roster``) hides both from SuperSuit, and nothing is raised.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from types import FrameType
from typing import Any

#: How far up the call stack the check looks for SuperSuit (env wrappers in between included).
MAX_DEPTH = 12

_HOW = (
    "wrap the env with odg_env.fixed_roster before SuperSuit: "
    "supersuit.pettingzoo_env_to_vec_env_v1(odg_env.fixed_roster(odg_env.parallel_env(...))) "
    "(crashed agents then keep their slot; see odg_env.envs.fixed_roster)"
)


class NeedsFixedRosterError(RuntimeError):
    """The raw ODG env was wired into SuperSuit, which needs ``odg_env.fixed_roster`` around it."""


def supersuit_driver(depth: int = 2) -> Any:
    """The nearest SuperSuit ``MarkovVectorEnv`` or ``black_death_par`` on the call stack, or None.

    Args:
        depth: Frames to skip (this function's and its caller's).
    """
    frame: FrameType | None
    try:
        frame = sys._getframe(depth)
    except ValueError:
        return None
    for _ in range(MAX_DEPTH):
        if frame is None:
            return None
        obj = frame.f_locals.get("self")
        if obj is not None:
            cls = type(obj)
            if cls.__module__.startswith("supersuit.") and cls.__name__ in (
                "MarkovVectorEnv",
                "black_death_par",
            ):
                return obj
        frame = frame.f_back
    return None


def check_supersuit_driver(
    env: object, possible_agents: Sequence[str], agents: Sequence[str], left: Sequence[str]
) -> None:
    """Raise :class:`NeedsFixedRosterError` when SuperSuit's vec env drives ``env``, which lost ``left``.

    Called by the parallel env after a step on which agents left the game, ``agents`` being those that
    remain (empty when the episode has ended). It raises only when every wrapper between SuperSuit's
    ``MarkovVectorEnv`` and ``env`` is one of SuperSuit's or PettingZoo's own, none of which keeps a
    roster but ``black_death``; with ``fixed_roster`` or a wrapper of the user's in between, nothing.
    """
    if (
        not agents
    ):  # the episode has ended: MarkovVectorEnv resets it (black death is caught on the next step)
        return
    driver = supersuit_driver(3)
    if driver is None or type(driver).__name__ != "MarkovVectorEnv":
        return
    layer = getattr(driver, "par_env", None)
    for _ in range(MAX_DEPTH):
        if layer is env:
            break
        cls = type(layer)
        if cls.__name__ == "black_death_par" or not cls.__module__.startswith(("supersuit.", "pettingzoo.")):
            return  # a wrapper that may keep the roster
        layer = getattr(layer, "env", None) or getattr(layer, "aec_env", None)  # (aec_to_parallel)
    else:
        return
    raise NeedsFixedRosterError(
        f"{list(left)} crashed and left the game mid-episode, but SuperSuit's pettingzoo_env_to_vec_env_v1 "
        f"needs every agent at every step (its own check would fail next, and its black_death_v3 never "
        f"reports the end of an ODG episode): {_HOW}"
    )


def check_stepped_after_end() -> None:
    """Raise :class:`NeedsFixedRosterError` when SuperSuit's black death steps an ended episode."""
    driver = supersuit_driver(3)
    if driver is not None and type(driver).__name__ == "black_death_par":
        raise NeedsFixedRosterError(
            "the episode has ended, and SuperSuit's black_death_v3 stepped it again: SuperSuit 3.11 reports "
            "an episode done only when every agent is terminated and truncated on the same step, so it "
            f"misses the ODG's wins and timeouts and never resets the env (call reset() first); instead, {_HOW}"
        )
