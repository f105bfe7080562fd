"""The baselines' training-curve figures from run folders' progress.csv."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from odg_baselines.plots import band, find_curves, main, plot_all


def write_run(root: Path, name: str, team: str, steps: list[int], win: list[float], sb3: bool) -> None:
    d = root / name
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"team": team, "scenario": "3v3"}))
    ret = "team_return" if sb3 else f"{team}_return"
    lines = [f"env_steps,{team}s_win,{ret}"] + [f"{s},{w},{-w}" for s, w in zip(steps, win, strict=True)]
    (d / "progress.csv").write_text("\n".join(lines) + "\n")
    (d / "summary.json").write_text(
        json.dumps({"evaluation": {"scripted_vs_scripted": {f"{team}s_win": [0.25, 0.2, 0.3]}}})
    )


def test_groups_seeds_and_writes_pngs(tmp_path: Path) -> None:
    root = tmp_path / "runs"
    write_run(root, "ppo_att_3v3_s0", "attacker", [100, 200, 300, 400], [0.0, 0.2, 0.4, 0.6], sb3=False)
    write_run(root, "ppo_att_3v3_s1", "attacker", [100, 200, 300], [0.2, 0.4, 0.6], sb3=False)
    write_run(root, "sac_def_3v3_s0", "defender", [50, 100], [0.1, 0.3], sb3=True)
    groups = find_curves(root)
    assert sorted(groups) == ["ppo_att_3v3", "sac_def_3v3"]
    assert [c.name for c in groups["ppo_att_3v3"]] == ["ppo_att_3v3_s0", "ppo_att_3v3_s1"]
    x, mean, lo, hi = band(groups["ppo_att_3v3"], "win", window=1)
    np.testing.assert_array_equal(x, [100, 200, 300])  # up to the shortest seed
    np.testing.assert_allclose(mean, [0.1, 0.3, 0.5])
    np.testing.assert_allclose(lo, [0.0, 0.2, 0.4])
    np.testing.assert_allclose(hi, [0.2, 0.4, 0.6])
    assert groups["sac_def_3v3"][0].reference == 0.25
    np.testing.assert_allclose(groups["sac_def_3v3"][0].ret, [-0.1, -0.3])

    out = tmp_path / "figs"
    assert main(["--root", str(root), "--out", str(out), "--window", "2"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "overview_attacker_3v3.png", "overview_defender_3v3.png", "ppo_att_3v3.png", "sac_def_3v3.png",
    ]  # fmt: skip
    for p in out.iterdir():
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_an_empty_root_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no run folders"):
        plot_all(tmp_path, tmp_path / "figs")
