"""The simulator's step kernels against the dense reference kernels of ``tests/dense_kernels.py``.

:meth:`odg_env.BatchedODG.step` runs pair tables in a world-minor layout for ``B > 1`` and Python floats
for ``B = 1``; both must give exactly (bit for bit) what the dense all-pairs kernels give, on random
configs and on random states, awkward ones included.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from odg_env import BatchedODG, ODGConfig
from odg_env.config import PAIR_KINDS, PRESETS
from odg_env.core import StepResult

sys.path.insert(0, str(Path(__file__).parent))
from dense_kernels import DenseStep, dense_step

NUM_CONFIGS = 48
NUM_WORLDS = 12
STATES_PER_CONFIG = 3


def random_config(rng: np.random.Generator, k: int) -> ODGConfig:
    """Config ``k`` of the sweep: the presets first, then random sizes and parameters."""
    kw: dict[str, Any] = {}
    presets = sorted(PRESETS)
    if k < len(presets):
        kw["preset"] = presets[k]
    else:
        # Small games, and games with >= 8 agents (numpy's pairwise summation order) or > 4 soft
        # partners (the per-slot gather).
        nd, na = (int(v) for v in rng.integers(1, 5 if k % 3 else 11, size=2))
        kw.update(n_defenders=nd, n_attackers=na)
    kw["crash_mode"] = "freeze" if rng.random() < 0.7 else "continue"
    kw["crash_pairs"] = tuple(p for p in PAIR_KINDS if rng.random() < 0.5)
    kw["target_collides"] = bool(rng.random() < 0.7)
    kw["alive_flags"] = bool(rng.random() < 0.5)
    kw["random_target"] = bool(rng.random() < 0.5)
    kw["shared_defender_reward"] = bool(rng.random() < 0.7)
    kw["max_cycles"] = int(rng.integers(1, 30))
    if rng.random() < 0.6:  # heterogeneous teams
        kw["agent_radius"] = tuple(float(v) for v in rng.uniform(0.02, 0.15, 2))
        kw["mass"] = tuple(float(v) for v in rng.uniform(0.5, 3.0, 2))
        kw["max_force"] = tuple(float(v) for v in rng.uniform(0.5, 5.0, 2))
        kw["max_speed"] = tuple(float(v) for v in rng.uniform(0.3, 2.0, 2))
    if rng.random() < 0.5:
        kw.update(
            target_radius=float(rng.uniform(0.05, 0.3)),
            damping=float(rng.uniform(0.0, 0.5)),
            dt=float(rng.uniform(0.05, 0.2)),
            contact_margin=float(rng.choice([1e-3, 1e-2, 5e-2])),
            contact_force=float(rng.uniform(10.0, 300.0)),
        )
    return ODGConfig.from_kwargs(**kw)


def scramble(sim: BatchedODG, rng: np.random.Generator) -> None:
    """Overwrite the sim's state with a random one: frozen, overlapping, coincident and far-off agents."""
    b, n = sim.alive.shape
    c = sim.config
    pos = rng.uniform(-c.canvas, c.canvas, (b, n, 2)) * rng.choice([0.3, 1.0], (b, 1, 1))
    vel = rng.normal(0.0, 1.0, (b, n, 2)) * rng.choice([0.0, 0.5, 3.0], (b, n, 1))
    for w in range(b):
        for _ in range(int(rng.integers(0, n + 1))):
            i, j = rng.integers(0, n, 2)
            kind = rng.integers(0, 4)
            if kind == 0:  # identical centres
                pos[w, i] = pos[w, j]
            elif kind == 1:  # overlapping (or just touching)
                pos[w, i] = pos[w, j] + rng.normal(0.0, 0.05, 2)
            elif kind == 2:  # far outside the canvas
                pos[w, i] = rng.uniform(-100.0, 100.0, 2)
            else:  # on or at the target
                pos[w, i] = sim.target[w] + rng.normal(0.0, 0.1, 2) * rng.integers(0, 2)
    if rng.random() < 0.3:
        alive = np.ones((b, n), dtype=bool)  # the all-alive fast path
    else:
        alive = rng.random((b, n)) < rng.uniform(0.3, 1.0, (b, 1))
    # Frozen agents carry zero velocity in the simulator; a stale one must not move them either.
    vel[~alive & (rng.random((b, n)) < 0.5)] = 0.0
    sim.pos[...] = pos
    sim.vel[...] = vel
    sim.alive[...] = alive
    sim.steps[...] = rng.integers(0, c.max_cycles, b)


