"""PettingZoo conformance (the upstream test suite) and our own API checks."""

import types

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    seed_test,
    state_test,
)
from pettingzoo.utils.conversions import parallel_to_aec

import odg_env
from odg_env import PRESETS, ODGParallelEnv

CASES = [(p, m) for p in sorted(PRESETS) for m in ("freeze", "continue")]


@pytest.mark.parametrize(("preset", "mode"), CASES)
def test_parallel_api(preset, mode):
    parallel_api_test(odg_env.parallel_env(preset=preset, crash_mode=mode), num_cycles=300)


@pytest.mark.parametrize(("preset", "mode"), CASES)
def test_aec_api(preset, mode):
    api_test(odg_env.env(preset=preset, crash_mode=mode), num_cycles=300)


@pytest.mark.parametrize(("preset", "mode"), CASES)
def test_seed_tests(preset, mode):
    parallel_seed_test(lambda: odg_env.parallel_env(preset=preset, crash_mode=mode), num_cycles=200)
    seed_test(lambda: odg_env.env(preset=preset, crash_mode=mode), num_cycles=200)


@pytest.mark.parametrize(("preset", "mode"), CASES)
def test_state(preset, mode):
    state_test(
        odg_env.env(preset=preset, crash_mode=mode), odg_env.parallel_env(preset=preset, crash_mode=mode)
    )


class _QuietStart(ODGParallelEnv):
    """An ODG whose unseeded reset uses a fixed seed and whose action spaces are seeded.

    ``pettingzoo.test.max_cycles_test`` resets without a seed and samples unseeded actions, and it
    assumes that no agent terminates within ``max_cycles`` steps. To test truncation itself, we start
    from a seed screened (below) so that no crash or target hit happens in the first steps.
    """

    def __init__(self, default_seed, **kwargs):
        super().__init__(**kwargs)
        self._default_seed = default_seed
        for k, space in enumerate(self.action_spaces.values()):
            space.seed(1000 + k)

    def reset(self, seed=None, options=None):
        return super().reset(seed=self._default_seed if seed is None else seed, options=options)


def _quiet_seed(max_cycles, **kwargs):
    for seed in range(500):
        env = _QuietStart(seed, max_cycles=max_cycles, **kwargs)
        env.reset()
        for _ in range(max_cycles):
            _, _, term, _, _ = env.step({a: env.action_space(a).sample() for a in env.agents})
            if any(term.values()):
                break
        else:
            return seed
    raise AssertionError("no quiet start found")


@pytest.mark.parametrize(("preset", "mode"), CASES)
def test_max_cycles(preset, mode):
    seed = _quiet_seed(4, preset=preset, crash_mode=mode)
    mod = types.SimpleNamespace(
        parallel_env=lambda max_cycles: _QuietStart(
            seed, max_cycles=max_cycles, preset=preset, crash_mode=mode
        ),
        env=lambda max_cycles: parallel_to_aec(
            _QuietStart(seed, max_cycles=max_cycles, preset=preset, crash_mode=mode)
        ),
    )
    max_cycles_test(mod)


def test_timeout_truncates_everyone_exactly_at_max_cycles():
    env = odg_env.parallel_env(max_cycles=7, crash_mode="continue", target_position=(50.0, 50.0))
    env.reset(seed=3)
    for t in range(1, 8):
        _, _, term, trunc, infos = env.step({a: np.zeros(2) for a in env.agents})
        assert not any(term.values())
        assert all(trunc.values()) == (t == 7)
    assert env.agents == []
    assert {odg_env.OUTCOMES[i["outcome"]] for i in infos.values()} == {"timeout"}


def rollout(env, seed, steps_seed, n_steps=400):
    """Obs, rewards and done flags of several episodes with actions from a seeded generator."""
    rng = np.random.default_rng(steps_seed)
    trace = []
    obs, _ = env.reset(seed=seed)
    trace.append(np.concatenate([obs[a] for a in sorted(obs)]))
    for _ in range(n_steps):
        if not env.agents:
            obs, _ = env.reset()  # unseeded: continues the env's own generator
            trace.append(np.concatenate([obs[a] for a in sorted(obs)]))
            continue
        actions = {a: rng.uniform(-1.5, 1.5, 2) for a in env.agents}
        obs, rew, term, trunc, _ = env.step(actions)
        for a in sorted(obs):
            trace.append(np.concatenate([obs[a], [rew[a], term[a], trunc[a]]]))
    return np.concatenate(trace)


