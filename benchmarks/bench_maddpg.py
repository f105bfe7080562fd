"""Speed of the fa_maddpg trainer (a benchmark script, not a test).

Measures:

1. a full training run (default: FA-MADDPG, 3v3, 8000 episodes, the paper's hyperparameters, one
   torch thread): wall time, environment steps per second and gradient updates per second;
2. one MADDPG update of every agent (critics, actors, targets; batch 1024), batched over agents
   (:func:`fa_maddpg.maddpg.update`) against the same math as a per-agent loop
   (``looped_update`` of ``tests/maddpg_looped.py``), and their ratio.

Usage::

    python benchmarks/bench_maddpg.py                      # both parts
    python benchmarks/bench_maddpg.py --episodes 500       # a shorter training run
    python benchmarks/bench_maddpg.py --skip-train --scenario 3v5
    python benchmarks/bench_maddpg.py --num-envs 8         # parallel rollouts (a deviation)
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from fa_maddpg.config import TrainConfig
from fa_maddpg.maddpg import MADDPG, TensorBatch, update
from fa_maddpg.train import train
from odg_env import ODGConfig

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from maddpg_looped import LoopedMADDPG, looped_update


def bench_update(scenario: str, batch_size: int, repeats: int, seed: int = 0) -> dict[str, object]:
    """Seconds per full update, batched and looped, on the same random batch."""
    env = ODGConfig.from_kwargs(preset=scenario)
    n, d = env.n_agents, env.obs_dim
    rng = np.random.default_rng(seed)
    b = TensorBatch(
        obs=torch.tensor(rng.normal(size=(batch_size, n, d)), dtype=torch.float32),
        act=torch.tensor(rng.uniform(-1, 1, (batch_size, n, 2)), dtype=torch.float32),
        rew=torch.tensor(rng.normal(size=(batch_size, n)), dtype=torch.float32),
        next_obs=torch.tensor(rng.normal(size=(batch_size, n, d)), dtype=torch.float32),
        done=torch.zeros(batch_size, n),
        alive=torch.ones(batch_size, n),
        next_alive=torch.ones(batch_size, n),
    )
    m = MADDPG.create(n, d, 64, 2, 0.01, 0.01, torch.Generator().manual_seed(seed))
    lm = LoopedMADDPG.from_batched(m, 0.01, 0.01)

    def timed(fn: object) -> float:
        fn()  # type: ignore[operator]
        t = time.perf_counter()
        for _ in range(repeats):
            fn()  # type: ignore[operator]
        return (time.perf_counter() - t) / repeats

    batched = timed(lambda: update(m, b, 0.95, 0.01, 0.5))
    looped = timed(lambda: looped_update(lm, b, 0.95, 0.01, 0.5))
    return {
        "scenario": scenario,
        "n_agents": n,
        "batch_size": batch_size,
        "batched_update_ms": 1e3 * batched,
        "looped_update_ms": 1e3 * looped,
        "batched_updates_per_s": 1.0 / batched,
        "speedup": looped / batched,
    }


def bench_train(scenario: str, episodes: int, algorithm: str, num_envs: int = 1) -> dict[str, object]:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(
            algorithm=algorithm,  # type: ignore[arg-type]
            scenario=scenario,
            episodes=episodes,
            out_dir=tmp,
            progress=False,
            checkpoint_every=0,
            num_envs=num_envs,
        )
        s = train(cfg)
    return {"scenario": scenario, "algorithm": algorithm, "num_envs": num_envs, **s}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="3v3")
    p.add_argument("--algorithm", default="fa_maddpg")
    p.add_argument("--episodes", type=int, default=8000)
    p.add_argument("--batch-size", type=int, default=1024)
    p.add_argument("--repeats", type=int, default=30)
    p.add_argument("--skip-train", action="store_true")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument(
        "--num-envs", type=int, default=1, help="parallel training worlds (1: the paper's protocol)"
    )
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    out: dict[str, object] = {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "torch": torch.__version__,
            "threads": args.threads,
        },
        "update": bench_update(args.scenario, args.batch_size, args.repeats),
    }
    print(json.dumps(out["update"], indent=2), flush=True)
    if not args.skip_train:
        out["train"] = bench_train(args.scenario, args.episodes, args.algorithm, args.num_envs)
        print(json.dumps(out["train"], indent=2), flush=True)


if __name__ == "__main__":
    main()
