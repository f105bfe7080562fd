"""The native batched ``VectorEnv``: spaces, autoreset, and parity with scalar envs."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space

from odg_env import ODGTeamEnv, ODGTeamVectorEnv
from odg_env.envs.registration import ENV_IDS

IDS = list(ENV_IDS)


def make_vec(env_id: str, num_envs: int, **kwargs: Any) -> ODGTeamVectorEnv:
    env = gymnasium.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(env, ODGTeamVectorEnv)
    return env


def test_make_vec_returns_the_native_vector_env() -> None:
    env = make_vec(IDS[0], 6, n_defenders=4, crash_mode="continue")
    assert env.num_envs == 6 and env.sim.num_worlds == 6  # one batched simulator, no sub-env copies
    assert env.config.n_defenders == 4 and env.config.crash_mode == "continue"
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.single_observation_space == gymnasium.spaces.Box(-np.inf, np.inf, (4, 16), np.float32)
    assert env.single_action_space == gymnasium.spaces.Box(-1.0, 1.0, (4, 2), np.float32)
    assert env.observation_space == batch_space(env.single_observation_space, 6)
    assert env.action_space == batch_space(env.single_action_space, 6)
    obs, info = env.reset(seed=0)
    assert obs.shape == (6, 4, 16) and obs.dtype == np.float32
    assert obs in env.observation_space
    assert info["outcome"].tolist() == ["running"] * 6 and info["_outcome"].all()
    attack = make_vec(IDS[1], 2, preset="3v5")
    assert attack.team == "attacker" and attack.action_space.shape == (2, 5, 2)
    # Without a vectorization mode the vector entry point is the default.
    assert isinstance(gymnasium.make_vec(IDS[1], num_envs=2), ODGTeamVectorEnv)


def test_unknown_keyword_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'n_defendrs'"):
        make_vec(IDS[0], 2, n_defendrs=2)


def test_non_real_actions_are_a_type_error_naming_the_agent_and_sub_env() -> None:
    envs = make_vec(IDS[0], 2)
    envs.reset(seed=0)
    bad = np.zeros((2, 3, 2), dtype=object)
    bad[1, 2, 0] = "x"
    with pytest.raises(TypeError, match="agent 2 in sub-env 1"):
        envs.step(bad)
    with pytest.raises(TypeError, match="real numbers"):
        envs.step(np.zeros((2, 3, 2), dtype=bool))


@pytest.mark.parametrize(
    "kwargs, match",
    [({"opponent": "smart"}, "smart"), ({"num_envs": 0}, "num_envs")],
)
def test_bad_keywords_raise_value_error(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ODGTeamVectorEnv(**kwargs)


def test_bad_actions_raise() -> None:
    env = ODGTeamVectorEnv(num_envs=3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((3, 3, 2)))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 3, 2\)"):
        env.step(np.zeros((3, 2)))
    bad = np.zeros((3, 3, 2))
    bad[2, 1, 1] = np.nan
    with pytest.raises(ValueError, match="agent 1 in sub-env 2"):
        env.step(bad)
    with pytest.raises(TypeError, match="seed"):
        env.reset(seed=1.5)  # type: ignore[arg-type]


def run_parity(team: str, seeds: int | list[int], num_envs: int, steps: int, **kwargs: Any) -> int:
    """Step a vector env and ``num_envs`` scalar envs with the same actions; return episodes compared."""
    vec = ODGTeamVectorEnv(num_envs=num_envs, team=team, **kwargs)
    scalars = [ODGTeamEnv(team=team, **kwargs) for _ in range(num_envs)]
    per_env = [seeds + k for k in range(num_envs)] if isinstance(seeds, int) else seeds
    vobs, _ = vec.reset(seed=seeds)
    sobs = [env.reset(seed=s)[0] for env, s in zip(scalars, per_env, strict=True)]
    np.testing.assert_array_equal(vobs, np.stack(sobs))
    rng = np.random.default_rng(7)
    pending = np.zeros(num_envs, dtype=bool)  # scalar env k must be reset before its next step
    episodes = 0
    for t in range(steps):
        actions = rng.uniform(-1, 1, vec.action_space.shape)
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(actions)
        for k, env in enumerate(scalars):
            if pending[k]:  # NEXT_STEP autoreset: the vector env resets this sub-env now
                o, r, te, tr = env.reset()[0], 0.0, False, False
                pending[k] = False
            else:
                o, r, te, tr, info = env.step(actions[k])
                pending[k] = te or tr
                episodes += pending[k]
                assert vinfo["outcome"][k] == info["outcome"], (t, k)
                np.testing.assert_array_equal(vinfo["alive"][k], info["alive"])
            np.testing.assert_array_equal(vobs[k], o, err_msg=f"step {t}, sub-env {k}")
            assert vrew[k] == r, (t, k)
            assert bool(vterm[k]) == te and bool(vtrunc[k]) == tr, (t, k)
    return episodes


@pytest.mark.parametrize("team", ["defender", "attacker"])
@pytest.mark.parametrize("kwargs", [{}, {"preset": "3v5", "crash_mode": "continue"}, {"preset": "4v3"}])
def test_same_trajectories_as_scalar_envs(team: str, kwargs: dict[str, Any]) -> None:
    episodes = run_parity(team, seeds=100, num_envs=4, steps=70, **kwargs)
    assert episodes >= 8  # several episodes per sub-env, so the autoreset is compared too


def test_same_trajectories_with_a_seed_list_and_max_cycles() -> None:
    assert (
        run_parity("attacker", seeds=[5, 17, 3], num_envs=3, steps=40, max_cycles=6, alive_flags=True) >= 12
    )


def test_same_trajectories_as_gymnasium_sync_vector_env() -> None:
    """Gymnasium's own NEXT_STEP autoreset over scalar envs agrees with ours."""
    native = make_vec(IDS[0], 4, preset="3v4")
    sync = gymnasium.make_vec(IDS[0], num_envs=4, vectorization_mode="sync", preset="3v4")
    assert isinstance(sync, SyncVectorEnv)
    assert sync.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    a, _ = native.reset(seed=9)
    b, _ = sync.reset(seed=9)
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(60):
        actions = rng.uniform(-1, 1, native.action_space.shape).astype(np.float32)
        na, nr, nte, ntr, _ = native.step(actions)
        sa, sr, ste, str_, _ = sync.step(actions)
        np.testing.assert_array_equal(na, sa)
        np.testing.assert_array_equal(nr, sr)
        np.testing.assert_array_equal(nte, ste)
        np.testing.assert_array_equal(ntr, str_)
        ended += int((nte | ntr).sum())
    assert ended >= 8


