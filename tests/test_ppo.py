"""The IPPO / MAPPO trainer of :mod:`odg_baselines.ppo`: learning, masks, resumption, export, CLI."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from fa_maddpg.common.checkpoint import load_checkpoint  # noqa: E402
from odg_baselines.ppo import (  # noqa: E402
    PPOConfig,
    TeamLearner,
    load_policy,
    ppo_loss,
    snapshot_policy,
    train,
)
from odg_env import ODGConfig  # noqa: E402
from odg_env.eval.runner import evaluate  # noqa: E402
from odg_env.eval.weights import load_mlp_policy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def tiny(tmp_path: Path, name: str, **kw: object) -> PPOConfig:
    base: dict[str, object] = dict(
        num_worlds=16, rollout_steps=8, total_steps=16 * 8 * 4, epochs=2, minibatches=2, hidden=(16,),
        eval_episodes=0, threads=1, checkpoint_every=1, out_dir=str(tmp_path / name),
    )  # fmt: skip
    base.update(kw)
    return PPOConfig(**base)  # type: ignore[arg-type]


def test_attackers_learn_to_reach_the_target_against_idle_defenders(tmp_path: Path) -> None:
    cfg = tiny(
        tmp_path, "learn", opponent="zero", num_worlds=64, rollout_steps=16, total_steps=64 * 16 * 15,
        epochs=4, minibatches=4, hidden=(32, 32), lr=2e-3, eval_episodes=0,
    )  # fmt: skip
    env = cfg.env_config()
    before = TeamLearner(cfg, env, "attacker", torch.Generator().manual_seed(0))
    untrained = snapshot_policy(before.snapshot(), cfg.hidden, "attacker", env, {})
    train(cfg, resume=False)
    trained = load_mlp_policy(Path(cfg.out_dir) / "attacker.npz")
    win_before = evaluate("zero", untrained, env, episodes=300, seed=123).attackers_win_rate.mean
    win_after = evaluate("zero", trained, env, episodes=300, seed=123).attackers_win_rate.mean
    # Measured: 0.0 before, 0.43 after 15 iterations (15k environment steps).
    assert win_after > win_before + 0.25, (win_before, win_after)


def minibatch(n: int, dim: int, state_dim: int, n_team: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
    return {
        "obs": torch.randn(n, dim, generator=gen),
        "state": torch.randn(n, state_dim, generator=gen),
        "agent": torch.randint(0, n_team, (n,), generator=gen),
        "action": torch.randn(n, 2, generator=gen),
        "logp": torch.randn(n, generator=gen),
        "adv": torch.randn(n, generator=gen),
        "ret": torch.randn(n, generator=gen),
        "mask": torch.rand(n, generator=gen) < 0.6,
    }


@pytest.mark.parametrize("algorithm", ["ippo", "mappo"])
def test_a_frozen_agents_slot_gets_no_gradient_and_does_not_change_the_loss(algorithm: str) -> None:
    cfg = PPOConfig(algorithm=algorithm, hidden=(8,))
    env = ODGConfig()
    gen = torch.Generator().manual_seed(1)
    learner = TeamLearner(cfg, env, "attacker", gen)
    mb = minibatch(40, env.obs_dim, env.state_dim, 3, gen)
    dead = ~mb["mask"]
    assert dead.any() and mb["mask"].any()

    def grads(batch: dict[str, torch.Tensor]) -> tuple[float, list[torch.Tensor], torch.Tensor]:
        batch = {k: v.clone() for k, v in batch.items()}
        batch["obs"].requires_grad_(True)
        learner.zero_grad()
        loss, _ = ppo_loss(learner, batch, cfg)
        loss.backward()
        return float(loss.detach()), [p.grad.clone() for p in learner.parameters()], batch["obs"].grad

    loss, param_grads, obs_grad = grads(mb)
    assert (obs_grad[dead] == 0).all()
    assert (obs_grad[mb["mask"]] != 0).any()
    garbage = {k: v.clone() for k, v in mb.items()}
    for k in ("obs", "state", "action", "logp", "adv", "ret"):
        garbage[k][dead] = float("nan") if k != "logp" else 1e6
    loss2, param_grads2, _ = grads(garbage)
    assert loss2 == loss
    for g1, g2 in zip(param_grads, param_grads2, strict=True):
        assert torch.equal(g1, g2)


def test_frozen_agents_are_not_sampled_and_are_masked_in_the_rollout(tmp_path: Path) -> None:
    from odg_baselines.ppo import _iterate, _Run

    cfg = tiny(tmp_path, "masks", opponent="scripted", team="attacker", num_worlds=64, rollout_steps=25)
    run = _Run(cfg)
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    step = run.sim.step

    def spy(actions: np.ndarray, active: object = None) -> object:
        seen.append((np.asarray(run.sim.alive).copy(), np.asarray(actions).copy()))
        return step(actions)

    run.sim.step = spy  # type: ignore[method-assign]
    _iterate(run)
    dead = [(alive[:, 3:], act[:, 3:]) for alive, act in seen]
    assert any((~a).any() for a, _ in dead), "no attacker crashed: the test saw no frozen agent"
    for alive, act in dead:
        assert (act[~alive] == 0).all()


def _learners(ck: dict[str, object]) -> dict[str, torch.Tensor]:
    out = {}
    for team, st in ck["learners"].items():  # type: ignore[attr-defined]
        out.update({f"{team}.{k}": v for k, v in st["model"].items()})
    return out


@pytest.mark.parametrize(
    "kw",
    [
        {"algorithm": "ippo", "team": "attacker", "opponent": "random"},
        {"algorithm": "mappo", "team": "both", "opponent": "pool", "pool_every": 1},
    ],
)
def test_an_interrupted_and_resumed_run_equals_an_uninterrupted_one(
    tmp_path: Path, kw: dict[str, object]
) -> None:
    straight = tiny(tmp_path, "straight", **kw)
    train(straight, resume=False)
    cut = tiny(tmp_path, "cut", **kw)
    part = train(cut, resume=False, stop_after=2)
    assert part["complete"] is False
    assert load_checkpoint(cut.out_dir)["iteration"] == 2
    train(cut, resume=True)
    assert_same_run(straight, cut, kw)


@pytest.mark.parametrize(
    "fault",
    [
        "renamed:3",
        pytest.param("state.pt:mid:2", marks=pytest.mark.slow),
        pytest.param("switched:2", marks=pytest.mark.slow),
    ],
)
def test_a_run_killed_at_a_checkpoint_boundary_resumes_to_the_uninterrupted_run(
    tmp_path: Path, fault: str
) -> None:
    """SIGKILL inside the checkpoint writer (fa_maddpg.common.faults), then resume: the same run."""
    kw: dict[str, object] = {"algorithm": "ippo", "team": "attacker", "opponent": "random"}
    straight = tiny(tmp_path, "straight", **kw)
    train(straight, resume=False)
    cut = tiny(tmp_path, "cut", **kw)
    script = (
        "import json, sys\n"
        "from odg_baselines.ppo import PPOConfig, train\n"
        "train(PPOConfig.from_dict(json.loads(sys.argv[1])), resume=False)\n"
    )
    args = json.dumps(cut.to_dict())
    env = {**os.environ, "FA_MADDPG_FAULT": fault}
    killed = subprocess.run([sys.executable, "-c", script, args], env=env, capture_output=True, timeout=300)
    assert killed.returncode == -signal.SIGKILL, killed.stderr.decode()
    train(cut, resume=True)
    assert_same_run(straight, cut, kw)


def assert_same_run(straight: PPOConfig, cut: PPOConfig, kw: dict[str, object]) -> None:
    a, b = load_checkpoint(straight.out_dir), load_checkpoint(cut.out_dir)
    assert a["iteration"] == b["iteration"] == straight.iterations
    la, lb = _learners(a), _learners(b)
    assert la.keys() == lb.keys()
    for k in la:
        assert torch.equal(la[k], lb[k]), k
    assert a["env_steps"] == b["env_steps"] and a["episode"] == b["episode"]
    logs = [
        [
            {k: v for k, v in json.loads(line).items() if k != "wall_s"}
            for line in (Path(c.out_dir) / "log.jsonl").read_text().splitlines()
        ]
        for c in (straight, cut)
    ]
    assert logs[0] == logs[1] and len(logs[0]) == straight.iterations
    csv_lines = (Path(cut.out_dir) / "progress.csv").read_text().splitlines()
    assert len(csv_lines) == straight.iterations + 1 and csv_lines[0].startswith("iteration,env_steps")
    if kw["opponent"] == "pool":
        assert sorted(p.name for p in (Path(cut.out_dir) / "pool").iterdir())[:2] == [
            "attacker_000.npz",
            "attacker_001.npz",
        ]


def test_the_exported_weights_are_the_deterministic_policy_with_the_normalisation_folded_in(
    tmp_path: Path,
) -> None:
    cfg = tiny(tmp_path, "export", algorithm="mappo", team="defender", opponent="scripted")
    train(cfg, resume=False)
    ck = load_checkpoint(cfg.out_dir)
    env = cfg.env_config()
    learner = TeamLearner(cfg, env, "defender", torch.Generator().manual_seed(5))
    learner.load_learner_state(ck["learners"]["defender"])
    assert not torch.allclose(learner.obs_norm.mean, torch.zeros_like(learner.obs_norm.mean))
    obs = np.random.default_rng(0).normal(size=(7, 3, env.obs_dim)).astype(np.float32)
    with torch.no_grad():
        expect = learner.mean(torch.from_numpy(obs)).clamp(-1, 1).numpy()
    exported = load_mlp_policy(Path(cfg.out_dir) / "defender.npz", team="defender")
    np.testing.assert_allclose(exported.act(obs), expect, atol=1e-5)
    np.testing.assert_allclose(load_policy(cfg.out_dir, "defender").act(obs), expect, atol=1e-5)
    joint = load_policy(cfg.out_dir, "all")
    both = np.random.default_rng(1).normal(size=(7, env.n_agents, env.obs_dim)).astype(np.float32)
    assert joint.act(both).shape == (7, env.n_agents, 2)


@pytest.mark.parametrize(
    ("field", "value"),
    [("algorithm", "ppo"), ("team", "attackers"), ("num_worlds", 0), ("lr", -1.0), ("scenario", "9v9"),
     ("hidden", ()), ("pool_share", 2.0), ("bc_steps", -1), ("bc_lr", 2.0), ("agent_id", 1),
     ("residual", 1)],
)  # fmt: skip
def test_bad_settings_are_a_value_error_naming_them(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        PPOConfig(**{field: value})  # type: ignore[arg-type]


def test_self_play_opponents_need_both_teams_and_both_teams_need_self_play() -> None:
    with pytest.raises(ValueError, match="needs team='both'"):
        PPOConfig(team="attacker", opponent="pool")
    with pytest.raises(ValueError, match="team='both'"):
        PPOConfig(team="both", opponent="scripted")


def test_a_residual_run_needs_one_team_and_no_behaviour_cloning() -> None:
    with pytest.raises(ValueError, match=r"residual .*team='both'"):
        PPOConfig(team="both", opponent="learn", residual=True)
    with pytest.raises(ValueError, match=r"residual .*bc_steps=10"):
        PPOConfig(team="defender", residual=True, bc_steps=10)


def test_a_residual_actor_adds_its_output_to_the_scripted_action_in_training_and_in_its_export(
    tmp_path: Path,
) -> None:
    from odg_env import BatchedODG
    from odg_env.eval.scripted import scripted_policy

    cfg = tiny(tmp_path, "residual", team="defender", opponent="scripted", residual=True, agent_id=True)
    train(cfg, resume=False)
    env = cfg.env_config()
    ck = load_checkpoint(cfg.out_dir)
    learner = TeamLearner(cfg, env, "defender", torch.Generator().manual_seed(5))
    learner.load_learner_state(ck["learners"]["defender"])
    sim = BatchedODG(env, 32)
    obs = np.asarray(sim.reset(seed=3))[:, :3]
    scripted = scripted_policy(env, "defender").act(obs)
    with torch.no_grad():
        correction = learner.mean(torch.from_numpy(obs)).numpy()
    assert np.abs(correction).max() > 1e-4  # trained: not the scripted policy itself
    expect = np.clip(scripted + correction, -1.0, 1.0)
    exported = load_mlp_policy(Path(cfg.out_dir) / "defender.npz", team="defender")
    assert exported.residual == "scripted" and "residual='scripted'" in repr(exported)
    np.testing.assert_allclose(exported.act(obs), expect, atol=1e-5)
    np.testing.assert_allclose(load_policy(cfg.out_dir, "defender").act(obs), expect, atol=1e-5)
    # The PPO loss sees the same mean: a minibatch whose actions are that mean has the Gaussian's
    # largest log-probability, so its ratio to the stored log-probability of that action is 1.
    n = obs.shape[0] * 3
    flat_obs = torch.from_numpy(obs.reshape(n, -1))
    mean = torch.from_numpy((scripted + correction).reshape(n, 2))
    mb = {"obs": flat_obs, "state": torch.zeros(n, 0), "agent": torch.arange(3).repeat(obs.shape[0]),
          "base": torch.from_numpy(scripted.reshape(n, 2)), "action": mean,
          "logp": learner.log_prob(mean, mean).detach(), "adv": torch.randn(n), "ret": torch.zeros(n),
          "mask": torch.ones(n, dtype=torch.bool)}  # fmt: skip
    _, info = ppo_loss(learner, mb, cfg)
    assert abs(info["approx_kl"]) < 1e-9 and info["clip_frac"] == 0.0


def test_a_checkpoint_from_before_the_residual_field_resumes(tmp_path: Path) -> None:
    from fa_maddpg.common.checkpoint import save_checkpoint
    from fa_maddpg.common.run_dir import RunDir

    straight = tiny(tmp_path, "straight", opponent="zero")
    train(straight, resume=False)
    cut = tiny(tmp_path, "old", opponent="zero")
    train(cut, resume=False, stop_after=2)
    ck = load_checkpoint(cut.out_dir)
    del ck["config"]["residual"]  # as written before the field existed
    save_checkpoint(RunDir(cut.out_dir), ck)
    train(cut, resume=True)
    a, b = load_checkpoint(straight.out_dir), load_checkpoint(cut.out_dir)
    for k, v in a["learners"]["attacker"]["model"].items():
        assert torch.equal(v, b["learners"]["attacker"]["model"][k]), k


def test_resuming_with_another_config_is_refused(tmp_path: Path) -> None:
    cfg = tiny(tmp_path, "refuse", opponent="zero")
    train(cfg, resume=False, stop_after=1)
    with pytest.raises(ValueError, match="lr"):
        train(tiny(tmp_path, "refuse", opponent="zero", lr=1e-2), resume=True)


def test_the_train_subcommand_has_help_with_defaults_and_trains(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from odg_baselines.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["train", "--help"])
    assert exit_.value.code == 0
    help_ = capsys.readouterr().out
    assert "--algo" in help_ and "(default: ippo)" in help_ and "--opponent" in help_
    out = tmp_path / "cli"
    args = ["train", "--algo", "ippo", "--team", "defenders", "--opponent", "random", "--total-steps", "128",
            "--num-worlds", "16", "--rollout-steps", "8", "--hidden", "8", "--eval-episodes", "20",
            "--threads", "1", "--no-progress", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["complete"] and summary["env_steps"] == 128
    assert set(summary["evaluation"]) == {"defender_vs_scripted", "scripted_vs_scripted"}
    assert (out / "defender.npz").is_file() and (out / "summary.json").is_file()
    with pytest.raises(SystemExit) as exit_:
        main(["train", "--team", "goalies"])
    assert exit_.value.code == 2 and "goalies" in capsys.readouterr().err


def test_python_m_runs_the_train_subcommand() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "odg_baselines", "train", "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("usage: odg-baselines train")


def test_compare_plays_the_shipped_policies_against_the_anchors_on_the_same_episodes(tmp_path: Path) -> None:
    from odg_baselines.compare import compare

    ref = ROOT / "baselines" / "reference"
    att, dfn = str(ref / "ippo_attacker_3v3_s0.npz"), str(ref / "ippo_defender_3v3_s0.npz")
    table = compare("3v3", [att, att], [dfn], episodes=40, seed=7)
    direct = evaluate("scripted", "scripted", ODGConfig(), episodes=40, seed=7)
    assert table["scripted_vs_scripted"]["attackers_win"][0] == direct.attackers_win_rate.mean
    runs = table["attackers"]["runs"]
    assert runs[0]["vs_scripted"] == runs[1]["vs_scripted"]  # the same policy on the same episodes
    mean, low, high = table["attackers"]["mean_over_seeds"]["win_vs_scripted"]
    assert mean == runs[0]["vs_scripted"]["attackers_win"][0] and low == high == mean
    row = table["defenders"]["runs"][0]["vs_scripted"]
    assert set(row) == {"attackers_win", "defenders_win", "wilson", "outcomes", "length"}
    played = evaluate(dfn, "scripted", ODGConfig(), episodes=40, seed=7)  # the row's match, played here
    assert row["length"][0] == played.length.mean
    assert 1.0 <= row["length"][1] <= row["length"][0] <= row["length"][2] <= ODGConfig().max_cycles
    k = row["outcomes"]["defenders_win"]
    assert row["defenders_win"][0] == k / 40
    low, high = row["wilson"]["defenders_win"]
    assert low <= k / 40 <= high and 0 < high - low < 0.5
    with pytest.raises(ValueError, match="no policy weights"):
        compare("3v3", [str(tmp_path / "missing.npz")], episodes=1)


def test_an_agent_id_actor_exports_as_the_same_deterministic_policy(tmp_path: Path) -> None:
    cfg = tiny(tmp_path, "ident", team="defender", opponent="scripted", agent_id=True)
    train(cfg, resume=False)
    ck = load_checkpoint(cfg.out_dir)
    env = cfg.env_config()
    learner = TeamLearner(cfg, env, "defender", torch.Generator().manual_seed(5))
    learner.load_learner_state(ck["learners"]["defender"])
    row = np.random.default_rng(0).normal(size=env.obs_dim).astype(np.float32)
    obs = np.broadcast_to(row, (4, 3, env.obs_dim)).copy()  # one observation for every defender
    with torch.no_grad():
        expect = learner.mean(torch.from_numpy(obs)).clamp(-1, 1).numpy()
    exported = load_mlp_policy(Path(cfg.out_dir) / "defender.npz", team="defender")
    assert exported.per_agent
    np.testing.assert_allclose(exported.act(obs), expect, atol=1e-5)
    assert not np.allclose(expect[0, 0], expect[0, 1])  # the index alone separates the defenders


def test_behaviour_cloning_brings_the_actor_close_to_the_scripted_defenders(tmp_path: Path) -> None:
    from odg_env import BatchedODG
    from odg_env.eval.scripted import scripted_policy

    kw: dict[str, object] = dict(team="defender", opponent="scripted", num_worlds=64, rollout_steps=8,
                                 hidden=(64, 64), agent_id=True, epochs=4, minibatches=4)  # fmt: skip
    cloned = tiny(tmp_path, "bc", bc_steps=64 * 8 * 20, total_steps=1, **kw)
    summary = train(cloned, resume=False)
    assert summary["bc"]["env_steps"] == 64 * 8 * 20
    env = cloned.env_config()
    # Scripted-vs-scripted observations of fresh worlds; the scripted defenders' actions as the labels.
    sim = BatchedODG(env, 128)
    obs = np.asarray(sim.reset(seed=99))
    teacher, attackers = scripted_policy(env, "defender"), scripted_policy(env, "attacker")
    rows: list[np.ndarray] = []
    for _ in range(6):
        rows.append(obs)
        act = np.concatenate([teacher.act(obs[:, :3]), attackers.act(obs[:, 3:])], axis=1)
        out = sim.step(act.astype(np.float64))
        sim.reset(mask=np.asarray(out.outcome) != 0)
        obs = np.asarray(sim.observe())
    data = np.concatenate(rows)[:, :3]
    target = teacher.act(data)
    untrained = TeamLearner(cloned, env, "defender", torch.Generator().manual_seed(0))
    before = snapshot_policy(untrained.snapshot(), cloned.hidden, "defender", env, {}, agent_id=True)
    after = load_mlp_policy(Path(cloned.out_dir) / "defender.npz")
    err_before = float(((before.act(data) - target) ** 2).sum(-1).mean())
    err_after = float(((after.act(data) - target) ** 2).sum(-1).mean())
    assert err_after < 0.6 * err_before, (err_before, err_after)


def test_tensorboard_events_hold_the_logged_scalars(tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = tiny(tmp_path, "tb", tensorboard=True)
    train(cfg, resume=False)
    tb = Path(cfg.out_dir) / "tb"
    assert any(p.name.startswith("events.out.tfevents") for p in tb.iterdir())
    acc = EventAccumulator(str(tb))
    acc.Reload()
    records = [json.loads(line) for line in (Path(cfg.out_dir) / "log.jsonl").read_text().splitlines()]
    assert len(records) == 4
    for tag in ("attackers_win", "attacker_value_loss", "attacker_std"):
        events = acc.Scalars(tag)
        assert [e.step for e in events] == [r["env_steps"] for r in records]
        np.testing.assert_allclose([e.value for e in events], [r[tag] for r in records], rtol=1e-6)
    assert all(0.0 <= e.value <= 1.0 for e in acc.Scalars("attackers_win"))
    assert acc.Scalars("attacker_value_loss")[0].value > 0.0


def test_a_second_trainer_on_a_locked_run_folder_fails_at_once_naming_the_holder(tmp_path: Path) -> None:
    from fa_maddpg.common.run_dir import RunDir, RunFolderError

    cfg = tiny(tmp_path, "locked")
    with RunDir(cfg.out_dir).lock(), pytest.raises(RunFolderError, match=rf"pid {os.getpid()}\b"):
        train(cfg, resume=False)
    assert not (Path(cfg.out_dir) / "log.jsonl").exists()  # refused before anything was written
