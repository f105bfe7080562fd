"""The game did not change: the simulator replays trajectories recorded by odg-env 0.1.0's simulator.

``tests/data/golden_trajectories.npz`` holds every state and output of 150 steps of 8 worlds for five
configs (both crash modes, every crash-pair kind, alive flags, a random target, unequal radii and
speeds), recorded before the kernels were rewritten (see ``tests/make_golden_trajectories.py``). The
numpy backend must reproduce them to 1e-9 with identical events, and the torch backend (float64) too.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from make_golden_trajectories import CASES, OUT, WORLDS, actions

from odg_env import BatchedODG, ODGConfig

BACKENDS = ["numpy", pytest.param("torch", marks=pytest.mark.torch)]


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    with np.load(OUT, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def replay(case: str, backend: str) -> dict[str, np.ndarray]:
    cfg = ODGConfig(**CASES[case])
    sim = BatchedODG(cfg, WORLDS, backend=backend, dtype="float64")
    host = sim.backend.to_numpy
    obs = [host(sim.reset(seed=11))]
    out: dict[str, list[np.ndarray]] = {
        k: [] for k in ("pos", "vel", "rewards", "flags", "contacts", "outcome")
    }
    for a in actions(case, cfg.n_agents):
        r = sim.step(a)
        e = r.events
        out["pos"].append(host(sim.pos))
        out["vel"].append(host(sim.vel))
        out["rewards"].append(host(r.rewards))
        flags = (r.terminated, r.truncated, r.acted, e.crashed, e.hit_target, e.intercepted, e.defender_hit)
        out["flags"].append(np.stack([host(f) for f in flags]))
        out["contacts"].append(host(e.contacts))
        out["outcome"].append(host(r.outcome))
        obs.append(host(r.obs))
        done = sim.done
        if done.any():
            obs.append(host(sim.reset(mask=done)))
    return {**{k: np.stack(v) for k, v in out.items()}, "obs": np.concatenate(obs)}


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", sorted(CASES))
def test_replays_the_recorded_game(golden: dict[str, np.ndarray], case: str, backend: str) -> None:
    got = replay(case, backend)
    ref = {k.split("/", 1)[1]: v for k, v in golden.items() if k.startswith(f"{case}/")}
    assert set(got) == set(ref)
    # Exact agreement of every discrete quantity: flags, contacts, outcomes, episode boundaries.
    for key in ("flags", "contacts", "outcome"):
        assert np.array_equal(got[key], ref[key]), f"{case}: {key} differ"
    assert got["obs"].shape == ref["obs"].shape, f"{case}: episodes ended at other steps"
    for key, atol in (("pos", 1e-9), ("vel", 1e-9), ("rewards", 1e-9), ("obs", 1e-6)):
        err = float(np.abs(got[key] - ref[key]).max())
        assert err <= atol, f"{case}: {key} differ by {err:.3g}"
    # The recording is not vacuous: it has crashes or contacts, and finished episodes.
    assert ref["flags"][:, 3:].any() or ref["contacts"].any()
    assert (ref["outcome"] != 0).any()
