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
from fa_maddpg_golden import GOLDEN, run_all, versions

RESULTS = Path(__file__).parent.parent / "results" / "runs"


def test_short_runs_give_the_recorded_weights_logs_and_evaluations(tmp_path):
    """Five short runs (every algorithm, parallel worlds, interrupted and resumed, and a run written by an
    earlier version resumed now): the same final weights, log and evaluation, bit for bit."""
    golden = json.loads(GOLDEN.read_text(encoding="utf-8"))
    if golden["versions"] != versions():
        pytest.skip(f"golden numbers are for {golden['versions']}, this is {versions()}")
    assert run_all(tmp_path) == golden["cases"]


def test_committed_policies_replay_their_recorded_evaluation():
    """The seed-0 policies under results/runs play the first episodes of their eval.json again.

    The same episodes (lengths and outcomes exactly), and returns to 1e-9: the simulator's sums may
    round in another order than the one that recorded them (odg-env 0.1.0).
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
        np.testing.assert_allclose(got["episode_rewards"], recorded["episode_rewards"][:k], rtol=0, atol=1e-9)