def test_autoreset_step_returns_a_fresh_episode_and_ignores_the_action() -> None:
    env = ODGTeamVectorEnv(num_envs=2, opponent="zero", max_cycles=3)
    env.reset(seed=0)
    for _ in range(3):
        obs, rew, term, trunc, info = env.step(np.zeros((2, 3, 2)))
    assert trunc.all() and not term.any()
    fresh = ODGTeamEnv(opponent="zero", max_cycles=3)
    fresh.reset(seed=0)
    for _ in range(3):
        fresh.step(np.zeros((3, 2)))
    expected, _ = fresh.reset()  # the next episode of sub-env 0
    obs, rew, term, trunc, info = env.step(np.ones((2, 3, 2)))  # ignored
    np.testing.assert_array_equal(obs[0], expected)
    assert (rew == 0).all() and not term.any() and not trunc.any()
    assert (info["step"] == 0).all() and info["outcome"].tolist() == ["running"] * 2
    assert (obs[:, :, 2:4] == 0).all()  # at rest: the ones-action did not move anyone


def test_opponent_is_called_once_per_step_on_the_whole_batch() -> None:
    calls: list[tuple[int, ...]] = []

    class Still:
        def act(self, obs: np.ndarray) -> np.ndarray:
            calls.append(obs.shape)
            return np.zeros((obs.shape[0], 3, 2), np.float32)

    env = ODGTeamVectorEnv(num_envs=5, opponent=Still())
    env.reset(seed=1)
    for _ in range(4):
        env.step(np.zeros((5, 3, 2)))
    assert calls == [(5, 3, 14)] * 4


