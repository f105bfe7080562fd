"""Deprecated: moved to :mod:`odg_env.eval`; this shim re-exports its names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.eval.leaderboard import ANCHORS, format_leaderboard, leaderboard
from odg_env.eval.policy import PolicySpec, resolve_policy
from odg_env.eval.runner import EvalResult, evaluate
from odg_env.eval.stats import Estimate, bootstrap_ci

__all__ = [
    "ANCHORS",
    "Estimate",
    "EvalResult",
    "PolicySpec",
    "bootstrap_ci",
    "evaluate",
    "format_leaderboard",
    "leaderboard",
    "resolve_policy",
]

warn_moved(__name__)
