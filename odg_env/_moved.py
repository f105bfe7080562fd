"""The deprecation warning of the modules that moved into ``sim/``, ``envs/``, ``eval/`` and ``render/``.

The old module paths (``odg_env.gym_env``, ``odg_env.policies``, ...) are kept as small shims that
re-export the names from their new home and warn once, on import, with :func:`warn_moved`.
"""

from __future__ import annotations

import importlib
import warnings
from types import ModuleType

#: Old module (under ``odg_env``) -> the module or modules that hold its names now.
MOVED: dict[str, str] = {
    "gym_env": "odg_env.envs.team",
    "vector_env": "odg_env.envs.team_vector",
    "fixed_roster": "odg_env.envs.fixed_roster",
    "registration": "odg_env.envs.registration",
    "policy": "odg_env.eval.policy",
    "policies": "odg_env.eval.scripted",
    "evaluation": "odg_env.eval.stats, odg_env.eval.runner and odg_env.eval.leaderboard",
    "rendering": "odg_env.render.renderer",
    "gif": "odg_env.render.gif",
    "core": "odg_env.sim.batched",
    "rules": "odg_env.sim.state",
    "world": "odg_env.sim.world",
    "spawn": "odg_env.sim.spawn",
    "observations": "odg_env.sim.state",
}


def warn_moved(module: str, stacklevel: int = 3) -> None:
    """Warn that ``module`` (a shim's ``__name__``) moved; the warning points at the importing code.

    The default ``stacklevel`` skips this function and the shim's module code (the import machinery's
    own frames are skipped by :mod:`warnings`).
    """
    old = module.rpartition(".")[2]
    warnings.warn(
        f"{module} is deprecated and will be removed: import from {MOVED[old]} instead",
        DeprecationWarning,
        stacklevel=stacklevel,
    )


def import_moved(name: str) -> ModuleType:
    """The shim ``odg_env.<name>`` for an attribute access on the package, warning at the caller's line."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        module = importlib.import_module(f"odg_env.{name}")
    warn_moved(module.__name__, stacklevel=4)  # warn_moved <- import_moved <- odg_env.__getattr__ <- caller
    return module