def test_seeded_reset_is_deterministic_and_seeds_differ() -> None:
    env = ODGTeamVectorEnv(num_envs=3, opponent="random")
    a, _ = env.reset(seed=3)
    steps_a = [env.step(np.zeros((3, 3, 2)))[0] for _ in range(5)]
    b, _ = env.reset(seed=3)
    steps_b = [env.step(np.zeros((3, 3, 2)))[0] for _ in range(5)]
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(np.stack(steps_a), np.stack(steps_b))
    c, _ = env.reset(seed=4)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(a[1], c[0])  # sub-env k is seeded with seed + k


def test_render_rgb_array_one_frame_per_sub_env() -> None:
    pytest.importorskip("pygame")
    env = make_vec(IDS[1], 3, render_mode="rgb_array")
    env.reset(seed=0)
    frames = env.render()
    assert frames is not None and len(frames) == 3
    assert all(f.ndim == 3 and f.dtype == np.uint8 for f in frames)
    env.close()


def test_gymnasium_vector_wrappers_work_on_it() -> None:
    from gymnasium.wrappers.vector import ClipAction, RecordEpisodeStatistics

    env = RecordEpisodeStatistics(ClipAction(make_vec(IDS[0], 4)))
    env.reset(seed=0)
    returns = np.zeros(4)
    recorded = 0
    for _ in range(40):
        _, rew, term, trunc, info = env.step(np.full((4, 3, 2), 2.0, np.float32))  # clipped to 1
        returns += rew
        if "episode" in info:
            done = info["_episode"]
            np.testing.assert_allclose(info["episode"]["r"][done], returns[done], rtol=1e-5)
            recorded += int(done.sum())
        returns[term | trunc] = 0.0
    assert recorded >= 4


def test_world_is_a_property_with_one_view_per_sub_env() -> None:
    """``envs.world[k]`` is what ``world`` of a scalar env seeded ``seed + k`` shows."""
    envs = ODGTeamVectorEnv(num_envs=3, team="attacker")
    envs.reset(seed=4)
    envs.step(np.zeros((3, 3, 2), np.float32))
    views = envs.world
    assert isinstance(views, tuple) and len(views) == 3
    for k, view in enumerate(views):
        scalar = ODGTeamEnv(team="attacker")
        scalar.reset(seed=4 + k)
        scalar.step(np.zeros((3, 2), np.float32))
        np.testing.assert_array_equal(view.positions, scalar.world.positions)
        np.testing.assert_array_equal(view.alive, scalar.world.alive)
        assert view.step == scalar.world.step == 1
    assert not views[0].positions.flags.writeable


# ---------------------------------------------------------------------- the torch backend
def _host(x: Any) -> np.ndarray:
    return x.detach().cpu().numpy() if not isinstance(x, np.ndarray) else x


