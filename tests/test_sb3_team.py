"""SB3 PPO, SAC and TD3 per team on the native vector env: training, export, resume, pool opponents."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from odg_baselines.sb3_ippo import SB3TeamPolicy, load_team_policy
from odg_baselines.sb3_team import (
    OffPolicySettings,
    PoolOpponent,
    SB3TeamConfig,
    make_env,
    make_opponent,
    train,
)
from odg_env.config import ODGConfig
from odg_env.eval.weights import MLPPolicy, load_mlp_policy, save_mlp_policy

TINY_OFF = OffPolicySettings(
    buffer_size=4000, learning_starts=64, batch_size=32, hidden=(16, 16), gradient_steps=1
)


def tiny(tmp: Path, algo: str, team: str = "defender", **kw: Any) -> SB3TeamConfig:
    from odg_baselines.sb3_ippo import PPOSettings

    base: dict[str, Any] = {
        "algorithm": algo, "team": team, "scenario": "3v4", "total_steps": 256, "num_worlds": 8,
        "ppo": PPOSettings(num_copies=8, n_steps=16, batch_size=64, n_epochs=1, hidden=(16, 16)),
        "off_policy": TINY_OFF, "log_every": 64, "checkpoint_every": 128, "eval_episodes": 20,
        "out_dir": str(tmp / f"{algo}_{team}"),
    }  # fmt: skip
    base.update(kw)
    return SB3TeamConfig(**base)


def team_observations(config: SB3TeamConfig, steps: int = 30) -> np.ndarray:
    """Observations the learner meets (several episodes, crashed agents included)."""
    vec = make_env(config)
    rng = np.random.default_rng(1)
    obs = [vec.reset()]
    for _ in range(steps):
        o, *_ = vec.step(rng.uniform(-1, 1, (vec.num_envs, *vec.action_space.shape)).astype(np.float32))
        obs.append(o)
    vec.close()
    return np.concatenate(obs).astype(np.float32)


@pytest.mark.parametrize(("algo", "team"), [("ppo", "attacker"), ("sac", "defender"), ("td3", "defender")])
def test_training_run_exports_weights_that_play_the_models_actions(
    tmp_path: Path, algo: str, team: str
) -> None:
    cfg = tiny(tmp_path, algo, team)
    summary = train(cfg)
    out = Path(cfg.out_dir)
    assert summary["complete"] and summary["env_steps"] >= cfg.total_steps
    assert json.loads((out / "summary.json").read_text())["env_steps"] == summary["env_steps"]
    rows = list(csv.DictReader((out / "progress.csv").open()))
    assert len(rows) >= 3
    steps = [int(r["env_steps"]) for r in rows]
    assert steps == sorted(steps) and steps[-1] == summary["env_steps"]
    assert sum(int(r["window_episodes"]) for r in rows) == int(rows[-1]["episodes"]) > 0
    ev = summary["evaluation"]
    assert ev[f"{team}_vs_scripted"]["episodes"] == 20
    assert sum(ev["scripted_vs_scripted"]["outcomes"].values()) == 20

    policy = load_team_policy(out / "model.zip", trust=True)
    assert policy.joint and type(policy.model).__name__ == algo.upper()
    weights = load_mlp_policy(out / f"{team}.npz")
    assert weights.joint and weights.output == ("clip" if algo == "ppo" else "tanh")
    obs = team_observations(cfg)
    want, _ = policy.model.predict(obs, deterministic=True)
    got = weights.act(obs)
    assert got.shape == (*obs.shape[:2], 2)
    np.testing.assert_allclose(got, np.clip(want, -1, 1), atol=1e-5)
    assert np.abs(got).max() > 1e-3  # a real actor, not zeros


@pytest.mark.slow
def test_resume_continues_the_run_and_its_replay_buffer(tmp_path: Path) -> None:
    cfg = tiny(tmp_path, "sac", eval_episodes=0)
    first = train(cfg)
    longer = tiny(tmp_path, "sac", eval_episodes=0, total_steps=512)
    from fa_maddpg.common.checkpoint import open_checkpoint

    arrays = open_checkpoint(cfg.out_dir).arrays()
    assert arrays is not None and int(arrays["pos_full"][0]) == first["env_steps"] // cfg.num_worlds
    second = train(longer)
    assert second["env_steps"] >= 512 > first["env_steps"]
    rows = list(csv.DictReader((Path(cfg.out_dir) / "progress.csv").open()))
    assert [int(r["record"]) for r in rows] == list(range(1, len(rows) + 1))
    assert [int(r["env_steps"]) for r in rows] == sorted(int(r["env_steps"]) for r in rows)
    # a changed hyper-parameter is refused, naming it
    with pytest.raises(ValueError, match="num_worlds"):
        train(tiny(tmp_path, "sac", eval_episodes=0, total_steps=1024, num_worlds=4))


class Constant:
    def __init__(self, value: float) -> None:
        self.value = value

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.full((*obs.shape[:2], 2), self.value, dtype=np.float32)


def test_pool_opponent_gives_world_k_member_k_mod_m() -> None:
    cfg = ODGConfig.from_kwargs(preset="3v3")
    pool = PoolOpponent([Constant(0.1), Constant(-0.2), Constant(0.3)], cfg, "attacker")
    out = pool.act(np.zeros((7, 3, cfg.obs_dim), np.float32))
    np.testing.assert_allclose(out[:, 0, 0], [0.1, -0.2, 0.3, 0.1, -0.2, 0.3, 0.1], rtol=1e-6)


def test_pool_spec_reads_a_folder_and_refuses_missing_files(tmp_path: Path) -> None:
    cfg = ODGConfig.from_kwargs(preset="3v3")
    rng = np.random.default_rng(0)
    for k in range(2):
        layers = [(rng.normal(size=(4, cfg.obs_dim)), np.zeros(4)), (rng.normal(size=(2, 4)), np.zeros(2))]
        save_mlp_policy(tmp_path / f"a{k}.npz", layers, activation="tanh", team="attacker", config=cfg)
    pool = make_opponent(f"pool:{tmp_path}", cfg, "defender")
    assert isinstance(pool, PoolOpponent) and len(pool.members) == 2
    assert make_opponent("scripted", cfg, "defender") == "scripted"
    with pytest.raises(ValueError, match=r"missing\.npz"):
        make_opponent(f"pool:{tmp_path / 'a0.npz'},{tmp_path / 'missing.npz'}", cfg, "defender")
    with pytest.raises(ValueError, match="empty"):
        make_opponent(f"pool:{tmp_path / 'empty_dir'}", cfg, "defender")


def test_joint_weights_round_trip_and_validation(tmp_path: Path) -> None:
    cfg = ODGConfig.from_kwargs(preset="3v4")  # 3 defenders
    rng = np.random.default_rng(0)
    n, d = 3, cfg.obs_dim
    layers = [
        (rng.normal(size=(8, n * d)), rng.normal(size=8)),
        (rng.normal(size=(2 * n, 8)), np.zeros(2 * n)),
    ]
    pol = MLPPolicy(layers, "relu", "defender", cfg, joint=True, output="tanh")
    obs = rng.normal(size=(5, n, d)).astype(np.float32)
    h = np.maximum(obs.reshape(5, -1) @ layers[0][0].T + layers[0][1], 0)
    np.testing.assert_allclose(pol.act(obs), np.tanh(h @ layers[1][0].T).reshape(5, n, 2), atol=1e-5)
    back = load_mlp_policy(pol.save(tmp_path / "joint.npz"))
    assert back.joint
    np.testing.assert_array_equal(back.act(obs), pol.act(obs))
    with pytest.raises(ValueError, match="6 action components"):
        MLPPolicy([(rng.normal(size=(2, n * d)), np.zeros(2))], "relu", "defender", cfg, joint=True)
    with pytest.raises(ValueError, match="not both"):
        MLPPolicy(layers, "relu", "defender", cfg, joint=True, per_agent=True)
    with pytest.raises(ValueError, match="4v3"):
        load_mlp_policy(tmp_path / "joint.npz", config=ODGConfig.from_kwargs(preset="4v3"))


def test_sb3_team_policy_refuses_a_model_of_another_game() -> None:
    class Fake:
        class observation_space:
            shape = (5,)

    with pytest.raises(ValueError, match="per team"):
        SB3TeamPolicy(Fake(), ODGConfig(), "attacker")


def test_bad_settings_name_the_value() -> None:
    with pytest.raises(ValueError, match="algorithm"):
        SB3TeamConfig(algorithm="dqn")
    with pytest.raises(ValueError, match="gradient_steps"):
        OffPolicySettings(gradient_steps=0)
    with pytest.raises(ValueError, match="ent_coef"):
        OffPolicySettings(ent_coef="lots")


def test_cli_help_lists_defaults_and_refuses_both_teams(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from odg_baselines.cli import main

    with pytest.raises(SystemExit):
        main(["train", "sb3", "--help"])
    out = capsys.readouterr().out
    assert "--algo {ppo,sac,td3}" in out and "(default: ppo)" in out and "pool:" in out
    assert "(default: 64)" in out  # --num-worlds
    with pytest.raises(SystemExit) as err:
        main(["train", "sb3", "--team", "both", "--out", str(tmp_path / "x")])
    assert err.value.code == 2 and "one team" in capsys.readouterr().err
