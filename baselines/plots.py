"""Training curves of the baselines as figures: win rate and return against environment steps.

Every run folder under ``root`` with a ``progress.csv`` and a ``config.json`` (written by
``odg-baselines train`` and ``odg-baselines train sb3``) is one curve. Runs whose folder names differ only
in the seed (``..._s0``, ``..._s1``, ...; a suffix after the seed, as in ``..._s1_ent``, is kept) form one
group, drawn as the mean over its seeds with a band from the seeds' minimum to their maximum (each seed
interpolated onto the first seed's steps, up to the shortest run), smoothed with a trailing moving average
of ``window`` records. The win rate is the training win rate of the trained team (its stochastic policy,
the episodes finished in each record), with the scripted-versus-scripted rate of the run's final
evaluation as a dashed line when ``summary.json`` has it.

    python -m odg_baselines.plots --root results/ppo --out results/ppo/curves

writes ``<group>.png`` per group and ``overview_<team>_<preset>.png`` (the mean win rates of every group
of a team and preset trained against the scripted opponent on one panel), and prints the paths.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fa_maddpg.common.plots import _save, moving_average, plt
from odg_env._argparse import OneLineParser, fail, int_range

_SEED = re.compile(r"_s(\d+)(?=_|$)")


@dataclass
class Curve:
    """One run's training curve.

    Attributes:
        name: The run folder's name.
        group: The name without its seed.
        team: The trained team (``"attacker"``, ``"defender"``; ``"both"`` is drawn as the attackers).
        preset: The game preset.
        steps: Environment steps of each record.
        win: The trained team's training win rate per record.
        ret: The trained team's mean episode return per record (``nan`` where not logged).
        reference: The scripted team's win rate on the run's evaluation episodes, if known.
        opponent: The run's opponent (``"scripted"``, ``"pool"``, ...).
    """

    name: str
    group: str
    team: str
    preset: str
    steps: NDArray[np.float64]
    win: NDArray[np.float64]
    ret: NDArray[np.float64]
    reference: float | None
    opponent: str = "scripted"


def _column(rows: list[dict[str, str]], key: str) -> NDArray[np.float64]:
    return np.array([float(r[key]) if r.get(key) not in (None, "") else np.nan for r in rows])


def read_curve(run: str | os.PathLike[str]) -> Curve:
    """The curve of one run folder.

    Raises:
        ValueError: a folder without ``progress.csv``/``config.json`` or whose CSV lacks the columns.
    """
    d = Path(run)
    csv_path, cfg_path = d / "progress.csv", d / "config.json"
    if not csv_path.is_file() or not cfg_path.is_file():
        raise ValueError(f"{d} holds no progress.csv and config.json")
    cfg = json.loads(cfg_path.read_text())
    team = str(cfg.get("team", "attacker"))
    shown = "attacker" if team == "both" else team
    preset = str(cfg.get("scenario", cfg.get("preset", "?")))
    with csv_path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    win_key = f"{shown}s_win"
    if not rows or "env_steps" not in rows[0] or win_key not in rows[0]:
        raise ValueError(f"{csv_path} has no env_steps and {win_key} columns")
    ret_key = "team_return" if "team_return" in rows[0] else f"{shown}_return"
    reference = None
    summary = d / "summary.json"
    if summary.is_file():
        ref = json.loads(summary.read_text()).get("evaluation", {}).get("scripted_vs_scripted")
        if ref:
            reference = float(ref[win_key][0])
    return Curve(
        name=d.name,
        group=_SEED.sub("", d.name),
        team=shown,
        preset=preset,
        steps=_column(rows, "env_steps"),
        win=_column(rows, win_key),
        ret=_column(rows, ret_key) if ret_key in rows[0] else np.full(len(rows), np.nan),
        reference=reference,
        opponent=str(cfg.get("opponent", "scripted")),
    )


def find_curves(root: str | os.PathLike[str]) -> dict[str, list[Curve]]:
    """Every run folder directly under ``root``, grouped over seeds (sorted by group and name)."""
    groups: dict[str, list[Curve]] = {}
    for d in sorted(Path(root).iterdir()):
        if (d / "progress.csv").is_file() and (d / "config.json").is_file():
            c = read_curve(d)
            groups.setdefault(c.group, []).append(c)
    return dict(sorted(groups.items()))


def band(
    curves: Sequence[Curve], attr: str, window: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Steps, mean, minimum and maximum over the curves' smoothed ``attr`` (``"win"`` or ``"ret"``)."""
    end = min(c.steps[-1] for c in curves)
    x = curves[0].steps[curves[0].steps <= end]
    ys = np.array([np.interp(x, c.steps, moving_average(getattr(c, attr), window)) for c in curves])
    return x, ys.mean(axis=0), ys.min(axis=0), ys.max(axis=0)


