"""PPO on the ODG with Stable-Baselines3 through SuperSuit: PettingZoo's SB3 tutorial pipeline.

The pipeline of PettingZoo's "SB3: PPO for Waterworld" tutorial, with one change: the parallel env is
wrapped with ``odg_env.fixed_roster`` before SuperSuit, so that crashed agents keep their slot (SuperSuit's
vec env needs every agent at every step; the raw env fails at the first crash with an error that says
so). One PPO policy is shared by all six agents of a 3v3 game (each agent is one slot of the vec env),
then evaluated on the AEC env, as in the tutorial.

    python examples/sb3_supersuit_ppo.py --steps 20000

Needs ``pip install "odg-env[baselines]"`` (stable-baselines3, supersuit).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.ppo import MlpPolicy

import odg_env


def train(steps: int, seed: int, num_copies: int, num_cpus: int, out_dir: Path, **env_kwargs: object) -> Path:
    """Train one parameter-shared PPO policy for every agent; return the saved model's path."""
    env = odg_env.fixed_roster(odg_env.parallel_env(**env_kwargs))  # the one change to the tutorial
    env.reset(seed=seed)
    print(f"Starting training on {env.metadata['name']}.")
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, num_copies, num_cpus=num_cpus, base_class="stable_baselines3")
    # (No seed= here: SuperSuit's ConcatVecEnv has no seed(), which SB3 would call; the env is seeded above.)
    model = PPO(MlpPolicy, vec, verbose=0, learning_rate=1e-3, n_steps=64, batch_size=256)
    model.learn(total_timesteps=steps)
    path = out_dir / f"{env.metadata['name']}_{time.strftime('%Y%m%d-%H%M%S')}.zip"
    model.save(path)
    print(f"Model saved to {path}.")
    vec.close()
    return path


def evaluate(model_path: Path, num_games: int, **env_kwargs: object) -> dict[str, float]:
    """Mean return per agent over ``num_games`` games on the AEC env, each agent acting with the model."""
    env = odg_env.env(**env_kwargs)
    model = PPO.load(model_path)  # our own file, just written: safe to unpickle
    returns = dict.fromkeys(env.possible_agents, 0.0)
    for game in range(num_games):
        env.reset(seed=game)
        for agent in env.agent_iter():
            obs, reward, termination, truncation, _ = env.last()
            returns[agent] += reward
            action = None if termination or truncation else model.predict(obs, deterministic=True)[0]
            env.step(action)
    env.close()
    return {a: r / num_games for a, r in returns.items()}


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=int(os.environ.get("ODG_EXAMPLE_STEPS", 20_000)))
    parser.add_argument("--games", type=int, default=int(os.environ.get("ODG_EXAMPLE_GAMES", 20)))
    parser.add_argument("--copies", type=int, default=4, help="games side by side (SuperSuit concat)")
    parser.add_argument("--num-cpus", type=int, default=0, help="worker processes (the tutorial uses 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="folder for the model (default: a temp dir)")
    args = parser.parse_args(argv)
    env_kwargs = {"preset": "3v3", "max_cycles": 25}
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = args.out or Path(tmp)
        path = train(args.steps, args.seed, args.copies, args.num_cpus, out_dir, **env_kwargs)
        returns = evaluate(path, args.games, **env_kwargs)
    for agent, r in returns.items():
        print(f"{agent:<12} mean return {r:9.3f}")
    return returns


if __name__ == "__main__":
    main()
