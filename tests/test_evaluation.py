"""Batched evaluation and the leaderboard."""

import json
import sys
import types

import numpy as np
import pytest

from odg_env import BatchedODG, ODGConfig
from odg_env.eval.leaderboard import format_leaderboard, leaderboard
from odg_env.eval.runner import evaluate, resolve_policy
from odg_env.eval.scripted import make_policy
from odg_env.eval.stats import bootstrap_ci
from odg_env.io import write_json_atomic


def test_same_seed_same_numbers_and_exact_episode_count():
    a = evaluate("scripted", "random", episodes=300, num_worlds=64, seed=3)
    b = evaluate("scripted", "random", episodes=300, num_worlds=64, seed=3)
    assert a.to_dict(per_episode=True) == b.to_dict(per_episode=True)
    assert sum(a.outcomes.values()) == 300 == len(a.per_episode["outcome"])
    c = evaluate("scripted", "random", episodes=300, num_worlds=64, seed=4)
    assert c.per_episode != a.per_episode


def test_evaluation_matches_a_hand_written_loop():
    """The first episode of every world equals a direct run of the core with the same seeds."""
    config = ODGConfig()
    res = evaluate("scripted", "scripted", config, episodes=16, num_worlds=16, seed=7)
    sim = BatchedODG(config, 16)
    obs = sim.reset(seed=7)
    d, a = make_policy("scripted", config, "defender"), make_policy("scripted", config, "attacker")
    ret = np.zeros(16)
    done = np.zeros(16, dtype=bool)
    outcome = np.zeros(16, dtype=np.int8)
    while not done.all():
        acts = np.concatenate([d.act(obs[:, :3]), a.act(obs[:, 3:])], axis=1)
        out = sim.step(acts)
        ret += np.where(done, 0.0, out.rewards[:, :3].sum(axis=1) / 3)
        outcome = np.where(done, outcome, out.outcome)
        done |= out.outcome != 0
        obs = sim.reset(mask=sim.done)
    names = {1: "attackers_win", 2: "defenders_win", 3: "timeout"}
    assert sorted(res.per_episode["outcome"]) == sorted(names[int(o)] for o in outcome)
    assert sorted(res.per_episode["defender_return"]) == pytest.approx(sorted(ret))


def test_scripted_defenders_beat_random_defenders():
    scripted = evaluate("scripted", "random", episodes=2000, seed=0)
    rand = evaluate("random", "random", episodes=2000, seed=0)
    assert scripted.defenders_win_rate.low > rand.defenders_win_rate.high
    assert scripted.attackers_win_rate.high < rand.attackers_win_rate.low


def test_bootstrap_interval_covers_the_mean_and_shrinks_with_n():
    rng = np.random.default_rng(0)
    small, big = rng.normal(1.0, 1.0, 50), rng.normal(1.0, 1.0, 5000)
    lo_s, hi_s = bootstrap_ci(small)
    lo_b, hi_b = bootstrap_ci(big)
    assert lo_s < small.mean() < hi_s and lo_b < big.mean() < hi_b
    assert hi_b - lo_b < (hi_s - lo_s) / 5
    # The standard error of the mean of 5000 N(0, 1) samples is 0.0141: a 95% interval is about 0.055 wide.
    assert hi_b - lo_b == pytest.approx(2 * 1.96 / np.sqrt(5000), rel=0.15)
    with pytest.raises(ValueError):
        bootstrap_ci([])
    with pytest.raises(ValueError):
        bootstrap_ci([1.0, np.nan])


class ChaseTarget:
    """A user policy: every agent pushes toward the target."""

    def act(self, obs):
        rel = obs[..., 0:2]
        return -rel / np.maximum(np.linalg.norm(rel, axis=-1, keepdims=True), 1e-6)


def test_policies_from_module_attr_and_factory():
    mod = types.ModuleType("user_policies_for_test")
    mod.chase = ChaseTarget()
    mod.factory = lambda config, team: ChaseTarget()
    sys.modules[mod.__name__] = mod
    try:
        cfg = ODGConfig()
        assert isinstance(resolve_policy("user_policies_for_test:chase", cfg, "attacker"), ChaseTarget)
        assert isinstance(resolve_policy("user_policies_for_test:factory", cfg, "attacker"), ChaseTarget)
        with pytest.raises(ValueError, match="nope"):
            resolve_policy("user_policies_for_test:nope", cfg, "attacker")
    finally:
        del sys.modules[mod.__name__]
    with pytest.raises(ValueError, match="no_such_module"):
        resolve_policy("no_such_module:x", ODGConfig(), "attacker")
    with pytest.raises(ValueError, match="sneaky"):
        resolve_policy("sneaky", ODGConfig(), "attacker")
    with pytest.raises(TypeError):
        resolve_policy(object(), ODGConfig(), "attacker")  # type: ignore[arg-type]


def test_bad_policy_output_is_reported():
    class Broken:
        def act(self, obs):
            return np.full((obs.shape[0], obs.shape[1], 3), 0.0)

    with pytest.raises(ValueError, match="attacker policy"):
        evaluate("random", Broken(), episodes=4)

    class Nan:
        def act(self, obs):
            return np.full((obs.shape[0], obs.shape[1], 2), np.nan)

    with pytest.raises(ValueError, match="non-finite"):
        evaluate(Nan(), "random", episodes=4)


@pytest.mark.parametrize("bad", [0, -3, 2.5, True])
def test_bad_episode_counts(bad):
    with pytest.raises(ValueError, match="episodes"):
        evaluate("random", "random", episodes=bad)


def test_leaderboard_ranks_a_submission_and_writes_json(tmp_path):
    board = leaderboard("attacker", {"chase": ChaseTarget()}, episodes=200, seed=1)
    names = [r["name"] for r in board["rows"]]
    assert set(names) == {"anchor:random", "anchor:zero", "anchor:scripted", "chase"}
    scores = [r["mean_score"] for r in board["rows"]]
    assert scores == sorted(scores, reverse=True)
    # Flying straight at the target beats doing nothing.
    by_name = {r["name"]: r for r in board["rows"]}
    assert by_name["chase"]["mean_score"] > by_name["anchor:zero"]["mean_score"]
    text = format_leaderboard(board)
    assert "chase" in text and "vs scripted" in text
    path = write_json_atomic(tmp_path / "board.json", board)
    assert json.loads(path.read_text())["rows"][0]["name"] == names[0]
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_cli_evaluate_and_leaderboard(tmp_path, monkeypatch):
    import subprocess

    (tmp_path / "my_team.py").write_text(
        "import numpy as np\n"
        "class Chase:\n"
        "    def __init__(self, config, team):\n"
        "        self.team = team\n"
        "    def act(self, obs):\n"
        "        rel = obs[..., 0:2]\n"
        "        return -rel / np.maximum(np.linalg.norm(rel, axis=-1, keepdims=True), 1e-6)\n"
    )
    out = tmp_path / "board.json"
    cmd = [sys.executable, "-m", "odg_env.cli", "leaderboard", "--team", "attacker", "--episodes", "100"]
    run = subprocess.run(
        [*cmd, "--submit", "chase=my_team:Chase", "--out", str(out)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert "chase" in run.stdout
    assert {r["name"] for r in json.loads(out.read_text())["rows"]} >= {"chase", "anchor:scripted"}
    bad = subprocess.run(
        [*cmd, "--submit", "chase=my_team:Nope"], cwd=tmp_path, capture_output=True, text=True, check=False
    )
    assert bad.returncode == 2 and "Nope" in bad.stderr