def plot_group(curves: Sequence[Curve], path: str | os.PathLike[str], window: int = 5) -> Path:
    """One group's figure: win rate and return against environment steps (mean, min-max band)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    n = len(curves)
    label = f"{curves[0].group} ({n} seed{'s' if n > 1 else ''})"
    for ax, attr, ylabel in ((axes[0], "win", f"{curves[0].team}s' training win rate"), (axes[1], "ret", "team return per episode")):  # fmt: skip
        if attr == "ret" and all(np.isnan(c.ret).all() for c in curves):
            ax.set_visible(False)
            continue
        x, mean, lo, hi = band(curves, attr, window)
        ax.plot(x, mean, color="tab:blue", label=label)
        if n > 1:
            ax.fill_between(x, lo, hi, color="tab:blue", alpha=0.25, linewidth=0)
        refs = [c.reference for c in curves if c.reference is not None]
        if attr == "win" and refs:
            ax.axhline(
                float(np.mean(refs)), color="k", linestyle="--", linewidth=1, label="scripted vs scripted"
            )
        ax.set_xlabel("environment steps")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"{curves[0].group}: {curves[0].preset}, moving average of {window} records")
    out = Path(path)
    _save(fig, out)
    return out


def plot_overview(groups: Sequence[Sequence[Curve]], path: str | os.PathLike[str], window: int = 5) -> Path:
    """The mean training win rates of several groups (one team and preset) on one panel."""
    fig, ax = plt.subplots(figsize=(8, 5))
    for curves in groups:
        x, mean, lo, hi = band(curves, "win", window)
        (line,) = ax.plot(x, mean, label=f"{curves[0].group} ({len(curves)})")
        if len(curves) > 1:
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
    refs = [c.reference for g in groups for c in g if c.reference is not None]
    if refs:
        ax.axhline(float(np.mean(refs)), color="k", linestyle="--", linewidth=1, label="scripted vs scripted")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"{groups[0][0].team}s' training win rate")
    ax.set_title(f"{groups[0][0].team}s, {groups[0][0].preset} (mean over seeds, min-max band)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    out = Path(path)
    _save(fig, out)
    return out


def plot_all(root: str | os.PathLike[str], out_dir: str | os.PathLike[str], window: int = 5) -> list[Path]:
    """Every group's figure and the overviews per team and preset; returns the paths written.

    Raises:
        ValueError: when ``root`` holds no run folders.
    """
    groups = find_curves(root)
    if not groups:
        raise ValueError(f"no run folders (progress.csv and config.json) under {root}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [plot_group(curves, out / f"{name}.png", window) for name, curves in groups.items()]
    by_kind: dict[tuple[str, str], list[list[Curve]]] = {}
    for curves in groups.values():
        if curves[0].opponent != "scripted":
            continue  # the overviews compare runs against the same (scripted) opponent
        by_kind.setdefault((curves[0].team, curves[0].preset), []).append(curves)
    for (team, preset), gs in sorted(by_kind.items()):
        paths.append(plot_overview(gs, out / f"overview_{team}_{preset}.png", window))
    plt.close("all")
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineParser(
        prog="python -m odg_baselines.plots",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--root", default="results/ppo", help="folder of run folders")
    p.add_argument("--out", default="results/ppo/curves", help="folder of the PNGs")
    p.add_argument("--window", type=int_range(1), default=5, help="moving average, in records")
    args = p.parse_args(argv)
    try:
        paths = plot_all(args.root, args.out, args.window)
    except (ValueError, OSError) as err:
        fail("plots", str(err))
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
