"""Process time of a ShardedODG worker's copy of one step's results into the shared block.

The kernels produce a step's state, rewards, flags and events world-last in memory; the copy into a
block that holds them world-major transposes every array, the copy into a world-last block (the layout
``odg_env.sim.sharded`` uses) runs along contiguous rows. Run with the code to measure on the path::

    python benchmarks/shard_copy.py --worlds 4096
"""

from __future__ import annotations

import argparse
import time
import timeit

import numpy as np

from odg_env import BatchedODG, ODGConfig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--worlds", type=int, default=4096)
    args = parser.parse_args(argv)
    b, cfg = args.worlds, ODGConfig()
    n = cfg.n_agents
    sim = BatchedODG(cfg, b)
    sim.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(3):
        sim.step(rng.uniform(-1, 1, (b, n, 2)))
        sim.reset(mask=sim.done)
    out = sim.step(rng.uniform(-1, 1, (b, n, 2)))
    ev = out.events
    arrays = {
        "rewards": out.rewards, "terminated": out.terminated, "truncated": out.truncated,
        "acted": out.acted, "contacts": ev.contacts, "crashed": ev.crashed, "hit_target": ev.hit_target,
        "intercepted": ev.intercepted, "defender_hit": ev.defender_hit, "pos": sim.pos, "vel": sim.vel,
        "alive": sim.alive,
    }  # fmt: skip
    blocks = {
        "world-major block": {k: np.empty(v.shape, v.dtype) for k, v in arrays.items()},
        "world-last block": {k: np.empty(v.shape[::-1], v.dtype).T for k, v in arrays.items()},
    }
    for name, block in blocks.items():

        def publish(block: dict[str, np.ndarray] = block) -> None:
            for key, value in arrays.items():
                block[key][...] = value

        runs = timeit.repeat(publish, number=20, repeat=7, timer=time.process_time)
        print(f"{name}: {min(runs) / 20 * 1e3:.3f} ms per step (process time, best of 7 x 20)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
