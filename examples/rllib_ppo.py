"""RLlib on the ODG: multi-agent PPO with one policy per team, through ``ParallelPettingZooEnv``.

Needs the rllib extra (``pip install "odg-env[rllib]"``). Examples::

    python examples/rllib_ppo.py                     # 2 iterations, crashed agents leave the episode
    python examples/rllib_ppo.py --fixed-roster      # crashed agents keep their slot (odg_env.fixed_roster)
    python examples/rllib_ppo.py --iterations 50 --batch 4000

Every agent maps to the RLModule of its team (``defender`` or ``attacker``, the prefix of its name), so
each team learns one shared policy. RLlib ends an episode when ``__all__`` is set, which the ODG's step
contract gives on the last step: every agent still in the game is terminated (a win) or truncated (the
``max_cycles`` timeout).
"""

from __future__ import annotations

import argparse
from typing import Any

import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

import odg_env

TEAMS = ("defender", "attacker")


def make_env(env_config: dict[str, Any]) -> ParallelPettingZooEnv:
    """The ODG Parallel env as an RLlib ``MultiAgentEnv``; ``env_config`` holds ``ODGConfig`` fields and
    ``fixed_roster`` (bool)."""
    config = dict(env_config)
    keep_slots = bool(config.pop("fixed_roster", False))
    env = odg_env.parallel_env(**config)
    return ParallelPettingZooEnv(odg_env.fixed_roster(env) if keep_slots else env)


def team_of(agent_id: str, *args: Any, **kwargs: Any) -> str:
    """The policy mapping: ``defender_0`` -> ``defender``."""
    return agent_id.rsplit("_", 1)[0]


def make_config(
    preset: str = "3v3", fixed_roster: bool = False, batch: int = 200, seed: int = 0
) -> PPOConfig:
    """A PPO config of the ODG: one RLModule per team, tiny batches, everything in this process."""
    register_env("odg", make_env)
    return (
        PPOConfig()
        .environment("odg", env_config={"preset": preset, "fixed_roster": fixed_roster})
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length="auto")
        .learners(num_learners=0)
        .multi_agent(policies=set(TEAMS), policy_mapping_fn=team_of)
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(rl_module_specs={team: RLModuleSpec() for team in TEAMS}),
            model_config=DefaultModelConfig(fcnet_hiddens=[64, 64]),
        )
        .training(train_batch_size_per_learner=batch, minibatch_size=min(64, batch), num_epochs=1, lr=3e-4)
        .debugging(seed=seed)
    )


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Train for a few iterations; print and return the episodes and the team returns."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="3v3")
    parser.add_argument("--fixed-roster", action="store_true", help="crashed agents keep their slot")
    parser.add_argument("--iterations", type=int, default=2)
    parser.add_argument("--batch", type=int, default=200, help="env steps per training batch")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    try:
        algo = make_config(args.preset, args.fixed_roster, args.batch, args.seed).build_algo()
        history = []
        for i in range(args.iterations):
            result = algo.train()
            runners = result["env_runners"]
            returns = runners.get("module_episode_returns_mean", {})
            row = {
                "iteration": i + 1,
                "episodes": int(runners.get("num_episodes_lifetime", runners.get("num_episodes", 0))),
                "returns": {team: float(returns[team]) for team in TEAMS if team in returns},
                "trained": sorted(k for k in result["learners"] if k in TEAMS),
            }
            history.append(row)
            print(
                f"iteration {row['iteration']}: {row['episodes']} episodes, team returns {row['returns']}, "
                f"trained {row['trained']}"
            )
        algo.stop()
    finally:
        ray.shutdown()
    return {"history": history}


if __name__ == "__main__":
    main()
