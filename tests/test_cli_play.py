"""``odg-env play``: the summary it prints is in the paper's terms and internally consistent."""

from __future__ import annotations

import pytest

from odg_env.cli import format_table, play


@pytest.mark.parametrize("preset", ["3v3", "4v3"])
def test_play_summary_in_the_papers_terms(preset):
    s = play(preset=preset, episodes=12, seed=3)
    n_def, n_att = (int(x) for x in preset.split("v"))
    outcomes = s["outcomes"]
    assert sum(outcomes.values()) == 12
    # Task completion (Fig. 7): a hit or a full interception, i.e. every episode that is not a timeout.
    assert s["completion_rate"] == pytest.approx(1 - outcomes["timeout"] / 12)
    # Average reward (Table 3) is over all agents: the team means weighted by team size.
    both = (s["mean_defender_return"] * n_def + s["mean_attacker_return"] * n_att) / (n_def + n_att)
    assert s["average_reward"] == pytest.approx(both)
    assert 0 <= s["mean_crashes"] <= n_def + n_att
    assert 1 <= s["mean_length"] <= 25
    table = format_table(s)
    for label in ("completion rate", "average reward", "crashed agents", "mean length"):
        assert label in table


def test_play_is_reproducible_and_seed_dependent():
    assert play(episodes=4, seed=1) == play(episodes=4, seed=1)
    assert play(episodes=4, seed=1) != play(episodes=4, seed=2)
