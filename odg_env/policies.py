"""Deprecated: moved to :mod:`odg_env.eval.scripted`; this shim re-exports its names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.eval.scripted import (
    ASSIGNMENTS,
    POLICY_NAMES,
    Assignment,
    HeadForTargetAttackers,
    InterceptDefenders,
    RandomPolicy,
    TeamPolicyBase,
    TeamView,
    ZeroPolicy,
    make_policy,
    scripted_policy,
    team_sizes,
)

__all__ = [
    "ASSIGNMENTS",
    "POLICY_NAMES",
    "Assignment",
    "HeadForTargetAttackers",
    "InterceptDefenders",
    "RandomPolicy",
    "TeamPolicyBase",
    "TeamView",
    "ZeroPolicy",
    "make_policy",
    "scripted_policy",
    "team_sizes",
]

warn_moved(__name__)
