"""The SB3 VecEnv adapter over the native vector env, against SB3's DummyVecEnv over scalar envs."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pytest

from odg_env.envs.team_vector import ODGTeamVectorEnv

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor, VecNormalize

from odg_baselines.vec_env import ODGVecEnv, make_sb3_vec_env

ENV_ID = {"defender": "odg_env/ODG-Defense-v0", "attacker": "odg_env/ODG-Attack-v0"}


def dummy_vec_env(team: str, n: int, **kwargs: Any) -> DummyVecEnv:
    return DummyVecEnv([lambda: gymnasium.make(ENV_ID[team], **kwargs) for _ in range(n)])


@pytest.mark.parametrize("team", ["defender", "attacker"])
def test_trajectories_equal_dummy_vec_env_over_scalar_envs(team: str) -> None:
    """Same seeds, same actions: the same observations, rewards, dones, terminal observations and infos,
    over several episodes (wins, crashes and timeouts) of every sub-env."""
    n, kwargs = 5, {"preset": "3v4", "max_cycles": 9}
    ours = make_sb3_vec_env(ENV_ID[team], num_envs=n, **kwargs)
    ref = dummy_vec_env(team, n, **kwargs)
    assert isinstance(ours, VecEnv)
    assert ours.observation_space == ref.observation_space and ours.action_space == ref.action_space
    for vec in (ours, ref):
        vec.seed(7)
    obs, ref_obs = ours.reset(), ref.reset()
    np.testing.assert_array_equal(obs, ref_obs)
    rng = np.random.default_rng(0)
    n_done = {"TimeLimit.truncated": 0, "terminated": 0}
    for t in range(40):
        actions = rng.uniform(-1, 1, (n, *ours.action_space.shape)).astype(np.float32)
        obs, rew, done, infos = ours.step(actions)
        ref_obs, ref_rew, ref_done, ref_infos = ref.step(actions)
        where = f"step {t}"
        np.testing.assert_allclose(obs, ref_obs, atol=1e-6, err_msg=where)
        np.testing.assert_allclose(rew, ref_rew, atol=1e-5, err_msg=where)
        np.testing.assert_array_equal(done, ref_done, err_msg=where)
        assert rew.dtype == np.float32 and done.dtype == bool
        for k in range(n):
            info, ref_info = infos[k], ref_infos[k]
            assert info["outcome"] == ref_info["outcome"] and info["step"] == ref_info["step"], where
            np.testing.assert_array_equal(info["alive"], ref_info["alive"], err_msg=where)
            np.testing.assert_allclose(info["agent_rewards"], ref_info["agent_rewards"], atol=1e-9)
            if done[k]:
                np.testing.assert_allclose(
                    info["terminal_observation"], ref_info["terminal_observation"], atol=1e-6
                )
                assert info["TimeLimit.truncated"] == ref_info["TimeLimit.truncated"], where
                n_done["TimeLimit.truncated" if info["TimeLimit.truncated"] else "terminated"] += 1
                assert ours.reset_infos[k]["step"] == ref.reset_infos[k]["step"] == 0
                np.testing.assert_array_equal(ours.reset_infos[k]["alive"], ref.reset_infos[k]["alive"])
            else:
                assert "terminal_observation" not in info
    assert n_done["TimeLimit.truncated"] > 0 and n_done["terminated"] > 0  # both kinds of episode end


def test_sb3_wrappers_and_a_short_ppo_learn() -> None:
    venv = VecNormalize(VecMonitor(make_sb3_vec_env(num_envs=8, seed=0, max_cycles=10)))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    assert len(model.ep_info_buffer) > 0  # VecMonitor saw whole episodes through the adapter
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (8, 3, 2)
    venv.close()


def test_attributes_and_methods_act_on_the_native_env() -> None:
    vec = make_sb3_vec_env(num_envs=3, seed=1)
    assert vec.get_attr("n_team") == [3, 3, 3] and vec.get_attr("render_mode", [0]) == [None]
    vec.set_attr("_probe", 5)
    assert vec.venv._probe == 5  # type: ignore[attr-defined]
    assert vec.env_method("close", indices=[1, 2]) == [None, None]
    assert vec.env_is_wrapped(gymnasium.Wrapper) == [False] * 3
    assert vec.seed(4) == [4, 5, 6]
    vec.reset()
    np.testing.assert_array_equal(vec.venv.sim.steps, 0)
    vec.close()


def test_bad_native_envs_are_refused() -> None:
    with pytest.raises(TypeError, match="ODGTeamVectorEnv"):
        ODGVecEnv(gymnasium.make("odg_env/ODG-Defense-v0"))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="SAME_STEP"):
        ODGVecEnv(ODGTeamVectorEnv(num_envs=2))
    with pytest.raises(ValueError, match="autoreset_mode"):
        ODGTeamVectorEnv(num_envs=2, autoreset_mode="sometimes")


def test_same_step_autoreset_plays_the_same_episodes_as_next_step() -> None:
    """The native env's SAME_STEP mode: each episode as in NEXT_STEP, one step earlier reset."""
    n, kwargs = 4, {"max_cycles": 6, "preset": "3v3", "opponent": "zero"}
    same = ODGTeamVectorEnv(num_envs=n, autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP, **kwargs)
    nxt = ODGTeamVectorEnv(num_envs=n, **kwargs)
    assert same.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    same.reset(seed=3)
    obs_n, _ = nxt.reset(seed=3)
    zeros = np.zeros((n, 3, 2), np.float32)
    for _ in range(6):  # nobody moves: every sub-env ends by timeout at step 6
        obs_s, rew_s, te_s, tr_s, info_s = same.step(zeros)
        obs_n, rew_n, te_n, tr_n, _ = nxt.step(zeros)
        np.testing.assert_array_equal(rew_s, rew_n)
        np.testing.assert_array_equal(te_s | tr_s, te_n | tr_n)
    assert tr_s.all() and info_s["_final_obs"].all()
    np.testing.assert_array_equal(np.stack(list(info_s["final_obs"])), obs_n)
    assert [i["outcome"] for i in info_s["final_info"]] == ["timeout"] * n
    assert (info_s["step"] == 0).all() and list(info_s["outcome"]) == ["running"] * n
    obs_n, *_ = nxt.step(zeros)  # NEXT_STEP resets now: the first observations SAME_STEP returned
    np.testing.assert_array_equal(obs_s, obs_n)
