"""Run safety: a run killed anywhere resumes to the uninterrupted run; corrupt parts are refused clearly.

The fault-injection tests kill a training subprocess with ``SIGKILL`` at the checkpoint writer's write
boundaries (``FA_MADDPG_FAULT``, :mod:`fa_maddpg.common.faults`), resume the run and compare its final
weights and ``log.jsonl`` with an uninterrupted run's, byte for byte. The default run kills at a few
boundaries; ``test_a_kill_at_every_write_boundary_resumes_to_the_same_run`` (slow) at all of them.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from fa_maddpg.cli import main
from fa_maddpg.common import checkpoint as ckpt
from fa_maddpg.common.faults import FAULT_ENV
from fa_maddpg.common.run_dir import RunDir, RunFolderError
from fa_maddpg.config import TrainConfig
from fa_maddpg.train import train

ROOT = Path(__file__).resolve().parent.parent
EPISODES = 5

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")


def tiny(out: Path, **kw: Any) -> TrainConfig:
    base: dict[str, Any] = dict(
        episodes=EPISODES, learning_starts=40, update_every=10, batch_size=16, hidden=16,
        checkpoint_every=1, eval_steps=100, progress=False, torch_threads=1, out_dir=str(out),
    )  # fmt: skip
    base.update(kw)
    return TrainConfig(**base)


def learner_bytes(run: Path) -> list[bytes]:
    """The final learner's tensors as raw bytes, in a fixed order."""
    out: list[bytes] = []

    def walk(obj: Any) -> None:
        if isinstance(obj, dict):
            for k in sorted(obj, key=str):
                out.append(repr(k).encode())
                walk(obj[k])
        elif isinstance(obj, list | tuple):
            for v in obj:
                walk(v)
        elif isinstance(obj, torch.Tensor):
            out.append(obj.contiguous().numpy().tobytes())
        else:
            out.append(repr(obj).encode())

    walk(ckpt.load_checkpoint(run)["learner"])
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted run."""
    out = tmp_path_factory.mktemp("reference") / "run"
    train(tiny(out))
    return out


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A run stopped at episode 2 (checkpoints at 1 and 2) and the same run stopped at episode 3."""
    root = tmp_path_factory.mktemp("interrupted")
    at2, at3 = root / "at2", root / "at3"
    train(tiny(at2), stop_at_episode=2)
    shutil.copytree(at2, at3)
    train(tiny(at3), resume=True, stop_at_episode=3)
    return at2, at3


def killed_then_resumed(out: Path, fault: str) -> int:
    """Train in a subprocess killed at ``fault``, then resume here; the subprocess's exit status."""
    code = (
        "import sys\nfrom fa_maddpg.config import TrainConfig\nfrom fa_maddpg.train import train\n"
        "train(TrainConfig.from_dict(__import__('json').loads(sys.argv[1])))\n"
    )
    env = {**os.environ, FAULT_ENV: fault, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", code, json.dumps(tiny(out).to_dict())],
        env=env,
        capture_output=True,
        timeout=300,
    )
    train(tiny(out), resume=True)
    return proc.returncode


def assert_same_run(run: Path, reference: Path) -> None:
    assert (run / "log.jsonl").read_bytes() == (reference / "log.jsonl").read_bytes()
    assert learner_bytes(run) == learner_bytes(reference)
    assert (run / "summary.json").exists()
    leftovers = sorted(
        p.name for p in run.iterdir() if p.name.startswith(("ckpt", ".")) and p.name != ".lock"
    )
    assert leftovers == [f"ckpt-{EPISODES:06d}"]  # one checkpoint, no temporary files


#: A few boundaries for the default run: mid-write of the buffer, between the rename and the switch
#: (``summary:1``, after the last checkpoint, and every other one run under ``-m slow``).
FEW = ["buffer.npz:mid:2", "renamed:3"]


@pytest.mark.parametrize("fault", FEW)
def test_a_kill_at_a_write_boundary_resumes_to_the_same_run(
    tmp_path: Path, reference: Path, fault: str
) -> None:
    assert killed_then_resumed(tmp_path / "run", fault) == -signal.SIGKILL
    assert_same_run(tmp_path / "run", reference)