@pytest.mark.torch
@pytest.mark.parametrize("team", ["defender", "attacker"])
@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"preset": "3v5", "crash_mode": "continue", "opponent": "zero"},
        {"preset": "4v3", "max_cycles": 12},
    ],
)
def test_torch_backend_gives_the_numpy_trajectories(team: str, kwargs: dict[str, Any]) -> None:
    """float64 on the CPU: every sub-env's observations and rewards to 1e-9, flags and infos exactly."""
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    ref = ODGTeamVectorEnv(num_envs=4, team=team, **kwargs)
    dev = make_vec(
        IDS[0] if team == "defender" else IDS[1], 4, backend="torch", device="cpu", dtype="float64", **kwargs
    )
    assert dev.sim.backend.name == "torch" and dev.sim.backend.float_dtype == torch.float64
    o_ref, _ = ref.reset(seed=11)
    o_dev, _ = dev.reset(seed=11)
    assert isinstance(o_dev, torch.Tensor) and o_dev.dtype == torch.float32 and o_dev.device.type == "cpu"
    np.testing.assert_array_equal(_host(o_dev), o_ref)
    rng = np.random.default_rng(3)
    episodes = 0
    for t in range(80):
        actions = rng.uniform(-1, 1, ref.action_space.shape)
        # tensors in (float32 and float64) and numpy in
        given = torch.from_numpy(actions) if t % 3 == 0 else actions if t % 3 == 1 else actions.tolist()
        out_ref = ref.step(actions)
        out_dev = dev.step(given)
        obs, rew, term, trunc, info = out_dev
        for x, dtype in ((obs, torch.float32), (rew, torch.float64), (term, torch.bool), (trunc, torch.bool)):
            assert isinstance(x, torch.Tensor) and x.dtype == dtype and x.device.type == "cpu"
        np.testing.assert_allclose(_host(obs), out_ref[0], rtol=0, atol=1e-9, err_msg=f"step {t}")
        np.testing.assert_allclose(_host(rew), out_ref[1], rtol=0, atol=1e-9, err_msg=f"step {t}")
        np.testing.assert_array_equal(_host(term), out_ref[2])
        np.testing.assert_array_equal(_host(trunc), out_ref[3])
        assert set(info) == set(out_ref[4])
        for key, value in out_ref[4].items():
            if key == "agent_rewards":
                np.testing.assert_allclose(_host(info[key]), value, rtol=0, atol=1e-9)
            else:
                np.testing.assert_array_equal(_host(info[key]), value, err_msg=key)
        episodes += int(out_ref[2].sum() + out_ref[3].sum())
    assert episodes >= 4  # the autoreset is compared too


@pytest.mark.torch
def test_torch_backend_float32_and_bad_backend_device_dtype() -> None:
    torch = pytest.importorskip("torch")
    env = ODGTeamVectorEnv(num_envs=2, backend="torch", dtype="float32")
    env.reset(seed=0)
    _, rew, *_ = env.step(torch.zeros((2, 3, 2)))
    assert rew.dtype == torch.float32
    with pytest.raises(ValueError, match="backend"):
        ODGTeamVectorEnv(num_envs=2, backend="jax")
    with pytest.raises(ValueError, match="dtype"):
        ODGTeamVectorEnv(num_envs=2, backend="torch", dtype="float16")
    with pytest.raises(ValueError, match="CPU only"):
        ODGTeamVectorEnv(num_envs=2, device="cuda")  # the numpy backend
    with pytest.raises(ValueError, match="device"):
        ODGTeamVectorEnv(num_envs=2, backend="torch", device="tpu:x")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match=r"device='cuda'.*CUDA"):
            make_vec(IDS[0], 2, backend="torch", device="cuda")


@pytest.mark.torch
def test_torch_backend_checks_tensor_actions_like_numpy() -> None:
    torch = pytest.importorskip("torch")
    env = ODGTeamVectorEnv(num_envs=3, backend="torch")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 3, 2\)"):
        env.step(torch.zeros((3, 2)))
    bad = torch.zeros((3, 3, 2))
    bad[2, 1, 1] = float("nan")
    with pytest.raises(ValueError, match="agent 1 in sub-env 2"):
        env.step(bad)
    with pytest.raises(TypeError, match="real"):
        env.step(torch.zeros((3, 3, 2), dtype=torch.complex64))
    env.step(torch.zeros((3, 3, 2), dtype=torch.int64))  # integers are numbers
    bad64 = torch.zeros((3, 3, 2), dtype=torch.float64)
    bad64[0, 0, 0], bad64[2, 1, 1] = 1e308, float("nan")  # a huge finite action before the NaN
    for given in (bad64, bad64.numpy()):
        with pytest.raises(ValueError, match="agent 1 in sub-env 2"):
            env.step(given)