@pytest.mark.parametrize("mode", ["freeze", "continue"])
def test_multi_step_determinism_across_episodes(mode):
    """Same seed, same actions: identical trajectories over many steps and several episodes."""
    a = rollout(odg_env.parallel_env(preset="3v4", crash_mode=mode), seed=11, steps_seed=5)
    b = rollout(odg_env.parallel_env(preset="3v4", crash_mode=mode), seed=11, steps_seed=5)
    c = rollout(odg_env.parallel_env(preset="3v4", crash_mode=mode), seed=12, steps_seed=5)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_reset_seed_reproduces_start_and_unseeded_resets_differ():
    env = odg_env.parallel_env()
    o1, _ = env.reset(seed=42)
    o2, _ = env.reset()
    o3, _ = env.reset(seed=42)
    for a in o1:
        np.testing.assert_array_equal(o1[a], o3[a])
    assert any(not np.array_equal(o1[a], o2[a]) for a in o1)


def test_global_numpy_rng_is_untouched():
    np.random.seed(123)  # noqa: NPY002 - the global RNG is what this test guards
    expected = np.random.random(3)  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002 - the global RNG is what this test guards
    env = odg_env.parallel_env()
    env.reset(seed=1)
    for _ in range(30):
        if not env.agents:
            env.reset()
        env.step({a: np.ones(2) for a in env.agents})
    np.testing.assert_array_equal(np.random.random(3), expected)  # noqa: NPY002


# ---------------------------------------------------------------------------- bad input
def _fresh():
    env = odg_env.parallel_env()
    env.reset(seed=0)
    return env


def test_missing_agent_action_names_the_agent():
    env = _fresh()
    actions = {a: np.zeros(2) for a in env.agents if a != "attacker_1"}
    with pytest.raises(ValueError, match="attacker_1"):
        env.step(actions)


def test_extra_agent_action_names_the_agent():
    env = _fresh()
    actions = {a: np.zeros(2) for a in env.agents}
    actions["attacker_9"] = np.zeros(2)
    with pytest.raises(ValueError, match="attacker_9"):
        env.step(actions)


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((1, 2)), np.float32(0.5), [0.1]])
def test_wrong_action_shape_names_the_agent(bad):
    env = _fresh()
    actions = {a: np.zeros(2) for a in env.agents}
    actions["defender_2"] = bad
    with pytest.raises(ValueError, match="defender_2"):
        env.step(actions)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_action_names_the_agent(value):
    env = _fresh()
    actions = {a: np.zeros(2) for a in env.agents}
    actions["defender_0"] = np.array([0.0, value])
    with pytest.raises(ValueError, match="defender_0"):
        env.step(actions)


def test_non_numeric_action_is_a_type_error():
    env = _fresh()
    actions = {a: np.zeros(2) for a in env.agents}
    actions["attacker_0"] = "left"
    with pytest.raises(TypeError, match="attacker_0"):
        env.step(actions)


def test_bad_input_does_not_advance_the_world():
    env = _fresh()
    before = env.state().copy()
    with pytest.raises(ValueError):
        env.step({"defender_0": np.zeros(2)})
    np.testing.assert_array_equal(env.state(), before)
    assert env.world.step == 0


def test_out_of_range_actions_are_clipped():
    e1, e2 = _fresh(), _fresh()
    e1.step({a: np.array([7.0, -3.0]) for a in e1.agents})
    e2.step({a: np.array([1.0, -1.0]) for a in e2.agents})
    np.testing.assert_array_equal(e1.state(), e2.state())


def test_step_after_episode_end_raises():
    env = odg_env.parallel_env(max_cycles=2)
    env.reset(seed=0)
    while env.agents:
        env.step({a: np.zeros(2) for a in env.agents})
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        odg_env.parallel_env().step({})


def test_bad_render_mode():
    with pytest.raises(ValueError, match="ascii"):
        odg_env.parallel_env(render_mode="ascii")


