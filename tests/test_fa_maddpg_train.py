"""Integration tests of fa_maddpg: training loop, checkpoints, resume, evaluation, CLI, learning."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from fa_maddpg.common import checkpoint as ckpt
from fa_maddpg.common.evaluation import evaluate, mean_ci
from fa_maddpg.common.run_dir import BUFFER
from fa_maddpg.common.seeding import seeds
from fa_maddpg.config import TrainConfig
from fa_maddpg.maddpg import MADDPG, TensorBatch, update
from fa_maddpg.policy import ActorPolicy, export_policy, load_policy
from fa_maddpg.train import make_learner, train
from fa_maddpg.trainer import evaluate_run
from odg_env import BatchedODG, ODGConfig


def tiny(tmp_path, name="run", **kw) -> TrainConfig:
    base = dict(
        episodes=12, learning_starts=60, update_every=10, batch_size=32, hidden=16,
        checkpoint_every=4, eval_steps=300, progress=False, out_dir=str(tmp_path / name),
    )  # fmt: skip
    base.update(kw)
    return TrainConfig(**base)


def read_log(cfg: TrainConfig) -> list[dict]:
    with open(f"{cfg.out_dir}/log.jsonl") as f:
        return [json.loads(line) for line in f]


def params(m: MADDPG) -> list[torch.Tensor]:
    return [
        p.detach().clone()
        for net in (m.actors, m.critics, m.target_actors, m.target_critics)
        for p in net.parameters()
    ]


def learner_of(cfg: TrainConfig) -> MADDPG:
    state = ckpt.load_checkpoint(cfg.out_dir)
    m, _ = make_learner(cfg, 0)
    m.load_state_dict(state["learner"])
    return m


@pytest.mark.parametrize("algorithm", ["fa_maddpg", "maddpg", "masked"])
def test_training_writes_a_complete_run(tmp_path, algorithm):
    cfg = tiny(tmp_path, algorithm=algorithm)
    summary = train(cfg)
    assert summary["episodes"] == 12 and summary["updates"] > 0
    log = read_log(cfg)
    assert [r["episode"] for r in log] == list(range(1, 13))
    assert sum(r["length"] for r in log) == summary["env_steps"]
    # the summary's replay share: the transitions in the buffer (no wrap here) over the environment steps
    assert summary["stored"] == summary["buffer_size"]
    assert summary["stored_fraction"] == pytest.approx(summary["buffer_size"] / summary["env_steps"])
    assert (summary["stored_fraction"] < 1.0) == (algorithm == "fa_maddpg")
    if algorithm == "fa_maddpg":  # stored up to and including the first crash
        assert all(r["stored"] < r["length"] for r in log if r["crashes"]) and any(r["crashes"] for r in log)
        assert all(r["stored"] == r["length"] for r in log if not r["crashes"])
    else:
        assert all(r["stored"] == r["length"] for r in log)
    for r in log:
        assert r["outcome"] in ("attackers_win", "defenders_win", "timeout")
        assert r["reward"] == pytest.approx((3 * r["defender_reward"] + 3 * r["attacker_reward"]) / 6)
        if algorithm == "maddpg":
            assert r["crashes"] == 0  # trained in "continue" mode
    state = ckpt.load_checkpoint(cfg.out_dir)
    assert state["complete"] and state["episode"] == 12
    assert ckpt.load_checkpoint_arrays(cfg.out_dir) is None  # a finished run drops its buffer
    assert sorted(p.name for p in (tmp_path / "run" / "ckpt-000012").iterdir()) == [
        "manifest.json",
        "state.pt",
    ]
    assert json.loads((tmp_path / "run" / "config.json").read_text()) == cfg.to_dict()


def test_resume_equals_uninterrupted(tmp_path):
    full = tiny(tmp_path, "full")
    train(full)
    part = tiny(tmp_path, "part")
    train(part, stop_at_episode=7)  # an interruption: checkpoint at 4 (periodic) and 7 (on stop)
    state = ckpt.load_checkpoint(part.out_dir)
    assert not state["complete"] and state["episode"] == 7
    assert (ckpt.open_checkpoint(part.out_dir).path / BUFFER).exists()
    with open(f"{part.out_dir}/log.jsonl", "a") as f:  # episodes logged after the last checkpoint
        f.write(json.dumps({"episode": 8, "reward": 0.0}) + "\n")
    train(part, resume=True)
    assert read_log(part) == read_log(full)
    for a, b in zip(params(learner_of(part)), params(learner_of(full)), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    # resuming a finished run does nothing; resuming with another config is refused
    assert train(part, resume=True)["episodes"] == 12
    with pytest.raises(ValueError, match="different config"):
        train(part.replace(lr_actor=0.02), resume=True)


def test_resume_with_parallel_worlds_equals_uninterrupted(tmp_path):
    full = tiny(tmp_path, "full", num_envs=3, algorithm="masked")
    train(full)
    part = tiny(tmp_path, "part", num_envs=3, algorithm="masked")
    train(part, stop_at_episode=5)
    train(part, resume=True)
    assert read_log(part) == read_log(full)
    for a, b in zip(params(learner_of(part)), params(learner_of(full)), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_same_seed_same_run_other_seed_other_run(tmp_path):
    a, b, c = (
        tiny(tmp_path, "a", episodes=6),
        tiny(tmp_path, "b", episodes=6),
        tiny(tmp_path, "c", episodes=6, seed=1),
    )
    for cfg in (a, b, c):
        train(cfg)
    assert read_log(a) == read_log(b)
    assert read_log(a) != read_log(c)
    t0, _, w0 = seeds(0, 3)
    t1, _, w1 = seeds(1, 3)
    assert t0 != t1 and not set(w0) & set(w1)


def test_fa_training_buffer_holds_no_post_crash_data(tmp_path):
    """The real training loop with an unreachable sentinel: stored x never holds it, x' only when done."""
    cfg = tiny(tmp_path, episodes=40, env={"sentinel": [-99.0, -99.0], "agent_radius": 0.12})
    train(cfg, stop_at_episode=30)
    buf = ckpt.load_checkpoint_arrays(tmp_path / "run")
    assert buf is not None
    log = read_log(cfg)
    assert sum(r["crashes"] for r in log) > 0
    assert len(buf["obs"]) < sum(r["length"] for r in log)  # post-crash steps were not stored
    assert not (buf["obs"] == -99.0).any() and buf["alive"].all()
    sentinel_next = (buf["next_obs"] == -99.0).any(axis=(1, 2))
    assert sentinel_next.any()  # crash transitions are kept by default ...
    assert buf["done"][sentinel_next].all()  # ... and do not bootstrap
    # so the sentinel never enters learning: an update on the buffer is the same whatever value it has
    fields = ("obs", "act", "rew", "next_obs", "done", "alive", "next_alive")
    moved = {**buf, "next_obs": np.where(buf["next_obs"] == -99.0, np.float32(7.0), buf["next_obs"])}
    after = []
    for arrays in (buf, moved):
        m = learner_of(cfg)
        update(m, TensorBatch.from_numpy(tuple(arrays[f] for f in fields)), 0.95, 0.01, 0.5, 0.0, False)
        after.append(params(m))
    assert all(torch.equal(a, b) for a, b in zip(*after, strict=True))


