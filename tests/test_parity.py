"""Parity of the batched core and the PettingZoo env against the per-agent reference in ``reference.py``.

The reference is written from the module docstring of :mod:`odg_env.env` only. Every test feeds the
same random actions (some outside ``[-1, 1]``) to both, compares the whole state and every output after
every step, resets finished worlds by mask and counts the events it saw, so that it cannot pass without
exercising crashes, target hits, defender wins, timeouts and soft contacts.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from odg_env import OUTCOMES, BatchedODG, ODGConfig, ODGParallelEnv
from odg_env.envs.parallel import INFO_KEYS

sys.path.insert(0, str(Path(__file__).parent))
from reference import ReferenceWorld, RefStep
from reference import spawn as reference_spawn
from torch_device import TORCH_DEVICE

STATE_ATOL = 1e-9
OBS_ATOL = 1e-6
NUM_WORLDS = 8


@dataclass
class Counts:
    """Events seen during a parity run."""

    steps: int = 0
    episodes: int = 0
    crashes: int = 0
    hits: int = 0
    attacker_wins: int = 0
    defender_wins: int = 0
    timeouts: int = 0
    soft_contacts: int = 0
    scoring_contacts: int = 0
    clipped_actions: int = 0
    sentinels: int = 0
    hit_while_intercepted: int = 0
    no_live_defenders: int = 0
    crash_at_timeout: int = 0

    def __iadd__(self, other: Counts) -> Counts:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))
        return self


def _count(counts: Counts, ref: RefStep, actions: NDArray[np.float64], n_defenders: int) -> None:
    counts.steps += 1
    counts.crashes += sum(ref.crashed)
    counts.hits += sum(ref.hit_target)
    counts.soft_contacts += ref.soft_contacts
    counts.scoring_contacts += sum(ref.intercepted)
    counts.clipped_actions += int((np.abs(actions[np.array(ref.acted)]) > 1.0).sum())
    # Observations after this step show a frozen agent as the sentinel.
    counts.sentinels += int(any(ref.crashed) or not all(ref.acted))
    counts.hit_while_intercepted += sum(h and x for h, x in zip(ref.hit_target, ref.intercepted, strict=True))
    counts.no_live_defenders += int(not any(ref.acted[:n_defenders]))
    counts.crash_at_timeout += int(ref.outcome == "timeout" and any(ref.crashed))
    if ref.outcome != "running":
        counts.episodes += 1
        counts.attacker_wins += ref.outcome == "attackers_win"
        counts.defender_wins += ref.outcome == "defenders_win"
        counts.timeouts += ref.outcome == "timeout"


def _close(what: str, ref: Any, got: Any, atol: float, where: str) -> None:
    ref_a = np.asarray(ref, dtype=np.float64)
    got_a = np.asarray(got, dtype=np.float64)
    assert ref_a.shape == got_a.shape, f"{what} shape {got_a.shape} != reference {ref_a.shape} at {where}"
    if not np.allclose(got_a, ref_a, rtol=0.0, atol=atol):
        bad = np.argwhere(~np.isclose(got_a, ref_a, rtol=0.0, atol=atol))
        raise AssertionError(
            f"{what} differs at {where}, first bad index {bad[0].tolist()}:\n"
            f"core      {got_a.tolist()}\nreference {ref_a.tolist()}"
        )


def _check_spawn(
    config: ODGConfig, pos: NDArray[np.float64], target: NDArray[np.float64], where: str
) -> None:
    """The documented initial state: inside the canvas, no overlaps, fixed target unless random."""
    radii = [config.agent_radius[0]] * config.n_defenders + [config.agent_radius[1]] * config.n_attackers  # type: ignore[index]
    bodies = [(float(p[0]), float(p[1]), r) for p, r in zip(pos, radii, strict=True)]
    bodies.append((float(target[0]), float(target[1]), config.target_radius))
    for x, y, _ in bodies:
        assert abs(x) <= config.canvas and abs(y) <= config.canvas, f"spawn outside the canvas at {where}"
    for a in range(len(bodies)):
        for b in range(a + 1, len(bodies)):
            xa, ya, ra = bodies[a]
            xb, yb, rb = bodies[b]
            assert math.hypot(xa - xb, ya - yb) >= ra + rb, f"bodies {a} and {b} overlap at spawn at {where}"
    if not config.random_target:
        _close("target", config.target_position, target, 0.0, where)


def _compare_world(
    sim: BatchedODG, k: int, ref: ReferenceWorld, where: str, *, state: NDArray[np.float32] | None = None
) -> None:
    _close("pos", ref.pos, sim.pos[k], STATE_ATOL, where)
    _close("vel", ref.vel, sim.vel[k], STATE_ATOL, where)
    _close("alive", ref.alive, sim.alive[k], 0.0, where)
    assert int(sim.steps[k]) == ref.steps, f"steps {sim.steps[k]} != {ref.steps} at {where}"
    assert OUTCOMES[int(sim.outcome[k])] == ref.outcome, f"outcome differs at {where}"
    if state is not None:
        _close("state", ref.state(), state[k], OBS_ATOL, where)


def _compare_step(out: Any, k: int, ref: RefStep, where: str) -> None:
    _close("acted", ref.acted, out.acted[k], 0.0, where)
    _close("rewards", ref.rewards, out.rewards[k], STATE_ATOL, where)
    _close("terminated", ref.terminated, out.terminated[k], 0.0, where)
    _close("truncated", ref.truncated, out.truncated[k], 0.0, where)
    _close("crashed", ref.crashed, out.events.crashed[k], 0.0, where)
    _close("hit_target", ref.hit_target, out.events.hit_target[k], 0.0, where)
    _close("intercepted", ref.intercepted, out.events.intercepted[k], 0.0, where)
    _close("defender_hit", ref.defender_hit, out.events.defender_hit[k], 0.0, where)
    _close("contacts", ref.contacts, out.events.contacts[k], 0.0, where)
    assert OUTCOMES[int(out.outcome[k])] == ref.outcome, f"step outcome differs at {where}"
    for i, obs in enumerate(ref.obs):
        if obs is not None:
            assert out.obs.dtype == np.float32
            _close(f"obs[{i}]", obs, out.obs[k, i], OBS_ATOL, where)


class _HostView:
    """A simulator whose arrays are read back to the host as numpy (for the torch backend)."""

    def __init__(self, sim: BatchedODG) -> None:
        self.sim = sim

    def __getattr__(self, name: str) -> Any:
        value = getattr(self.sim, name)
        return (
            self.sim.backend.to_numpy(value)
            if name in ("pos", "vel", "alive", "target", "steps", "outcome")
            else value
        )

    def state(self) -> NDArray[np.float32]:
        return self.sim.backend.to_numpy(self.sim.state())


def _host_result(sim: BatchedODG, out: Any) -> Any:
    host = sim.backend.to_numpy
    events = type(out.events)(*(host(e) for e in out.events))
    return type(out)(*(events if f is out.events else host(f) for f in out))


def run_batched_parity(
    config: ODGConfig, seed: int, n_steps: int, num_worlds: int = NUM_WORLDS, backend: str = "numpy"
) -> Counts:
    """Step ``BatchedODG`` and one reference world per batch entry with the same actions; compare all."""
    counts = Counts()
    torch = backend == "torch"
    core = BatchedODG(
        config,
        num_worlds=num_worlds,
        backend=backend,
        device=TORCH_DEVICE if torch else None,
        dtype="float64" if torch else None,
    )
    sim: Any = _HostView(core)
    obs = core.backend.to_numpy(core.reset(seed=seed))
    rng = np.random.default_rng(10_000 + seed)

    def fresh(k: int, obs: NDArray[np.float32], where: str) -> ReferenceWorld:
        _check_spawn(config, sim.pos[k], sim.target[k], where)
        ref = ReferenceWorld(config, sim.pos[k], sim.target[k])
        _compare_world(sim, k, ref, where)
        _close("reset obs", np.stack(ref.observe()), obs[k], OBS_ATOL, where)
        return ref

    refs = [fresh(k, obs, f"seed={seed} world={k} reset") for k in range(num_worlds)]
    for t in range(n_steps):
        # Mostly in-range actions, some far outside [-1, 1] to exercise the clipping.
        actions = rng.uniform(-1.0, 1.0, (num_worlds, config.n_agents, 2))
        wild = rng.random(actions.shape) < 0.2
        actions[wild] *= 3.0
        out = _host_result(core, core.step(actions))
        state = sim.state()
        for k in range(num_worlds):
            where = f"seed={seed} world={k} step={t} (episode step {refs[k].steps + 1})"
            ref_out = refs[k].step(actions[k])
            _count(counts, ref_out, actions[k], config.n_defenders)
            _compare_step(out, k, ref_out, where)
            _compare_world(sim, k, refs[k], where, state=state)
        done = np.asarray(sim.done, dtype=bool).copy()
        _close("done", [r.done for r in refs], done, 0.0, f"seed={seed} step={t}")
        if done.any():
            obs = core.backend.to_numpy(core.reset(mask=done))
            for k in np.flatnonzero(done).tolist():
                refs[k] = fresh(k, obs, f"seed={seed} world={k} reset after step {t}")
            for k in np.flatnonzero(~done).tolist():
                _compare_world(sim, k, refs[k], f"seed={seed} world={k} untouched by reset {t}")
    return counts


# (id, config kwargs, events each run must see)
CASES: list[tuple[str, dict[str, Any], set[str]]] = [
    ("3v3", {"preset": "3v3"}, {"crashes", "timeouts"}),
    ("3v4", {"preset": "3v4"}, {"crashes", "timeouts"}),
    (
        "3v5-busy",
        {"preset": "3v5", "agent_radius": 0.15, "target_radius": 0.2, "max_cycles": 15},
        {"crashes", "hits", "timeouts", "soft_contacts"},
    ),
    ("4v3", {"preset": "4v3", "max_cycles": 10}, {"crashes", "timeouts"}),
    (
        "1v1-big",
        {"n_defenders": 1, "n_attackers": 1, "agent_radius": 0.2, "target_radius": 0.2, "max_cycles": 15},
        {"crashes", "hits", "defender_wins", "timeouts"},
    ),
    (
        "2v5-hetero",
        {
            "n_defenders": 2,
            "n_attackers": 5,
            "agent_radius": (0.08, 0.05),
            "max_speed": (1.3, 1.0),
            "mass": (1.0, 0.7),
            "max_force": (3.0, 4.0),
            "max_cycles": 15,
        },
        {"crashes", "hits", "timeouts"},
    ),
    (
        "6v2-flags",
        {"n_defenders": 6, "n_attackers": 2, "agent_radius": 0.12, "alive_flags": True, "max_cycles": 15},
        {"crashes", "defender_wins", "soft_contacts", "sentinels"},
    ),
    (
        "continue",
        {"crash_mode": "continue", "agent_radius": 0.15, "target_radius": 0.2, "max_cycles": 15},
        {"hits", "scoring_contacts", "soft_contacts", "timeouts"},
    ),
    (
        "continue-flags-random-target",
        {
            "crash_mode": "continue",
            "alive_flags": True,
            "random_target": True,
            "agent_radius": 0.12,
            "preset": "3v4",
        },
        {"scoring_contacts", "timeouts"},
    ),
    (
        "crash-all-pairs",
        {
            "crash_pairs": ("defender-attacker", "defender-defender", "attacker-attacker"),
            "agent_radius": 0.15,
            "max_cycles": 15,
        },
        {"crashes", "defender_wins", "timeouts"},
    ),
    (
        "crash-dd-only",
        {"crash_pairs": ("defender-defender",), "agent_radius": 0.15, "max_cycles": 15},
        {"crashes", "scoring_contacts", "soft_contacts"},
    ),
    (
        "crash-aa-da",
        {
            "crash_pairs": ("attacker-attacker", "defender-attacker"),
            "preset": "3v5",
            "agent_radius": 0.12,
            "max_cycles": 15,
        },
        {"crashes", "soft_contacts"},
    ),
    (
        "crash-none",
        {"crash_pairs": (), "agent_radius": 0.15, "max_cycles": 15},
        {"scoring_contacts", "soft_contacts", "timeouts"},
    ),
    (
        "no-target-collide-individual",
        {
            "target_collides": False,
            "shared_defender_reward": False,
            "agent_radius": 0.12,
            "random_target": True,
            "max_cycles": 15,
        },
        {"crashes", "hits", "timeouts"},
    ),
    (
        "custom-constants",
        {
            "preset": "4v3",
            "sentinel": (-2.0, 3.0),
            "alive_flags": True,
            "target_position": (0.3, -0.2),
            "target_hit_reward": 2.5,
            "intercept_penalty": 1.5,
            "defender_target_penalty": 7.0,
            "defender_collision_penalty": 0.25,
            "damping": 0.1,
            "dt": 0.05,
            "contact_force": 50.0,
            "contact_margin": 1e-2,
            "agent_radius": 0.12,
            "max_cycles": 20,
            "shared_defender_reward": False,
        },
        {"crashes", "timeouts", "sentinels"},
    ),
]


BACKENDS = ["numpy", pytest.param("torch", marks=pytest.mark.torch)]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("kwargs", "expect"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_batched_matches_reference(kwargs: dict[str, Any], expect: set[str], backend: str) -> None:
    """The numpy backend, and the torch backend in float64, against the reference (1e-9, same events)."""
    config = ODGConfig.from_kwargs(**kwargs)
    counts = Counts()
    for seed in (0, 101):
        counts += run_batched_parity(config, seed, n_steps=40, backend=backend)
    assert counts.episodes >= NUM_WORLDS, counts
    assert counts.clipped_actions > 0, counts
    for name in expect:
        assert getattr(counts, name) > 0, f"no {name} seen: {counts}"


def test_parity_sees_every_kind_of_event() -> None:
    """Across a few busy configs the parity check must exercise every rule it compares."""
    busy = ("1v1-big", "2v5-hetero", "3v5-busy", "4v3", "6v2-flags", "continue", "crash-all-pairs")
    counts = Counts()
    for name, kwargs, _ in CASES:
        if name in busy:
            for seed in (7, 8):
                counts += run_batched_parity(ODGConfig.from_kwargs(**kwargs), seed=seed, n_steps=30)
    for f in fields(counts):
        assert getattr(counts, f.name) > 0, f"no {f.name} seen: {counts}"


@pytest.mark.slow
@pytest.mark.parametrize(("kwargs", "expect"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_batched_matches_reference_sweep(kwargs: dict[str, Any], expect: set[str]) -> None:
    config = ODGConfig.from_kwargs(**kwargs)
    counts = Counts()
    for seed in range(1000, 1012):
        counts += run_batched_parity(config, seed, n_steps=60, num_worlds=16)
    for name in expect:
        assert getattr(counts, name) > 0, f"no {name} seen: {counts}"


# ---------------------------------------------------------------------- scripted corner cases
def run_scripted_parity(
    config: ODGConfig,
    positions: list[tuple[float, float]],
    target: tuple[float, float],
    actions: list[list[tuple[float, float]]],
) -> list[RefStep]:
    """Put one world in a hand-made state, step core and reference with the given actions, compare."""
    sim = BatchedODG(config, num_worlds=1)
    sim.reset(seed=0)
    sim.pos[0] = np.array(positions, dtype=np.float64)
    sim.vel[0] = 0.0
    sim.target[0] = np.array(target, dtype=np.float64)
    ref = ReferenceWorld(config, np.array(positions, dtype=np.float64), np.array(target))
    _close("observe", np.stack(ref.observe()), sim.observe()[0], OBS_ATOL, "scripted start")
    steps = []
    for t, act in enumerate(actions):
        a = np.array([act], dtype=np.float64)
        out = sim.step(a)
        r = ref.step(a[0])
        _compare_step(out, 0, r, f"scripted step {t}")
        _compare_world(sim, 0, ref, f"scripted step {t}", state=sim.state())
        steps.append(r)
    return steps


def test_last_attacker_hitting_while_intercepted_wins() -> None:
    """The hit wins over the interception of the last attacker in the same step."""
    config = ODGConfig(n_defenders=1, n_attackers=1)
    (r,) = run_scripted_parity(config, [(0.14, 0.07), (0.14, 0.0)], (0.0, 0.0), [[(0.0, 0.0), (0.0, 0.0)]])
    assert r.hit_target == [False, True] and r.crashed == [True, True]
    assert r.outcome == "attackers_win"


def test_crash_on_the_last_step_terminates_and_the_rest_truncate() -> None:
    config = ODGConfig(n_defenders=2, n_attackers=2, max_cycles=2)
    positions = [(0.5, 0.5), (-0.6, 0.6), (0.5, 0.62), (-0.6, -0.6)]
    steps = run_scripted_parity(
        config, positions, (0.0, 0.0), [[(0.0, 0.0)] * 4, [(0.0, 1.0)] + [(0.0, 0.0)] * 3]
    )
    assert steps[0].outcome == "running" and not any(steps[0].crashed)
    last = steps[1]
    assert last.outcome == "timeout" and last.crashed == [True, False, True, False]
    assert last.terminated == [True, False, True, False] and last.truncated == [False, True, False, True]


def test_attackers_without_live_defenders() -> None:
    """With every defender frozen the attacker's min-distance term is 0 (the documented choice)."""
    config = ODGConfig(n_defenders=1, n_attackers=2, max_cycles=3)
    positions = [(0.5, 0.5), (0.5, 0.42), (-0.6, -0.6)]
    steps = run_scripted_parity(config, positions, (0.0, 0.0), [[(0.0, 0.0), (0.0, 0.0), (1.0, 0.5)]] * 3)
    assert steps[0].crashed == [True, True, False] and steps[0].outcome == "running"
    for r in steps[1:]:
        assert r.acted == [False, False, True] and r.rewards[:2] == [0.0, 0.0]
    assert steps[-1].outcome == "timeout" and steps[-1].truncated == [False, False, True]


