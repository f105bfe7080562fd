"""The fixed-roster wrapper: constant agents, down agents, joint episode end, and the SuperSuit path."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import odg_env
from odg_env.envs.fixed_roster import FixedRosterParallelEnv, NeedsFixedRosterError, fixed_roster
from odg_env.envs.parallel import INFO_KEYS

ss = pytest.importorskip("supersuit")


def chase_actions(env: Any, pairs: list[tuple[str, str]]) -> dict[str, np.ndarray]:
    """Each named pair runs straight at each other; every other agent stays put."""
    w = env.unwrapped.world
    idx = {a: i for i, a in enumerate(w.agent_names)}
    acts = {a: np.zeros(2, np.float32) for a in env.agents}
    for a, b in pairs:
        d = w.positions[idx[b]] - w.positions[idx[a]]
        if a in acts:
            acts[a] = np.clip(20.0 * d, -1, 1).astype(np.float32)
        if b in acts:
            acts[b] = np.clip(-20.0 * d, -1, 1).astype(np.float32)
    return acts


def test_parallel_api_test() -> None:
    parallel_api_test(fixed_roster(odg_env.parallel_env()), num_cycles=200)


def test_crashed_agents_keep_their_slot_and_the_episode_ends_together() -> None:
    max_cycles = 40
    env = fixed_roster(odg_env.parallel_env(max_cycles=max_cycles))
    raw = odg_env.parallel_env(max_cycles=max_cycles)
    obs, infos = env.reset(seed=1)
    raw.reset(seed=1)
    assert env.agents == env.possible_agents
    assert all(info["down"] is False for info in infos.values())
    keys = (*INFO_KEYS, "down", "crash_observation")
    for info in infos.values():
        assert tuple(info) == keys
        np.testing.assert_array_equal(info["crash_observation"], np.zeros(env.config.obs_dim, np.float32))
    pair = [("defender_0", "attacker_0")]
    crash_step = None
    for t in range(1, max_cycles + 1):
        actions = chase_actions(env, pair)
        # Actions of down agents are ignored: give them garbage.
        for a in env.down:
            actions[a] = np.array([1.0, -1.0], np.float32)
        obs, rew, term, trunc, infos = env.step(actions)
        r_obs, r_rew, _, _, r_infos = raw.step({a: actions[a] for a in raw.agents})
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(env.possible_agents)
        assert all(sorted(info) == sorted(keys) for info in infos.values())
        for a in env.possible_agents:
            if a in r_rew:  # live at the start of the step: the real reward
                assert rew[a] == r_rew[a]
                assert infos[a]["crashed"] == r_infos[a]["crashed"]
            else:
                assert rew[a] == 0.0
                assert infos[a]["down"] is True
        if crash_step is None and infos["defender_0"]["crashed"]:
            crash_step = t
            assert infos["attacker_0"]["crashed"]
            crash_obs = r_obs["defender_0"]
        if crash_step is not None:  # kept until the episode ends
            np.testing.assert_array_equal(infos["defender_0"]["crash_observation"], crash_obs)
        for a in ("defender_0", "attacker_0"):
            down = crash_step is not None
            assert infos[a]["down"] is down
            if down:
                np.testing.assert_array_equal(obs[a], np.zeros(env.config.obs_dim, np.float32))
        for a in ("defender_1", "defender_2", "attacker_1", "attacker_2"):
            assert infos[a]["down"] is False
            np.testing.assert_array_equal(obs[a], r_obs[a])
        if t < max_cycles:
            assert env.agents == env.possible_agents
            assert not any(term.values()) and not any(trunc.values())
            assert infos["defender_1"]["outcome"] == 0
    assert crash_step is not None and crash_step < max_cycles
    # Ended by timeout: every slot, down or not, is truncated together.
    assert all(trunc.values()) and not any(term.values())
    assert {odg_env.OUTCOMES[info["outcome"]] for info in infos.values()} == {"timeout"}
    assert env.agents == [] and raw.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_win_terminates_every_slot() -> None:
    env = fixed_roster(odg_env.parallel_env(n_defenders=2, n_attackers=2, max_cycles=200))
    env.reset(seed=0)
    pairs = [("defender_0", "attacker_0"), ("defender_1", "attacker_1")]
    for _ in range(200):
        _, _, term, trunc, infos = env.step(chase_actions(env, pairs))
        if not env.agents:
            break
        assert env.agents == env.possible_agents
        assert not any(term.values())
    assert {odg_env.OUTCOMES[info["outcome"]] for info in infos.values()} == {"defenders_win"}
    assert all(term.values()) and not any(trunc.values())
    assert env.down == env.possible_agents


def test_down_observation_last_repeats_the_crash_observation() -> None:
    env = fixed_roster(odg_env.parallel_env(max_cycles=40), down_observation="last")
    env.reset(seed=1)
    frozen = None
    while env.agents:
        obs, _, _, _, infos = env.step(chase_actions(env, [("defender_0", "attacker_0")]))
        if infos["defender_0"]["down"]:
            if frozen is None:
                frozen = infos["defender_0"]["crash_observation"]
            np.testing.assert_array_equal(obs["defender_0"], frozen)
    assert frozen is not None and np.abs(frozen).sum() > 0


def test_continue_mode_is_unchanged() -> None:
    env = fixed_roster(odg_env.parallel_env(crash_mode="continue", max_cycles=10))
    raw = odg_env.parallel_env(crash_mode="continue", max_cycles=10)
    env.reset(seed=5)
    raw.reset(seed=5)
    rng = np.random.default_rng(0)
    while raw.agents:
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in raw.agents}
        o1, r1, _, tr1, _ = env.step(actions)
        o2, r2, _, tr2, _ = raw.step(actions)
        assert r1 == r2 and tr1 == tr2
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])


def test_bad_input() -> None:
    with pytest.raises(TypeError, match="ODGParallelEnv"):
        fixed_roster("env")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="down_observation"):
        fixed_roster(odg_env.parallel_env(), down_observation="nan")  # type: ignore[arg-type]
    env = fixed_roster(odg_env.parallel_env())
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=0)
    actions = {a: np.zeros(2) for a in env.agents}
    with pytest.raises(ValueError, match="defender_9"):
        env.step({**actions, "defender_9": np.zeros(2)})
    with pytest.raises(ValueError, match="attacker_0"):
        env.step({a: v for a, v in actions.items() if a != "attacker_0"})
    assert isinstance(env, FixedRosterParallelEnv)


# ---------------------------------------------------------------------------- SuperSuit / SB3


def sb3_vec_env(max_cycles: int, num_envs: int = 2, **kwargs: Any) -> Any:
    pytest.importorskip("stable_baselines3")
    vec = ss.pettingzoo_env_to_vec_env_v1(fixed_roster(odg_env.parallel_env(max_cycles=max_cycles, **kwargs)))
    return ss.concat_vec_envs_v1(vec, num_envs, base_class="stable_baselines3")


@pytest.mark.parametrize("crash_mode", ["freeze", "continue"])
def test_supersuit_vec_env_reports_truncation_at_max_cycles(crash_mode: str) -> None:
    max_cycles = 12
    vec = sb3_vec_env(max_cycles, crash_mode=crash_mode)
    n = 6
    assert vec.num_envs == 2 * n
    obs = vec.reset()
    assert obs.shape == (2 * n, vec.observation_space.shape[0])
    # Zero actions: nobody moves, no contact and no hit can happen, so every episode ends by truncation.
    zeros = np.zeros((vec.num_envs, 2), np.float32)
    done_steps = []
    for t in range(1, 3 * max_cycles + 1):
        obs, _, dones, infos = vec.step(zeros)
        assert dones.shape == (2 * n,)
        if dones.any():
            assert dones.all(), "every slot of every sub-env ends together"
            done_steps.append(t)
            assert all("terminal_observation" in info for info in infos)
            # SuperSuit resets on the spot and merges the reset infos over the last step's, which have the
            # same keys (the step contract): the infos are those of the new episode.
            assert all(info["step"] == 0 and info["outcome"] == 0 for info in infos)
            assert all(info["down"] is False for info in infos)
            # The vec env has reset: the new observations are the first of a new episode.
            assert not np.array_equal(obs, np.stack([info["terminal_observation"] for info in infos]))
    assert done_steps == [max_cycles, 2 * max_cycles, 3 * max_cycles]
    vec.close()


def test_supersuit_vec_env_with_crashes_then_truncation() -> None:
    """Two agents crash into each other early; the episode still ends by truncation at max_cycles."""
    max_cycles = 40
    # The vec env resets unseeded; a target out of reach makes a target hit impossible, so the chase
    # below ends in a crash and the episode by truncation whatever the spawn.
    vec = sb3_vec_env(max_cycles, num_envs=1, target_position=(50.0, 50.0))
    obs = vec.reset()
    n = 6
    # Observation layout: for defender_0 (slot 0) attacker_0 is its 3rd other agent, and for
    # attacker_0 (slot 3) defender_0 is its 3rd other agent: obs[8:10] is the partner's relative position.
    down_seen = False
    for t in range(1, max_cycles + 1):
        actions = np.zeros((n, 2), np.float32)
        for slot in (0, 3):
            actions[slot] = np.clip(20.0 * (obs[slot, 8:10] - obs[slot, 0:2]), -1, 1)
        obs, rew, dones, infos = vec.step(actions)
        for slot in range(n):
            if infos[slot]["down"] and not infos[slot]["crashed"]:
                down_seen = True
                assert rew[slot] == 0.0
                np.testing.assert_array_equal(obs[slot], 0.0)
        assert dones.all() == (t == max_cycles)
        assert not dones.any() or t == max_cycles
        if t == max_cycles - 1:
            assert all(info["outcome"] == 0 and info["step"] == t for info in infos)
    assert down_seen
    assert all(info["step"] == 0 and not info["down"] for info in infos)  # the new episode's reset infos
    vec.close()


# ---------------------------------------------------------------------------- SuperSuit's black death


def test_supersuit_black_death_never_reports_done() -> None:
    """SuperSuit 3.11's black_death_v3 reports done only if all agents are terminated *and* truncated.

    If this test fails, SuperSuit has changed: update the docstring of ``odg_env.fixed_roster``.
    """
    max_cycles = 5
    env = ss.black_death_v3(odg_env.parallel_env(max_cycles=max_cycles))
    env.reset(seed=0)
    for _ in range(max_cycles):
        _, _, term, trunc, _ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert env.unwrapped.world.outcome == "timeout"  # the game has ended by truncation...
    assert not any(term.values()) and not any(trunc.values())  # ...but black death does not say so
    # The step after the end raises, and the error says what to use instead.
    with pytest.raises(
        NeedsFixedRosterError, match=r"black_death_v3 stepped it again.*odg_env\.fixed_roster"
    ):
        env.step({a: np.zeros(2, np.float32) for a in env.agents})

    # Through the vec env, it is never reset and the step after max_cycles fails.
    vec = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(odg_env.parallel_env(max_cycles=max_cycles)))
    vec.reset(seed=0)
    zeros = np.zeros((vec.num_envs, 2), np.float32)
    for _ in range(max_cycles):
        _, _, tms, tcs, _ = vec.step(zeros)
        assert not tms.any() and not tcs.any()
    with pytest.raises(NeedsFixedRosterError, match="reset") as err:
        vec.step(zeros)
    assert isinstance(err.value, RuntimeError) and "fixed_roster" in str(err.value)


def test_supersuit_black_death_misses_wins_too() -> None:
    env = ss.black_death_v3(odg_env.parallel_env(n_defenders=1, n_attackers=1, max_cycles=100))
    env.reset(seed=0)
    for _ in range(100):
        _, _, term, trunc, _ = env.step(chase_actions(env, [("defender_0", "attacker_0")]))
        if env.unwrapped.world.outcome != "running":
            break
    assert env.unwrapped.world.outcome == "defenders_win"
    assert not any(term.values()) and not any(trunc.values())


# ---------------------------------------------------------------------------- the raw env in SuperSuit


def _crash_soon(vec: Any, steps: int = 400) -> None:
    """Step ``vec`` (6 slots, a 3v3 game) with seeded random actions until something raises."""
    rng = np.random.default_rng(0)
    for _ in range(steps):
        vec.step(rng.uniform(-1, 1, (vec.num_envs, 2)).astype(np.float32))


@pytest.mark.parametrize("extra_wrapper", [False, True])
def test_raw_env_in_supersuit_fails_at_the_first_crash_naming_fixed_roster(extra_wrapper: bool) -> None:
    raw = odg_env.parallel_env(max_cycles=200)
    par = ss.clip_actions_v0(raw) if extra_wrapper else raw  # a wrapper that passes the agents on
    vec = ss.pettingzoo_env_to_vec_env_v1(par)
    vec.reset(seed=0)
    with pytest.raises(NeedsFixedRosterError, match=r"crashed and left the game.*odg_env\.fixed_roster\("):
        _crash_soon(vec)
    assert 0 < len(raw.agents) < 6  # it is the first crash, in the middle of the episode
    assert raw.world.step < 200


def test_raw_env_in_the_sb3_tutorial_pipeline_fails_naming_fixed_roster() -> None:
    pytest.importorskip("stable_baselines3")
    vec = ss.pettingzoo_env_to_vec_env_v1(odg_env.parallel_env(max_cycles=200))
    vec = ss.concat_vec_envs_v1(vec, 2, num_cpus=0, base_class="stable_baselines3")
    vec.reset()
    with pytest.raises(NeedsFixedRosterError, match="fixed_roster"):
        _crash_soon(vec)


def test_fixed_roster_in_supersuit_runs_through_crashes() -> None:
    raw = odg_env.parallel_env(max_cycles=200)
    vec = ss.pettingzoo_env_to_vec_env_v1(fixed_roster(raw))
    vec.reset(seed=0)
    _crash_soon(vec, steps=300)  # the same actions as above: crashes, several episodes, no error
