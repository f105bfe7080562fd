"""The paper's experiment: scenarios x algorithms x seeds, trained, evaluated, plotted and reported.

:func:`reproduce` trains every run (default: the four scenarios 3v3, 3v4, 3v5, 4v3 x FA-MADDPG, MADDPG
and the masked variant x seeds 0, 1, 2, 8000 episodes each) in parallel worker processes (spawn
context, one torch thread each), evaluates each with the paper's 50,000-step execution protocol, then
writes the Figure 4, 6 and 7 analogues, ``summary.json`` and a ``REPRODUCTION.md`` that puts our
Table 3 (mean and 95% percentile-bootstrap confidence interval over seeds) beside the paper's.

Each run lives in ``<out>/runs/<scenario>/<algorithm>/seed<k>/`` (config.json, log.jsonl,
the checkpoint folder, summary.json, eval.json, all written atomically). A run whose ``eval.json`` exists is
skipped, and an interrupted run resumes from its last checkpoint (on any backend of the job runner,
:mod:`odg_env.eval.jobs`: local processes or Ray), so the whole experiment is resumable
by running the same command again. Runs are scheduled seed by seed, so that a partial experiment covers
every scenario and algorithm.

The grid runner, the packing and the aggregation over seeds are the shared machinery of
:mod:`fa_maddpg.common.grid`; this module holds what is the paper's: its Table 3, the grid of its
experiment and the report that compares the two.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fa_maddpg.common.checkpoint import atomic_write_json, atomic_write_text
from fa_maddpg.common.evaluation import mean_ci
from fa_maddpg.common.grid import collect, pack_results, paired_differences, run_grid, summarize
from fa_maddpg.common.plots import LABELS, SCENARIO_ORDER, plot_all
from fa_maddpg.common.run_dir import grid_run_dir
from fa_maddpg.config import TrainConfig
from fa_maddpg.trainer import TRAINER

#: Table 3 of the paper: scenario -> algorithm -> (execution episodes, average reward).
PAPER_TABLE3: dict[str, dict[str, tuple[int, float]]] = {
    "3v3": {"fa_maddpg": (3902, -72.47), "maddpg": (2088, -163.27)},
    "3v4": {"fa_maddpg": (5428, -48.48), "maddpg": (2435, -148.8)},
    "3v5": {"fa_maddpg": (5906, -55.23), "maddpg": (2591, -145.15)},
    "4v3": {"fa_maddpg": (5254, -54.83), "maddpg": (2432, -151.25)},
}

DEFAULT_SCENARIOS = ("3v3", "3v4", "3v5", "4v3")
DEFAULT_ALGORITHMS = ("fa_maddpg", "maddpg", "masked")


def _fmt(mean: float, lo: float, hi: float, digits: int = 1) -> str:
    if mean != mean:
        return "n/a"
    if lo != lo:
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _agreement(table: dict[str, Any]) -> list[str]:
    """Plain statements comparing our FA-MADDPG and MADDPG with the paper's claims."""
    lines: list[str] = []
    scen = [s for s in SCENARIO_ORDER if s in table and "fa_maddpg" in table[s] and "maddpg" in table[s]]
    if not scen:
        return ["No scenario has finished runs of both FA-MADDPG and MADDPG yet."]
    more_eps = [
        s for s in scen if table[s]["fa_maddpg"]["episodes"]["mean"] > table[s]["maddpg"]["episodes"]["mean"]
    ]
    higher_rew = [
        s
        for s in scen
        if table[s]["fa_maddpg"]["average_reward"]["mean"] > table[s]["maddpg"]["average_reward"]["mean"]
    ]
    higher_comp = [
        s
        for s in scen
        if table[s]["fa_maddpg"]["completion_rate"]["mean"] > table[s]["maddpg"]["completion_rate"]["mean"]
    ]
    ratio = [table[s]["maddpg"]["episodes"]["mean"] / table[s]["fa_maddpg"]["episodes"]["mean"] for s in scen]
    comp_gap = [
        table[s]["fa_maddpg"]["completion_rate"]["mean"] - table[s]["maddpg"]["completion_rate"]["mean"]
        for s in scen
    ]
    lines.append(
        f"- Execution episodes: FA-MADDPG executes more episodes than MADDPG in {len(more_eps)} of {len(scen)} "
        f"scenarios ({', '.join(more_eps) or 'none'}); MADDPG executes {np.mean(ratio):.0%} as many on average "
        "(paper: about 50%)."
    )
    lines.append(
        f"- Average reward: FA-MADDPG's is higher in {len(higher_rew)} of {len(scen)} scenarios "
        f"({', '.join(higher_rew) or 'none'}) (paper: in all four)."
    )
    lines.append(
        f"- Completion rate: FA-MADDPG's is higher in {len(higher_comp)} of {len(scen)} scenarios "
        f"({', '.join(higher_comp) or 'none'}); the mean difference is {100 * np.mean(comp_gap):+.1f} "
        "percentage points (paper: nearly +37)."
    )
    return lines