# ---------------------------------------------------------------------- PettingZoo parallel env
PARALLEL_CASES: list[tuple[str, dict[str, Any]]] = [
    ("3v3-busy", {"agent_radius": 0.15, "target_radius": 0.2, "max_cycles": 15}),
    ("6v2-flags", {"n_defenders": 6, "n_attackers": 2, "agent_radius": 0.12, "alive_flags": True}),
    ("continue-3v5", {"preset": "3v5", "crash_mode": "continue", "agent_radius": 0.12}),
]


@pytest.mark.parametrize("kwargs", [c[1] for c in PARALLEL_CASES], ids=[c[0] for c in PARALLEL_CASES])
def test_parallel_env_matches_reference(kwargs: dict[str, Any]) -> None:
    env = ODGParallelEnv(**kwargs)
    config = env.config
    names = config.agent_names
    rng = np.random.default_rng(5)
    seen = Counts()
    for seed in range(6):
        obs, infos = env.reset(seed=seed)
        view = env.world
        ref = ReferenceWorld(config, view.positions, view.target)
        assert env.agents == names
        for i, a in enumerate(names):
            _close(f"reset obs {a}", ref.observe_agent(i), obs[a], OBS_ATOL, f"seed={seed} reset")
            assert infos[a] == {
                "step": 0,
                "crashed": False,
                "hit_target": False,
                "collisions": 0,
                "outcome": 0,
            }
        assert env.collided_with == {a: [] for a in names}
        while env.agents:
            live = list(env.agents)
            actions = {a: rng.uniform(-1.5, 1.5, 2).astype(np.float32) for a in live}
            obs, rewards, terms, truncs, infos = env.step(actions)
            r = ref.step({a: np.asarray(v, dtype=np.float64) for a, v in actions.items()})
            _count(
                seen,
                r,
                np.array([actions.get(a, np.zeros(2)) for a in names], dtype=np.float64),
                config.n_defenders,
            )
            where = f"seed={seed} step={ref.steps}"
            for key in (obs, rewards, terms, truncs, infos):
                assert sorted(key) == sorted(live), (
                    f"keys {sorted(key)} != live agents {sorted(live)} at {where}"
                )
            for a in live:
                i = names.index(a)
                obs_i = r.obs[i]
                assert obs_i is not None
                _close(f"obs {a}", obs_i, obs[a], OBS_ATOL, where)
                _close(f"reward {a}", r.rewards[i], rewards[a], STATE_ATOL, where)
                assert terms[a] == r.terminated[i], f"termination of {a} at {where}"
                # The step contract: at the timeout every agent present is truncated, one that crashed
                # on that step (terminated in the reference) too.
                timeout = ref.outcome == "timeout"
                assert truncs[a] == (r.truncated[i] or timeout), f"truncation of {a} at {where}"
                info = infos[a]
                assert set(info) == set(INFO_KEYS), where
                assert info["step"] == ref.steps
                assert info["crashed"] == r.crashed[i] and info["hit_target"] == r.hit_target[i], where
                touched = [names[j] for j in range(len(names)) if r.contacts[i][j]]
                assert env.collided_with[a] == touched, f"collided_with of {a} at {where}"
                assert info["collisions"] == len(touched), where
                assert OUTCOMES[info["outcome"]] == ref.outcome, where
            assert sorted(env.collided_with) == sorted(live), where
            if ref.done:  # the episode ends for everyone present in one sense (RLlib's __all__)
                assert all(terms.values()) or all(truncs.values()), where
            else:
                assert not all(terms.values()) and not all(truncs.values()), where
            expected_agents = [] if ref.done else [a for a in names if ref.alive[names.index(a)]]
            assert env.agents == expected_agents, f"agents {env.agents} != {expected_agents} at {where}"
            _close("state", ref.state(), env.state(), OBS_ATOL, where)
            view = env.world
            _close("positions", ref.pos, view.positions, STATE_ATOL, where)
            _close("velocities", ref.vel, view.velocities, STATE_ATOL, where)
            _close("alive", ref.alive, view.alive, 0.0, where)
            assert view.outcome == ref.outcome
        with pytest.raises(RuntimeError):
            env.step({})
    assert seen.episodes == 6
    assert seen.crashes + seen.scoring_contacts > 0, seen
    env.close()


