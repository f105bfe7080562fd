"""Deprecated: moved to :mod:`odg_env.eval.policy`; this shim re-exports its names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.eval.policy import TEAMS, Policy, Team, check_policy_output, check_team

__all__ = ["TEAMS", "Policy", "Team", "check_policy_output", "check_team"]

warn_moved(__name__)