def test_strict_fa_training_drops_crash_transitions(tmp_path):
    cfg = tiny(
        tmp_path,
        episodes=40,
        strict_crash_transition=True,
        env={"sentinel": [-99.0, -99.0], "agent_radius": 0.12},
    )
    train(cfg, stop_at_episode=30)
    buf = ckpt.load_checkpoint_arrays(tmp_path / "run")
    assert buf is not None
    assert not (buf["next_obs"] == -99.0).any() and buf["next_alive"].all()


def test_checkpoint_round_trip_and_policy_export(tmp_path):
    cfg = tiny(tmp_path, episodes=8)
    train(cfg)
    state_file = ckpt.open_checkpoint(cfg.out_dir).state_file
    state = torch.load(state_file, weights_only=True)  # loads safely
    assert set(state["learner"]) == {
        "actors",
        "critics",
        "target_actors",
        "target_critics",
        "actor_opt",
        "critic_opt",
    }
    m = learner_of(cfg)
    m2 = learner_of(cfg)
    for a, b in zip(params(m), params(m2), strict=True):
        assert torch.equal(a, b)
    obs = BatchedODG(cfg.env_config(), 5).reset(seed=3)
    joint = load_policy(cfg.out_dir, "all")
    np.testing.assert_allclose(joint.act(obs), m.act(obs), rtol=1e-5, atol=1e-6)
    d, a = load_policy(cfg.out_dir, "defender"), load_policy(cfg.out_dir, "attacker")
    np.testing.assert_allclose(d.act(obs[:, :3]), m.act(obs)[:, :3], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(a.act(obs[:, 3:]), m.act(obs)[:, 3:], rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        d.act(obs)
    small = export_policy(cfg.out_dir, tmp_path / "policy.npz")  # actors only, for committing and sharing
    np.testing.assert_array_equal(load_policy(small, "attacker").act(obs[:, 3:]), a.act(obs[:, 3:]))
    assert small.stat().st_size < state_file.stat().st_size / 3
    with pytest.raises(ValueError, match="team"):
        load_policy(cfg.out_dir, "referee")
    with pytest.raises(FileNotFoundError):
        ckpt.load_checkpoint(tmp_path / "nowhere")


def test_evaluate_counts_episodes_and_outcomes():
    cfg = ODGConfig.from_kwargs(preset="3v3")

    def rush(obs):  # attackers fly straight at the target, defenders stand still
        a = np.zeros((1, 6, 2), dtype=np.float32)
        a[0, 3:] = -np.sign(obs[0, 3:, 0:2])
        return a

    ev = evaluate(rush, cfg, steps=2000, seed=1)
    assert ev["episodes"] == len(ev["episode_rewards"]) > 0
    assert 2000 - cfg.max_cycles < ev["episodes"] * ev["mean_length"] <= 2000
    assert ev["attackers_win"] > 0.6
    assert ev["completion_rate"] == pytest.approx(ev["attackers_win"] + ev["defenders_win"])
    assert ev["attackers_win"] + ev["defenders_win"] + ev["timeout"] == pytest.approx(1.0)
    idle = evaluate(lambda obs: np.zeros((1, 6, 2), np.float32), cfg, steps=500, seed=1)
    assert idle["timeout"] == 1.0 and idle["episodes"] == 500 // cfg.max_cycles
    with pytest.raises(ValueError, match="steps"):
        evaluate(rush, cfg, steps=0)


def test_mean_ci_brackets_the_mean():
    m, lo, hi = mean_ci([1.0, 2.0, 6.0])
    assert m == pytest.approx(3.0) and 1.0 <= lo < m < hi <= 6.0
    assert mean_ci([2.0])[0] == 2.0


@pytest.mark.slow  # a learning check (about 30 s of CPU)
def test_trained_attackers_beat_random_attackers(tmp_path):
    """Learning works: after a short FA-MADDPG run the attackers hit the target far more often than random ones."""
    cfg = TrainConfig(episodes=300, learning_starts=500, update_every=5, batch_size=128, hidden=32,
                      checkpoint_every=0, progress=False, out_dir=str(tmp_path / "learn"))  # fmt: skip
    train(cfg)

    def win_rate(attackers: ActorPolicy | None) -> float:
        env = cfg.env_config()
        sim = BatchedODG(env, 16)
        obs, rng, wins, eps = sim.reset(seed=123), np.random.default_rng(123), 0, 0
        for _ in range(200):
            a = rng.uniform(-1, 1, (16, 6, 2)).astype(np.float32)
            if attackers is not None:
                a[:, 3:] = attackers.act(obs[:, 3:])
            res = sim.step(a)
            end = res.outcome != 0
            wins, eps = wins + int((res.outcome == 1).sum()), eps + int(end.sum())
            obs = sim.reset(mask=end) if end.any() else res.obs
        return wins / eps

    random_rate, trained_rate = win_rate(None), win_rate(load_policy(cfg.out_dir, "attacker"))
    assert trained_rate > random_rate + 0.15, (random_rate, trained_rate)


def test_cli_train_evaluate_plot(tmp_path):
    run = tmp_path / "cli"
    base = [sys.executable, "-m", "fa_maddpg.cli"]
    out = subprocess.run(
        [*base, "train", "--episodes", "5", "--learning-starts", "40", "--batch-size", "16", "--hidden", "8",
         "--no-progress", "--out-dir", str(run), "--env", "max_cycles=10", "--algorithm", "masked"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert json.loads(out.stdout)["episodes"] == 5
    again = subprocess.run([*base, "train", "--out-dir", str(run), "--resume", "--no-progress"],
                           capture_output=True, text=True, check=True)  # fmt: skip
    assert json.loads(again.stdout)["episodes"] == 5  # the stored config is used; the run is complete
    out = subprocess.run(
        [*base, "evaluate", str(run), "--steps", "100"], capture_output=True, text=True, check=True
    )
    ev = json.loads(out.stdout)
    assert ev["algorithm"] == "masked" and ev["steps"] == 100 and (run / "eval.json").exists()
    out = subprocess.run(
        [*base, "plot", str(run), "--out", str(tmp_path / "figs")], capture_output=True, text=True, check=True
    )
    assert (tmp_path / "figs" / "fig4_training_rewards.png").stat().st_size > 0
    bad = subprocess.run(
        [*base, "train", "--tau", "2", "--out-dir", str(run)], capture_output=True, text=True
    )
    assert bad.returncode != 0 and "tau" in bad.stderr


def test_evaluate_run_writes_eval_json(tmp_path):
    cfg = tiny(tmp_path, episodes=5, algorithm="maddpg")
    train(cfg)
    ev = evaluate_run(cfg.out_dir)
    assert ev["crash_mode"] == "freeze" and ev["steps"] == cfg.eval_steps and ev["seed"] == 10_000
    assert json.loads((tmp_path / "run" / "eval.json").read_text())["episodes"] == ev["episodes"]


def test_checkpoint_policy_plays_in_the_shared_evaluation(tmp_path, monkeypatch):
    from odg_env.eval.runner import evaluate as shared_evaluate

    cfg = tiny(tmp_path, episodes=4)
    train(cfg)
    monkeypatch.setenv("FA_MADDPG_CHECKPOINT", cfg.out_dir)
    res = shared_evaluate(
        "fa_maddpg.policy:checkpoint_policy", "random", cfg.env_config(), episodes=8, seed=0
    )
    assert res is not None
    monkeypatch.setenv("FA_MADDPG_CHECKPOINT", cfg.out_dir)
    with pytest.raises(ValueError, match="3v3"):
        from fa_maddpg.policy import checkpoint_policy

        checkpoint_policy(ODGConfig.from_kwargs(preset="4v3"), "defender")