# ---------------------------------------------------------------------- the reference by hand
def _world(
    config: ODGConfig, positions: list[tuple[float, float]], target: tuple[float, float] = (0.0, 0.0)
) -> ReferenceWorld:
    return ReferenceWorld(config, np.array(positions, dtype=np.float64), np.array(target))


def test_reference_free_motion_damping_and_speed_clip() -> None:
    """Hand-computed semi-implicit Euler steps of a lone-moving agent far from everything."""
    config = ODGConfig(n_defenders=1, n_attackers=1, max_speed=(0.5, 1.0))
    ref = _world(config, [(0.6, 0.6), (-0.6, -0.6)])
    ref.step([(2.0, -0.5), (0.0, 0.0)])  # clipped to (1, -0.5): v = (0.3, -0.15)
    _close("vel", [[0.3, -0.15], [0.0, 0.0]], ref.vel, 1e-12, "step 1")
    _close("pos", [[0.63, 0.585], [-0.6, -0.6]], ref.pos, 1e-12, "step 1")
    ref.step([(1.0, 1.0), (0.0, 0.0)])  # v = 0.75 v + 0.3 = (0.525, 0.1875), |v| > 0.5: clipped
    v = np.array([0.525, 0.1875])
    v = v / np.linalg.norm(v) * 0.5
    _close("vel", v, ref.vel[0], 1e-12, "step 2")
    _close("pos", np.array([0.63, 0.585]) + 0.1 * v, ref.pos[0], 1e-12, "step 2")


