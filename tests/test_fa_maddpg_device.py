"""fa_maddpg with the loop on a torch device (``sim_backend="torch"``), checked on the CPU.

The same code runs on a GPU with ``--device cuda``; on the CPU the torch simulator computes in float64,
so without exploration noise the device loop must give the numpy loop's run bit for bit (same spawns,
same actions, same stored rows, same minibatches), and with noise (drawn on the device) it must be
deterministic and resume exactly.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from fa_maddpg.buffer import DeviceReplayBuffer, ReplayBuffer, insert_step, storage_rule
from fa_maddpg.cli import main
from fa_maddpg.common import checkpoint as ckpt
from fa_maddpg.common.episodes import EpisodeStats
from fa_maddpg.config import TrainConfig
from fa_maddpg.policy import export_policy, load_policy
from fa_maddpg.train import check_device, make_learner, train
from fa_maddpg.trainer import evaluate_run
from odg_env import BatchedODG, ODGConfig
from odg_env.sim import make_backend

pytestmark = pytest.mark.torch
CUDA = torch.cuda.is_available()


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def tiny(tmp_path: Path, name: str = "run", **kw: Any) -> TrainConfig:
    base: dict[str, Any] = dict(
        episodes=12, learning_starts=60, update_every=10, batch_size=32, hidden=16,
        checkpoint_every=4, eval_steps=300, progress=False, out_dir=str(tmp_path / name),
    )  # fmt: skip
    base.update(kw)
    return TrainConfig(**base)


def read_log(cfg: TrainConfig) -> list[dict[str, Any]]:
    with open(f"{cfg.out_dir}/log.jsonl", encoding="utf-8") as f:
        return [json.loads(line) for line in f]


def weights(cfg: TrainConfig) -> list[torch.Tensor]:
    learner = ckpt.load_checkpoint(cfg.out_dir)["learner"]
    return [learner[net][k] for net in ("actors", "critics", "target_actors", "target_critics")
            for k in sorted(learner[net])]  # fmt: skip


def assert_same_weights(a: TrainConfig, b: TrainConfig) -> None:
    for x, y in zip(weights(a), weights(b), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)


def assert_same_run(a: TrainConfig, b: TrainConfig) -> None:
    """The same episodes in both logs (outcome, length, crashes, intercepts, stored rows and updates
    exactly; rewards to 1e-9), the same weights to 1e-6: what two backends can promise, as the loops'
    own arithmetic around the simulator (which computes the same bits on both on the CPU) may round an
    operation differently (torch's and numpy's vectorised math differ by an ulp at times, depending on
    the CPU)."""
    log_a, log_b = read_log(a), read_log(b)
    assert len(log_a) == len(log_b)
    for x, y in zip(log_a, log_b, strict=True):
        assert x.keys() == y.keys()
        for key, value in y.items():
            if isinstance(value, float):
                assert x[key] == pytest.approx(value, rel=0, abs=1e-9), (x["episode"], key)
            else:
                assert x[key] == value, (x["episode"], key)
    for u, v in zip(weights(a), weights(b), strict=True):
        torch.testing.assert_close(u, v, rtol=0, atol=1e-6)


# ---------------------------------------------------------------- the whole loop
@pytest.mark.parametrize(
    "fields",
    [
        {"algorithm": "fa_maddpg"},
        {"algorithm": "fa_maddpg", "num_envs": 3, "strict_crash_transition": True, "seed": 4},
        {"algorithm": "maddpg", "num_envs": 2, "seed": 1},
        {"algorithm": "masked", "num_envs": 3, "actor_reg": 1e-3, "seed": 2},
    ],
    ids=["fa", "fa_strict_3_worlds", "maddpg_2_worlds", "masked_3_worlds"],
)
def test_device_loop_without_noise_is_the_numpy_loop(tmp_path: Path, fields: dict[str, Any]) -> None:
    """float64 torch on the CPU, no exploration noise: the numpy loop's run.

    Every episode the same (outcome, length, crashes, intercepts, stored rows, updates exactly; rewards
    to 1e-9: the loops' own arithmetic may round a sum in another order), the same weights to 1e-6.
    """
    ref = tiny(tmp_path, "numpy", noise_sigma=0.0, **fields)
    dev = tiny(tmp_path, "torch", noise_sigma=0.0, sim_backend="torch", **fields)
    assert ref.loop_backend == "numpy" and dev.loop_backend == "torch"
    s_ref, s_dev = train(ref), train(dev)
    assert len(read_log(dev)) == 12
    assert_same_run(dev, ref)
    for key in ("episodes", "env_steps", "updates", "buffer_size"):
        assert s_dev[key] == s_ref[key], key
    assert s_dev["updates"] > 0


def test_device_loop_with_noise_is_deterministic_and_resumes_exactly(tmp_path: Path) -> None:
    a = tiny(tmp_path, "a", sim_backend="torch", num_envs=2)
    b = tiny(tmp_path, "b", sim_backend="torch", num_envs=2)
    train(a)
    train(b)
    assert read_log(a) == read_log(b)
    assert_same_weights(a, b)
    state = ckpt.load_checkpoint(a.out_dir)
    assert state["noise_rng"]["device"] == "cpu"
    # the noise is the device's own stream: the same spawns as the numpy loop, other trajectories
    numpy_run = tiny(tmp_path, "numpy", num_envs=2)
    train(numpy_run)
    assert read_log(numpy_run) != read_log(a)
    # interrupted (checkpoints at 4 and on the stop at 7) and resumed: the uninterrupted run
    part = tiny(tmp_path, "part", sim_backend="torch", num_envs=2)
    train(part, stop_at_episode=7)
    state = ckpt.load_checkpoint(part.out_dir)
    assert not state["complete"] and state["episode"] >= 7
    assert ckpt.load_checkpoint_arrays(part.out_dir) is not None
    train(part, resume=True)
    assert read_log(part) == read_log(a)
    assert_same_weights(part, a)
    assert ckpt.load_checkpoint_arrays(part.out_dir) is None


def test_a_run_moves_between_the_numpy_and_the_device_loop_on_resume(tmp_path: Path) -> None:
    """sim_backend (like device) may change on resume: the state carries over; without noise and in
    float64 the run is the same one (to the two backends' parity, :func:`assert_same_run`)."""
    full = tiny(tmp_path, "full", noise_sigma=0.0)
    train(full)
    part = tiny(tmp_path, "part", noise_sigma=0.0)
    train(part, stop_at_episode=5)  # numpy loop
    train(part.replace(sim_backend="torch"), resume=True, stop_at_episode=9)  # device loop
    train(part, resume=True)  # numpy again, from a device-loop checkpoint
    assert len(read_log(part)) == 12
    assert_same_run(part, full)


def test_device_run_checkpoint_exports_and_evaluates(tmp_path: Path) -> None:
    cfg = tiny(tmp_path, sim_backend="torch", algorithm="masked")
    train(cfg)
    raw = torch.load(ckpt.open_checkpoint(cfg.out_dir).state_file, map_location="cpu", weights_only=True)
    assert raw["complete"] and all(t.device.type == "cpu" for t in raw["learner"]["actors"].values())
    policy = load_policy(cfg.out_dir, team="attacker")
    assert policy.act(np.zeros((2, 3, 14), np.float32)).shape == (2, 3, 2)
    assert export_policy(cfg.out_dir).exists()
    ev = evaluate_run(cfg.out_dir, steps=100)
    assert ev["steps"] == 100


# ---------------------------------------------------------------- the pieces
def test_actors_give_a_cpu_tensor_the_numpy_bits_and_torch_agrees() -> None:
    learner, _ = make_learner(TrainConfig(hidden=16), 5)
    obs = np.random.default_rng(0).normal(size=(7, 6, 14)).astype(np.float32)
    a_np = learner.act(obs)
    a_t = learner.act(torch.from_numpy(obs))
    assert isinstance(a_t, torch.Tensor) and a_t.dtype == torch.float32
    np.testing.assert_array_equal(a_t.numpy(), a_np)
    with torch.no_grad():  # what a GPU runs
        np.testing.assert_allclose(learner._act_torch(torch.from_numpy(obs)).numpy(), a_np, atol=1e-6)


def test_storage_rules_on_tensors_equal_numpy() -> None:
    rng = np.random.default_rng(1)
    for algorithm in ("fa_maddpg", "maddpg", "masked"):
        for strict in (False, True):
            acted = rng.random((5, 4)) < 0.8
            crashed = acted & (rng.random((5, 4)) < 0.3)
            term = crashed | (rng.random((5, 4)) < 0.1)
            open_ = rng.random(5) < 0.7
            ref = storage_rule(algorithm, open_, acted, crashed, term, strict)
            t = torch.from_numpy
            got = storage_rule(algorithm, t(open_), t(acted), t(crashed), t(term), strict)
            for x, y in zip(got, ref, strict=True):
                assert isinstance(x, torch.Tensor) and x.dtype == torch.bool
                np.testing.assert_array_equal(x.numpy(), y)


@pytest.mark.parametrize("algorithm", ["fa_maddpg", "masked"])
def test_device_buffer_stores_and_samples_the_numpy_buffer_rows(algorithm: str) -> None:
    """Real steps, masked writes, a wrap-around: the same rows, the same minibatches, the same state."""
    cfg = ODGConfig.from_kwargs(preset="3v3", crash_mode="freeze", agent_radius=0.15, canvas=0.8)
    sim = BatchedODG(cfg, num_worlds=4)
    host, dev = (
        ReplayBuffer(90, cfg.n_agents, cfg.obs_dim),
        DeviceReplayBuffer(90, cfg.n_agents, cfg.obs_dim, "cpu"),
    )
    rng = np.random.default_rng(2)
    open_h, open_d = np.ones(4, bool), torch.ones(4, dtype=torch.bool)
    obs = sim.reset(seed=3)
    stored = 0
    for _ in range(60):
        act = rng.uniform(-1, 1, (4, cfg.n_agents, 2)).astype(np.float32)
        res = sim.step(act)
        args = (obs, act, res.rewards, res.obs, res.acted, res.events.crashed, res.terminated)
        rows = insert_step(host, algorithm, open_h, *args)
        open_h = rows.open_next
        open_d = insert_step(
            dev, algorithm, open_d, *(torch.from_numpy(np.asarray(a)) for a in args)
        ).open_next
        stored += int(rows.keep.sum())
        ended = res.outcome != 0
        open_h = open_h | ended
        open_d = open_d | torch.from_numpy(ended)
        obs = sim.reset(mask=ended) if ended.any() else res.obs
    assert stored > 90  # it wrapped
    assert (len(dev), dev.pos) == (len(host), host.pos)
    for f in ReplayBuffer.FIELDS:
        np.testing.assert_array_equal(getattr(dev, f)[:90].numpy(), getattr(host, f), err_msg=f)
    r1, r2 = np.random.default_rng(9), np.random.default_rng(9)
    for x, y in zip(dev.sample(r1, 16), host.sample(r2, 16), strict=True):
        np.testing.assert_array_equal(x.numpy(), y)
    # the checkpoint format is shared: each loads the other's state
    back = ReplayBuffer(90, cfg.n_agents, cfg.obs_dim)
    back.load_state_dict(dev.state_dict())
    again = DeviceReplayBuffer(90, cfg.n_agents, cfg.obs_dim, "cpu")
    again.load_state_dict(host.state_dict())
    np.testing.assert_array_equal(back.obs, host.obs)
    np.testing.assert_array_equal(again.next_obs[:90].numpy(), host.next_obs)
    assert (again.pos, len(again)) == (host.pos, len(host))
    with pytest.raises(ValueError, match="capacity"):
        DeviceReplayBuffer(0, 2, 3, "cpu")
    with pytest.raises(ValueError, match="empty"):
        DeviceReplayBuffer(4, 2, 3, "cpu").sample(r1, 2)


def test_episode_stats_on_the_torch_backend_equal_numpy() -> None:
    rng = np.random.default_rng(4)
    ref, dev = EpisodeStats(3, 6, 3), EpisodeStats(3, 6, 3, make_backend("torch", dtype="float64"))
    for step in range(9):
        rew = rng.normal(size=(3, 6))
        crashed, inter, kept = rng.random((3, 6)) < 0.2, rng.random((3, 6)) < 0.3, rng.random(3) < 0.6
        ref.add(rew, crashed, inter, kept)
        dev.add(*(torch.from_numpy(a) for a in (rew, crashed, inter, kept)))
        if step == 4:
            ended = np.array([True, False, True])
            assert dev.records([0, 2], 1, [1, 3], 10, 2) == ref.records([0, 2], 1, [1, 3], 10, 2)
            ref.reset(ended)
            dev.reset(torch.from_numpy(ended))
    assert [dev.record(w, 5, 2, 20, 3) for w in range(3)] == [ref.record(w, 5, 2, 20, 3) for w in range(3)]
    state = dev.state_dict()
    assert all(isinstance(v, np.ndarray) for v in state.values())
    other = EpisodeStats(3, 6, 3, make_backend("torch", dtype="float64"))
    other.load_state_dict(ref.state_dict())
    assert other.record(1, 5, 2, 20, 3) == ref.record(1, 5, 2, 20, 3)


# ---------------------------------------------------------------- config and command line
def test_sim_backend_and_device_values() -> None:
    assert TrainConfig().loop_backend == "numpy"
    assert TrainConfig(device="cuda:1").loop_backend == "torch"
    assert TrainConfig(device="cuda", sim_backend="numpy").loop_backend == "numpy"
    assert TrainConfig(sim_backend="torch").loop_backend == "torch"
    with pytest.raises(ValueError, match="sim_backend"):
        TrainConfig(sim_backend="jax")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="device"):
        TrainConfig(device="cudax")
    # a config written on a GPU machine still loads anywhere (evaluation, export); only training checks
    assert TrainConfig.from_dict(TrainConfig(device="cuda").to_dict()).device == "cuda"
    assert check_device("cpu") == torch.device("cpu")
    if not CUDA:
        with pytest.raises(ValueError, match=r"device='cuda'.*CUDA"):
            check_device("cuda")


@pytest.mark.skipif(CUDA, reason="checks the message of a machine without CUDA")
def test_cli_device_cuda_without_cuda_is_one_clear_error(tmp_path: Path, capsys: Any) -> None:
    run = tmp_path / "cli"
    with pytest.raises(SystemExit) as exit_:
        main(["train", "--device", "cuda", "--episodes", "2", "--no-progress", "--out-dir", str(run)])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.splitlines() == [
        "fa-maddpg: error: device='cuda' asks for CUDA, but torch.cuda.is_available() is False"
    ]
    assert not run.exists()  # nothing was started


def test_cli_trains_on_the_torch_simulator(tmp_path: Path, capsys: Any) -> None:
    run = tmp_path / "cli"
    base = ["train", "--no-progress", "--out-dir", str(run)]
    assert main([*base, "--sim-backend", "torch", "--episodes", "3", "--learning-starts", "30",
                 "--batch-size", "8", "--hidden", "8", "--env", "max_cycles=10"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["episodes"] == 3
    assert json.loads((run / "config.json").read_text())["sim_backend"] == "torch"
    with pytest.raises(SystemExit) as exit_:
        main([*base, "--sim-backend", "jax"])
    assert exit_.value.code == 2 and "--sim-backend" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main([*base, "--tau", "2"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.startswith("fa-maddpg: error: tau must be in")


# ---------------------------------------------------------------- on a GPU (skipped without CUDA)
@pytest.mark.skipif(not CUDA, reason="needs CUDA")
def test_cuda_loop_trains_checkpoints_on_the_host_and_resumes(tmp_path: Path) -> None:
    full = tiny(tmp_path, "full", device="cuda", num_envs=4)
    assert full.loop_backend == "torch"
    summary = train(full)
    assert summary["episodes"] == 12 and summary["updates"] > 0
    raw = torch.load(ckpt.open_checkpoint(full.out_dir).state_file, map_location="cpu", weights_only=True)
    assert raw["noise_rng"]["device"] == "cuda"
    assert all(t.device.type == "cpu" for t in raw["learner"]["actors"].values())
    part = tiny(tmp_path, "part", device="cuda", num_envs=4)
    train(part, stop_at_episode=6)
    train(part, resume=True)
    assert [r["episode"] for r in read_log(part)] == list(range(1, 13))
    assert load_policy(part.out_dir).act(np.zeros((1, 6, 14), np.float32)).shape == (1, 6, 2)