def all_faults() -> list[str]:
    """Every boundary of every checkpoint of a tiny run (``EPISODES`` saves; the last has no buffer)."""
    faults = []
    for point in ckpt.FAULT_POINTS:
        saves = EPISODES - 1 if point.startswith("buffer.npz") else EPISODES
        faults += [f"{point}:{k}" for k in range(1, saves + 1)]
    faults += [f"log:{k}" for k in range(1, EPISODES + 1)] + ["summary:1"]
    return faults


@pytest.mark.slow
def test_a_kill_at_every_write_boundary_resumes_to_the_same_run(tmp_path: Path, reference: Path) -> None:
    faults = all_faults()
    bad = []
    for i, fault in enumerate(faults):
        out = tmp_path / f"run{i}"
        try:
            assert killed_then_resumed(out, fault) == -signal.SIGKILL, "not killed"
            assert_same_run(out, reference)
        except AssertionError as err:
            bad.append(f"{fault}: {err}")
    print(f"{len(faults)} kill points, {len(faults) - len(bad)} resumed runs equal the uninterrupted run")
    assert not bad, bad


def test_a_run_folder_copied_elsewhere_resumes_there(
    tmp_path: Path, reference: Path, interrupted: Any
) -> None:
    moved = tmp_path / "elsewhere" / "run"
    shutil.copytree(interrupted[0], moved)
    assert main(["train", "--resume", "--out-dir", str(moved)]) == 0
    assert_same_run(moved, reference)
    # what a kill after the last checkpoint leaves: no summary.json; --resume writes it
    summary = (moved / "summary.json").read_text()
    (moved / "summary.json").unlink()
    assert main(["train", "--resume", "--out-dir", str(moved)]) == 0
    assert (moved / "summary.json").read_text() == summary
    assert json.loads((moved / "config.json").read_text())["out_dir"] == str(moved)
    assert not (Path(interrupted[0]) / "summary.json").exists()  # the original was not touched


def test_stale_temporaries_are_removed_on_start(tmp_path: Path, interrupted: Any) -> None:
    run = tmp_path / "run"
    shutil.copytree(interrupted[0], run)
    (run / "ckpt.tmp-99999-0").mkdir()
    (run / "ckpt.tmp-99999-0" / "state.pt").write_bytes(b"half")
    (run / "ckpt-000009").mkdir()  # finished but never switched to
    (run / ".log.jsonl.abc.tmp").write_text("x")
    train(tiny(run), resume=True, stop_at_episode=3)
    names = sorted(p.name for p in run.iterdir())
    assert names == [".lock", "CURRENT", "ckpt-000003", "config.json", "log.jsonl"]


# ---------------------------------------------------------------- corrupt parts
def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _random(p: Path) -> None:
    p.write_bytes(np.random.default_rng(0).integers(0, 256, p.stat().st_size, dtype=np.uint8).tobytes())


def _flip_log(p: Path) -> None:
    data = bytearray(p.read_bytes())
    data[5] ^= 0x01
    p.write_bytes(bytes(data))


def corrupt(run: Path, case: str, at3: Path, other_seed: Path) -> None:
    part = run / "ckpt-000002"
    if case == "state truncated":
        _truncate(part / "state.pt")
    elif case == "state random bytes":
        _random(part / "state.pt")
    elif case == "buffer truncated":
        _truncate(part / "buffer.npz")
    elif case == "buffer of a later step":
        shutil.copy(at3 / "ckpt-000003" / "buffer.npz", part / "buffer.npz")
    elif case == "buffer of another seed":
        shutil.copy(other_seed / "ckpt-000002" / "buffer.npz", part / "buffer.npz")
    elif case == "manifest garbled":
        (part / "manifest.json").write_text('{"format": 2, "epis')
    elif case == "manifest missing":
        (part / "manifest.json").unlink()
    elif case == "CURRENT garbled":
        (run / "CURRENT").write_text("../../etc\n")
    elif case == "log garbled":
        _flip_log(run / "log.jsonl")
    elif case == "log truncated":
        _truncate(run / "log.jsonl")
    elif case == "log missing":
        (run / "log.jsonl").unlink()
    elif case == "config garbled":
        (run / "config.json").write_text("{not json")
    else:
        raise AssertionError(case)