def test_reference_soft_contact_force() -> None:
    """Two overlapping defenders (r_sum 0.1 at distance 0.08) push each other apart by hand."""
    config = ODGConfig(n_defenders=2, n_attackers=1, target_collides=False)
    ref = _world(config, [(0.5, 0.0), (0.58, 0.0), (-0.8, -0.8)])
    r = ref.step(np.zeros((3, 2)))
    penetration = math.log1p(math.exp(20.0)) * 1e-3
    dv = 100.0 * penetration * 0.1  # force / mass * dt, along the unit separation
    _close("vel", [[-dv, 0.0], [dv, 0.0], [0.0, 0.0]], ref.vel, 1e-12, "contact")
    assert r.soft_contacts == 1 and not any(r.crashed) and r.contacts[0][1] is False


def test_reference_rewards_intercept_and_hit() -> None:
    """Eqs. (5)-(6) on hand-made positions; an intercept ends a 1v1 as a defender win."""
    config = ODGConfig(n_defenders=1, n_attackers=1, shared_defender_reward=False)
    ref = _world(config, [(0.0, 0.5), (0.5, 0.0)])
    r = ref.step(np.zeros((2, 2)))
    d = math.sqrt(0.5)
    _close("rewards", [0.5 - d, -0.5 + d], r.rewards, 1e-9, "distances")
    assert r.outcome == "running"

    ref = _world(config, [(0.5, 0.5), (0.5, 0.42)])  # touching: both crash
    r = ref.step(np.zeros((2, 2)))
    dist = float(np.linalg.norm(ref.pos[0] - ref.pos[1]))
    d_t = float(np.linalg.norm(ref.pos[1]))
    _close("rewards", [d_t - dist - 1.0, -d_t + dist - 5.0], r.rewards, 1e-12, "intercept")
    assert r.crashed == [True, True] and r.terminated == [True, True] and r.outcome == "defenders_win"
    assert not ref.alive.any() and not ref.vel.any()

    # An attacker touching the target while intercepted still wins; defenders share the mean reward.
    config = ODGConfig(n_defenders=2, n_attackers=1)
    ref = _world(config, [(0.14, 0.07), (-0.7, 0.7), (0.14, 0.0)])
    r = ref.step(np.zeros((3, 2)))
    assert r.hit_target[2] and r.crashed[0] and r.crashed[2] and r.outcome == "attackers_win"
    assert r.terminated == [True, True, True] and r.truncated == [False] * 3
    assert r.rewards[0] == r.rewards[1]
    p = ref.pos
    d_att = float(np.linalg.norm(p[2]))
    own = [d_att - 5.0 - float(np.linalg.norm(p[i] - p[2])) for i in (0, 1)]
    own[0] -= 1.0
    _close("shared", [sum(own) / 2] * 2, r.rewards[:2], 1e-12, "hit")
    d_min = min(float(np.linalg.norm(p[2] - p[i])) for i in (0, 1))
    _close("attacker", -d_att + d_min + 5.0 - 5.0, r.rewards[2], 1e-12, "hit")
    obs = r.obs[1]
    assert obs is not None
    _close("sentinel", [-1.0, -1.0, -1.0, -1.0], obs[4:8], 0.0, "teammate and opponent frozen")


