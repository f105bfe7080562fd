"""The single-team Gymnasium envs: registration, Gymnasium's checker, rewards, episode end, seeding."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from numpy.typing import NDArray

import odg_env
from odg_env import ODGConfig, ODGTeamEnv, parallel_env
from odg_env.envs.registration import ENV_IDS, register_envs
from odg_env.eval.scripted import HeadForTargetAttackers, InterceptDefenders

IDS = list(ENV_IDS)
# Our observation spaces are genuinely unbounded; the checker's advice does not apply.
UNBOUNDED = pytest.mark.filterwarnings("ignore:.*Box observation space m.*:UserWarning")


class RecordingPolicy:
    """A deterministic opponent that records the observation shapes it was called on."""

    def __init__(self, n_team: int, action: tuple[float, float] = (0.0, 0.0)) -> None:
        self.n_team = n_team
        self.action = np.asarray(action, dtype=np.float32)
        self.shapes: list[tuple[int, ...]] = []
        self.seeds: list[int | None] = []

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        self.shapes.append(obs.shape)
        return np.broadcast_to(self.action, (obs.shape[0], self.n_team, 2)).copy()

    def reset(self, seed: int | None = None) -> None:
        self.seeds.append(seed)


def rollout(env: Any, seed: int, steps: int = 60, action_seed: int = 0) -> list[tuple[Any, ...]]:
    """Transitions of ``env`` under seeded random actions, resetting after every episode end."""
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out: list[tuple[Any, ...]] = [(obs,)]
    for _ in range(steps):
        obs, r, te, tr, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out.append((obs, r, te, tr, info["outcome"]))
        if te or tr:
            obs, _ = env.reset()
            out.append((obs,))
    return out


def same(a: list[tuple[Any, ...]], b: list[tuple[Any, ...]]) -> bool:
    return len(a) == len(b) and all(
        len(x) == len(y) and all(np.array_equal(u, v) for u, v in zip(x, y, strict=True))
        for x, y in zip(a, b, strict=True)
    )


# ---------------------------------------------------------------------- registration
def test_ids_are_registered_with_both_entry_points() -> None:
    for env_id, team in ENV_IDS.items():
        spec = gymnasium.spec(env_id)
        assert spec.entry_point == "odg_env.envs.team:ODGTeamEnv"
        assert spec.vector_entry_point == "odg_env.envs.team_vector:ODGTeamVectorEnv"
        assert spec.max_episode_steps is None  # the env truncates on its own
        assert spec.kwargs == {"team": team}
    register_envs()  # a second registration is a no-op, not a re-registration warning or error
    assert gymnasium.spec(IDS[0]).kwargs == {"team": "defender"}
    assert odg_env.envs.registration is not None


def test_make_passes_game_keywords_through() -> None:
    env = gymnasium.make("odg_env/ODG-Defense-v0", n_defenders=4, crash_mode="continue")
    base = env.unwrapped
    assert isinstance(base, ODGTeamEnv)
    assert base.team == "defender"
    assert base.config.n_defenders == 4 and base.config.crash_mode == "continue"
    assert env.observation_space.shape == (4, base.config.obs_dim)
    assert env.action_space.shape == (4, 2)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 16) and obs.dtype == np.float32
    attack = gymnasium.make("odg_env/ODG-Attack-v0", preset="3v5", alive_flags=True, max_cycles=7)
    assert attack.unwrapped.team == "attacker"  # type: ignore[attr-defined]
    assert attack.action_space.shape == (5, 2)
    assert attack.observation_space.shape == (5, 4 + 3 * 7)
    config = ODGConfig(n_attackers=2)
    assert gymnasium.make(IDS[1], config=config).unwrapped.config is config  # type: ignore[attr-defined]


def test_make_with_module_prefix() -> None:
    env = gymnasium.make("odg_env:odg_env/ODG-Defense-v0")
    assert isinstance(env.unwrapped, ODGTeamEnv)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"preset": "9v9"}, "9v9"),
        ({"crash_mode": "explode"}, "explode"),
        ({"opponent": "smart"}, "smart"),
        ({"render_mode": "ascii"}, "ascii"),
        ({"team": "goalie"}, "goalie"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*render_mode='ascii':UserWarning")
def test_bad_keywords_raise_value_error(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gymnasium.make(IDS[0], **kwargs)


def test_unknown_keyword_is_a_type_error() -> None:
    # Python's convention, which wrappers such as TorchRL's GymEnv rely on to retry without frameskip.
    with pytest.raises(TypeError, match="unexpected keyword argument 'n_defendrs'"):
        gymnasium.make(IDS[0], n_defendrs=4)


def test_opponent_without_act_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="act"):
        ODGTeamEnv(opponent=42)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- Gymnasium's checker
@UNBOUNDED
@pytest.mark.parametrize("crash_mode", ["freeze", "continue"])
@pytest.mark.parametrize("preset", sorted(odg_env.PRESETS))
@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id: str, preset: str, crash_mode: str) -> None:
    env = gymnasium.make(env_id, preset=preset, crash_mode=crash_mode)
    check_env(env.unwrapped, skip_render_check=True)


@UNBOUNDED
@pytest.mark.parametrize("opponent", ["random", "zero"])
def test_check_env_other_opponents(opponent: str) -> None:
    check_env(gymnasium.make(IDS[1], opponent=opponent, alive_flags=True).unwrapped, skip_render_check=True)


# ---------------------------------------------------------------------- actions
@pytest.mark.parametrize("bad", [np.zeros((3,)), np.zeros((2, 2)), np.zeros((3, 2, 1)), np.zeros((4, 2))])
def test_wrong_action_shape_raises(bad: NDArray[np.float64]) -> None:
    env = ODGTeamEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        env.step(bad)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises(value: float) -> None:
    env = ODGTeamEnv(team="attacker")
    env.reset(seed=0)
    a = np.zeros((3, 2))
    a[1, 0] = value
    with pytest.raises(ValueError, match="finite"):
        env.step(a)


def test_non_numeric_action_raises_type_error() -> None:
    env = ODGTeamEnv()
    env.reset(seed=0)
    with pytest.raises(TypeError, match=r"real numbers.*defender_0"):
        env.step([["a", "b"]] * 3)


@pytest.mark.parametrize(
    ("action", "agent"),
    [
        (np.zeros((3, 2), dtype=bool), "defender_0"),
        (np.zeros((3, 2), dtype=complex), "defender_0"),
        (np.zeros((3, 2), dtype=object), "defender_0"),
        ([[0.0, 0.0], [0.0, 0.0], [0.0, "1"]], "defender_2"),
        ([[0.0, 0.0], [None, 0.0], [0.0, 0.0]], "defender_1"),
        ([[0.0, 0.0], [0.0, 0.0], [0.0, 1j]], "defender_2"),
    ],
)
def test_bools_strings_complex_and_objects_are_refused_naming_the_agent(action: Any, agent: str) -> None:
    env = ODGTeamEnv()
    env.reset(seed=0)
    with pytest.raises(TypeError, match=agent) as err:
        env.step(action)
    assert err.value.__cause__ is None and err.value.__context__ is None  # one error, no chain


@pytest.mark.parametrize("seed", [1.5, [0], "0", True, np.float64(2.0)])
def test_seeds_other_than_ints_or_none_are_a_type_error_naming_seed(seed: Any) -> None:
    env = ODGTeamEnv()
    with pytest.raises(TypeError, match="seed"):
        env.reset(seed=seed)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    obs_np, _ = env.reset(seed=np.int64(5))
    obs_int, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs_np, obs_int)


def test_step_before_reset_or_after_the_end_raises() -> None:
    env = ODGTeamEnv(max_cycles=2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((3, 2)))
    env.reset(seed=0)
    for _ in range(2):
        *_, te, tr, _ = env.step(np.zeros((3, 2)))
    assert te or tr
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((3, 2)))


# ---------------------------------------------------------------------- opponents
def test_opponent_policy_object_is_called_on_its_team_and_drives_it() -> None:
    still = RecordingPolicy(3)
    env = ODGTeamEnv(team="defender", opponent=still, preset="4v3")
    env.reset(seed=3)
    start = env.world.positions[4:].copy()
    for _ in range(3):
        env.step(np.zeros((4, 2)))
    assert still.shapes == [(1, 3, env.config.obs_dim)] * 3
    assert still.seeds and isinstance(still.seeds[0], int)  # reseeded from reset(seed)
    # Zero force from rest: the attackers have not moved (the defenders are pushing no one either).
    np.testing.assert_allclose(env.world.positions[4:], start)
    moving = ODGTeamEnv(team="defender", opponent=RecordingPolicy(3, (1.0, 0.0)), preset="4v3")
    moving.reset(seed=3)
    moving.step(np.zeros((4, 2)))
    assert (moving.world.positions[4:, 0] > start[:, 0]).all()


def test_bad_opponent_output_raises() -> None:
    env = ODGTeamEnv(team="attacker", opponent=RecordingPolicy(2))  # defenders: 3, not 2
    env.reset(seed=0)
    with pytest.raises(ValueError, match="opponent policy"):
        env.step(np.zeros((3, 2)))


@pytest.mark.parametrize("opponent", ["scripted", "random"])
@pytest.mark.parametrize("team", ["defender", "attacker"])
def test_same_seed_same_episodes(team: str, opponent: str) -> None:
    a = rollout(ODGTeamEnv(team=team, opponent=opponent), seed=11)
    b = rollout(ODGTeamEnv(team=team, opponent=opponent), seed=11)
    c = rollout(ODGTeamEnv(team=team, opponent=opponent), seed=12)
    assert same(a, b)
    assert not same(a, c)
    env = ODGTeamEnv(team=team, opponent=opponent)
    rollout(env, seed=99)  # a used env reseeded gives the same episodes again
    assert same(rollout(env, seed=11), a)


def test_random_opponent_depends_on_the_seed_only_through_reset() -> None:
    """Two envs, same world seed, differently seeded random opponents would diverge: they do not."""
    env_a, env_b = ODGTeamEnv(opponent="random"), ODGTeamEnv(opponent="random")
    env_b.opponent.act(np.zeros((5, 3, 14), np.float32))  # advance b's opponent stream before reset
    assert same(rollout(env_a, seed=5), rollout(env_b, seed=5))


# ---------------------------------------------------------------------- rewards, observations, ends
@pytest.mark.parametrize("crash_mode", ["freeze", "continue"])
@pytest.mark.parametrize("team", ["defender", "attacker"])
def test_team_reward_is_mean_over_agents_that_acted_matching_the_parallel_env(
    team: str, crash_mode: str
) -> None:
    """Cross-check against the PettingZoo env driven with the same actions."""
    config = ODGConfig(n_defenders=3, n_attackers=4, crash_mode=crash_mode)  # type: ignore[arg-type]
    env = ODGTeamEnv(team=team, config=config)
    par = parallel_env(config=config)
    mine = [a for a in config.agent_names if a.startswith(team)]
    theirs = [a for a in config.agent_names if not a.startswith(team)]
    opponent = HeadForTargetAttackers(config) if team == "defender" else InterceptDefenders(config)
    rng = np.random.default_rng(1)
    checked = 0
    for episode in range(4):
        obs, _ = env.reset(seed=20 + episode)
        pobs, _ = par.reset(seed=20 + episode)
        done = False
        while not done:
            np.testing.assert_array_equal(obs[[mine.index(a) for a in mine if a in par.agents]],
                                          np.stack([pobs[a] for a in mine if a in par.agents]))  # fmt: skip
            action = rng.uniform(-1, 1, (len(mine), 2))
            opp_obs = env.sim.observe()[:, [config.agent_names.index(a) for a in theirs]]
            opp_act = opponent.act(opp_obs)[0]
            acts = {a: action[i] for i, a in enumerate(mine) if a in par.agents}
            acts |= {a: opp_act[i] for i, a in enumerate(theirs) if a in par.agents}
            obs, reward, te, tr, _ = env.step(action)
            pobs, prew, *_ = par.step(acts)
            acted = [a for a in mine if a in prew]
            expected = np.mean([prew[a] for a in acted]) if acted else 0.0
            assert reward == pytest.approx(expected, abs=1e-9)
            if team == "defender" and acted:
                assert reward == pytest.approx(prew[acted[0]], abs=1e-9)  # eq. (7): one shared value
            done = te or tr
            assert done == (not par.agents)
            checked += 1
    assert checked > 10


def test_frozen_agent_rows_keep_their_last_observation() -> None:
    froze = 0
    for seed in range(20):
        env = ODGTeamEnv(team="attacker", max_cycles=40)
        env.reset(seed=seed)
        rows: list[NDArray[np.float32]] = []
        alive: list[NDArray[np.bool_]] = []
        done = False
        while not done:
            obs, _, te, tr, info = env.step(np.zeros((3, 2)))
            rows.append(obs)
            alive.append(info["alive"])
            done = te or tr
        for i in range(3):
            dead = [t for t, a in enumerate(alive) if not a[i]]
            if dead and dead[0] + 1 < len(rows):
                froze += 1
                for t in dead[1:]:
                    np.testing.assert_array_equal(rows[t][i], rows[dead[0]][i])
                alive_mate = [j for j in range(3) if alive[-1][j]]
                if alive_mate:  # a live teammate's row does change
                    j = alive_mate[0]
                    assert not np.array_equal(rows[-1][j], rows[dead[0]][j])
    assert froze > 0


def test_episode_end_termination_and_truncation() -> None:
    # Nobody moves: nothing can happen, the episode is truncated at max_cycles.
    env = ODGTeamEnv(team="defender", opponent="zero", max_cycles=5)
    env.reset(seed=0)
    ends = [env.step(np.zeros((3, 2)))[2:] for _ in range(5)]
    assert [te for te, _, _ in ends] == [False] * 5
    assert [tr for _, tr, _ in ends] == [False] * 4 + [True]
    assert ends[-1][2]["outcome"] == "timeout"
    # Scripted attackers against motionless defenders hit the target: a termination.
    env = ODGTeamEnv(team="defender", opponent="scripted")
    env.reset(seed=0)
    te = tr = False
    while not (te or tr):
        _, reward, te, tr, info = env.step(np.zeros((3, 2)))
    assert te and not tr and info["outcome"] == "attackers_win"
    assert reward < -env.config.defender_target_penalty + 1.0  # the -5 of the hit is in it
    assert info["hit_target"].shape == (3,) and not info["hit_target"].any()  # defenders never hit it


def test_info_contents() -> None:
    env = ODGTeamEnv(team="attacker", preset="3v5")
    _, info = env.reset(seed=0)
    assert info["outcome"] == "running" and info["step"] == 0
    assert info["alive"].shape == (5,) and info["alive"].all()
    assert info["opponent_alive"].shape == (3,)
    _, _, _, _, info = env.step(np.zeros((5, 2)))
    assert info["step"] == 1
    assert set(info) == {
        "outcome",
        "step",
        "alive",
        "opponent_alive",
        "crashed",
        "hit_target",
        "agent_rewards",
    }
    assert info["crashed"].dtype == bool and info["agent_rewards"].shape == (5,)


def test_render_rgb_array() -> None:
    pytest.importorskip("pygame")
    env = gymnasium.make(IDS[0], render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.dtype == np.uint8
    env.close()


# ---------------------------------------------------------------------- shared with the other shells
def test_opponent_takes_every_policy_spec_through_the_one_resolver() -> None:
    import sys
    import types

    mod = types.ModuleType("opponents_for_gym_test")
    mod.zero = lambda config, team: odg_env.ZeroPolicy(config, team)  # type: ignore[attr-defined]
    sys.modules[mod.__name__] = mod
    try:
        env = ODGTeamEnv(team="defender", opponent="opponents_for_gym_test:zero")
        assert isinstance(env.opponent, odg_env.ZeroPolicy) and env.opponent.team == "attacker"
    finally:
        del sys.modules[mod.__name__]
    assert isinstance(ODGTeamEnv(team="attacker", opponent="scripted").opponent, InterceptDefenders)
    with pytest.raises(ValueError, match=r"opponent must be one of .*'clever'"):
        ODGTeamEnv(opponent="clever")
    with pytest.raises(ValueError, match="opponent 'no_such_module:x'"):
        ODGTeamEnv(opponent="no_such_module:x")


def test_opponent_is_reseeded_by_the_documented_derivation() -> None:
    """``reset(seed)`` reseeds the opponent with ``opponent_seed(seed)``, a stream apart from the world's."""
    from odg_env.envs._common import opponent_seed

    env = ODGTeamEnv(opponent="random")
    env.reset(seed=5)
    want = np.random.default_rng(opponent_seed(5)).uniform(-1.0, 1.0, size=(2, 3, 2))
    got = env.opponent.act(np.zeros((2, 3, env.config.obs_dim), np.float32))
    np.testing.assert_array_equal(got, want.astype(np.float32))
    assert opponent_seed(5) != opponent_seed(6) and opponent_seed(None) is None
    assert opponent_seed([5]) == opponent_seed(5)


def test_every_env_declares_the_one_tuple_of_render_modes() -> None:
    from odg_env.render.renderer import RENDER_MODES

    envs = [parallel_env(), ODGTeamEnv(), odg_env.ODGTeamVectorEnv(2)]
    for env in envs:
        assert env.metadata["render_modes"] == list(RENDER_MODES)
        with pytest.raises(ValueError, match="render_mode must be one of"):
            type(env)(render_mode="ascii")
