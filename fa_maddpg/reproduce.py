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

Beside the paper's tables the report holds the reward per step and episode length, the gradient updates
and stored fraction per cell, the results of every seed, each run's skill against the scripted anchors
(``skill.json``, from ``skill_episodes``), and the grids under ``<out>/ablation_*``,
``<out>/sensitivity/<name>`` and ``<out>/converged`` against the main runs, paired by seed.

The grid runner, the packing and the aggregation over seeds are the shared machinery of
:mod:`fa_maddpg.common.grid`; this module holds what is the paper's: its Table 3, the grid of its
experiment and the report that compares the two.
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

from fa_maddpg.common.checkpoint import atomic_write_json, atomic_write_text
from fa_maddpg.common.evaluation import SKILL, mean_ci, scripted_skill
from fa_maddpg.common.grid import collect, pack_results, paired_differences, run_grid, summarize
from fa_maddpg.common.logs import has_log, read_log, stored_share
from fa_maddpg.common.plots import LABELS, SCENARIO_ORDER, plot_all, plot_budget_curves
from fa_maddpg.common.run_dir import grid_run_dir
from fa_maddpg.config import TrainConfig
from fa_maddpg.trainer import TRAINER
from odg_env.eval import stats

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

    ``<out>/notes.md``, if present, is included verbatim as the discussion section, and
    ``<out>/commands.md`` in place of ``command`` (the record of every command behind the results).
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
    commands = Path(out) / "commands.md"
    if commands.exists():  # the hand-kept record of every command that wrote these results
        L += ["", commands.read_text(encoding="utf-8").rstrip()]
    elif command:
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
    res = collect(out)
    L += [
        "",
        "### Average reward, episode length and reward per step",
        "",
        "The paper's average reward sums rewards over an episode, so it scales with the episode length. "
        "*Reward per step* is the average reward divided by the mean episode length of the same run (the "
        "mean over all execution steps of the all-agent mean reward). The paper's implied length is "
        "50,000 / its execution episodes, and its implied reward per step its average reward over that.",
        "",
        *_per_step_lines(table, res),
        "",
        "## Training budget and replay data",
        "",
        "Gradient updates and environment steps from each run's `summary.json`; the stored fraction is the "
        "share of the training steps whose transition entered the replay buffer (from `summary.json`, or "
        "summed over the episode log's `stored` field; runs trained before the field existed have "
        "neither and are not counted). MADDPG and the masked variant store every transition.",
        "",
        *_budget_lines(res, _side_grids(out)),
    ]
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
        "## Results per seed",
        "",
        *_per_seed_lines(res),
        *_section(
            "Skill against the scripted anchors",
            "Each run's defenders against the scripted attackers, and its attackers against the scripted "
            "defenders (`odg_env.eval.scripted`), on the league's worlds of the scenario (`freeze` mode, "
            "episodes `0 .. n-1` of `odg-league-v0`'s seed tree; the same worlds for every run), from "
            "`skill.json` of every run with its actors at hand (`policy.npz`: seeds 0, 5 and 6 of the "
            "committed runs, and the runs trained since). Counts are pooled over the seeds listed, with a 95% Wilson "
            "interval over the pooled episodes (it ignores the spread between seeds). *Held*: the episode "
            "ends without a target hit (defenders win or timeout). The last rows are the scripted "
            "defenders against the scripted attackers.",
            _skill_lines(res),
        ),
        *(["## Ablations", "", *_ablation_lines(out)] if _ablation_lines(out) else []),
        *_section(
            "Sensitivity to the constants the paper does not give",
            "Grids under `" + rel + "/sensitivity/<name>` (the paper's 8,000 episodes, the seeds listed), "
            "each changing one constant against the defaults of the main grid. With fewer than 3 seeds no "
            "difference is bold: the interval is then the range of the paired differences.",
            _sensitivity_lines(out),
        ),
        *_section(
            "Converged budget: 5x the gradient updates",
            "Runs under `" + rel + "/converged`: the same 8,000 episodes and environment steps with an "
            "update every 20 steps instead of 100, against the main runs of the same seeds. Training curves "
            "of both budgets: `" + rel + "/converged/fig_budget_curves.png`.",
            _converged_lines(out),
        ),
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
    if (Path(out) / "converged" / "runs").is_dir():
        plot_budget_curves(
            {"paper's budget (update every 100 steps)": Path(out) / "runs",
             "5x updates (every 20 steps)": Path(out) / "converged" / "runs"},
            Path(out) / "converged" / "fig_budget_curves.png",
        )  # fmt: skip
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
    skill_episodes: int = 0,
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
        skill_episodes: If positive, every evaluated run of the grid with its actors at hand
            (``policy.npz``) and no ``skill.json`` yet also plays this many episodes against the scripted
            anchors (:func:`fa_maddpg.common.evaluation.scripted_skill`); runs on a modified game are
            skipped. ``0`` (default): no skill matches.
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
    if skill_episodes:
        for c in configs:
            run = Path(c["out_dir"])
            ready = (run / "eval.json").exists() and (run / "policy.npz").exists()
            if not c["env"] and ready and not (run / SKILL).exists():
                scripted_skill(run, skill_episodes)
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


