"""Tests of fa_maddpg.common, the training machinery shared by trainers: run folder, checkpoints, logs,
episode accounting, seeds, and the grid driving a trainer other than MADDPG in worker processes."""

from __future__ import annotations

import gzip
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from fa_maddpg.common import checkpoint as ckpt
from fa_maddpg.common.episodes import EpisodeStats
from fa_maddpg.common.evaluation import evaluate_run
from fa_maddpg.common.grid import pack_results, run_grid, summarize
from fa_maddpg.common.logs import EpisodeLog, pack_log, read_log, truncate_log
from fa_maddpg.common.plots import plot_all
from fa_maddpg.common.run_dir import RunDir, find_runs, grid_run_dir
from fa_maddpg.common.seeding import seeds
from odg_env import BatchedODG, ODGConfig

sys.path.insert(0, str(Path(__file__).parent))
from scripted_trainer import TRAINER, ScriptedConfig


def test_the_machinery_imports_without_the_algorithm():
    code = (
        "import sys\n"
        "import fa_maddpg.common.grid, fa_maddpg.common.evaluation, fa_maddpg.common.plots\n"
        "print(sorted(m for m in sys.modules if m.startswith('fa_maddpg')))\n"
        "from fa_maddpg import ALGORITHMS, TrainConfig, train\n"  # the package's names load on first use
        "import fa_maddpg.train\n"
        "print(callable(train), fa_maddpg.train is train)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    first, second = out.splitlines()
    loaded = eval(first)
    assert loaded and all(m == "fa_maddpg" or m.startswith("fa_maddpg.common") for m in loaded), loaded
    assert second == "True True"


def test_run_dir_layout(tmp_path):
    run = RunDir(tmp_path / "a" / "b").create()
    assert run.path.is_dir() and not run.can_resume() and not run.is_evaluated()
    run.write_config({"seed": 1, "algorithm": "x"})
    assert run.read_config() == {"seed": 1, "algorithm": "x"}
    assert run.config.read_text().index('"algorithm"') < run.config.read_text().index('"seed"')  # sorted
    run.log.write_text("old\n")
    run.buffer.write_bytes(b"")
    run.start_fresh()
    assert not run.log.exists() and not run.buffer.exists()
    d = grid_run_dir(tmp_path, "3v3", "maddpg", 2)
    assert d == tmp_path / "runs" / "3v3" / "maddpg" / "seed2"
    d.mkdir(parents=True)
    assert find_runs(tmp_path / "runs") == {("3v3", "maddpg"): [d]}


def test_episode_log_truncate_and_pack(tmp_path):
    path = tmp_path / "log.jsonl"
    with EpisodeLog(path) as log:
        for k in range(1, 6):
            log.write({"episode": k, "reward": k / 3, "extra": "x"})
        log.sync()
    assert [r["episode"] for r in read_log(path)] == [1, 2, 3, 4, 5]
    truncate_log(path, 3)
    assert [r["episode"] for r in read_log(path)] == [1, 2, 3]
    with pytest.raises(ValueError, match="3 episodes"):
        truncate_log(path, 4)
    with pytest.raises(ValueError, match="missing"):
        truncate_log(tmp_path / "none.jsonl", 1)
    packed = pack_log(path, ("episode", "reward"), digits=2)
    first = packed.read_bytes()
    assert pack_log(path, ("episode", "reward"), digits=2).read_bytes() == first  # deterministic bytes
    assert json.loads(gzip.decompress(first).splitlines()[0]) == {"episode": 1, "reward": 0.33}
    path.unlink()
    assert read_log(path)[2] == {"episode": 3, "reward": 1.0}  # the packed copy stands in for the log


def test_checkpoint_files(tmp_path):
    run = RunDir(tmp_path).create()
    state = {"config": {"seed": 0}, "episode": 2, "complete": False, "summary": {}, "t": torch.arange(3)}
    folder = ckpt.save_checkpoint(run, state, arrays={"obs": np.ones((2, 3), np.float32)})
    assert folder == tmp_path / "ckpt-000002" == run.checkpoint
    assert (tmp_path / "CURRENT").read_text() == "ckpt-000002\n"
    assert sorted(p.name for p in folder.iterdir()) == ["buffer.npz", "manifest.json", "state.pt"]
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["episode"] == 2 and manifest["format"] == ckpt.MANIFEST_FORMAT
    for name in ("state.pt", "buffer.npz"):  # sizes and digests of the bytes on disk
        data = (folder / name).read_bytes()
        assert manifest["parts"][name] == {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    got = ckpt.load_checkpoint(tmp_path)
    assert got["format"] == ckpt.FORMAT and torch.equal(got["t"], torch.arange(3))
    arrays = ckpt.load_checkpoint_arrays(tmp_path)
    assert arrays is not None
    np.testing.assert_array_equal(arrays["obs"], np.ones((2, 3)))
    # a finished run drops its buffer; the same episode again gets a folder of its own, the old one goes
    again = ckpt.save_checkpoint(run, {**state, "complete": True})
    assert again.name == "ckpt-000002.1" and not folder.exists() and run.checkpoint == again
    assert ckpt.load_checkpoint_arrays(tmp_path) is None and ckpt.load_checkpoint(again)["complete"]
    torch.save({"weights": torch.zeros(1)}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="format"):
        ckpt.load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(FileNotFoundError):
        ckpt.load_checkpoint(tmp_path / "missing")
    ckpt.check_same_config({"a": 1, "b": 2}, {"a": 1, "b": 3}, "x", ignore=("b",))
    with pytest.raises(ValueError, match=r"different config \(a, c\)"):
        ckpt.check_same_config({"a": 1, "c": 0}, {"a": 2}, "x", ignore=())


def test_simulator_state_round_trips_through_a_checkpoint(tmp_path):
    cfg = ODGConfig.from_kwargs(preset="3v3")
    a, b = BatchedODG(cfg, 2), BatchedODG(cfg, 2)
    a.reset(seed=[1, 2])
    act = np.full((2, 6, 2), 0.3, np.float32)
    a.step(act)
    ckpt.atomic_torch_save(tmp_path / "s.pt", {"sim": ckpt.sim_state(a)})
    ckpt.restore_sim(b, torch.load(tmp_path / "s.pt", weights_only=True))
    ra, rb = a.step(act), b.step(act)
    np.testing.assert_array_equal(ra.obs, rb.obs)
    np.testing.assert_array_equal(a.reset(mask=np.ones(2, bool)), b.reset(mask=np.ones(2, bool)))


def test_episode_stats_count_the_game():
    cfg = ODGConfig.from_kwargs(preset="3v3", agent_radius=0.15)
    sim = BatchedODG(cfg, 2)
    rng = np.random.default_rng(0)
    sim.reset(seed=[3, 4])
    stats = EpisodeStats(2, 6, 3)
    ret, crashes = np.zeros((2, 6)), np.zeros(2, int)
    for _ in range(5):
        res = sim.step(rng.uniform(-1, 1, (2, 6, 2)).astype(np.float32))
        stats.add(res.rewards, res.events.crashed, res.events.intercepted, np.array([True, False]))
        ret += res.rewards
        crashes += res.events.crashed.sum(axis=1)
    rec = stats.record(0, 7, 3, env_steps=10, updates=1)
    assert rec["episode"] == 7 and rec["outcome"] == "timeout" and rec["length"] == 5
    assert rec["reward"] == float(ret[0].mean()) and rec["defender_reward"] == float(ret[0, :3].mean())
    assert rec["crashes"] == crashes[0] and rec["stored"] == 5 and stats.record(1, 8, 3, 10, 1)["stored"] == 0
    other = EpisodeStats(2, 6, 3)
    other.load_state_dict(stats.state_dict())
    assert other.record(0, 7, 3, 10, 1) == rec
    stats.reset(np.array([True, False]))
    assert stats.record(0, 1, 3, 0, 0)["length"] == 0 and stats.record(1, 1, 3, 0, 0)["length"] == 5
    with pytest.raises(ValueError, match="ep_ret"):
        EpisodeStats(3, 6, 3).load_state_dict(other.state_dict())
    with pytest.raises(ValueError, match="n_defenders"):
        EpisodeStats(1, 6, 6)


def test_seed_streams():
    s = seeds(0, 3)
    assert len(s.worlds) == 3 and len(set(s.worlds)) == 3
    assert s.torch == seeds(0, 5).torch and s.worlds == seeds(0, 5).worlds[:3]
    assert s.learner.random() == seeds(0, 1).learner.random()
    with pytest.raises(ValueError, match="num_envs"):
        seeds(0, 0)
    with pytest.raises(TypeError, match="seed"):
        seeds(1.5, 1)  # type: ignore[arg-type]


def test_a_second_trainer_runs_on_the_grid(tmp_path):
    """A scripted trainer, through the grid in a worker process: trained, evaluated, packed, summarised,
    plotted; the worker never imports the MADDPG code; a second call finds every run finished."""
    configs = [
        ScriptedConfig(
            scenario=sc, seed=seed, out_dir=str(grid_run_dir(tmp_path, sc, "scripted", seed))
        ).to_dict()
        for seed in (0, 1)
        for sc in ("3v3", "4v3")
    ]
    results = run_grid(TRAINER, configs, workers=1)
    assert len(results) == 4 and all(r["train"]["algorithm_modules"] == [] for r in results)
    for c in configs:
        ev = json.loads(RunDir(c["out_dir"]).eval.read_text())
        assert ev["algorithm"] == "scripted" and ev["steps"] == 100 and ev["seed"] == 10_000 + c["seed"]
        assert ev["train_episodes"] == 3 and ev["complete"]
        assert len(read_log(RunDir(c["out_dir"]).log)) == 3
    again = evaluate_run(configs[0]["out_dir"], TRAINER, write=False)  # the same worlds, the same result
    assert (
        again["episode_rewards"]
        == json.loads(RunDir(configs[0]["out_dir"]).eval.read_text())["episode_rewards"]
    )
    assert run_grid(TRAINER, configs, workers=1) == []
    assert pack_results(tmp_path, TRAINER) == 4
    assert all(
        RunDir(c["out_dir"]).policy.exists() and RunDir(c["out_dir"]).packed_log.exists() for c in configs
    )
    table = summarize(tmp_path)
    assert table["4v3"]["scripted"]["seeds"] == [0, 1]
    assert table["3v3"]["scripted"]["episodes"]["values"] == [
        json.loads(RunDir(c["out_dir"]).eval.read_text())["episodes"]
        for c in configs
        if c["scenario"] == "3v3"
    ]
    paths = plot_all(tmp_path / "runs", tmp_path)
    assert all(p.stat().st_size > 0 for p in paths)
    with pytest.raises(ValueError, match="out_dir"):
        run_grid(TRAINER, [configs[0], configs[0]], workers=1)
    with pytest.raises(ValueError, match="workers"):
        run_grid(TRAINER, configs, workers=0)


def test_reproduce_a_tiny_grid_and_its_report(tmp_path):
    """The paper's experiment end to end on a tiny grid: runs, figures, summary and report."""
    from fa_maddpg.reproduce import reproduce

    report = tmp_path / "REPORT.md"
    res = reproduce(out=tmp_path / "res", scenarios=["3v3"], algorithms=["fa_maddpg", "maddpg"], seeds=[0],
                    episodes=3, workers=1, eval_steps=60, report=report, command="test", learning_starts=20,
                    batch_size=8, hidden=8, env={"max_cycles": 10})  # fmt: skip
    assert res["runs"] == 2 and res["trained"] == 2
    text = report.read_text()
    assert "| 3v3 | FA-MADDPG | 1 |" in text and "| 3v3 | MADDPG | 1 |" in text
    summary = json.loads((tmp_path / "res" / "summary.json").read_text())
    assert summary["3v3"]["maddpg"]["seeds"] == [0]
    run = RunDir(grid_run_dir(tmp_path / "res", "3v3", "fa_maddpg", 0))
    assert run.policy.exists() and run.packed_log.exists() and run.eval.exists()
    assert reproduce(out=tmp_path / "res", scenarios=["3v3"], algorithms=["fa_maddpg", "maddpg"], seeds=[0],
                     episodes=3, workers=1, eval_steps=60, report=None, learning_starts=20, batch_size=8,
                     hidden=8, env={"max_cycles": 10})["trained"] == 0  # fmt: skip


def test_report_sections_of_the_reproduction(tmp_path):
    """Skill matches, per-seed and budget tables, and the sensitivity and converged grids of the report."""
    from fa_maddpg.common.evaluation import SKILL
    from fa_maddpg.reproduce import reproduce, write_report
    from odg_env.eval.stats import wilson_interval

    out = tmp_path / "res"
    tiny = dict(scenarios=["3v3"], episodes=2, workers=1, eval_steps=60, learning_starts=20, batch_size=8,
                hidden=8, backend="serial", report=None)  # fmt: skip
    reproduce(out=out, algorithms=["fa_maddpg", "maddpg"], seeds=[0, 1], skill_episodes=30, **tiny)
    from fa_maddpg.config import TrainConfig
    from fa_maddpg.trainer import TRAINER as FA_TRAINER

    side = {"bounce": ("sensitivity/bounce", "maddpg", {"continue_contact": "bounce"}),
            "converged": ("converged", "fa_maddpg", {"update_every": 20})}  # fmt: skip
    for folder, alg, change in side.values():  # the side grids through the same runner, without figures
        cfg = TrainConfig(algorithm=alg, episodes=2, eval_steps=60, learning_starts=20, batch_size=8, hidden=8,
                          progress=False, out_dir=str(grid_run_dir(out / folder, "3v3", alg, 0)), **change)  # fmt: skip
        run_grid(FA_TRAINER, [cfg.to_dict()], 1, backend="serial")
    skill = json.loads((grid_run_dir(out, "3v3", "maddpg", 1) / SKILL).read_text())
    for match in ("defenders", "attackers", "scripted"):
        assert sum(skill[match].values()) == 30  # every episode ends in one of the three outcomes
    assert not (grid_run_dir(out / "converged", "3v3", "fa_maddpg", 0) / SKILL).exists()  # not asked for
    text = write_report(out, tmp_path / "REPORT.md")
    # skill: pooled over both seeds, with the Wilson interval of the pooled count
    sk = [json.loads((grid_run_dir(out, "3v3", "maddpg", k) / SKILL).read_text()) for k in (0, 1)]
    held = 60 - sum(s["defenders"]["attackers_win"] for s in sk)
    lo, hi = wilson_interval(held, 60)
    row = next(line for line in text.splitlines() if line.startswith("| 3v3 | MADDPG | 0, 1 | 60 |"))
    assert f"{100 * held / 60:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]" in row
    assert "| 3v3 | scripted anchors |" in text
    # per seed: both seeds' completion rates, as evaluated
    evs = [json.loads((grid_run_dir(out, "3v3", "fa_maddpg", k) / "eval.json").read_text()) for k in (0, 1)]
    per_seed = next(line for line in text.splitlines() if line.startswith("| 3v3 | FA-MADDPG | ") and
                    line.count("|") == 5)  # fmt: skip
    assert all(f"{100 * e['completion_rate']:.1f}" in per_seed for e in evs)
    # budget: the summaries' updates; the stored share is logged for every new run
    ups = [json.loads((grid_run_dir(out, "3v3", "maddpg", k) / "summary.json").read_text())["updates"]
           for k in (0, 1)]  # fmt: skip
    assert f"| 3v3 | MADDPG | 2 | {np.mean(ups):,.0f} ({min(ups):,} to {max(ups):,}) |" in text
    assert "| 3v3 | MADDPG | 2 | " in text and "100.0% (100.0 to 100.0%, 2)" in text
    # the sensitivity grid: MADDPG bounced there, FA-MADDPG from the main grid, on the grid's seed 0
    assert '| 3v3 | `bounce`: MADDPG: `continue_contact="bounce"` | 1 |' in text
    assert "| 3v3 | defaults (main grid) | 1 |" in text
    # the converged grid against the main runs of its seed, and its curves
    assert "| 3v3 | FA-MADDPG, `update_every=20` | 1 |" in text
    assert (out / "converged" / "fig_budget_curves.png").stat().st_size > 0