#: case -> (the file the message names, what it says).
CORRUPT = {
    "state truncated": ("state.pt", "bytes"),
    "state random bytes": ("state.pt", "SHA-256 does not match"),
    "buffer truncated": ("buffer.npz", "bytes"),
    "buffer of a later step": ("buffer.npz", "bytes|SHA-256"),
    "buffer of another seed": ("buffer.npz", "bytes|SHA-256"),
    "manifest garbled": ("manifest.json", "not valid JSON"),
    "manifest missing": ("manifest.json", "is missing"),
    "CURRENT garbled": ("CURRENT", "not the name of a checkpoint folder"),
    "log garbled": ("log.jsonl", "differ from those"),
    "log truncated": ("log.jsonl", "shorter than"),
    "log missing": ("log.jsonl", "is missing"),
    "config garbled": ("config.json", "not valid JSON"),
}


@pytest.fixture(scope="module")
def other_seed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("seed1") / "run"
    train(tiny(out, seed=1), stop_at_episode=2)
    return out


@pytest.mark.parametrize("case", sorted(CORRUPT))
def test_a_corrupt_part_is_refused_with_one_line_naming_it(
    tmp_path: Path, interrupted: Any, other_seed: Path, case: str, capsys: Any
) -> None:
    run = tmp_path / "run"
    shutil.copytree(interrupted[0], run)
    corrupt(run, case, interrupted[1], other_seed)
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file() and p.name != ".lock"}
    with pytest.raises(SystemExit) as stop:
        main(["train", "--resume", "--out-dir", str(run)])
    err = capsys.readouterr().err
    name, what = CORRUPT[case]
    assert stop.value.code == 2 and len(err.splitlines()) == 1 and err.startswith("fa-maddpg: error: "), err
    assert name in err, err
    assert any(w in err for w in what.split("|")), err
    assert "Traceback" not in err
    if case != "config garbled":  # (the config is read first, by the command line)
        with pytest.raises(RunFolderError, match=name.replace(".", r"\.")):
            train(tiny(run), resume=True)
    after = {p: p.read_bytes() for p in run.rglob("*") if p.is_file() and p.name != ".lock"}
    assert after == before  # refused before anything was written


@pytest.mark.parametrize("case", ["truncated", "random bytes", "buffer random bytes"])
def test_a_corrupt_legacy_checkpoint_is_refused_naming_it(tmp_path: Path, case: str) -> None:
    legacy = ROOT / "tests" / "data" / "fa_maddpg_format1"
    run = tmp_path / "legacy"
    shutil.copytree(legacy, run)
    target = run / ("buffer.npz" if case.startswith("buffer") else "checkpoint.pt")
    (_truncate if case == "truncated" else _random)(target)
    cfg = TrainConfig.from_dict(json.loads((run / "config.json").read_text())).replace(out_dir=str(run))
    with pytest.raises(ckpt.CheckpointError, match=rf"{target.name}: not a readable"):
        train(cfg, resume=True)


# ---------------------------------------------------------------- the lock
def test_a_second_trainer_on_a_run_folder_fails_at_once_naming_the_holder(
    tmp_path: Path, capsys: Any
) -> None:
    run = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys\nfrom fa_maddpg.common.run_dir import RunDir\n"
         "with RunDir(sys.argv[1]).lock():\n    print('locked', flush=True)\n    sys.stdin.read()\n",
         str(run)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, env={**os.environ, "PYTHONPATH": str(ROOT)}, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        with pytest.raises(RunFolderError, match=rf"in use by another trainer \(pid {holder.pid}"):
            train(tiny(run))
        with pytest.raises(SystemExit) as stop:
            main(["train", "--episodes", "1", "--no-progress", "--out-dir", str(run)])
        err = capsys.readouterr().err
        assert stop.value.code == 2 and len(err.splitlines()) == 1 and f"pid {holder.pid}" in err, err
        assert sorted(p.name for p in run.iterdir()) == [".lock"]  # nothing of the holder's run touched
    finally:
        assert holder.stdin is not None
        holder.stdin.close()
        holder.wait(timeout=60)
    # free again once the holder is gone; held, it refuses even another open of this process
    with RunDir(run).lock(), pytest.raises(RunFolderError, match=f"pid {os.getpid()}"), RunDir(run).lock():
        pass


