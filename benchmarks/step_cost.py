"""The work of one step, counted in ways that do not depend on the machine's load.

Three measures of ``BatchedODG.step`` (and of the PettingZoo ``parallel_env`` step, ``--target
parallel``, and of MPE2's ``simple_tag`` step, ``--target mpe2``), each in a loop with random actions
that resets finished worlds by mask like ``bench_env.py``'s core loop (the PettingZoo targets run
``bench_env.py``'s own PettingZoo loop, which resets when the episode ends):

* ``calls``: Python and C function calls per step, counted with ``sys.setprofile`` (the resets are not
  counted);
* ``time``: process time per step, the median of ``--repeats`` runs of ``--steps`` steps (CPU time, not
  wall time: another process on the machine slows it much less);
* ``instr``: instructions per step counted by valgrind's callgrind, which collects only inside the
  ``map`` that runs the timed steps (``--toggle-collect=map_next``: start-up and warm-up are not counted).
  Needs valgrind; slow. ``--callgrind-out FILE`` keeps the profile (``callgrind_annotate FILE``).

Run it with the code to measure first on the path, e.g. side by side with another checkout::

    PYTHONPATH=/path/to/checkout python benchmarks/step_cost.py --worlds 1 4096 65536 --measure calls time

Prints one line per target and batch size and, with ``--json``, writes them as JSON. With ``mpe2``
among several targets, a line per other target gives its measures over MPE2's: ``--target parallel
mpe2 --worlds 1 --measure instr`` prints the instructions of a ``parallel_env`` step per MPE2 step, the
speed goal of the PettingZoo env (at least 5x MPE2) in a form the machine's load does not change::

    python benchmarks/step_cost.py --target parallel mpe2 --worlds 1 --measure instr calls --steps 1000
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

MEASURES = ("calls", "time", "instr")
TARGETS = ("core", "parallel", "mpe2")


def _loop(target: str, config: Any, num_worlds: int, backend: str, dtype: str | None) -> Callable[[], None]:
    """One step (and the resets it makes necessary) of a seeded random-action loop.

    ``parallel`` and ``mpe2`` run ``bench_env.py``'s PettingZoo loop (random actions from a pool, the
    per-agent action dict built in the loop, a reset when the episode ends) over odg_env's
    ``parallel_env`` and over MPE2's ``simple_tag`` with ``bench_env.py``'s settings.
    """
    if target in ("parallel", "mpe2"):
        import bench_env  # beside this file

        if target == "parallel":
            from odg_env import parallel_env

            env = parallel_env(config)
        else:
            found = bench_env.mpe2_tag()
            if isinstance(found, str):
                raise SystemExit(f"--target mpe2 needs mpe2 (pip install -e '.[bench]'): {found}")
            kwargs = dict(
                bench_env.MPE2_KWARGS, num_adversaries=config.n_defenders, num_good=config.n_attackers
            )
            env = found[0].parallel_env(**kwargs)
        run = bench_env.parallel_env_loop(env, seed=0)
        return lambda: run(1)
    from odg_env import BatchedODG

    rng = np.random.default_rng(0)
    # (tune_chunks=False: the automatic chunk size itself, not one chosen by the wall time of a trial.)
    sim = BatchedODG(config, num_worlds=num_worlds, backend=backend, dtype=dtype, tune_chunks=False)
    size = max(2, min(16, 2**26 // (num_worlds * config.n_agents * 16)))
    pool_b = [sim.backend.asarray(a) for a in rng.uniform(-1.0, 1.0, (size, num_worlds, config.n_agents, 2))]
    sim.reset(seed=0)
    t = 0

    def step_core() -> None:
        nonlocal t
        sim.step(pool_b[t % size])
        t += 1
        done = sim.done
        if done.any():
            sim.reset(mask=done)

    return step_core


def count_calls(step: Callable[[], None], steps: int) -> tuple[float, float]:
    """Mean ``(C calls, Python calls)`` per step over ``steps`` steps."""
    counts = {"c_call": 0, "call": 0}

    def prof(frame: Any, event: str, arg: Any) -> None:
        if event in counts:
            counts[event] += 1

    sys.setprofile(prof)
    try:
        for _ in range(steps):
            step()
    finally:
        sys.setprofile(None)
    return counts["c_call"] / steps, counts["call"] / steps


def process_time(step: Callable[[], None], steps: int, repeats: int) -> float:
    """Median process seconds per step over ``repeats`` runs of ``steps`` steps."""
    per = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(steps):
            step()
        per.append((time.process_time() - t0) / steps)
    return statistics.median(per)


def instructions(argv: list[str], steps: int, out_file: str | None = None) -> float:
    """Instructions per step of ``steps`` steps, counted by callgrind inside the loop's ``map`` only."""
    env = dict(os.environ, PYTHONHASHSEED="0", OMP_NUM_THREADS="1")
    cmd = [
        "valgrind",
        "--tool=callgrind",
        "--collect-atstart=no",
        "--toggle-collect=map_next",
        f"--callgrind-out-file={out_file or os.devnull}",
        sys.executable,
        __file__,
        *argv,
        "--run-only",
        str(steps),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    match = re.search(r"Collected\s*:\s*(\d+)", out.stderr)
    if not match:
        raise RuntimeError(f"no instruction count in callgrind's output:\n{out.stderr[-2000:]}")
    return int(match.group(1)) / steps


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--target", choices=TARGETS, nargs="+", default=["core"])
    parser.add_argument("--worlds", type=int, nargs="+", default=[1, 4096])
    parser.add_argument("--agents", default="3v3", help="DvA, e.g. 3v3 or 20v20")
    parser.add_argument("--backend", default="numpy")
    parser.add_argument("--dtype", default=None)
    parser.add_argument("--measure", nargs="+", choices=MEASURES, default=["calls", "time"])
    parser.add_argument("--steps", type=int, default=0, help="steps per run (0: from the batch size)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--warmup", type=int, default=20)
    parser.add_argument("--json", default=None, help="also write the results to this file")
    parser.add_argument("--callgrind-out", default=None, help="keep the callgrind profile of instr here")
    parser.add_argument("--run-only", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if set(args.target) & {"parallel", "mpe2"} and args.worlds != [1]:
        parser.error(f"--target parallel and mpe2 step one world: give --worlds 1, not {args.worlds}")

    from odg_env import ODGConfig

    nd, na = (int(v) for v in args.agents.lower().split("v"))
    config = ODGConfig(n_defenders=nd, n_attackers=na)
    if args.run_only:  # a child of ``instr``: warm up and run, nothing else
        step = _loop(args.target[0], config, args.worlds[0], args.backend, args.dtype)
        for _ in range(args.warmup):
            step()
        for _ in map(lambda _: step(), range(args.run_only)):  # callgrind collects inside map_next
            pass
        return 0
    results = []
    for b in args.worlds:
        for target in args.target:
            results.append(_measure(args, target, config, b))
            print(json.dumps(results[-1]), flush=True)
        results.extend(_ratios([r for r in results if "target" in r and r["worlds"] == b]))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(results, f, indent=1)
    return 0


def _measure(args: argparse.Namespace, target: str, config: Any, b: int) -> dict[str, Any]:
    """One row: the measures of ``args.measure`` of ``target`` at ``b`` worlds."""
    steps = args.steps or max(3, min(2000, 2_000_000 // (b * config.n_agents**2)))
    row: dict[str, Any] = {"target": target, "agents": args.agents, "worlds": b, "steps": steps}
    for m in args.measure:
        if m == "instr":
            child = [
                "--target", target, "--worlds", str(b), "--agents", args.agents,
                "--backend", args.backend, "--warmup", str(min(args.warmup, 5)),
            ] + (["--dtype", args.dtype] if args.dtype else [])  # fmt: skip
            row["instructions"] = instructions(child, max(1, steps // 10), args.callgrind_out)
            continue
        step = _loop(target, config, b, args.backend, args.dtype)
        for _ in range(args.warmup):
            step()
        if m == "calls":
            row["c_calls"], row["py_calls"] = count_calls(step, min(steps, 200))
        else:
            row["process_s"] = process_time(step, steps, args.repeats)
    return row


def _ratios(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each odg_env target's measures over MPE2's (the work of one of its steps per MPE2 step), printed."""
    mpe = next((r for r in rows if r["target"] == "mpe2"), None)
    out = []
    for r in rows:
        if mpe is None or r["target"] == "mpe2":
            continue
        keys = [k for k in ("instructions", "c_calls", "py_calls", "process_s") if k in r and mpe.get(k)]
        ratio = {"ratio": f"{r['target']}/mpe2", "worlds": r["worlds"]} | {k: r[k] / mpe[k] for k in keys}
        print(json.dumps(ratio), flush=True)
        out.append(ratio)
    return out


if __name__ == "__main__":
    raise SystemExit(main())
