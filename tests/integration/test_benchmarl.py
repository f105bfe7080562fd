"""BenchMARL on the ODG: the task (:class:`odg_env.envs.benchmarl.ODGTask`) and short experiments of
BenchMARL's own MAPPO, IPPO and MADDPG. Run with ``pytest -m integration`` in a venv with the
benchmarl extra.
"""

from __future__ import annotations

import csv
import json

import pytest
import torch
from _helpers import load_example, run_example
from torchrl.envs.utils import check_env_specs

import odg_env
from odg_env.envs.benchmarl import ODGTask

pytestmark = pytest.mark.integration

GROUPS = {
    "defender": ["defender_0", "defender_1", "defender_2"],
    "attacker": ["attacker_0", "attacker_1", "attacker_2", "attacker_3"],
}


def test_task_env_passes_torchrl_checks():
    task = ODGTask.make(preset="3v4", max_cycles=20)
    env = task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")()
    check_env_specs(env)
    assert task.group_map(env) == GROUPS
    assert task.max_steps(env) == 20
    assert task.state_spec(env)["state"].shape == env.observation_spec["state"].shape
    obs_dim = odg_env.parallel_env(preset="3v4").observation_space("defender_0").shape[0]
    for group, names in GROUPS.items():
        assert task.observation_spec(env)[group, "observation"].shape == torch.Size([len(names), obs_dim])
        assert task.action_spec(env)[group, "action"].shape == torch.Size([len(names), 2])
        assert set(task.info_spec(env)[group, "info"].keys()) >= {"step", "crashed", "outcome", "down"}
    rollout = env.rollout(60, break_when_any_done=False)
    # fixed_roster: every episode ends on one step for all agents, at the latest at max_cycles.
    assert int(rollout["next", "done"].sum()) >= 60 // 20
    for group in GROUPS:
        assert torch.equal(rollout["next", group, "done"].all(-2), rollout["next", "done"])


def test_task_refuses_bad_input():
    with pytest.raises(ValueError, match="max_cycles"):
        ODGTask.make(max_cycles=0)
    with pytest.raises(TypeError, match="n_defender"):
        ODGTask.make(n_defender=3)
    with pytest.raises(ValueError, match="continuous"):
        ODGTask.make().get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")


def _scalars(folder) -> dict[str, float]:
    """The last value of every scalar BenchMARL logged as csv."""
    out = {}
    for path in folder.rglob("scalars/*.csv"):
        with path.open() as f:
            rows = list(csv.reader(f))
        out[path.stem] = float(rows[-1][-1])
    return out


@pytest.mark.parametrize("algorithm", ["ippo", "maddpg"])
def test_benchmarl_algorithms_train_on_the_odg(algorithm, tmp_path):
    experiment = load_example("benchmarl_mappo").make_experiment(
        algorithm, frames_per_batch=100, iterations=1, seed=0, folder=str(tmp_path)
    )
    experiment.run()
    assert experiment.n_iters_performed == 1
    assert experiment.total_frames == 100
    scalars = _scalars(tmp_path)
    for group in GROUPS:  # both teams learned: a loss per group, and their episode rewards were logged
        assert any(k.startswith(f"train_{group}_loss") for k in scalars), sorted(scalars)
        assert f"collection_{group}_reward_episode_reward_mean" in scalars


def test_example_script_runs_mappo(tmp_path):
    out = run_example(
        "benchmarl_mappo.py",
        "--algorithm",
        "mappo",
        "--frames",
        "100",
        "--iterations",
        "2",
        "--folder",
        str(tmp_path),
    )
    assert "mappo: 2 iterations, 200 frames" in out
    (record,) = tmp_path.rglob("*.json")
    assert json.loads(record.read_text())  # BenchMARL's json record of the run
    assert "train_defender_loss_objective" in _scalars(tmp_path)
