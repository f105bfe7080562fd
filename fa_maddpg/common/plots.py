"""Figures of the paper from run directories (matplotlib, Agg backend).

- :func:`plot_training_curves`: Figure 4, the training reward (mean over seeds, with a band from the
  seeds' minimum to maximum) against the episode, one panel per scenario, one line per algorithm,
  smoothed with a moving average;
- :func:`plot_execution_rewards`: Figure 6, the reward of every execution episode of the 50,000-step
  evaluation (seed 0 of each algorithm, moving average);
- :func:`plot_completion_rates`: Figure 7, completion rates per scenario and algorithm (mean over seeds,
  with the seeds as dots).

Runs are found as ``<root>/<scenario>/<algorithm>/seed<k>/`` holding ``log.jsonl`` (or ``log.jsonl.gz``)
and ``eval.json`` (:func:`fa_maddpg.common.run_dir.find_runs`). The figures need nothing of the trainer
but these files; an algorithm missing from :data:`LABELS` is drawn under its own name.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fa_maddpg.common.logs import has_log, read_log
from fa_maddpg.common.run_dir import find_runs
from odg_env._extras import raise_missing_extra
from odg_env.io import atomic_path

try:  # the train extra
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ModuleNotFoundError as err:
    raise_missing_extra(err, "train", "fa_maddpg")

#: Display names and colours of the project's algorithms, in the order the figures list them.
LABELS = {"fa_maddpg": "FA-MADDPG", "maddpg": "MADDPG", "masked": "masked MADDPG"}
COLORS = {"fa_maddpg": "tab:blue", "maddpg": "tab:red", "masked": "tab:green"}
SCENARIO_ORDER = ("3v3", "3v4", "3v5", "4v3")


def moving_average(x: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """Trailing moving average (shorter windows at the start)."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) == 0 or window <= 1:
        return x
    c = np.cumsum(np.insert(x, 0, 0.0))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def _grid(scenarios: list[str]) -> tuple[plt.Figure, list[plt.Axes]]:
    k = len(scenarios)
    cols = 2 if k > 1 else 1
    rows = (k + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 4 * rows), squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[k:]:
        ax.set_visible(False)
    return fig, flat[:k]


def _scenarios(runs: dict[tuple[str, str], list[Path]]) -> list[str]:
    found = {s for s, _ in runs}
    return [s for s in SCENARIO_ORDER if s in found] + sorted(found - set(SCENARIO_ORDER))


def _algorithms(runs: dict[tuple[str, str], list[Path]]) -> list[str]:
    found = {a for _, a in runs}
    return [a for a in LABELS if a in found] + sorted(found - set(LABELS))


def _save(fig: plt.Figure, path: str | os.PathLike[str]) -> None:
    fig.tight_layout()
    try:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight")
    finally:
        plt.close(fig)


def plot_training_curves(
    root: str | os.PathLike[str], path: str | os.PathLike[str], window: int = 200
) -> None:
    """Figure 4 analogue: training reward per episode, mean over seeds and min-max band."""
    runs = find_runs(root)
    scenarios = _scenarios(runs)
    fig, axes = _grid(scenarios)
    for ax, sc in zip(axes, scenarios, strict=True):
        for alg in _algorithms(runs):
            curves = []
            for d in runs.get((sc, alg), []):
                if has_log(d):
                    rew = np.array([r["reward"] for r in read_log(d / "log.jsonl")])
                    if len(rew):
                        curves.append(moving_average(rew, window))
            if not curves:
                continue
            m = min(len(c) for c in curves)
            stack = np.stack([c[:m] for c in curves])
            x = np.arange(1, m + 1)
            ax.plot(
                x, stack.mean(0), color=COLORS.get(alg), label=f"{LABELS.get(alg, alg)} ({len(curves)} seeds)"
            )
            ax.fill_between(x, stack.min(0), stack.max(0), color=COLORS.get(alg), alpha=0.2, linewidth=0)
        ax.set_title(f"{sc} training reward (moving average {window})")
        ax.set_xlabel("episode")
        ax.set_ylabel("average reward of all agents")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    _save(fig, path)


