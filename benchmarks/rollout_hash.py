"""SHA-256 digests of every output of seeded rollouts, to check that a speed change keeps the game's
results bit for bit: run it with each checkout on ``PYTHONPATH`` and compare the printed digests::

    PYTHONPATH=/tmp/old python benchmarks/rollout_hash.py > old.txt
    PYTHONPATH=. python benchmarks/rollout_hash.py > new.txt && diff old.txt new.txt

``--backend torch --dtype float32`` (or ``float64``) digests the torch backend's rollouts on the CPU.
"""

from __future__ import annotations

import argparse
import hashlib

import numpy as np

from odg_env import BatchedODG, ODGConfig

CASES = [
    (ODGConfig(), 1),
    (ODGConfig(), 64),
    (ODGConfig(), 1024),
    (ODGConfig(), 3000),
    (ODGConfig(n_defenders=10, n_attackers=10, random_target=True), 256),
    (ODGConfig(n_defenders=20, n_attackers=20), 128),
    (ODGConfig(n_defenders=50, n_attackers=50), 110),
    (ODGConfig(n_defenders=4, n_attackers=3, crash_mode="continue", alive_flags=True), 512),
]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", choices=("numpy", "torch"), default="numpy")
    parser.add_argument("--dtype", choices=("float32", "float64"), default=None)
    args = parser.parse_args(argv)
    arrays = 0
    for cfg, b in CASES:
        sim = BatchedODG(cfg, b, backend=args.backend, dtype=args.dtype)
        h = hashlib.sha256()
        rng = np.random.default_rng(7)

        def add(x: object, h: hashlib._Hash = h, sim: BatchedODG = sim) -> None:
            nonlocal arrays
            h.update(np.ascontiguousarray(sim.backend.to_numpy(x)).tobytes())
            arrays += 1

        add(sim.reset(seed=11))
        for t in range(60 if cfg.n_agents < 50 else 25):
            act = rng.uniform(-1.2, 1.2, (b, cfg.n_agents, 2))
            active = rng.random(b) < 0.6 if t % 4 == 3 else None
            r = sim.step(act, active=active)
            ev = r.events
            for x in (*r[:5], r.outcome, ev.contacts, ev.collisions, *list(ev)[1:]):
                add(x)
            for x in (sim.pos, sim.vel, sim.alive, sim.state()):
                add(x)
            done = sim.done
            if done.any():
                add(sim.reset(mask=done))
        print(f"{cfg.n_defenders}v{cfg.n_attackers} B={b}: {h.hexdigest()[:16]}")
    print("arrays", arrays)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
