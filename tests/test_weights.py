"""The pickle-free weights format of :mod:`odg_env.eval.weights`: the optional agent-index input."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from odg_env import ODGConfig
from odg_env.eval.weights import MLPPolicy, load_mlp_policy, save_mlp_policy


def layers(rng: np.random.Generator, n_in: int, hidden: int = 8) -> list[tuple[np.ndarray, np.ndarray]]:
    return [
        (rng.normal(size=(hidden, n_in)), rng.normal(size=hidden)),
        (rng.normal(size=(2, hidden)) * 0.3, rng.normal(size=2) * 0.1),
    ]


def test_an_agent_id_policy_appends_each_agents_one_hot_and_survives_the_file(tmp_path: Path) -> None:
    config = ODGConfig()  # 3v3: a defender team of 3
    rng = np.random.default_rng(0)
    weights = layers(rng, config.obs_dim + 3)
    path = save_mlp_policy(
        tmp_path / "d.npz", weights, activation="tanh", team="defender", config=config, agent_id=True
    )
    with np.load(path, allow_pickle=False) as npz:
        assert json.loads(str(npz["architecture"]))["agent_id"] is True
    policy = load_mlp_policy(path)
    assert policy.agent_id
    # Every agent sees the same observation: only the index tells them apart.
    row = rng.normal(size=config.obs_dim).astype(np.float32)
    obs = np.broadcast_to(row, (2, 3, config.obs_dim)).copy()
    got = policy.act(obs)
    (w0, b0), (w1, b1) = weights
    for i in range(3):
        x = np.concatenate([row, np.eye(3)[i]])
        want = np.clip(w1 @ np.tanh(w0 @ x + b0) + b1, -1, 1)
        np.testing.assert_allclose(got[:, i], np.broadcast_to(want, (2, 2)), atol=1e-5)
    assert not np.allclose(got[0, 0], got[0, 1])


def test_files_without_the_key_read_as_before_and_a_mismatched_first_layer_is_refused(tmp_path: Path) -> None:
    config = ODGConfig()
    rng = np.random.default_rng(1)
    plain = save_mlp_policy(
        tmp_path / "p.npz", layers(rng, config.obs_dim), activation="tanh", team="attacker", config=config
    )
    with np.load(plain, allow_pickle=False) as npz:
        assert "agent_id" not in json.loads(str(npz["architecture"]))
    assert not load_mlp_policy(plain).agent_id
    with pytest.raises(ValueError, match="layer 0"):
        MLPPolicy(layers(rng, config.obs_dim), "tanh", "attacker", config, agent_id=True)
    with pytest.raises(TypeError, match="agent_id"):
        MLPPolicy(layers(rng, config.obs_dim), "tanh", "attacker", config, agent_id=1)  # type: ignore[arg-type]


def test_a_non_boolean_agent_id_in_the_file_is_a_value_error(tmp_path: Path) -> None:
    config = ODGConfig()
    rng = np.random.default_rng(2)
    path = save_mlp_policy(
        tmp_path / "p.npz", layers(rng, config.obs_dim), activation="tanh", team="attacker", config=config
    )
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arch = json.loads(str(arrays["architecture"]))
    arch["agent_id"] = "yes"
    arrays["architecture"] = np.array(json.dumps(arch))
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    assert zipfile.is_zipfile(bad)
    with pytest.raises(ValueError, match="agent_id must be true or false, got 'yes'"):
        load_mlp_policy(bad)


def test_an_agent_id_policy_needs_the_whole_team(tmp_path: Path) -> None:
    config = ODGConfig()
    policy = MLPPolicy(
        layers(np.random.default_rng(3), config.obs_dim + 3), "tanh", "defender", config, agent_id=True
    )
    with pytest.raises(ValueError, match="whole team"):
        policy.act(np.zeros((1, 2, config.obs_dim), dtype=np.float32))
