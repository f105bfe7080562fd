"""Golden numbers of short fa_maddpg runs: hashes of their final weights, logs and evaluations.

``tests/data/fa_maddpg_golden.json`` holds what these runs gave, one record per platform they were run on
(the torch and numpy versions and the CPU, :func:`versions`); ``tests/test_fa_maddpg_golden.py`` reruns
them and asks for the same bits as the record of its platform, so that a refactor of the training
machinery cannot change a result unnoticed. Add or rewrite this platform's record (after a deliberate
change of the numbers, rewrite every platform's) with::

    python tests/fa_maddpg_golden.py --write
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fa_maddpg.common.checkpoint import load_checkpoint
from fa_maddpg.config import TrainConfig
from fa_maddpg.train import train
from fa_maddpg.trainer import evaluate_run
from odg_env.sim.backend import numpy_cpu_dispatch

GOLDEN = Path(__file__).parent / "data" / "fa_maddpg_golden.json"
#: An interrupted run (checkpoint format 1, replay buffer, log), written before the training machinery
#: moved to ``fa_maddpg.common``; its ``out_dir`` is relative, so it resumes from a copy in any directory.
FORMAT1_RUN = Path(__file__).parent / "data" / "fa_maddpg_format1"

#: name -> (TrainConfig fields, episode at which the run is interrupted and resumed, or None).
CASES: dict[str, tuple[dict[str, Any], int | None]] = {
    "fa_maddpg": ({"algorithm": "fa_maddpg"}, None),
    "fa_maddpg_resumed": ({"algorithm": "fa_maddpg"}, 7),
    "fa_maddpg_strict": ({"algorithm": "fa_maddpg", "strict_crash_transition": True, "seed": 3}, None),
    "maddpg_3_worlds": ({"algorithm": "maddpg", "num_envs": 3, "seed": 1}, 5),
    "masked": ({"algorithm": "masked", "actor_reg": 1e-3, "seed": 2}, None),
}


def versions() -> dict[str, str]:
    """What the bits of a run depend on besides the code: the libraries, and the CPU (numpy and torch
    pick vectorised kernels by the CPU's instruction sets, and those round float32 ``tanh`` or a matrix
    product differently at times)."""
    return {
        "torch": torch.__version__,
        "numpy": np.__version__,
        "machine": platform.machine(),
        "cpu_vendor": _cpu_vendor(),
        "numpy_cpu_dispatch": numpy_cpu_dispatch(),  # the kernels numpy may dispatch to, e.g. X86_V3
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
    }


def _cpu_vendor() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("vendor_id"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def golden_cases() -> tuple[dict[str, Any] | None, list[dict[str, str]]]:
    """The recorded cases of this platform (:func:`versions`), or ``None``, and every recorded platform."""
    records = json.loads(GOLDEN.read_text(encoding="utf-8"))["records"]
    here = versions()
    cases = next((r["cases"] for r in records if r["versions"] == here), None)
    return cases, [r["versions"] for r in records]


def _hash_tree(h: Any, obj: Any) -> None:
    """Feed a nested state dict into ``h`` in a canonical order (keys sorted, tensors as raw bytes)."""
    if isinstance(obj, dict):
        for k in sorted(obj, key=str):
            h.update(repr(k).encode())
            _hash_tree(h, obj[k])
    elif isinstance(obj, list | tuple):
        for v in obj:
            _hash_tree(h, v)
    elif isinstance(obj, torch.Tensor):
        h.update(str(obj.dtype).encode() + repr(tuple(obj.shape)).encode())
        h.update(obj.detach().cpu().contiguous().numpy().tobytes())
    else:
        h.update(repr(obj).encode())


def run_case(out: Path, fields: dict[str, Any], interrupt_at: int | None) -> dict[str, Any]:
    """Train, (interrupt and resume,) evaluate one short run; the hashes and headline numbers."""
    cfg = TrainConfig(**{
        "episodes": 12, "learning_starts": 60, "update_every": 10, "batch_size": 32, "hidden": 16,
        "checkpoint_every": 4, "eval_steps": 300, "progress": False, "torch_threads": 1,
        "out_dir": str(out), **fields,
    })  # fmt: skip
    if interrupt_at is not None:
        train(cfg, stop_at_episode=interrupt_at)
        summary = train(cfg, resume=True)
    else:
        summary = train(cfg)
    return {
        **_digest(out, evaluate_run(cfg.out_dir)),
        "env_steps": summary["env_steps"],
        "updates": summary["updates"],
        "final_reward": summary["final_reward_100"],
    }


def _digest(out: Path, ev: dict[str, Any]) -> dict[str, Any]:
    state = load_checkpoint(out)  # (verified against its manifest)
    weights = hashlib.sha256()
    _hash_tree(weights, state["learner"])
    ev_core = {k: v for k, v in ev.items() if k != "wall_s"}
    return {
        "learner_sha256": weights.hexdigest(),
        "log_sha256": hashlib.sha256((out / "log.jsonl").read_bytes()).hexdigest(),
        "eval_sha256": hashlib.sha256(json.dumps(ev_core, sort_keys=True).encode()).hexdigest(),
        "eval_episodes": ev["episodes"],
        "eval_average_reward": ev["average_reward"],
    }


def resume_format1(root: Path) -> dict[str, Any]:
    """Copy :data:`FORMAT1_RUN` into ``root``, resume it to the end there and evaluate it."""
    out = root / FORMAT1_RUN.name
    shutil.copytree(FORMAT1_RUN, out)
    cwd = os.getcwd()
    os.chdir(root)
    try:
        cfg = TrainConfig.from_dict(json.loads((out / "config.json").read_text(encoding="utf-8")))
        train(cfg, resume=True)
        return _digest(out, evaluate_run(cfg.out_dir))
    finally:
        os.chdir(cwd)


def run_all(root: Path) -> dict[str, dict[str, Any]]:
    torch.set_num_threads(1)
    cases = {name: run_case(root / name, fields, stop) for name, (fields, stop) in CASES.items()}
    cases["format1_resumed"] = resume_format1(root)
    return cases


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        record = {"versions": versions(), "cases": run_all(Path(tmp))}
    print(json.dumps(record, indent=2, sort_keys=True))
    if "--write" in sys.argv:  # this platform's record, replaced or added; the others kept
        others = [
            r
            for r in json.loads(GOLDEN.read_text(encoding="utf-8"))["records"]
            if r["versions"] != record["versions"]
        ]
        text = json.dumps({"records": [*others, record]}, indent=2, sort_keys=True) + "\n"
        GOLDEN.write_text(text, encoding="utf-8")
