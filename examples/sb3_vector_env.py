"""PPO on the ODG's native vector env through the SB3 VecEnv adapter: many worlds, one numpy core.

``odg_baselines.vec_env.make_sb3_vec_env`` turns ``gymnasium.make_vec(..., vectorization_mode=
"vector_entry_point")`` into a Stable-Baselines3 ``VecEnv``: SB3 steps all ``--envs`` games with one call
of the batched simulator (instead of ``DummyVecEnv`` looping over scalar envs). The learner is one team
(``--team defender`` controls the three defenders of a 3v3 game with one action ``(3, 2)``) against the
scripted opponent; the trained policy is then scored on fresh episodes.

    python examples/sb3_vector_env.py --steps 50000 --envs 64

Needs ``pip install "odg-env[baselines]"`` (stable-baselines3).
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

from odg_baselines.vec_env import make_sb3_vec_env

ENV_IDS = {"defender": "odg_env/ODG-Defense-v0", "attacker": "odg_env/ODG-Attack-v0"}


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=int(os.environ.get("ODG_EXAMPLE_STEPS", 50_000)))
    parser.add_argument("--envs", type=int, default=64, help="games simulated together")
    parser.add_argument("--team", choices=sorted(ENV_IDS), default="defender")
    parser.add_argument("--episodes", type=int, default=int(os.environ.get("ODG_EXAMPLE_EPISODES", 64)))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    venv = VecMonitor(make_sb3_vec_env(ENV_IDS[args.team], num_envs=args.envs, seed=args.seed, preset="3v3"))
    model = PPO(
        "MlpPolicy", venv, n_steps=32, batch_size=256, learning_rate=3e-4, seed=args.seed, device="cpu"
    )
    model.learn(total_timesteps=args.steps)

    # Score: mean episode return and outcomes of the deterministic policy on new episodes.
    venv.seed(args.seed + 10_000)
    obs = venv.reset()
    returns: list[float] = []
    outcomes: dict[str, int] = {}
    while len(returns) < args.episodes:
        obs, _, dones, infos = venv.step(model.predict(obs, deterministic=True)[0])
        for k in np.flatnonzero(dones):
            returns.append(float(infos[k]["episode"]["r"]))
            outcomes[str(infos[k]["outcome"])] = outcomes.get(str(infos[k]["outcome"]), 0) + 1
    venv.close()
    summary = {"mean_return": float(np.mean(returns)), **{k: v / len(returns) for k, v in outcomes.items()}}
    print(f"{args.team}s, {model.num_timesteps} steps on {args.envs} worlds, {len(returns)} episodes:")
    for key, value in summary.items():
        print(f"  {key:<16}{value:10.3f}")
    return summary


if __name__ == "__main__":
    main()
