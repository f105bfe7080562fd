"""Record the trajectories that ``tests/test_golden_trajectories.py`` replays.

The file ``tests/data/golden_trajectories.npz`` was written with this script by the simulator of
odg-env 0.1.0 (commit 8d5295c, before the kernels moved to ``odg_env.sim``), so the test checks that
the game did not change across that rewrite. Rewriting it with the current simulator
(``python tests/make_golden_trajectories.py``) turns the test into a regression check from then on.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from odg_env import BatchedODG, ODGConfig

OUT = Path(__file__).parent / "data" / "golden_trajectories.npz"
STEPS = 150
WORLDS = 8

#: name -> config keywords; together they cover both crash modes, every crash-pair kind, alive flags,
#: a random target, no target contact, unshared defender rewards and unequal teams.
CASES: dict[str, dict[str, Any]] = {
    "3v3": {},
    "4v3_continue": {"n_defenders": 4, "n_attackers": 3, "crash_mode": "continue"},
    "5v5_flags_aa": {
        "n_defenders": 5,
        "n_attackers": 5,
        "alive_flags": True,
        "crash_pairs": ("defender-attacker", "attacker-attacker"),
    },
    "6v6_dd_random": {
        "n_defenders": 6,
        "n_attackers": 6,
        "random_target": True,
        "target_collides": False,
        "shared_defender_reward": False,
        "crash_pairs": ("defender-defender",),
    },
    "3v5_mixed": {"n_defenders": 3, "n_attackers": 5, "agent_radius": (0.08, 0.04), "max_speed": (1.3, 1.0)},
}


def actions(case: str, n_agents: int) -> np.ndarray:
    """The actions every recording and replay uses: uniform in [-1.5, 1.5] (some get clipped)."""
    seed = sum(map(ord, case))
    return np.random.default_rng(seed).uniform(-1.5, 1.5, (STEPS, WORLDS, n_agents, 2))


def record(case: str) -> dict[str, np.ndarray]:
    """Every state and output of ``STEPS`` steps of the case, resetting finished worlds by mask."""
    cfg = ODGConfig(**CASES[case])
    sim = BatchedODG(cfg, WORLDS)
    obs = [np.asarray(sim.reset(seed=11))]
    out: dict[str, list[np.ndarray]] = {
        k: [] for k in ("pos", "vel", "rewards", "flags", "contacts", "outcome")
    }
    for a in actions(case, cfg.n_agents):
        r = sim.step(a)
        e = r.events
        out["pos"].append(np.array(sim.pos, dtype=np.float64, copy=True))
        out["vel"].append(np.array(sim.vel, dtype=np.float64, copy=True))
        out["rewards"].append(np.asarray(r.rewards))
        flags = (r.terminated, r.truncated, r.acted, e.crashed, e.hit_target, e.intercepted, e.defender_hit)
        out["flags"].append(np.stack([np.asarray(f) for f in flags]))
        out["contacts"].append(np.asarray(e.contacts))
        out["outcome"].append(np.asarray(r.outcome))
        obs.append(np.asarray(r.obs))
        done = sim.done
        if done.any():
            obs.append(np.asarray(sim.reset(mask=done)))
    return {**{k: np.stack(v) for k, v in out.items()}, "obs": np.concatenate(obs)}


if __name__ == "__main__":
    arrays = {f"{case}/{k}": v for case in CASES for k, v in record(case).items()}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)", file=sys.stderr)