def _paired_lines(out: str | os.PathLike[str]) -> list[str]:
    L = [
        "| scenario | comparison | seeds | episodes | average reward | completion rate (points) |",
        "|---|---|---|---|---|---|",
    ]
    any_row = False
    for a, b in (("fa_maddpg", "maddpg"), ("masked", "maddpg"), ("masked", "fa_maddpg")):
        diffs = paired_differences(out, a, b)
        for sc in [s for s in SCENARIO_ORDER if s in diffs] + sorted(set(diffs) - set(SCENARIO_ORDER)):
            r = diffs[sc]

            def cell(key: str, scale: float = 1.0, digits: int = 1, r: dict[str, Any] = r) -> str:
                d = r[key]
                text = _fmt(scale * d["mean"], scale * d["lo"], scale * d["hi"], digits)
                return f"**{text}**" if d["clear"] else text

            n = r["episodes"]["n"]
            L.append(
                f"| {sc} | {LABELS[a]} - {LABELS[b]} | {n} | {cell('episodes', digits=0)} | "
                f"{cell('average_reward', digits=2)} | {cell('completion_rate', 100.0)} |"
            )
            any_row = True
    return L if any_row else []


def _config_diff(a: Path, b: Path) -> dict[str, Any]:
    ca = json.loads((a / "config.json").read_text(encoding="utf-8"))
    cb = json.loads((b / "config.json").read_text(encoding="utf-8"))
    return {k: ca[k] for k in ca if k not in ("out_dir",) and ca.get(k) != cb.get(k)}


def _ablation_lines(out: str | os.PathLike[str]) -> list[str]:
    """A table per ``<out>/ablation_*`` directory: its runs against the main runs, paired by seed."""
    L: list[str] = []
    main = collect(out)
    for abl in sorted(Path(out).glob("ablation_*")):
        if not (abl / "runs").is_dir():
            continue
        res = collect(abl)
        rows = []
        for sc in [s for s in SCENARIO_ORDER if s in res]:
            for alg, evs in res[sc].items():
                base = {e["train_seed"]: e for e in main.get(sc, {}).get(alg, [])}
                pairs = [(e, base[e["train_seed"]]) for e in evs if e["train_seed"] in base]
                if not pairs:
                    continue
                seed0 = pairs[0][0]["train_seed"]
                diff = _config_diff(
                    abl / "runs" / sc / alg / f"seed{seed0}", Path(out) / "runs" / sc / alg / f"seed{seed0}"
                )
                cells = []
                for key, digits, scale in (
                    ("episodes", 0, 1.0),
                    ("average_reward", 2, 1.0),
                    ("completion_rate", 1, 100.0),
                ):
                    m, lo, hi = mean_ci([scale * float(e[key]) for e, _ in pairs])
                    dm, dlo, dhi = mean_ci([scale * (float(e[key]) - float(b[key])) for e, b in pairs])
                    d = _fmt(dm, dlo, dhi, digits)
                    clear = dlo == dlo and (dlo > 0 or dhi < 0)
                    cells.append(f"{_fmt(m, lo, hi, digits)} ({'**' + d + '**' if clear else d})")
                changed = ", ".join(f"`{k}={v}`" for k, v in diff.items())
                rows.append(
                    f"| {sc} | {LABELS.get(alg, alg)}, {changed} | {len(pairs)} | " + " | ".join(cells) + " |"
                )
        if rows:
            L += [
                f"### `{abl.name}`",
                "",
                "Each cell: the ablation's mean [95% CI] over seeds, and in parentheses its paired difference to "
                "the main run of the same algorithm and seed (**bold**: the interval excludes 0).",
                "",
                "| scenario | runs | seeds | episodes | average reward | completion rate (%) |",
                "|---|---|---|---|---|---|",
                *rows,
                "",
            ]
    return L


