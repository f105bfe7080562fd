"""ShardedODG: worlds in shards (the first in this process, the others in worker processes), bitwise
equal to one BatchedODG with the same seeds."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from odg_env import BatchedODG, ODGConfig
from odg_env.sim.sharded import ShardedODG

CONFIG = ODGConfig(n_defenders=3, n_attackers=4, max_cycles=12)
B = 10


@pytest.fixture(scope="module")
def sharded() -> Iterator[ShardedODG]:
    sim = ShardedODG(CONFIG, B, workers=2)
    yield sim
    sim.close()


def assert_same(a: object, b: object) -> None:
    for name in ("obs", "rewards", "terminated", "truncated", "acted", "outcome"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    for name in ("contacts", "crashed", "hit_target", "intercepted", "defender_hit"):
        assert np.array_equal(getattr(a.events, name), getattr(b.events, name)), name  # type: ignore[attr-defined]


def test_bitwise_equal_to_one_batch(sharded: ShardedODG) -> None:
    """Resets (all, masked, seeded per world), steps and masked steps: every result equals BatchedODG's."""
    ref = BatchedODG(CONFIG, B)
    assert sharded.bounds == [0, 5, 10]
    assert np.array_equal(sharded.reset(seed=11), ref.reset(seed=11))
    rng = np.random.default_rng(3)
    ended = 0
    for t in range(40):
        actions = rng.uniform(-2.0, 2.0, (B, CONFIG.n_agents, 2))
        if t % 5 == 4:  # a masked step; inactive worlds' actions need not be finite
            active = rng.random(B) < 0.5
            actions[~active] = np.nan
            assert_same(sharded.step(actions, active=active), ref.step(actions, active=active))
        else:
            assert_same(sharded.step(actions), ref.step(actions))
        assert np.array_equal(sharded.done, ref.done)
        for name in ("pos", "vel", "alive", "target", "steps", "outcome"):
            assert np.array_equal(getattr(sharded, name), getattr(ref, name)), name
        done = ref.done
        if done.any():
            ended += int(done.sum())
            seeds = [int(s) for s in rng.integers(0, 1000, int(done.sum()))]
            assert np.array_equal(sharded.reset(seed=seeds, mask=done), ref.reset(seed=seeds, mask=done))
    assert ended > B  # episodes ended and were reset across both shards
    assert np.array_equal(sharded.observe(), ref.observe())
    assert np.array_equal(sharded.state(), ref.state())


def test_views_of_the_block_are_read_only_and_masked_resets_stay_exact() -> None:
    """With copy=False the results are read-only views; a masked reset rewrites only the reset worlds'
    rows of the block, and every world's observation and state still equals BatchedODG's. The contacts,
    published only when read, are the step's even when read after the reset that follows it."""
    ref = BatchedODG(CONFIG, 6)
    with ShardedODG(CONFIG, 6, workers=2, copy=False) as sim:
        np.testing.assert_array_equal(sim.reset(seed=2), ref.reset(seed=2))
        rng = np.random.default_rng(8)
        resets = contacts = 0
        for t in range(30):
            actions = rng.uniform(-1, 1, (6, CONFIG.n_agents, 2))
            out = sim.step(actions)
            expected = ref.step(actions)
            with pytest.raises(ValueError, match="read-only"):
                out.obs[0, 0, 0] = 1.0
            if t % 2:
                assert_same(out, expected)
            mask = ref.done | (rng.random(6) < 0.2)
            if mask.any():
                resets += 1
                np.testing.assert_array_equal(sim.reset(mask=mask), ref.reset(mask=mask))
                for name in ("pos", "vel", "alive", "target", "steps", "outcome"):
                    np.testing.assert_array_equal(getattr(sim, name), getattr(ref, name))
            np.testing.assert_array_equal(out.events.contacts, expected.events.contacts)
            np.testing.assert_array_equal(out.events.collisions, expected.events.collisions)
            contacts += int(expected.events.contacts.sum())
        assert resets > 5 and contacts > 0


