"""SB3 IPPO baselines through SuperSuit: team env, tiny training runs, save/load, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("supersuit")

from pettingzoo.test import parallel_api_test

from odg_baselines.sb3_ippo import (
    PPOSettings,
    SB3TeamPolicy,
    compare_with_random,
    load_team_policy,
    train_team,
)
from odg_baselines.team_env import make_team_vec_env, team_parallel_env
from odg_env.config import ODGConfig
from odg_env.eval.policy import UntrustedFileError
from odg_env.eval.runner import evaluate
from odg_env.eval.weights import load_mlp_policy, save_mlp_policy

TINY = PPOSettings(num_copies=2, n_steps=64, batch_size=128, n_epochs=2)
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tiny_attackers() -> SB3TeamPolicy:
    return train_team("attacker", timesteps=1500, seed=0, opponent="random", ppo=TINY, preset="3v4")


def test_team_env_passes_the_parallel_api_test() -> None:
    parallel_api_test(team_parallel_env("defender", "scripted", preset="3v4"), num_cycles=100)


def test_team_env_drives_the_opponent_with_its_policy() -> None:
    env = team_parallel_env("attacker", "zero", max_cycles=10)
    obs, _ = env.reset(seed=4)
    assert env.agents == ["attacker_0", "attacker_1", "attacker_2"]
    assert set(obs) == set(env.agents)
    start = env.unwrapped.world.positions[:3].copy()
    rng = np.random.default_rng(0)
    while env.agents:
        _, _, term, trunc, infos = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        assert set(infos) == {"attacker_0", "attacker_1", "attacker_2"}
    # Zero-force defenders never move unless pushed by a contact.
    w = env.unwrapped.world
    still = np.linalg.norm(w.positions[:3] - start, axis=1) < 1e-9
    assert still.sum() >= 1
    assert all(term.values()) or all(trunc.values())
    with pytest.raises(ValueError, match="defender_0"):
        env.reset(seed=0)
        env.step({"defender_0": np.zeros(2)})


def test_vec_env_seeding_is_reproducible() -> None:
    a = make_team_vec_env("attacker", "random", num_copies=2, seed=3).reset()
    b = make_team_vec_env("attacker", "random", num_copies=2, seed=3).reset()
    c = make_team_vec_env("attacker", "random", num_copies=2, seed=4).reset()
    assert a.shape == (6, ODGConfig().obs_dim)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # The two copies are different games (seed + i), not clones.
    assert not np.array_equal(a[:3], a[3:])


def test_team_env_seeds_its_opponent_like_the_gymnasium_envs() -> None:
    """One opponent-seed derivation: the SB3 team env and ``ODGTeamEnv`` draw the same opponent stream."""
    from odg_env import ODGTeamEnv

    par = team_parallel_env("attacker", "random")
    gym_env = ODGTeamEnv(team="attacker", opponent="random")
    par.reset(seed=8)
    gym_env.reset(seed=8)
    obs = np.zeros((1, 3, ODGConfig().obs_dim), np.float32)
    for _ in range(3):
        np.testing.assert_array_equal(par.opponent.act(obs), gym_env.opponent.act(obs))


def test_tiny_training_run_gives_a_team_policy(tiny_attackers: SB3TeamPolicy) -> None:
    p = tiny_attackers
    assert p.team == "attacker" and p.n_team == 4
    assert p.model.num_timesteps >= 1500
    obs = np.random.default_rng(1).normal(size=(5, 4, p.config.obs_dim)).astype(np.float32)
    act = p.act(obs)
    assert act.shape == (5, 4, 2) and act.dtype == np.float32
    assert np.all(np.abs(act) <= 1.0)
    # Rows are independent: the shared policy maps each agent's own observation.
    np.testing.assert_allclose(p.act(obs[:1, ::-1]), act[:1, ::-1], atol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        p.act(obs[:, :3])


def test_save_load_round_trip(tiny_attackers: SB3TeamPolicy, tmp_path: Path) -> None:
    path = tiny_attackers.save(tmp_path / "runs" / "att")
    assert path == tmp_path / "runs" / "att.zip" and path.is_file()
    record = json.loads((tmp_path / "runs" / "att.json").read_text())
    assert record["team"] == "attacker" and record["config"]["n_attackers"] == 4
    assert record["seed"] == 0 and record["opponent"] == "random"
    loaded = load_team_policy(path, trust=True)
    assert loaded.config == tiny_attackers.config
    obs = np.random.default_rng(2).normal(size=(16, 4, loaded.config.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(loaded.act(obs), tiny_attackers.act(obs))
    assert sorted(p.name for p in path.parent.iterdir()) == ["att.json", "att.zip"]


def test_training_is_deterministic_given_the_seed(tiny_attackers: SB3TeamPolicy) -> None:
    again = train_team("attacker", timesteps=1500, seed=0, opponent="random", ppo=TINY, preset="3v4")
    obs = np.random.default_rng(3).normal(size=(8, 4, again.config.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(again.act(obs), tiny_attackers.act(obs))


def test_evaluation_against_the_opponent(tiny_attackers: SB3TeamPolicy) -> None:
    res = compare_with_random(tiny_attackers, "scripted", episodes=40)
    for key in ("trained", "random"):
        assert sum(res[key]["outcomes"].values()) == 40
        lo, hi = res[key]["team_return_ci"]
        assert lo <= res[key]["team_return"] <= hi


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_steps": 0}, "n_steps"),
        ({"gamma": 1.5}, "gamma"),
        ({"hidden": ()}, "hidden"),
        ({"torch_threads": 0}, "torch_threads"),
    ],
)
def test_bad_settings(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PPOSettings(**kwargs)


def test_bad_training_arguments(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="timesteps"):
        train_team("attacker", timesteps=0)
    with pytest.raises(ValueError, match="team"):
        train_team("goalie", timesteps=10)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"opponent|policy"):
        train_team("attacker", timesteps=10, opponent="clever")
    with pytest.raises(FileNotFoundError, match="no model"):
        load_team_policy(tmp_path / "missing.zip")


def test_cli_trains_saves_and_evaluates(tmp_path: Path) -> None:
    out = tmp_path / "cli_model.zip"
    cmd = [sys.executable, "-m", "odg_baselines", "--team", "defender", "--timesteps", "600"]
    cmd += ["--num-copies", "1", "--eval-episodes", "20", "--out", str(out), "--no-progress"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["model"] == str(out) and out.is_file()
    record = json.loads(out.with_suffix(".json").read_text())
    assert record["team"] == "defender"
    assert record["evaluation"]["episodes"] == 20
    assert set(record["evaluation"]) >= {"trained", "random"}
    loaded = load_team_policy(out, trust=True)
    assert loaded.act(np.zeros((1, 3, loaded.config.obs_dim), np.float32)).shape == (1, 3, 2)


@pytest.mark.slow
def test_trained_attackers_beat_random_attackers() -> None:
    policy = train_team("attacker", timesteps=60_000, seed=0, opponent="random")
    res = compare_with_random(policy, "random", episodes=1000)
    trained, rand = res["trained"], res["random"]
    # Separate confidence intervals, and a clear margin in the win rate.
    assert trained["team_return_ci"][0] > rand["team_return_ci"][1]
    assert trained["win_rate"] > rand["win_rate"] + 0.2


def test_an_untrusted_sb3_zip_is_refused_before_it_is_unpickled(tmp_path: Path) -> None:
    # A zip whose "data" would run code when unpickled: the refusal must come before any reading.
    import pickle
    import zipfile

    marker = tmp_path / "ran"

    class Exploit:
        def __reduce__(self):
            return (Path.touch, (marker,))

    evil = tmp_path / "evil.zip"
    with zipfile.ZipFile(evil, "w") as zf:
        zf.writestr("data", pickle.dumps(Exploit()))
    evil.with_suffix(".json").write_text(json.dumps({"format": "odg-sb3-ippo-v1", "team": "attacker"}))
    with pytest.raises(ValueError, match="trust") as err:
        load_team_policy(evil)
    assert isinstance(err.value, UntrustedFileError)
    assert not marker.exists()
    # The same refusal through every policy spec (evaluate, leaderboard, the Gymnasium opponent).
    with pytest.raises(UntrustedFileError, match="--trust-pickle"):
        evaluate("scripted", str(evil), episodes=2)
    cmd = [sys.executable, "-m", "odg_env.cli", "evaluate", "--attackers", str(evil), "--episodes", "2"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.startswith("odg-env: error: refusing to load") and not marker.exists()


def test_pickle_free_weights_play_the_same_actions(tiny_attackers: SB3TeamPolicy, tmp_path: Path) -> None:
    path = tiny_attackers.save_weights(tmp_path / "att")
    assert path == tmp_path / "att.npz"
    with np.load(path, allow_pickle=False) as npz:  # numbers and a JSON text, nothing pickled
        arch = json.loads(str(npz["architecture"]))
        assert all(npz[k].dtype.kind in "fU" for k in npz.files)
    assert arch["format"] == "odg-mlp-policy-v1" and arch["hidden"] == list(TINY.hidden)
    policy = load_mlp_policy(path)
    assert policy.team == "attacker" and policy.config == tiny_attackers.config
    obs = np.random.default_rng(3).normal(size=(16, 4, policy.config.obs_dim)).astype(np.float32)
    np.testing.assert_allclose(policy.act(obs), tiny_attackers.act(obs), atol=1e-5)
    # The leaderboard and evaluate take the file as a spec, with no flag.
    res = evaluate("scripted", str(path), tiny_attackers.config, episodes=4)
    assert res.attackers == str(path)
    with pytest.raises(ValueError, match="attacker policy"):
        evaluate(str(path), "scripted", tiny_attackers.config, episodes=4)  # wrong team
    with pytest.raises(ValueError, match="observations of size"):
        evaluate("scripted", str(path), episodes=4)  # a 3v3 game: another observation size


def test_malformed_weights_files_are_value_errors(tmp_path: Path) -> None:
    cfg = ODGConfig()
    good = [(np.zeros((8, cfg.obs_dim)), np.zeros(8)), (np.zeros((2, 8)), np.zeros(2))]
    path = save_mlp_policy(tmp_path / "p.npz", good, activation="tanh", team="defender", config=cfg)
    assert load_mlp_policy(path).act(np.zeros((1, 3, cfg.obs_dim))).shape == (1, 3, 2)
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    cases = {
        "huge": {**arrays, "w0": np.zeros((8, cfg.obs_dim + 1))},
        "objects": {**arrays, "b0": np.array([None] * 8, dtype=object)},
        "nan": {**arrays, "b1": np.array([np.nan, 0.0])},
        "arch": {**arrays, "architecture": np.array("{not json")},
        "extra": {**arrays, "payload": np.zeros(3)},
    }
    for name, content in cases.items():
        bad = tmp_path / f"{name}.npz"
        np.savez(bad, **content)
        with pytest.raises(ValueError):
            load_mlp_policy(bad)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="junk"):
        load_mlp_policy(tmp_path / "junk.npz")


def test_a_residual_weights_file_plays_the_scripted_policy_plus_its_mlp(tmp_path: Path) -> None:
    import json

    from odg_env import BatchedODG
    from odg_env.eval.scripted import scripted_policy

    cfg = ODGConfig.from_kwargs(preset="4v3")
    rng = np.random.default_rng(0)
    layers = [(rng.normal(size=(8, cfg.obs_dim)) * 0.1, rng.normal(size=8) * 0.1),
              (rng.normal(size=(2, 8)) * 0.1, np.zeros(2))]  # fmt: skip
    path = save_mlp_policy(
        tmp_path / "res.npz", layers, activation="tanh", team="defender", config=cfg, residual="scripted"
    )
    obs = np.asarray(BatchedODG(cfg, 16).reset(seed=1))[:, :4]
    h = np.tanh(obs.astype(np.float64) @ layers[0][0].T + layers[0][1])
    mlp = h @ layers[1][0].T + layers[1][1]
    expect = np.clip(scripted_policy(cfg, "defender").act(obs) + mlp, -1.0, 1.0)
    loaded = load_mlp_policy(path)
    assert loaded.residual == "scripted"
    np.testing.assert_allclose(loaded.act(obs), expect, atol=1e-5)
    plain = load_mlp_policy(save_mlp_policy(tmp_path / "plain.npz", layers, activation="tanh",
                                            team="defender", config=cfg))  # fmt: skip
    assert plain.residual is None and not np.allclose(plain.act(obs), loaded.act(obs))
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arch = json.loads(str(arrays["architecture"]))
    bad = tmp_path / "bad.npz"
    np.savez(bad, **{**arrays, "architecture": np.array(json.dumps({**arch, "residual": "os:system"}))})
    with pytest.raises(ValueError, match="residual must be one of"):
        load_mlp_policy(bad)
    with pytest.raises(ValueError, match="residual must be None or one of"):
        save_mlp_policy(tmp_path / "x.npz", layers, activation="tanh", team="defender", config=cfg,
                        residual="random")  # fmt: skip