def write_report(
    out: str | os.PathLike[str],
    path: str | os.PathLike[str] = "REPRODUCTION.md",
    command: str | None = None,
    wall_s: float | None = None,
    expected_runs: int | None = None,
) -> str:
    """Write ``REPRODUCTION.md`` (and ``<out>/summary.json``) from the finished runs; returns the text.

    ``<out>/notes.md``, if present, is included verbatim as the discussion section.
    """
    table = summarize(out)
    atomic_write_json(Path(out) / "summary.json", table)
    n_runs = sum(len(r["seeds"]) for algs in table.values() for r in algs.values())
    rel = os.path.relpath(Path(out), Path(path).parent)
    L: list[str] = ["# Reproduction of Li et al. (2023), FA-MADDPG", ""]
    status = "complete" if expected_runs is None or n_runs >= expected_runs else "PARTIAL"
    L.append(
        f"Status: **{status}**, {n_runs} finished runs" + (f" of {expected_runs}." if expected_runs else ".")
    )
    if command:
        L += ["", "Command:", "", "```", command, "```"]
    if wall_s is not None:
        L += ["", f"Wall time of the command that produced these results: {wall_s / 60:.1f} min."]
    inv = Path(out) / "invocations.jsonl"
    if inv.exists():
        calls = [json.loads(line) for line in inv.read_text(encoding="utf-8").splitlines() if line.strip()]
        L += ["", "Invocations (a resumed experiment has several; finished runs are skipped):", ""]
        L += [f"- {c['finished']}: {c['wall_s'] / 60:.1f} min, {c['trained']} runs trained" for c in calls]
        L += ["", f"Total wall time: {sum(c['wall_s'] for c in calls) / 60:.1f} min."]
    L += [
        "",
        "Every run: training in the algorithm's crash mode (FA-MADDPG and masked: `freeze`; MADDPG: "
        "`continue`), then the execution evaluation of Section 4.2.2 (50,000 steps, `freeze` mode, "
        "deterministic actions, random initial positions, evaluation seed `10000 + seed`, the same for "
        "every algorithm). Numbers are the mean over seeds with a 95% percentile-bootstrap confidence "
        "interval over seeds in brackets (with a handful of seeds the interval is crude: it never reaches "
        "beyond the range of the seeds). *Average reward* is the mean over execution episodes of the mean over all "
        "agents of each agent's summed reward while alive.",
        "",
        "## Table 3: execution episodes and average reward",
        "",
        "| scenario | algorithm | seeds | episodes (ours) | episodes (paper) | average reward (ours) | average reward (paper) |",
        "|---|---|---|---|---|---|---|",
    ]
    for sc in [s for s in SCENARIO_ORDER if s in table] + sorted(set(table) - set(SCENARIO_ORDER)):
        for alg in [a for a in LABELS if a in table[sc]]:
            r = table[sc][alg]
            paper = PAPER_TABLE3.get(sc, {}).get(alg)
            pe, pr = (str(paper[0]), f"{paper[1]:.2f}") if paper else ("-", "-")
            e, rw = r["episodes"], r["average_reward"]
            L.append(
                f"| {sc} | {LABELS[alg]} | {len(r['seeds'])} | {_fmt(e['mean'], e['lo'], e['hi'], 0)} | {pe} | "
                f"{_fmt(rw['mean'], rw['lo'], rw['hi'], 2)} | {pr} |"
            )
    L += [
        "",
        "## Figure 7: completion rate and outcomes in execution",
        "",
        "| scenario | algorithm | completion rate | attackers win | defenders win | timeout | mean length |",
        "|---|---|---|---|---|---|---|",
    ]
    for sc in [s for s in SCENARIO_ORDER if s in table]:
        for alg in [a for a in LABELS if a in table[sc]]:
            r = table[sc][alg]
            cells = [_fmt(100 * r[k]["mean"], 100 * r[k]["lo"], 100 * r[k]["hi"], 1) + " %"
                     for k in ("completion_rate", "attackers_win", "defenders_win", "timeout")]  # fmt: skip
            ml = r["mean_length"]
            L.append(
                f"| {sc} | {LABELS[alg]} | "
                + " | ".join(cells)
                + f" | {_fmt(ml['mean'], ml['lo'], ml['hi'], 1)} |"
            )
    L += [
        "",
        "Paper (Figure 7, read from the text): FA-MADDPG's completion rate is on average nearly 37 percentage "
        "points higher than MADDPG's.",
        "",
        "## Paired differences (by seed)",
        "",
        "Differences between two algorithms trained with the same seed and evaluated on the same worlds, "
        "mean over seeds with a 95% bootstrap interval; **bold** where the interval excludes 0.",
        "",
        *_paired_lines(out),
        "",
        *(["## Ablations", "", *_ablation_lines(out)] if _ablation_lines(out) else []),
        "## Where we agree with the paper and where not (computed from the table)",
        "",
        *_agreement(table),
        "",
        "## Figures",
        "",
        f"- Figure 4 analogue (training reward curves): `{rel}/fig4_training_rewards.png`",
        f"- Figure 6 analogue (execution reward per episode): `{rel}/fig6_execution_rewards.png`",
        f"- Figure 7 analogue (completion rates): `{rel}/fig7_completion_rates.png`",
        "",
    ]
    notes = Path(out) / "notes.md"
    if notes.exists():
        L += [notes.read_text(encoding="utf-8").rstrip(), ""]
    text = "\n".join(L)
    atomic_write_text(path, text)
    return text