# ------------------------------------------------------------------ further tables of the report
def _section(title: str, intro: str, lines: list[str]) -> list[str]:
    """A report section, or nothing when it has no table."""
    return [f"## {title}", "", intro, "", *lines, ""] if lines else []


def _cells(table: dict[str, Any]) -> list[tuple[str, str]]:
    """``(scenario, algorithm)`` of ``table`` in report order."""
    order = [s for s in SCENARIO_ORDER if s in table] + sorted(set(table) - set(SCENARIO_ORDER))
    return [(sc, alg) for sc in order for alg in [a for a in LABELS if a in table[sc]]]


def _range(values: Sequence[float], digits: int = 0) -> str:
    return f"{min(values):,.{digits}f} to {max(values):,.{digits}f}" if values else "n/a"


def _per_step_lines(table: dict[str, Any], res: dict[str, Any]) -> list[str]:
    """Average reward beside episode length and reward per step, ours and the paper's implied ones."""
    L = [
        "| scenario | algorithm | seeds | average reward | mean episode length | reward per step | "
        "paper: average reward | paper: implied length | paper: implied reward per step |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for sc, alg in _cells(table):
        r = table[sc][alg]
        per_step = [float(e["average_reward"]) / float(e["mean_length"]) for e in res[sc][alg]]
        paper = PAPER_TABLE3.get(sc, {}).get(alg)
        if paper:
            plen = 50_000 / paper[0]
            pcells = f"{paper[1]:.2f} | {plen:.1f} | {paper[1] / plen:.2f}"
        else:
            pcells = "- | - | -"
        rw, ml = r["average_reward"], r["mean_length"]
        L.append(
            f"| {sc} | {LABELS[alg]} | {len(r['seeds'])} | {_fmt(rw['mean'], rw['lo'], rw['hi'], 2)} | "
            f"{_fmt(ml['mean'], ml['lo'], ml['hi'], 1)} | {_fmt(*mean_ci(per_step), 2)} | {pcells} |"
        )
    return L


def _stored(ev: dict[str, Any]) -> float:
    """A run's stored fraction: from its ``summary.json``, else from its episode log (NaN if neither has it)."""
    summ = ev.get("train_summary", {})
    if summ.get("stored_fraction") is not None:
        return float(summ["stored_fraction"])
    log = Path(ev["run_dir"]) / "log.jsonl"
    if not has_log(log.parent):
        return math.nan
    return float(stored_share(read_log(log))["stored_fraction"])


def _budget_lines(res: dict[str, Any], grids: Sequence[tuple[str, dict[str, Any]]] = ()) -> list[str]:
    """Gradient updates, environment steps and the stored fraction per cell (then per cell of ``grids``)."""
    L = [
        "| scenario | runs | seeds | gradient updates: mean (range) | environment steps: mean | "
        "stored fraction: mean (range, seeds logged) |",
        "|---|---|---|---|---|---|",
    ]
    cells = [(LABELS[alg], sc, res[sc][alg]) for sc, alg in _cells(res)]
    cells += [(f"{LABELS[alg]}, `{name}`", sc, r[sc][alg]) for name, r in grids for sc, alg in _cells(r)]
    for label, sc, evs in cells:
        ups = [float(e["train_summary"]["updates"]) for e in evs if "train_summary" in e]
        steps = [float(e["train_summary"]["env_steps"]) for e in evs if "train_summary" in e]
        fr = [f for f in (_stored(e) for e in evs) if f == f]
        frac = (
            f"{100 * np.mean(fr):.1f}% ({100 * min(fr):.1f} to {100 * max(fr):.1f}%, {len(fr)})"
            if fr
            else "n/a"
        )
        L.append(
            f"| {sc} | {label} | {len(evs)} | {np.mean(ups):,.0f} ({_range(ups)}) | "
            f"{np.mean(steps):,.0f} | {frac} |"
        )
    return L


def _side_grids(out: str | os.PathLike[str]) -> list[tuple[str, dict[str, Any]]]:
    """``(name, collect(grid))`` of the ablation, sensitivity and converged grids under ``out``."""
    root = Path(out)
    dirs = [*sorted(root.glob("ablation_*")), *sorted(root.glob("sensitivity/*")), root / "converged"]
    return [(str(d.relative_to(root)), collect(d)) for d in dirs if (d / "runs").is_dir() and collect(d)]


def _per_seed_lines(res: dict[str, Any]) -> list[str]:
    """Completion rate and average reward of every seed."""
    seeds = sorted({int(e["train_seed"]) for algs in res.values() for evs in algs.values() for e in evs})
    head = "| scenario | algorithm | " + " | ".join(f"seed {k}" for k in seeds) + " |"
    rule = "|---|---|" + "---|" * len(seeds)
    L: list[str] = []
    for title, key, scale, digits in (
        ("Completion rate (%)", "completion_rate", 100.0, 1),
        ("Average reward", "average_reward", 1.0, 2),
        ("Mean execution episode length (steps)", "mean_length", 1.0, 1),
    ):
        L += [f"{title}:", "", head, rule]
        for sc, alg in _cells(res):
            by = {int(e["train_seed"]): scale * float(e[key]) for e in res[sc][alg]}
            L.append(
                f"| {sc} | {LABELS[alg]} | "
                + " | ".join(f"{by[k]:.{digits}f}" if k in by else "-" for k in seeds)
                + " |"
            )
        L.append("")
    return L


def _wilson_cell(k: int, n: int) -> str:
    lo, hi = stats.wilson_interval(k, n)
    return f"{100 * k / n:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def _skill_lines(res: dict[str, Any]) -> list[str]:
    """Each cell's trained teams against the scripted anchors, pooled over the runs with a ``skill.json``."""
    rows: list[str] = []
    anchors: dict[str, dict[str, int]] = {}
    for sc, alg in _cells(res):
        sk = [
            json.loads((Path(e["run_dir"]) / SKILL).read_text(encoding="utf-8"))
            for e in res[sc][alg]
            if (Path(e["run_dir"]) / SKILL).exists()
        ]
        if not sk:
            continue
        anchors.setdefault(sc, sk[0]["scripted"] | {"episodes": sk[0]["episodes"]})
        n = sum(s["episodes"] for s in sk)
        d_win = sum(s["defenders"]["defenders_win"] for s in sk)
        d_hold = n - sum(s["defenders"]["attackers_win"] for s in sk)
        a_win = sum(s["attackers"]["attackers_win"] for s in sk)
        seeds = ", ".join(str(s["train_seed"]) for s in sorted(sk, key=lambda s: s["train_seed"]))
        rows.append(
            f"| {sc} | {LABELS[alg]} | {seeds} | {n:,} | {_wilson_cell(d_win, n)} | {_wilson_cell(d_hold, n)} | "
            f"{_wilson_cell(a_win, n)} |"
        )
    if not rows:
        return []
    for sc, a in anchors.items():
        n = a["episodes"]
        rows.append(
            f"| {sc} | scripted anchors | - | {n:,} | {_wilson_cell(a['defenders_win'], n)} | "
            f"{_wilson_cell(n - a['attackers_win'], n)} | {_wilson_cell(a['attackers_win'], n)} |"
        )
    return [
        "| scenario | trained team of | seeds | episodes | its defenders v scripted attackers: defenders win "
        "(%) | ... attackers held, no target hit (%) | its attackers v scripted defenders: attackers win (%) |",
        "|---|---|---|---|---|---|---|",
        *rows,
    ]


def _pair_cell(a: Sequence[float], b: Sequence[float], scale: float, digits: int) -> str:
    """``mean(a) / mean(b)`` and the paired difference ``a - b`` with its bootstrap interval."""
    d = [scale * (x - y) for x, y in zip(a, b, strict=True)]
    m, lo, hi = mean_ci(d)
    text = _fmt(m, lo, hi, digits)
    if len(d) >= 3 and lo == lo and (lo > 0 or hi < 0):  # (with 2 seeds the interval is their range)
        text = f"**{text}**"
    return f"{scale * np.mean(a):.{digits}f} / {scale * np.mean(b):.{digits}f} ({text})"


def _versus(
    a: list[dict[str, Any]], b: list[dict[str, Any]]
) -> tuple[list[int], list[dict[str, Any]], list[dict[str, Any]]]:
    ea = {int(e["train_seed"]): e for e in a}
    eb = {int(e["train_seed"]): e for e in b}
    common = sorted(set(ea) & set(eb))
    return common, [ea[k] for k in common], [eb[k] for k in common]


_COMPARED = (("completion_rate", 100.0, 1), ("average_reward", 1.0, 2), ("mean_length", 1.0, 1))


def _compared_cells(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> list[str]:
    """One :func:`_pair_cell` per metric of ``_COMPARED`` for the runs ``a`` and ``b``, paired by seed."""
    return [
        _pair_cell([float(e[k]) for e in a], [float(e[k]) for e in b], scale, digits)
        for k, scale, digits in _COMPARED
    ]


def _grid_config(evs: list[dict[str, Any]], main: dict[str, Any]) -> dict[str, Any]:
    """The config fields of a grid's runs that differ from the main grid's run of the same seed.

    ``main`` is the main grid's ``algorithm -> [eval.json]`` of the scenario: the run of the same
    algorithm and seed if there is one, else any main run of that seed (another algorithm), else the
    :class:`TrainConfig` defaults.
    """

    def config(ev: dict[str, Any]) -> dict[str, Any]:
        return dict(json.loads((Path(ev["run_dir"]) / "config.json").read_text(encoding="utf-8")))

    cfg = config(evs[0])
    same_seed = [e for alg_evs in main.values() for e in alg_evs if e["train_seed"] == cfg["seed"]]
    same_alg = [e for e in same_seed if e.get("algorithm") == cfg["algorithm"]]
    base = config((same_alg or same_seed)[0]) if same_seed else TrainConfig().to_dict()
    ignore = ("algorithm", "scenario", "seed", "out_dir", "progress")
    default = TrainConfig().to_dict()
    return {k: v for k, v in cfg.items() if k not in ignore and v != base.get(k, default.get(k))}


def _sensitivity_lines(out: str | os.PathLike[str]) -> list[str]:
    """FA-MADDPG v MADDPG in every grid of ``<out>/sensitivity/*``, paired by seed.

    A grid without one of the two algorithms takes it from the main runs of the grid's seeds (the same
    game and training for that algorithm); the first row of a scenario is the main grid on those seeds.
    """
    root = Path(out) / "sensitivity"
    grids = sorted(p for p in root.glob("*") if (p / "runs").is_dir()) if root.is_dir() else []
    main = collect(out)
    rows: list[str] = []
    for sc in [s for s in SCENARIO_ORDER if s in main]:
        found = [(g, collect(g).get(sc, {})) for g in grids]
        found = [(g, r) for g, r in found if r]
        if not found:
            continue
        all_seeds = {int(e["train_seed"]) for _, r in found for evs in r.values() for e in evs}
        settings: list[tuple[str, dict[str, Any], set[int]]] = [("defaults (main grid)", {}, all_seeds)]
        for g, r in found:
            desc = "; ".join(
                f"{LABELS[alg]}: "
                + ", ".join(f"`{k}={json.dumps(v)}`" for k, v in _grid_config(evs, main[sc]).items())
                for alg, evs in r.items()
            )
            seeds = {int(e["train_seed"]) for evs in r.values() for e in evs}
            settings.append((f"`{g.name}`: {desc}", r, seeds))
        for name, r, seeds in settings:
            algs = {
                alg: [e for e in r.get(alg, main[sc].get(alg, [])) if int(e["train_seed"]) in seeds]
                for alg in ("fa_maddpg", "maddpg")
            }
            common, ea, eb = _versus(algs["fa_maddpg"], algs["maddpg"])
            if not common:
                continue
            cells = _compared_cells(ea, eb)
            rows.append(f"| {sc} | {name} | {len(common)} | " + " | ".join(cells) + " |")
    if not rows:
        return []
    return [
        "Each cell: FA-MADDPG / MADDPG (mean over seeds), and in parentheses the paired difference "
        "FA-MADDPG - MADDPG with its 95% bootstrap interval over seeds (**bold**: it excludes 0). The "
        "paper's 3v3 gap: completion rate about +37 points (all scenarios), average reward -72.47 v -163.27, "
        "implied episode length 12.8 v 23.9 steps.",
        "",
        "| scenario | setting | seeds | completion rate (%) | average reward | mean episode length |",
        "|---|---|---|---|---|---|",
        *rows,
    ]


def _converged_lines(out: str | os.PathLike[str]) -> list[str]:
    """The runs of ``<out>/converged`` against the main runs of the same algorithm and seed."""
    conv = Path(out) / "converged"
    if not (conv / "runs").is_dir():
        return []
    main, res = collect(out), collect(conv)
    rows: list[str] = []
    gaps: list[str] = []
    for sc in [s for s in SCENARIO_ORDER if s in res]:
        for alg in [a for a in LABELS if a in res[sc]]:
            common, ec, em = _versus(res[sc][alg], main.get(sc, {}).get(alg, []))
            if not common:
                continue
            ups_c = np.mean([e["train_summary"]["updates"] for e in ec if "train_summary" in e])
            ups_m = np.mean([e["train_summary"]["updates"] for e in em if "train_summary" in e])
            cells = _compared_cells(ec, em)
            changed = ", ".join(f"`{k}={v}`" for k, v in _grid_config(res[sc][alg], main.get(sc, {})).items())
            rows.append(
                f"| {sc} | {LABELS[alg]}, {changed} | {len(common)} | {ups_c:,.0f} / {ups_m:,.0f} | "
                + " | ".join(cells)
                + " |"
            )
        for budget, grid in (("paper's budget (main runs)", main), ("5x updates", res)):
            algs = grid.get(sc, {})
            if "fa_maddpg" not in algs or "maddpg" not in algs:
                continue
            conv_seeds = {int(e["train_seed"]) for e in res[sc].get("fa_maddpg", [])}
            fa = [e for e in algs["fa_maddpg"] if int(e["train_seed"]) in conv_seeds]
            common, ea, eb = _versus(fa, algs["maddpg"])
            if common:
                cells = _compared_cells(ea, eb)
                gaps.append(f"| {sc} | {budget} | {len(common)} | " + " | ".join(cells) + " |")
    if not rows:
        return []
    return [
        "Each cell: 5x updates / paper's budget (mean over seeds), and in parentheses the paired "
        "difference with its 95% bootstrap interval (**bold**: it excludes 0).",
        "",
        "| scenario | runs | seeds | gradient updates | completion rate (%) | average reward | mean episode length |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
        "FA-MADDPG / MADDPG at each budget, and their paired difference:",
        "",
        "| scenario | budget | seeds | completion rate (%) | average reward | mean episode length |",
        "|---|---|---|---|---|---|",
        *gaps,
    ]