@pytest.mark.torch
def test_torch_backend_defaults_to_float32_and_clips_huge_float64_actions() -> None:
    """float32 by default; a finite float64 action beyond float32's range (host or tensor, learner or
    tensor opponent) is clipped like any large action: the same step as actions of 1."""
    torch = pytest.importorskip("torch")

    class Huge:
        accepts_tensors = True

        def __init__(self, value: float) -> None:
            self.value = value

        def act(self, obs: Any) -> Any:
            return torch.full((obs.shape[0], 3, 2), self.value, dtype=torch.float64, device=obs.device)

    for given in (np.full((3, 3, 2), 1e308), torch.full((3, 3, 2), 1e308, dtype=torch.float64)):
        env = ODGTeamVectorEnv(num_envs=3, backend="torch", opponent=Huge(-1e308))
        ref = ODGTeamVectorEnv(num_envs=3, backend="torch", opponent=Huge(-1.0))
        assert env.sim.backend.float_dtype == torch.float32
        env.reset(seed=4)
        ref.reset(seed=4)
        got, want = env.step(given), ref.step(np.ones((3, 3, 2)))
        for a, b in zip(got[:4], want[:4], strict=True):
            assert torch.equal(a, b)
        assert not torch.equal(got[0], env.reset(seed=4)[0])  # the step moved the agents


@pytest.mark.torch
def test_opponent_gets_host_numpy_unless_it_accepts_tensors() -> None:
    torch = pytest.importorskip("torch")
    seen: list[type] = []

    class NumpyStill:
        def act(self, obs: Any) -> np.ndarray:
            seen.append(type(obs))
            return np.zeros((obs.shape[0], 3, 2), np.float32)

    class TensorStill:
        accepts_tensors = True

        def act(self, obs: Any) -> Any:
            seen.append(type(obs))
            return torch.zeros((obs.shape[0], 3, 2), device=obs.device)

    outs = []
    for opponent in (NumpyStill(), TensorStill()):
        env = ODGTeamVectorEnv(num_envs=2, opponent=opponent, backend="torch")
        env.reset(seed=5)
        outs.append(env.step(torch.zeros((2, 3, 2)))[0])
    assert seen == [np.ndarray, torch.Tensor]
    torch.testing.assert_close(outs[0], outs[1], rtol=0, atol=0)
    # on the numpy backend the declaration changes nothing: numpy in, numpy out
    env = ODGTeamVectorEnv(num_envs=2, opponent=NumpyStill())
    assert not env.opponent_on_device

    class Broken(TensorStill):
        def act(self, obs: Any) -> Any:
            return torch.full((obs.shape[0], 3, 2), float("inf"))

    env = ODGTeamVectorEnv(num_envs=2, opponent=Broken(), backend="torch")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="opponent policy returned non-finite"):
        env.step(torch.zeros((2, 3, 2)))


@pytest.mark.torch
def test_cuda_backend_returns_tensors_on_the_gpu() -> None:
    torch = pytest.importorskip("torch")
    if not torch.cuda.is_available():
        pytest.skip("needs CUDA")
    ref = ODGTeamVectorEnv(num_envs=8, opponent="zero")
    env = make_vec(IDS[0], 8, opponent="zero", backend="torch", device="cuda", dtype="float64")
    o_ref, _ = ref.reset(seed=2)
    obs, _ = env.reset(seed=2)
    assert obs.device.type == "cuda"
    np.testing.assert_allclose(_host(obs), o_ref, atol=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(30):
        actions = rng.uniform(-1, 1, ref.action_space.shape)
        out_ref = ref.step(actions)
        obs, rew, term, trunc, info = env.step(torch.as_tensor(actions, device="cuda"))
        assert all(x.device.type == "cuda" for x in (obs, rew, term, trunc, info["agent_rewards"]))
        np.testing.assert_allclose(_host(obs), out_ref[0], atol=1e-6)
        np.testing.assert_allclose(_host(rew), out_ref[1], atol=1e-6)
        np.testing.assert_array_equal(_host(term), out_ref[2])
