"""A grid of runs (scenarios x algorithms x seeds): trained in worker processes, resumable, aggregated.

Each run lives in ``<out>/runs/<scenario>/<algorithm>/seed<k>/`` (:func:`fa_maddpg.common.run_dir.grid_run_dir`).
:func:`run_grid` trains and evaluates the runs of a list of configs through the job runner of
:mod:`odg_env.eval.jobs` (a process pool, spawn context, by default; Ray with ``backend="ray"``; a
trainer's config sets its own torch threads), skipping every run whose ``eval.json`` exists and resuming
an interrupted one from its checkpoint, so a grid is resumable by running the same command again.
:func:`pack_results` writes the small committable copies of finished runs; :func:`collect`,
:func:`summarize` and :func:`paired_differences` aggregate their ``eval.json`` files over seeds.

The grid needs of an algorithm only its :class:`~fa_maddpg.common.interface.Trainer`.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fa_maddpg.common.evaluation import evaluate_run, mean_ci
from fa_maddpg.common.interface import Trainer
from fa_maddpg.common.logs import pack_log
from fa_maddpg.common.run_dir import RunDir

#: Fields of the packed log (the cumulative ``env_steps`` and ``updates`` are in ``summary.json``).
PACKED_FIELDS = ("episode", "reward", "defender_reward", "attacker_reward", "outcome", "length", "crashes",
                 "intercepts", "stored")  # fmt: skip

#: The ``eval.json`` metrics that :func:`summarize` aggregates over seeds.
METRICS = ("episodes", "average_reward", "completion_rate", "attackers_win", "defenders_win", "timeout",
           "defender_reward", "attacker_reward", "mean_length")  # fmt: skip


def run_one(trainer: Trainer[Any], config: dict[str, Any]) -> dict[str, Any]:
    """Train (resuming if interrupted) and evaluate one run; a top-level function for worker processes."""
    cfg = trainer.config_from_dict(config)
    run = RunDir(cfg.out_dir)
    if run.is_evaluated():
        return {"out_dir": str(run.path), "skipped": True}
    t0 = time.perf_counter()
    summary = trainer.train(cfg, True)
    ev = evaluate_run(run.path, trainer)
    return {
        "out_dir": str(run.path),
        "skipped": False,
        "wall_s": time.perf_counter() - t0,
        "train": summary,
        "episodes": ev["episodes"],
        "average_reward": ev["average_reward"],
    }


def _run_job(job: tuple[Trainer[Any], dict[str, Any]]) -> dict[str, Any]:
    return run_one(*job)


def run_grid(
    trainer: Trainer[Any],
    configs: Sequence[dict[str, Any]],
    workers: int = 2,
    *,
    backend: str = "process",
    ray_address: str | None = None,
) -> list[dict[str, Any]]:
    """Train and evaluate every run of ``configs`` (``config.to_dict()`` data) not evaluated yet.

    The runs go through the project's job runner (:func:`odg_env.eval.jobs.run_jobs`): a local process
    pool by default, Ray with ``backend="ray"``.

    Args:
        trainer: The trainer of every run.
        configs: One config per run, each with its own ``out_dir``.
        workers: Parallel worker processes.
        backend: ``"process"`` (spawn context), ``"ray"`` or ``"serial"``.
        ray_address: ``ray.init(address=...)`` of the Ray backend (``None``: a local instance).

    Returns:
        :func:`run_one`'s result for each run trained now, in the order they finished.

    Raises:
        ValueError: if ``workers < 1``, the backend is unknown or two configs share an ``out_dir``.
    """
    from odg_env.eval.jobs import check_backend, run_jobs

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    check_backend(backend, workers)
    dirs = [c["out_dir"] for c in configs]
    if len(set(dirs)) != len(dirs):
        raise ValueError("every run of a grid needs its own out_dir")
    todo = [c for c in configs if not RunDir(c["out_dir"]).is_evaluated()]
    print(
        f"{len(configs)} runs, {len(configs) - len(todo)} already finished, {len(todo)} to do, {workers} workers",
        flush=True,
    )
    results: list[dict[str, Any]] = []
    if not todo:
        return results
    from tqdm.auto import tqdm

    jobs = [(trainer, c) for c in todo]
    with tqdm(total=len(todo), unit="run") as bar:
        for _, r in run_jobs(_run_job, jobs, backend=backend, workers=workers, ray_address=ray_address):
            results.append(r)
            bar.update(1)
            bar.write(
                f"{r['out_dir']}: {r.get('wall_s', 0):.0f} s, {r.get('episodes')} execution episodes, "
                f"average reward {r.get('average_reward', float('nan')):.2f}"
            )
    return results


def pack_run(d: str | os.PathLike[str], trainer: Trainer[Any], digits: int = 3) -> None:
    """Small committable copies of a finished run: ``policy.npz`` and ``log.jsonl.gz``.

    The packed log keeps :data:`PACKED_FIELDS`, floats rounded to ``digits`` decimals; the checkpoint
    and ``log.jsonl`` stay (the results directory's ``.gitignore`` keeps them out of version control).
    A run without a checkpoint or a log is left as it is.
    """
    run = RunDir(d)
    if not run.can_resume() or not run.log.exists():
        return
    trainer.export_policy(run.path)
    pack_log(run.log, PACKED_FIELDS, digits, dest=run.packed_log)


def pack_results(out: str | os.PathLike[str], trainer: Trainer[Any]) -> int:
    """:func:`pack_run` every evaluated run under ``<out>/runs``; returns how many."""
    runs = [p.parent for p in sorted((Path(out) / "runs").glob("*/*/seed*/eval.json"))]
    for d in runs:
        pack_run(d, trainer)
    return len(runs)


def collect(out: str | os.PathLike[str]) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """``scenario -> algorithm -> [eval.json of each finished seed]``, with ``run_dir`` added (and
    ``train_summary``, the run's ``summary.json``, when present)."""
    res: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for p in sorted((Path(out) / "runs").glob("*/*/seed*/eval.json")):
        ev = json.loads(p.read_text(encoding="utf-8"))
        ev["run_dir"] = str(p.parent)
        summ = p.parent / "summary.json"
        if summ.exists():
            ev["train_summary"] = json.loads(summ.read_text(encoding="utf-8"))
        res.setdefault(p.parent.parent.parent.name, {}).setdefault(p.parent.parent.name, []).append(ev)
    return res


def summarize(out: str | os.PathLike[str]) -> dict[str, Any]:
    """Per scenario and algorithm: seeds, and mean with CI of every metric of :data:`METRICS`."""
    table: dict[str, Any] = {}
    for sc, algs in collect(out).items():
        for alg, evs in algs.items():
            row: dict[str, Any] = {"seeds": sorted(e["train_seed"] for e in evs)}
            for key in METRICS:
                vals = [float(e[key]) for e in evs]
                m, lo, hi = mean_ci(vals)
                row[key] = {"mean": m, "lo": lo, "hi": hi, "values": vals}
            row["train_episodes"] = sorted({int(e["train_episodes"]) for e in evs})
            walls = [e["train_summary"]["wall_s"] for e in evs if "train_summary" in e]
            row["train_wall_s_mean"] = float(np.mean(walls)) if walls else math.nan
            table.setdefault(sc, {})[alg] = row
    return table


def paired_differences(out: str | os.PathLike[str], a: str, b: str) -> dict[str, dict[str, Any]]:
    """Per scenario, ``a - b`` of each metric paired by seed (same training seed, same evaluation worlds).

    Returns ``scenario -> metric -> {"mean", "lo", "hi", "n", "clear"}`` where ``clear`` says whether the
    95% bootstrap interval of the mean paired difference excludes 0.
    """
    res = collect(out)
    table: dict[str, dict[str, Any]] = {}
    for sc, algs in res.items():
        if a not in algs or b not in algs:
            continue
        ea = {e["train_seed"]: e for e in algs[a]}
        eb = {e["train_seed"]: e for e in algs[b]}
        common = sorted(set(ea) & set(eb))
        if not common:
            continue
        row: dict[str, Any] = {}
        for key in ("episodes", "average_reward", "completion_rate"):
            diffs = [float(ea[k][key]) - float(eb[k][key]) for k in common]
            m, lo, hi = mean_ci(diffs)
            row[key] = {"mean": m, "lo": lo, "hi": hi, "n": len(common), "clear": bool(lo > 0 or hi < 0)}
        table[sc] = row
    return table
