"""Results do not drift: short runs give the recorded bits, committed policies replay their evaluations."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from fa_maddpg.common.evaluation import evaluate
from fa_maddpg.config import TrainConfig
from fa_maddpg.policy import load_policy

sys.path.insert(0, str(Path(__file__).parent))
from fa_maddpg_golden import golden_cases, run_all, versions

RESULTS = Path(__file__).parent.parent / "results" / "runs"


def test_short_runs_give_the_recorded_weights_logs_and_evaluations(tmp_path):
    """Five short runs (every algorithm, parallel worlds, interrupted and resumed, and a run written by an
    earlier version resumed now): the same final weights, log and evaluation, bit for bit."""
    cases, platforms = golden_cases()
    if cases is None:
        pytest.skip(f"no golden numbers for this platform {versions()}; recorded: {platforms}")
    assert run_all(tmp_path) == cases


def test_committed_policies_replay_their_recorded_evaluation():
    """The seed-0 policies under results/runs play the first episodes of their eval.json again.

    The first episodes that end within 300 steps (at least 6), their returns to a relative 1e-5. The
    policy is float32 numpy, whose ``tanh`` and matrix products use the vectorised kernels of the CPU's
    instruction sets (numpy dispatches them at run time), which round differently at times; the game's contacts amplify an ulp
    of an action over an episode. On one machine, numpy's AVX2 kernels against its baseline ones
    (``NPY_DISABLE_CPU_FEATURES=X86_V3``) moved these returns by up to 7e-7 relative, and an AMD EPYC
    against the machine that recorded them by up to 5e-7; a change of the game or the policy moves them
    by whole units.
    """
    runs = sorted(RESULTS.glob("*/*/seed0/policy.npz"))
    assert len(runs) == 12  # 4 scenarios x 3 algorithms
    for path in runs:
        d = path.parent
        config = TrainConfig.from_dict(json.loads((d / "config.json").read_text(encoding="utf-8")))
        recorded = json.loads((d / "eval.json").read_text(encoding="utf-8"))
        policy = load_policy(d, team="all")
        got = evaluate(policy.act, config.env_config(crash_mode="freeze"), steps=300, seed=recorded["seed"])
        k = len(got["episode_rewards"])
        assert k > 5, d
        np.testing.assert_allclose(got["episode_rewards"], recorded["episode_rewards"][:k], rtol=1e-5, atol=0)