# ---------------------------------------------------------------------------- spaces and views
def test_spaces_and_state_layout():
    env = odg_env.parallel_env(preset="3v5", alive_flags=True)
    obs, infos = env.reset(seed=4)
    n = 8
    for a in env.possible_agents:
        assert env.observation_space(a).shape == (4 + 3 * (n - 1),)
        assert env.action_space(a).shape == (2,)
        assert obs[a].dtype == np.float32
        assert obs[a] in env.observation_space(a)
    assert infos["attacker_0"] == {
        "step": 0,
        "crashed": False,
        "hit_target": False,
        "collisions": 0,
        "outcome": 0,
    }
    assert env.state().shape == env.state_space.shape == (5 * n + 2,)
    w = env.world
    s = env.state()
    np.testing.assert_allclose(s[:-2].reshape(n, 5)[:, :2], w.positions, rtol=1e-6)
    np.testing.assert_allclose(s[-2:], w.target)
    with pytest.raises(ValueError):
        w.positions[0, 0] = 1.0  # read-only snapshot


def test_aec_env_roundtrip_runs_to_completion():
    env = odg_env.env(preset="4v3")
    env.reset(seed=2)
    steps = 0
    for agent in env.agent_iter():
        _, _, term, trunc, _ = env.last()
        env.step(None if term or trunc else env.action_space(agent).sample())
        steps += 1
    assert steps > 0
    assert env.agents == []


@pytest.mark.parametrize("seed", [1.5, [0], (1,), "0", True, np.float32(1.0)])
def test_reset_seed_must_be_an_int_or_none_in_both_apis(seed):
    for env in (odg_env.parallel_env(), odg_env.env()):
        with pytest.raises(TypeError, match="seed"):
            env.reset(seed=seed)
        with pytest.raises(ValueError, match="seed"):
            env.reset(seed=-3)
        env.reset(seed=np.int64(3))  # numpy ints are ints
        env.reset(seed=None)


@pytest.mark.parametrize(
    ("action", "error"),
    [
        (np.array([True, False]), TypeError),
        ("ab", TypeError),
        (np.array([1j, 0.0]), TypeError),
        (np.array([0.0, 1.0], dtype=object), TypeError),
        (None, TypeError),
        ([0.0, np.nan], ValueError),
        (np.zeros(3), ValueError),
    ],
)
def test_aec_step_refuses_a_bad_action_at_once_naming_the_agent(action, error):
    env = odg_env.env(preset="3v3")
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))  # defender_0
    assert env.agent_selection == "defender_1"
    with pytest.raises(error, match="defender_1") as err:
        env.step(action)  # refused at defender_1's own step, not at the last agent's
    assert err.value.__cause__ is None and err.value.__context__ is None
    env.step(np.zeros(2))  # the env is still usable
    assert env.agent_selection == "defender_2"


def test_aec_done_agent_must_be_given_none():
    env = odg_env.env(preset="3v3", max_cycles=1)
    env.reset(seed=0)
    for _ in range(6):
        env.step(np.zeros(2))
    agent = env.agent_selection
    assert env.terminations[agent] or env.truncations[agent]
    with pytest.raises(ValueError, match=agent):
        env.step(np.zeros(2))
    env.step(None)


# ---------------------------------------------------------------------------- the step contract
def _chase(env, a, b):
    """``a`` and ``b`` run straight at each other; every other agent stays put."""
    w = env.world
    idx = {n: i for i, n in enumerate(w.agent_names)}
    d = w.positions[idx[b]] - w.positions[idx[a]]
    acts = {n: np.zeros(2, np.float32) for n in env.agents}
    if a in acts and b in acts:
        acts[a] = np.clip(20.0 * d, -1, 1).astype(np.float32)
        acts[b] = np.clip(-20.0 * d, -1, 1).astype(np.float32)
    return acts


def _crash_step(**kwargs):
    """A seed and the step on which defender_0 and attacker_0, chasing, crash into each other only."""
    env = odg_env.parallel_env(**kwargs)
    for seed in range(20):
        env.reset(seed=seed)
        while env.agents:
            _, _, term, _, infos = env.step(_chase(env, "defender_0", "attacker_0"))
            if any(term.values()):
                if sorted(a for a, t in term.items() if t) == ["attacker_0", "defender_0"]:
                    return seed, infos["defender_0"]["step"]
                break
    raise AssertionError("no crash")


