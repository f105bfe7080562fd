"""SB3 PPO env-steps/s: ``DummyVecEnv`` over ``n`` scalar Gymnasium envs against the native-vector adapter.

Both sides run the same single-team game (``odg_env/ODG-Defense-v0``, 3v3, scripted attackers) with the
same PPO (``MlpPolicy``, ``n_steps`` per env, CPU):

* ``dummy``: ``DummyVecEnv([gymnasium.make(id) for _ in range(n)])``, SB3's default for ``n`` envs;
* ``adapter``: ``odg_baselines.vec_env.make_sb3_vec_env(id, num_envs=n)``, one simulator of ``n`` worlds.

Three numbers per side, each the median of ``--repeats`` timed repeats after one warm-up:

* ``env``: the VecEnv alone, ``step`` with pre-drawn random actions (auto-resets included);
* ``collect``: PPO's rollout collection alone (``collect_rollouts``: policy forward, env steps, buffer);
* ``learn``: ``PPO.learn`` of whole iterations (collection plus the gradient epochs).

An env-step is one step of one sub-env. The machine may be shared: read the ratios, measured side by
side in one process, rather than the absolute numbers.

Usage::

    python benchmarks/bench_sb3_vec.py --envs 64 --repeats 5 --out benchmarks/results/sb3_vec.json
    python benchmarks/bench_sb3_vec.py --quick
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

import odg_env  # noqa: F401  (registers the ids)
from odg_baselines.vec_env import make_sb3_vec_env
from odg_env.io import write_json_atomic

ENV_ID = "odg_env/ODG-Defense-v0"


def make(kind: str, n: int) -> VecEnv:
    if kind == "dummy":
        venv: VecEnv = DummyVecEnv([lambda: gymnasium.make(ENV_ID, preset="3v3") for _ in range(n)])
    else:
        venv = make_sb3_vec_env(ENV_ID, num_envs=n, preset="3v3")
    venv.seed(0)
    return venv


def timed(fn: Callable[[], int], repeats: int) -> list[float]:
    """Env-steps/s of ``fn`` (which returns the env-steps it made) over ``repeats`` runs, after a warm-up."""
    fn()
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        steps = fn()
        rates.append(steps / (time.perf_counter() - start))
    return rates


def measure(kind: str, n: int, n_steps: int, repeats: int) -> dict[str, Any]:
    venv = make(kind, n)
    rng = np.random.default_rng(0)
    pool = rng.uniform(-1, 1, (16, n, *venv.action_space.shape)).astype(np.float32)
    venv.reset()

    def env_only() -> int:
        for t in range(n_steps):
            venv.step(pool[t % len(pool)])
        return n * n_steps

    model = PPO(
        "MlpPolicy", venv, n_steps=n_steps, batch_size=min(256, n * n_steps), n_epochs=4, seed=0, device="cpu"
    )
    _, callback = model._setup_learn(total_timesteps=10**9, callback=None)
    callback.on_training_start(locals(), globals())

    def collect() -> int:
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=n_steps)
        return n * n_steps

    def learn() -> int:
        model.learn(total_timesteps=2 * n * n_steps, reset_num_timesteps=False)
        return 2 * n * n_steps

    rows = {
        "env": timed(env_only, repeats),
        "collect": timed(collect, repeats),
        "learn": timed(learn, repeats),
    }
    venv.close()
    return {
        "kind": kind,
        "num_envs": n,
        "n_steps": n_steps,
        "repeats": rows,
        **{k: statistics.median(v) for k, v in rows.items()},
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--n-steps", type=int, default=64, help="PPO rollout length per env")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="a smoke run: 8 envs, 16 steps, 1 repeat")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    args = parser.parse_args(argv)
    if args.quick:
        args.envs, args.n_steps, args.repeats = 8, 16, 1
    torch.set_num_threads(1)
    results = [measure(kind, args.envs, args.n_steps, args.repeats) for kind in ("dummy", "adapter")]
    dummy, adapter = results
    print(f"SB3 PPO on {ENV_ID} (3v3), {args.envs} envs, n_steps={args.n_steps}, medians of {args.repeats}")
    print(f"{'':<10}{'dummy':>12}{'adapter':>12}{'ratio':>9}   (env-steps/s)")
    for key in ("env", "collect", "learn"):
        print(f"{key:<10}{dummy[key]:>12,.0f}{adapter[key]:>12,.0f}{adapter[key] / dummy[key]:>8.1f}x")
    record = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load": os.getloadavg()},
        "torch_threads": 1,
        "rows": results,
        "ratios": {k: adapter[k] / dummy[k] for k in ("env", "collect", "learn")},
    }
    if args.out is not None:
        write_json_atomic(args.out, record)
    return record


if __name__ == "__main__":
    main()