def plot_budget_curves(
    roots: dict[str, str | os.PathLike[str]],
    path: str | os.PathLike[str],
    scenario: str = "3v3",
    window: int = 200,
) -> None:
    """Training reward of the same algorithms under several budgets: one panel per algorithm.

    Args:
        roots: Label -> runs root (``<scenario>/<algorithm>/seed<k>`` folders), e.g. the paper's budget
            and a longer one; each is drawn as its mean over seeds with a min-max band.
        path: The PNG file.
        scenario: The scenario drawn.
        window: Moving-average window in episodes.
    """
    found = {label: find_runs(root) for label, root in roots.items()}
    algs = [a for a in LABELS if any((scenario, a) in runs for runs in found.values())]
    fig, axes = _grid(algs)
    styles = ["-", "--", ":", "-."]
    for ax, alg in zip(axes, algs, strict=True):
        for k, (label, runs) in enumerate(found.items()):
            curves = [
                moving_average(np.array([r["reward"] for r in read_log(d / "log.jsonl")]), window)
                for d in runs.get((scenario, alg), [])
                if has_log(d)
            ]
            curves = [c for c in curves if len(c)]
            if not curves:
                continue
            m = min(len(c) for c in curves)
            stack = np.stack([c[:m] for c in curves])
            x = np.arange(1, m + 1)
            ax.plot(x, stack.mean(0), styles[k % len(styles)], color=COLORS.get(alg),
                    label=f"{label} ({len(curves)} seeds)")  # fmt: skip
            ax.fill_between(x, stack.min(0), stack.max(0), color=COLORS.get(alg), alpha=0.12, linewidth=0)
        ax.set_title(f"{scenario} {LABELS.get(alg, alg)}: training reward (moving average {window})")
        ax.set_xlabel("episode")
        ax.set_ylabel("average reward of all agents")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    _save(fig, path)


def _eval(d: Path) -> dict[str, Any] | None:
    p = d / "eval.json"
    if not p.exists():
        return None
    return json.loads(p.read_text(encoding="utf-8"))


def plot_execution_rewards(
    root: str | os.PathLike[str], path: str | os.PathLike[str], window: int = 50
) -> None:
    """Figure 6 analogue: reward of each execution episode (first seed of each algorithm)."""
    runs = find_runs(root)
    scenarios = _scenarios(runs)
    fig, axes = _grid(scenarios)
    for ax, sc in zip(axes, scenarios, strict=True):
        for alg in _algorithms(runs):
            dirs = runs.get((sc, alg), [])
            ev = next((e for e in (_eval(d) for d in dirs) if e is not None), None)
            if ev is None:
                continue
            rew = np.asarray(ev["episode_rewards"])
            ax.plot(np.arange(1, len(rew) + 1), moving_average(rew, window), color=COLORS.get(alg),
                    label=f"{LABELS.get(alg, alg)} (seed {ev['train_seed']}, {len(rew)} episodes)")  # fmt: skip
        ax.set_title(f"{sc} execution reward, {window}-episode moving average")
        ax.set_xlabel("execution episode")
        ax.set_ylabel("average reward of all agents")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    _save(fig, path)


def plot_completion_rates(root: str | os.PathLike[str], path: str | os.PathLike[str]) -> None:
    """Figure 7 analogue: completion rate per scenario and algorithm (bars: mean over seeds; dots: seeds)."""
    runs = find_runs(root)
    scenarios, algorithms = _scenarios(runs), _algorithms(runs)
    fig, ax = plt.subplots(figsize=(2.2 * len(scenarios) + 2, 4))
    width = 0.8 / max(len(algorithms), 1)
    for k, alg in enumerate(algorithms):
        for s, sc in enumerate(scenarios):
            vals = [
                e["completion_rate"] for e in (_eval(d) for d in runs.get((sc, alg), [])) if e is not None
            ]
            if not vals:
                continue
            x = s + (k - (len(algorithms) - 1) / 2) * width
            ax.bar(
                x, np.mean(vals), width, color=COLORS.get(alg), label=LABELS.get(alg, alg) if s == 0 else None
            )
            ax.scatter([x] * len(vals), vals, color="black", s=8, zorder=3)
    ax.set_xticks(range(len(scenarios)), scenarios)
    ax.set_ylim(0, 1)
    ax.set_ylabel("completion rate")
    ax.set_title("Task completion rate in execution (freeze mode)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_all(root: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> list[Path]:
    """All three figures as PNG files in ``out_dir``; returns their paths."""
    out = Path(out_dir)
    paths = [
        out / "fig4_training_rewards.png",
        out / "fig6_execution_rewards.png",
        out / "fig7_completion_rates.png",
    ]
    plot_training_curves(root, paths[0])
    plot_execution_rewards(root, paths[1])
    plot_completion_rates(root, paths[2])
    return paths