def test_infos_have_the_same_numeric_keys_at_reset_and_every_step():
    from odg_env.envs.parallel import INFO_KEYS

    env = odg_env.parallel_env(preset="3v4", max_cycles=60, target_position=(50.0, 50.0))
    _, infos = env.reset(seed=2)
    seen = [infos]
    while env.agents:
        _, _, _, _, infos = env.step(_chase(env, "defender_0", "attacker_0"))
        seen.append(infos)
    assert any(i["defender_0"]["crashed"] for i in seen[1:] if "defender_0" in i)
    for infos in seen:
        for info in infos.values():
            assert tuple(info) == INFO_KEYS
            assert all(type(v) in (int, bool) for v in info.values()), info
    assert [odg_env.OUTCOMES[i["outcome"]] for i in seen[-1].values()] == ["timeout"] * 5


def test_collided_with_names_the_partners_of_the_last_step():
    env = odg_env.parallel_env(max_cycles=60, target_position=(50.0, 50.0))
    env.reset(seed=1)
    assert env.collided_with == {a: [] for a in env.possible_agents}
    while True:
        live = list(env.agents)
        _, _, _, _, infos = env.step(_chase(env, "defender_0", "attacker_0"))
        assert sorted(env.collided_with) == sorted(live)
        if infos["defender_0"]["crashed"]:
            break
    assert env.collided_with["defender_0"] == ["attacker_0"]
    assert env.collided_with["attacker_0"] == ["defender_0"]
    assert infos["defender_0"]["collisions"] == infos["attacker_0"]["collisions"] == 1
    assert env.collided_with["defender_1"] == [] and infos["defender_1"]["collisions"] == 0


def test_a_crash_on_the_last_step_is_terminated_and_truncated():
    """RLlib's ``__all__`` (``all(truncations.values())``) must hold on the timeout step."""
    kwargs = {"max_cycles": 60, "target_position": (50.0, 50.0)}
    seed, t = _crash_step(**kwargs)
    assert 1 < t < 60
    env = odg_env.parallel_env(**{**kwargs, "max_cycles": t})
    env.reset(seed=seed)
    for _ in range(t):
        _, _, term, trunc, infos = env.step(_chase(env, "defender_0", "attacker_0"))
    assert env.agents == []
    assert infos["defender_0"]["crashed"] and infos["attacker_0"]["crashed"]
    assert {odg_env.OUTCOMES[i["outcome"]] for i in infos.values()} == {"timeout"}
    assert term == {a: a in ("defender_0", "attacker_0") for a in env.possible_agents}
    assert all(trunc.values()) and len(trunc) == 6
    # The same crash before the last step: terminated only, and the episode goes on for the others.
    env = odg_env.parallel_env(**{**kwargs, "max_cycles": t + 1})
    env.reset(seed=seed)
    for _ in range(t):
        _, _, term, trunc, infos = env.step(_chase(env, "defender_0", "attacker_0"))
    assert infos["defender_0"]["crashed"] and infos["defender_0"]["outcome"] == 0
    assert term == {a: a in ("defender_0", "attacker_0") for a in env.possible_agents}
    assert not any(trunc.values())
    assert len(env.agents) == 4


def test_actions_of_done_agents_are_ignored():
    """TorchRL's PettingZooWrapper sends an action for every agent, crashed ones included."""
    env, twin = odg_env.parallel_env(preset="3v3"), odg_env.parallel_env(preset="3v3")
    env.reset(seed=0)
    twin.reset(seed=0)
    rng = np.random.default_rng(0)
    compared = 0
    while env.agents:
        live = {a: rng.uniform(-1, 1, 2) for a in env.agents}
        done = {a: np.full(2, 0.9) for a in env.possible_agents if a not in env.agents}
        compared += bool(done)
        obs, rew, term, trunc, _ = env.step({**live, **done})
        obs2, rew2, term2, trunc2, _ = twin.step(live)
        assert rew == rew2 and term == term2 and trunc == trunc2
        assert all(np.array_equal(obs[a], obs2[a]) for a in obs2) and set(obs) == set(obs2)
    assert compared > 0, "no agent crashed before the end: pick another seed"
    env.reset(seed=0)
    with pytest.raises(ValueError, match="attacker_9"):
        env.step({**{a: np.zeros(2) for a in env.agents}, "attacker_9": np.zeros(2)})
