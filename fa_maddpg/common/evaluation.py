"""Execution evaluation of a trained run, as in the paper's Section 4.2.2, and the statistics over seeds.

All agents of both teams act with their trained policies, deterministically, in ``crash_mode="freeze"``
(whatever mode they were trained in), from random initial positions, for a fixed budget of environment
steps (paper: 50,000). :func:`evaluate` reports:

- ``episodes``: episodes *completed* within the budget (the paper's "execution episodes"; the episode
  running when the budget ends is not counted);
- ``average_reward``: mean over those episodes of the episode reward, the mean over all agents of each
  agent's summed reward while alive (as in training, :mod:`fa_maddpg.common.episodes`), and
  ``defender_reward`` / ``attacker_reward`` within each team;
- ``completion_rate``: fraction of episodes that end because an attacker hit the target or every
  attacker was intercepted (the paper's task completion), and the split into ``attackers_win``,
  ``defenders_win`` and ``timeout`` fractions;
- ``episode_rewards``: the per-episode rewards in order (the paper's Figure 6).

:func:`evaluate_run` evaluates a run directory with its trainer's policy loader. The evaluation world is
seeded from ``EVAL_SEED_OFFSET + seed`` of the run by default, the same for every algorithm, so that the
algorithms of one seed meet the same initial positions.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fa_maddpg.common.checkpoint import atomic_write_json, load_checkpoint
from fa_maddpg.common.interface import RunConfig, Trainer
from fa_maddpg.common.run_dir import EVAL
from odg_env import OUTCOMES, BatchedODG, ODGConfig
from odg_env.eval import stats
from odg_env.eval.metrics import summarize

EVAL_SEED_OFFSET = 10_000

#: A joint deterministic policy of every agent: ``(1, N, obs_dim) -> (1, N, 2)``.
JointAct = Callable[[NDArray[np.float32]], NDArray[np.float32]]


def evaluate(act: JointAct, env_config: ODGConfig, steps: int = 50_000, seed: int = 0) -> dict[str, Any]:
    """Run ``act`` (``(1, N, obs_dim) -> (1, N, 2)``, all agents) for ``steps`` steps in one world.

    Args:
        act: Joint deterministic policy of every agent.
        env_config: The game; evaluated as given (use ``crash_mode="freeze"`` for the paper's protocol).
        steps: Environment step budget.
        seed: Seed of the evaluation world.

    Raises:
        ValueError: if ``steps < 1``.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    nd = env_config.n_defenders
    sim = BatchedODG(env_config, num_worlds=1)
    obs = sim.reset(seed=seed)
    n = env_config.n_agents
    ret = np.zeros(n)
    rewards, d_rew, a_rew, lengths, crashes, outcomes = [], [], [], [], [], []
    ep_crash = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        res = sim.step(act(obs))
        ret += res.rewards[0]
        ep_crash += int(res.events.crashed[0].sum())
        if res.outcome[0] != 0:
            rewards.append(float(ret.mean()))
            d_rew.append(float(ret[:nd].mean()))
            a_rew.append(float(ret[nd:].mean()))
            lengths.append(int(sim.steps[0]))
            crashes.append(ep_crash)
            outcomes.append(OUTCOMES[res.outcome[0]])
            ret[:] = 0.0
            ep_crash = 0
            obs = sim.reset(mask=np.ones(1, dtype=bool))
        else:
            obs = res.obs
    episodes = len(rewards)
    # The rates and lengths of the project's one definition (odg_env.eval.metrics); average_reward is its
    # "average_reward" too, summed here over all agents at once as in the training logs.
    m = summarize(outcomes, lengths, d_rew, a_rew, nd, n - nd)
    count = m["outcome_counts"]
    return {
        "steps": steps,
        "seed": seed,
        "crash_mode": env_config.crash_mode,
        "episodes": episodes,
        "average_reward": float(np.mean(rewards)) if episodes else float("nan"),
        "defender_reward": float(np.mean(d_rew)) if episodes else float("nan"),
        "attacker_reward": float(np.mean(a_rew)) if episodes else float("nan"),
        "completion_rate": m["completion_rate"],
        "attackers_win": m["attackers_win_rate"],
        "defenders_win": m["defenders_win_rate"],
        "timeout": m["timeout_rate"],
        "outcome_counts": count,
        "mean_length": m["length"],
        "mean_crashes": float(np.mean(crashes)) if episodes else float("nan"),
        "episode_rewards": rewards,
        "wall_s": time.perf_counter() - t0,
    }


def evaluate_run(
    run_dir: str | os.PathLike[str],
    trainer: Trainer[Any],
    steps: int | None = None,
    seed: int | None = None,
    crash_mode: str = "freeze",
    write: bool = True,
) -> dict[str, Any]:
    """Evaluate a trained run directory; by default write ``eval.json`` beside its checkpoint.

    Args:
        run_dir: Directory with ``checkpoint.pt``.
        trainer: The trainer that wrote it (reads its config and loads its policy).
        steps: Step budget; ``None`` uses the run's ``eval_steps``.
        seed: Evaluation seed; ``None`` uses ``EVAL_SEED_OFFSET + config.seed``.
        crash_mode: ``"freeze"`` (the paper's execution protocol) or ``"continue"``.
        write: Write ``eval.json`` (atomically).

    Returns:
        :func:`evaluate`'s result with ``algorithm``, ``scenario``, ``train_seed``, ``train_episodes`` and
        ``complete`` of the run.
    """
    state = load_checkpoint(run_dir)
    config: RunConfig = trainer.config_from_dict(state["config"])
    policy = trainer.load_policy(run_dir, "all")
    result = evaluate(
        policy.act,
        config.env_config(crash_mode=crash_mode),
        steps=config.eval_steps if steps is None else steps,
        seed=EVAL_SEED_OFFSET + config.seed if seed is None else seed,
    )
    result.update(
        algorithm=config.algorithm,
        scenario=config.scenario,
        train_seed=config.seed,
        train_episodes=state["episode"],
        complete=bool(state["complete"]),
    )
    if write:
        atomic_write_json(Path(run_dir) / EVAL, result)
    return result


def mean_ci(
    values: Sequence[float], reps: int = 10_000, level: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """Mean and percentile-bootstrap confidence interval of the mean (over seeds), NaNs dropped.

    The interval is :func:`odg_env.eval.stats.bootstrap_ci`'s; with fewer than two values it is NaN.
    """
    x = [float(v) for v in values if v == v]
    if not x:
        return math.nan, math.nan, math.nan
    if len(x) == 1:
        return x[0], math.nan, math.nan
    lo, hi = stats.bootstrap_ci(x, reps=reps, confidence=level, seed=seed)
    return float(np.mean(x)), lo, hi


#: A run's skill file: its teams against the scripted anchors (:func:`scripted_skill`).
SKILL = "skill.json"


def scripted_skill(
    run_dir: str | os.PathLike[str], episodes: int = 1000, write: bool = True
) -> dict[str, Any]:
    """A run's defenders against the scripted attackers and its attackers against the scripted defenders.

    Each match plays the league's episodes ``0 .. episodes - 1`` of the run's scenario in ``"freeze"``
    mode (:func:`odg_env.eval.benchmark.play_match` on the default :class:`LeagueDefinition`'s seed tree),
    so every run, and the scripted-against-scripted reference match, meets the same worlds. The run's
    actors are read from its ``policy.npz`` (or a single-file checkpoint) by
    :func:`odg_env.eval.policy.resolve_policy`.

    Args:
        run_dir: A finished run folder (``config.json`` and ``policy.npz``).
        episodes: Episodes per match.
        write: Write ``skill.json`` (atomically) into the run folder.

    Returns:
        ``{"episodes", "scenario", "train_seed", "algorithm", "defenders", "attackers", "scripted"}``:
        the last three are outcome counts ``{"attackers_win", "defenders_win", "timeout"}`` of the run's
        defenders v scripted attackers, the scripted defenders v the run's attackers, and scripted v
        scripted.

    Raises:
        ValueError: for ``episodes < 1`` or a run trained on another game than the scenario's default
            (the league's scenarios are the presets' default games).
    """
    import json

    from fa_maddpg.common.run_dir import CONFIG
    from odg_env.eval.benchmark import LeagueDefinition, Scenario, play_match
    from odg_env.eval.policy import resolve_policy

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    cfg = json.loads((Path(run_dir) / CONFIG).read_text(encoding="utf-8"))
    if cfg.get("env"):
        raise ValueError(
            f"{run_dir}: trained on a modified game (env={cfg['env']!r}); the skill matches use the "
            "scenario's default game"
        )
    scenario = Scenario(cfg["scenario"], "freeze")
    game = scenario.config()
    definition = LeagueDefinition(episodes=episodes)

    def counts(defenders: Any, attackers: Any) -> dict[str, int]:
        res = play_match(defenders, attackers, definition, scenario, names=("defenders", "attackers"))
        return {OUTCOMES[c]: int((res.outcome == c).sum()) for c in (1, 2, 3)}

    run_d = resolve_policy(str(run_dir), game, "defender", who="run")
    run_a = resolve_policy(str(run_dir), game, "attacker", who="run")
    result = {
        "episodes": episodes,
        "scenario": cfg["scenario"],
        "algorithm": cfg["algorithm"],
        "train_seed": cfg["seed"],
        "defenders": counts(run_d, resolve_policy("scripted", game, "attacker")),
        "attackers": counts(resolve_policy("scripted", game, "defender"), run_a),
        "scripted": counts(
            resolve_policy("scripted", game, "defender"), resolve_policy("scripted", game, "attacker")
        ),
    }
    if write:
        atomic_write_json(Path(run_dir) / SKILL, result)
    return result