def reproduce(
    out: str | os.PathLike[str] = "results",
    scenarios: Sequence[str] = DEFAULT_SCENARIOS,
    algorithms: Sequence[str] = DEFAULT_ALGORITHMS,
    seeds: Sequence[int] = (0, 1, 2),
    episodes: int = 8000,
    workers: int = 2,
    eval_steps: int = 50_000,
    num_envs: int = 1,
    report: str | os.PathLike[str] | None = "REPRODUCTION.md",
    command: str | None = None,
    backend: str = "process",
    ray_address: str | None = None,
    **overrides: Any,
) -> dict[str, Any]:
    """Train, evaluate, plot and report the whole experiment (resumable; finished runs are skipped).

    Args:
        out: Results directory (runs under ``out/runs``; figures and ``summary.json`` in ``out``).
        scenarios, algorithms, seeds: The grid.
        episodes: Training episodes per run.
        workers: Parallel processes.
        eval_steps: Execution-evaluation steps per run.
        num_envs: Training worlds per run (1: the paper's protocol).
        report: Where to write ``REPRODUCTION.md`` (``None``: do not write it).
        command: The command line to record in the report.
        backend: The job runner's backend (:func:`odg_env.eval.jobs.run_jobs`): ``"process"``, ``"ray"``
            or ``"serial"``.
        ray_address: ``ray.init(address=...)`` of the Ray backend (``None``: a local instance).
        **overrides: Further :class:`TrainConfig` fields for every run.
    """
    t0 = time.perf_counter()
    configs = [
        TrainConfig(
            algorithm=alg,  # type: ignore[arg-type]
            scenario=sc,
            seed=seed,
            episodes=episodes,
            eval_steps=eval_steps,
            num_envs=num_envs,
            out_dir=str(grid_run_dir(out, sc, alg, seed)),
            progress=False,
            **overrides,
        ).to_dict()
        for seed in seeds
        for sc in scenarios
        for alg in algorithms
    ]
    results = run_grid(TRAINER, configs, workers, backend=backend, ray_address=ray_address)
    pack_results(out, TRAINER)
    plot_all(Path(out) / "runs", out)
    wall = time.perf_counter() - t0
    with open(Path(out) / "invocations.jsonl", "a", encoding="utf-8") as f:
        stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        f.write(
            json.dumps({"finished": stamp, "command": command, "wall_s": wall, "trained": len(results)})
            + "\n"
        )
    if report is not None:
        write_report(out, report, command=command, expected_runs=len(configs))
    return {"runs": len(configs), "trained": len(results), "wall_s": wall, "results": results}