def test_state_round_trip_with_batched(sharded: ShardedODG) -> None:
    """get_state is BatchedODG's dict; a state moves between the two and both go on identically."""
    ref = BatchedODG(CONFIG, B)
    ref.reset(seed=4)
    ref.step(np.full((B, CONFIG.n_agents, 2), 0.3))
    sharded.set_state(ref.get_state())
    got, want = sharded.get_state(), ref.get_state()
    assert got.keys() == want.keys()
    for key in want:
        if key == "rngs":
            assert got[key] == want[key]
        else:
            assert np.array_equal(got[key], want[key]), key
    # A masked reset right after set_state returns every world's observations of the restored state.
    mask = np.zeros(B, dtype=bool)
    mask[[0, 7]] = True
    assert np.array_equal(sharded.reset(mask=mask), ref.reset(mask=mask))
    actions = np.random.default_rng(0).uniform(-1, 1, (B, CONFIG.n_agents, 2))
    assert_same(sharded.step(actions), ref.step(actions))
    ref.reset(mask=ref.done)
    sharded.reset(mask=sharded.done)
    assert np.array_equal(sharded.observe(), ref.observe())


def play_side_by_side(sim: ShardedODG, ref: BatchedODG, steps: int, seed: int, masked_every: int) -> None:
    """Seeded reset, ``steps`` random steps (every ``masked_every``-th masked) and masked resets of the
    ended worlds: results, state and reset observations equal ``ref``'s at every step."""
    b, n = ref.num_worlds, ref.n_agents
    np.testing.assert_array_equal(sim.reset(seed=seed), ref.reset(seed=seed))
    rng = np.random.default_rng(seed)
    for t in range(steps):
        actions = rng.uniform(-1, 1, (b, n, 2))
        active = None if t % masked_every else rng.random(b) < 0.6
        assert_same(sim.step(actions, active=active), ref.step(actions, active=active))
        for name in ("pos", "vel", "alive", "target", "steps", "outcome"):
            assert np.array_equal(getattr(sim, name), getattr(ref, name)), name
        done = ref.done
        if done.any():
            np.testing.assert_array_equal(sim.reset(mask=done), ref.reset(mask=done))


def test_chunked_shards_and_masked_steps_without_copies() -> None:
    """Shards larger than a kernel chunk write every chunk's observations into the block; masked steps
    and masked resets with copy=False equal BatchedODG's."""
    config = ODGConfig(n_defenders=20, n_attackers=20, max_cycles=6)
    b = 600
    with ShardedODG(config, b, workers=2, copy=False) as sim:
        assert sim._local is not None and sim._local.sim.chunk_worlds < b // 2  # (two chunks a shard)
        play_side_by_side(sim, BatchedODG(config, b), steps=8, seed=2, masked_every=3)