# ---------------------------------------------------------------- paths and command lines
def test_plot_refuses_a_config_name_that_would_leave_the_folder(tmp_path: Path, capsys: Any) -> None:
    run = tmp_path / "a" / "b" / "run"
    run.mkdir(parents=True)
    (run / "log.jsonl").write_text(json.dumps({"episode": 1, "reward": 0.0}) + "\n")
    for bad in ({"scenario": "../../..", "algorithm": "x", "seed": 0},
                {"scenario": "3v3", "algorithm": "/tmp/evil", "seed": 0},
                {"scenario": "3v3", "algorithm": "x", "seed": "0/../.."}):  # fmt: skip
        (run / "config.json").write_text(json.dumps(bad))
        before = sorted(tmp_path.rglob("*"))
        with pytest.raises(SystemExit) as stop:
            main(["plot", str(run)])
        err = capsys.readouterr().err
        assert stop.value.code == 2 and len(err.splitlines()) == 1 and "config.json" in err, err
        assert sorted(tmp_path.rglob("*")) == before  # nothing written anywhere


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "{tmp}/missing"],
        ["evaluate", "{tmp}", "--steps", "0"],
        ["evaluate", "{tmp}"],  # a folder without a run
        ["reproduce", "--scenarios", "9v9", "--out", "{tmp}/r"],
        ["reproduce", "--scenarios", "../x", "--out", "{tmp}/r"],
        ["reproduce", "--episodes", "0", "--out", "{tmp}/r"],
        ["reproduce", "--workers", "0", "--out", "{tmp}/r"],
        ["reproduce", "--set", "bogus=1", "--out", "{tmp}/r"],
        ["reproduce", "--set", "lr_actor=-1", "--out", "{tmp}/r"],
        ["reproduce", "--set", "out_dir=/x", "--out", "{tmp}/r"],
        ["reproduce", "--set", "continue_contact=bounce", "--out", "{tmp}/r"],  # FA-MADDPG: freeze mode
        ["reproduce", "--out", "{tmp}/file"],
        ["train", "--out-dir", "{tmp}/file/run", "--episodes", "1"],
        ["train", "--out-dir", "{tmp}/file", "--episodes", "1"],
        ["train", "--resume", "--out-dir", "{tmp}/nothing"],
        ["train", "--episodes", "0", "--out-dir", "{tmp}/r"],
        ["train", "--scenario", "../x", "--out-dir", "{tmp}/r"],
        ["plot", "{tmp}/missing"],
        ["plot", "{tmp}", "--out", "{tmp}/file"],
    ],
)
def test_fa_maddpg_mistakes_are_one_error_line_and_status_2(
    tmp_path: Path, argv: list[str], capsys: Any
) -> None:
    (tmp_path / "file").write_text("a file, not a folder")
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(SystemExit) as stop:
        main([a.replace("{tmp}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    assert stop.value.code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("fa-maddpg: error: "), err
    assert sorted(tmp_path.rglob("*")) == before  # refused before anything was written


def test_unwritable_out_dir_is_one_error_line(tmp_path: Path, capsys: Any) -> None:
    locked = tmp_path / "ro"
    locked.mkdir(mode=0o500)
    # root may write into any folder of ours; nobody can make a folder in /proc.
    target = Path("/proc") / f"odg-{os.getpid()}" / "run" if os.geteuid() == 0 else locked / "run"
    try:
        with pytest.raises(SystemExit) as stop:
            main(["train", "--episodes", "1", "--out-dir", str(target)])
        err = capsys.readouterr().err
        assert stop.value.code == 2 and len(err.splitlines()) == 1, err
        assert err.startswith("fa-maddpg: error: ") and str(target.parent) in err, err
    finally:
        locked.chmod(0o700)