def random_actions(rng: np.random.Generator, b: int, n: int) -> NDArray[np.float64]:
    a = rng.uniform(-1.5, 1.5, (b, n, 2))  # beyond [-1, 1]: clipped
    a[rng.random((b, n)) < 0.2] = 0.0
    return a


def assert_same(out: StepResult, sim: BatchedODG, ref: DenseStep, rows: slice) -> None:
    eq = np.testing.assert_array_equal
    eq(sim.pos, ref.pos[rows], err_msg="pos")
    eq(sim.vel, ref.vel[rows], err_msg="vel")
    eq(sim.alive, ref.alive[rows], err_msg="alive")
    eq(sim.steps, ref.steps[rows], err_msg="steps")
    eq(sim.outcome, ref.outcome[rows], err_msg="sim.outcome")
    eq(out.outcome, ref.outcome[rows], err_msg="outcome")
    eq(out.rewards, ref.rewards[rows], err_msg="rewards")
    eq(out.terminated, ref.terminated[rows], err_msg="terminated")
    eq(out.truncated, ref.truncated[rows], err_msg="truncated")
    eq(out.obs, ref.obs[rows], err_msg="obs")
    for name in ref.events._fields:
        eq(getattr(out.events, name), getattr(ref.events, name)[rows], err_msg=name)
    assert out.obs.dtype == ref.obs.dtype == np.float32
    eq(sim.done, ref.outcome[rows] != 0, err_msg="done")


@pytest.mark.parametrize("block", range(4))
def test_batched_and_one_world_steps_equal_the_dense_step_bit_for_bit(block: int) -> None:
    for k in range(block, NUM_CONFIGS, 4):
        rng = np.random.default_rng([7, k])
        config = random_config(rng, k)
        n = config.n_agents
        sim = BatchedODG(config, num_worlds=NUM_WORLDS)
        one = BatchedODG(config, num_worlds=1)
        for s in range(STATES_PER_CONFIG):
            sim.reset(seed=1000 * k + s * NUM_WORLDS)
            scramble(sim, rng)
            state = (sim.pos.copy(), sim.vel.copy(), sim.alive.copy(), sim.target.copy(), sim.steps.copy())
            actions = random_actions(rng, NUM_WORLDS, n)
            ref = dense_step(config, *state, actions)
            where = f"config {k} ({config}), state {s}"
            try:
                assert_same(sim.step(actions), sim, ref, slice(None))
                for w in range(NUM_WORLDS):
                    one.reset(seed=0)
                    for mine, theirs in zip(
                        (one.pos, one.vel, one.alive, one.target, one.steps), state, strict=True
                    ):
                        mine[...] = theirs[w : w + 1]
                    assert_same(one.step(actions[w : w + 1]), one, ref, slice(w, w + 1))
            except AssertionError as err:
                raise AssertionError(f"{where}: {err}") from None


def test_the_sweep_reaches_every_branch() -> None:
    """The random states above do produce what the equality test must cover (so it cannot pass idly)."""
    seen = dict.fromkeys(("crash", "duel", "hit", "timeout", "dead_start", "coincident"), False)
    for k in range(NUM_CONFIGS):
        rng = np.random.default_rng([7, k])
        config = random_config(rng, k)
        sim = BatchedODG(config, num_worlds=NUM_WORLDS)
        for s in range(STATES_PER_CONFIG):
            sim.reset(seed=1000 * k + s * NUM_WORLDS)
            scramble(sim, rng)
            delta = sim.pos[:, :, None] - sim.pos[:, None]
            seen["coincident"] |= bool(((delta == 0).all(-1) & ~np.eye(config.n_agents, dtype=bool)).any())
            seen["dead_start"] |= not sim.alive.all()
            ref = dense_step(
                config,
                sim.pos,
                sim.vel,
                sim.alive,
                sim.target,
                sim.steps,
                random_actions(rng, NUM_WORLDS, config.n_agents),
            )
            seen["crash"] |= bool(ref.events.crashed.any())
            seen["duel"] |= bool(ref.events.defender_hit.any())
            seen["hit"] |= bool(ref.events.hit_target.any())
            seen["timeout"] |= bool((ref.outcome == 3).any())
    assert all(seen.values()), seen
