"""RLlib on the ODG: ``ParallelPettingZooEnv`` and multi-agent PPO with a policy per team, with and
without ``fixed_roster``. Run with ``pytest -m integration`` in a venv with the rllib extra.
"""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import load_example, run_example
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

import odg_env

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("keep_slots", [False, True], ids=["plain", "fixed_roster"])
def test_all_is_set_on_the_last_step_only(keep_slots):
    """RLlib ends an episode on ``__all__``; a step after the game's end would raise in the ODG."""
    par = odg_env.parallel_env(preset="3v3")
    env = ParallelPettingZooEnv(odg_env.fixed_roster(par) if keep_slots else par)
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0}
    crashes_before_end = 0
    for episode in range(30):
        env.reset(seed=episode)
        while True:
            inner = env.par_env
            actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in inner.agents}
            _, _, term, trunc, infos = env.step(actions)
            over = not inner.agents
            assert (term["__all__"] or trunc["__all__"]) == over
            if over:
                ends["terminated" if term["__all__"] else "truncated"] += 1
                break
            crashes_before_end += sum(bool(i["crashed"]) for i in infos.values())
    # Both kinds of end and mid-episode crashes happened, so the mixed cases were exercised.
    assert min(ends.values()) > 0 and crashes_before_end > 0, (ends, crashes_before_end)


def test_team_mapping():
    example = load_example("rllib_ppo")
    assert [example.team_of(a) for a in odg_env.parallel_env(preset="3v4").possible_agents] == [
        "defender"
    ] * 3 + ["attacker"] * 4


@pytest.mark.parametrize("args", [[], ["--fixed-roster"]], ids=["plain", "fixed_roster"])
def test_example_script_trains_ppo(args):
    out = run_example("rllib_ppo.py", "--iterations", "2", "--batch", "200", *args)
    lines = [line for line in out.splitlines() if line.startswith("iteration ")]
    assert len(lines) == 2, out
    # More episodes than one batch holds at max_cycles=25 means episodes ended and RLlib reset the env
    # (before the step contract, the first iteration's end crashed).
    assert "iteration 2: " in lines[1]
    episodes = int(lines[1].split(": ")[1].split(" episodes")[0])
    assert episodes >= 4
    assert "trained ['attacker', 'defender']" in lines[1]