def test_reference_observation_order_and_timeout() -> None:
    """Teammates in index order then opponents; at max_cycles every live agent is truncated."""
    config = ODGConfig(
        n_defenders=3, n_attackers=2, max_cycles=1, alive_flags=True, target_position=(0.1, 0.2)
    )
    pos = [(0.9, 0.9), (0.9, -0.9), (-0.9, 0.9), (-0.9, -0.9), (0.0, 0.9)]
    ref = _world(config, pos, (0.1, 0.2))
    obs = ref.observe_agent(1)  # defender_1 sees defender_0, defender_2, attacker_0, attacker_1
    rel = [(x - 0.1, y - 0.2) for x, y in pos]
    expected = [*rel[1], 0.0, 0.0, *rel[0], *rel[2], *rel[3], *rel[4], 1.0, 1.0, 1.0, 1.0]
    _close("obs", expected, obs, 1e-7, "reset")
    r = ref.step(np.zeros((5, 2)))
    assert r.outcome == "timeout" and r.truncated == [True] * 5 and r.terminated == [False] * 5


@pytest.mark.parametrize(
    "config",
    [
        ODGConfig(),
        ODGConfig(n_defenders=4, n_attackers=3, agent_radius=(0.08, 0.04), random_target=True),
        ODGConfig(n_defenders=10, n_attackers=10, random_target=True),
        ODGConfig(n_defenders=50, n_attackers=50),  # crowded: some worlds draw further blocks
    ],
    ids=["3v3", "4v3-radii-random-target", "10v10-random-target", "50v50"],
)
def test_the_batched_spawn_is_the_documented_one(config: ODGConfig) -> None:
    """World ``k`` of a batch reset with ``seed`` spawns bit for bit as the plain-Python placement of
    ``tests/reference.py`` draws from ``default_rng(seed + k)``, further blocks included."""
    worlds = 6 if config.n_agents > 50 else 40
    sim = BatchedODG(config, worlds)
    for seed in (0, 1000):
        sim.reset(seed=seed)
        for k in range(worlds):
            pos, target = reference_spawn(config, np.random.default_rng(seed + k))
            assert sim.pos[k].tolist() == pos and sim.target[k].tolist() == target, (seed, k)
