"""A second trainer for the tests of :mod:`fa_maddpg.common`: scripted teams, nothing learned.

It uses the shared machinery the way a real trainer does (run folder, seeds, episode log, checkpoint,
policy export) and nothing of the MADDPG code, so that the grid and the evaluation can be tested on a
trainer other than MADDPG, in worker processes, and shown not to need the algorithm.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fa_maddpg.common.checkpoint import atomic_savez, load_checkpoint, save_checkpoint, sim_state, to_tensors
from fa_maddpg.common.episodes import EpisodeStats
from fa_maddpg.common.interface import Trainer
from fa_maddpg.common.logs import EpisodeLog
from fa_maddpg.common.run_dir import RunDir
from fa_maddpg.common.seeding import seeds
from odg_env import BatchedODG, ODGConfig, make_policy
from odg_env.eval.policy import Policy


@dataclass(frozen=True)
class ScriptedConfig:
    algorithm: str = "scripted"
    scenario: str = "3v3"
    seed: int = 0
    episodes: int = 3
    eval_steps: int = 100
    out_dir: str = "runs/scripted"

    def env_config(self, crash_mode: str | None = None) -> ODGConfig:
        return ODGConfig.from_kwargs(preset=self.scenario, crash_mode=crash_mode or "freeze")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ScriptedConfig:
        return cls(**data)


class JointScripted:
    """The scripted defenders and attackers of a game as one policy of the agents of ``team``."""

    def __init__(self, config: ODGConfig, team: str) -> None:
        self.nd, self.team = config.n_defenders, team
        self.defenders = make_policy("scripted", config, "defender")
        self.attackers = make_policy("scripted", config, "attacker")

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        if self.team == "defender":
            return self.defenders.act(obs)
        if self.team == "attacker":
            return self.attackers.act(obs)
        return np.concatenate(
            [self.defenders.act(obs[:, : self.nd]), self.attackers.act(obs[:, self.nd :])], 1
        )


def train(config: ScriptedConfig, resume: bool) -> dict[str, Any]:
    run = RunDir(config.out_dir)
    with run.lock():  # the machinery's run lock (and cleanup of what a kill left)
        return _train(config, run, resume)


def _train(config: ScriptedConfig, run: RunDir, resume: bool) -> dict[str, Any]:
    if resume and run.can_resume():
        state = load_checkpoint(run.checkpoint)
        if state["complete"]:
            return dict(state["summary"])
    env = config.env_config()
    sim = BatchedODG(env, num_worlds=1)
    obs = sim.reset(seed=seeds(config.seed, 1).worlds)
    policy, stats = JointScripted(env, "all"), EpisodeStats(1, env.n_agents, env.n_defenders)
    run.start_fresh()
    run.write_config(config.to_dict())
    episode = env_steps = 0
    with EpisodeLog(run.log) as log:
        while episode < config.episodes:
            res = sim.step(policy.act(obs))
            stats.add(res.rewards, res.events.crashed, res.events.intercepted, np.ones(1, dtype=bool))
            env_steps += 1
            ended = res.outcome != 0
            if ended.any():
                episode += 1
                log.write(stats.record(0, episode, int(res.outcome[0]), env_steps, 0))
                stats.reset(ended)
                obs = sim.reset(mask=ended)
            else:
                obs = res.obs
        log.sync()
    algorithm_modules = sorted(
        m for m in sys.modules if m.startswith("fa_maddpg.") and not m.startswith("fa_maddpg.common")
    )
    summary = {
        "episodes": episode,
        "env_steps": env_steps,
        "wall_s": 0.0,
        "algorithm_modules": algorithm_modules,
    }
    state = {"config": config.to_dict(), "episode": episode, "complete": True, "summary": summary,
             "sim": sim_state(sim), "accum": to_tensors(stats.state_dict())}  # fmt: skip
    save_checkpoint(run, state)
    run.write_summary(summary)
    return summary


def load_policy(path: str | os.PathLike[str], team: str) -> Policy:
    config = ScriptedConfig.from_dict(load_checkpoint(path)["config"])
    return JointScripted(config.env_config(), team)


def export_policy(path: str | os.PathLike[str]) -> Path:
    run = RunDir(path)
    atomic_savez(run.policy, {"config_json": np.array(json.dumps(run.read_config()))})
    return run.policy


TRAINER: Trainer[ScriptedConfig] = Trainer(
    name="scripted",
    algorithms=("scripted",),
    config_from_dict=ScriptedConfig.from_dict,
    train=train,
    load_policy=load_policy,
    export_policy=export_policy,
)
