"""Deprecated: moved to :mod:`odg_env.envs.fixed_roster`; this shim re-exports its names and will be removed.

``odg_env.fixed_roster`` is also the wrapper function (exported by the package). Importing this shim
binds the package attribute to the module, so the module is made callable: ``odg_env.fixed_roster(env)``
keeps working either way.
"""

import sys
import types
from typing import Any

from odg_env._moved import warn_moved
from odg_env.envs.fixed_roster import DOWN_OBSERVATIONS, DownObservation, FixedRosterParallelEnv, fixed_roster

__all__ = ["DOWN_OBSERVATIONS", "DownObservation", "FixedRosterParallelEnv", "fixed_roster"]


class _CallableModule(types.ModuleType):
    def __call__(self, *args: Any, **kwargs: Any) -> FixedRosterParallelEnv:
        return fixed_roster(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
warn_moved(__name__)