def test_padded_shards_equal_one_batch() -> None:
    """Shards whose agents times worlds is a multiple of ``ALIASED_ENTRIES`` step with a world of
    padding (3v3, 512 worlds a shard), in this process and in the worker: results equal BatchedODG's."""
    from odg_env.sim.batched import ALIASED_ENTRIES

    config = ODGConfig(max_cycles=8)
    b = 1024
    assert (config.n_agents * b // 2) % ALIASED_ENTRIES == 0 and (config.n_agents * b) % ALIASED_ENTRIES == 0
    with ShardedODG(config, b, workers=2, copy=False) as sim:
        assert sim.bounds == [0, 512, 1024]
        play_side_by_side(sim, BatchedODG(config, b), steps=12, seed=4, masked_every=4)


def test_errors_name_the_global_world(sharded: ShardedODG) -> None:
    sharded.reset(seed=0)
    actions = np.zeros((B, CONFIG.n_agents, 2))
    actions[7, 2, 1] = np.inf
    with pytest.raises(ValueError, match=r"action of defender_2 in world 7 is not finite"):
        sharded.step(actions)
    with pytest.raises(ValueError, match=r"actions must have shape \(10, 7, 2\)"):
        sharded.step(np.zeros((B, 3, 2)))
    with pytest.raises(TypeError, match="actions must be numeric"):
        sharded.step(np.full((B, CONFIG.n_agents, 2), "a"))
    # A shard's own check comes back with its type and the shard's worlds, from a worker process (shard
    # 1) as from this one (shard 0); nothing is restored.
    before = sharded.get_state()
    bad = sharded.get_state()
    bad["pos"][8, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"'pos' is not finite \(in shard 1, worlds 5..9\)"):
        sharded.set_state(bad)
    assert np.array_equal(sharded.pos, before["pos"])
    bad = sharded.get_state()
    bad["vel"][2, 1, 0] = np.inf
    with pytest.raises(ValueError, match=r"'vel' is not finite \(in shard 0, worlds 0..4\)"):
        sharded.set_state(bad)
    bad = sharded.get_state()
    bad["alive"][8, 3], bad["vel"][8, 3] = False, (0.25, 0.0)  # a frozen agent that moves, in shard 1
    with pytest.raises(ValueError, match=r"frozen agents .*attacker_0 of world 8 has \[0\.25, 0\.0\]"):
        sharded.set_state(bad)
    assert np.array_equal(sharded.alive, before["alive"])
    bad["vel"][8, 3] = (np.nan, 0.0)  # not finite first, as a BatchedODG says
    with pytest.raises(ValueError, match=r"'vel' is not finite \(in shard 1, worlds 5..9\)"):
        sharded.set_state(bad)
    bad = sharded.get_state()
    bad["alive"] = bad["alive"].astype(np.float64)  # a wrong dtype in both shards
    with pytest.raises(ValueError, match="'alive' has dtype float64"):
        sharded.set_state(bad)
    assert np.array_equal(sharded.pos, before["pos"])
    with pytest.raises(ValueError, match="lacks"):
        sharded.set_state({"pos": before["pos"]})
    sharded.step(np.zeros((B, CONFIG.n_agents, 2)))  # still usable


def test_bad_arguments_and_close() -> None:
    with pytest.raises(TypeError, match="config must be an ODGConfig"):
        ShardedODG("3v3", 4)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="workers must be a positive int"):
        ShardedODG(CONFIG, 4, workers=0)
    with pytest.raises(ValueError, match="num_worlds must be at least workers=3"):
        ShardedODG(CONFIG, 2, workers=3)
    with pytest.raises(TypeError, match="workers must be an int"):
        ShardedODG(CONFIG, 4, workers=1.5)  # type: ignore[arg-type]
    alone = ShardedODG(CONFIG, 3, workers=1)  # one shard: this process alone, no worker process
    assert alone._procs == [] and alone.reset(seed=1).shape == (3, CONFIG.n_agents, CONFIG.obs_dim)
    alone.close()
    sim = ShardedODG(CONFIG, 3, workers=3, copy=False)
    procs = list(sim._procs)
    assert len(procs) == 2 and all(p.is_alive() for p in procs)
    out = sim.reset(seed=1)
    assert out.shape == (3, CONFIG.n_agents, CONFIG.obs_dim)
    sim.close()
    sim.close()  # idempotent
    assert all(not p.is_alive() for p in procs)
    with pytest.raises(RuntimeError, match="closed"):
        sim.step(np.zeros((3, CONFIG.n_agents, 2)))


def test_dead_worker_is_a_clear_error() -> None:
    sim = ShardedODG(CONFIG, 2, workers=2)
    sim.reset(seed=0)
    sim._procs[0].kill()  # the worker process of shard 1
    sim._procs[0].join()
    with pytest.raises(RuntimeError, match="the worker process of shard 1 of ShardedODG exited unexpectedly"):
        sim.step(np.zeros((2, CONFIG.n_agents, 2)))
    assert all(not p.is_alive() for p in sim._procs)
