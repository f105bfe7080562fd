"""torch on the CPU against numpy, ``BatchedODG`` 3v3: alternating fresh processes (or rounds in one process).

The benchmark's goal "torch float32 1 thread / numpy at B = 65536 > 1" in a few minutes instead of a full
``bench_env.py`` run (``--torch-threads 2``: torch on two intra-op threads, numpy's step has one)::

    python benchmarks/torch_vs_numpy.py --worlds 65536 --pairs 5

Each pair times numpy, torch float32 and torch float64, each in a fresh process (``bench_env``'s
``core_loop`` with masked resets, three repeats of ``--seconds``, the median kept), in that order and
in the reverse order in the next pair, so that a drift of the machine's speed favours no contender; it
prints their env-steps/s and the float32/numpy ratio, and the last line the median ratios of the pairs
and how many pairs are above 1.

``--same-process`` measures the same three loops in one process instead: each simulator is built (and
its chunk-size trial run) as in a fresh process, then the three loops take turns, one repeat of
``--seconds`` each, in alternating order, for ``--pairs`` rounds; each round gives one ratio per dtype.
A drift of the machine's speed within seconds, which separate fresh processes can straddle, then
affects the contenders of a round alike. The three loops share one heap and cache, though, and with
``--torch-threads 2`` torch's idle OpenMP workers may still spin on the second core while numpy is
timed::

    python benchmarks/torch_vs_numpy.py --worlds 65536 --pairs 20 --seconds 0.3 --same-process
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CONTENDERS = {
    "numpy": ("numpy", "none"),
    "torch float32": ("torch", "float32"),
    "torch float64": ("torch", "float64"),
}


def child(backend: str, dtype: str, worlds: int, seconds: float, threads: int = 1) -> float:
    import bench_env

    from odg_env import ODGConfig

    if backend == "torch":
        bench_env._torch_threads(threads)
    run = bench_env.core_loop(ODGConfig(), worlds, 0, backend, None if dtype == "none" else dtype, None)
    rates, _ = bench_env.measure(run, 3, seconds)
    return statistics.median(rates)


def same_process(worlds: int, rounds: int, seconds: float, threads: int = 1) -> list[dict[str, float]]:
    """The env-steps/s of each contender in each of ``rounds`` rounds of alternating repeats, in one
    process (see the module's docstring)."""
    import bench_env

    from odg_env import ODGConfig

    previous = bench_env._torch_threads(threads)
    try:
        loops = {
            name: bench_env.core_loop(
                ODGConfig(), worlds, 0, backend, None if dtype == "none" else dtype, None
            )
            for name, (backend, dtype) in CONTENDERS.items()
        }
        measured = bench_env.measure_alternating(list(loops.values()), rounds, seconds, mirrored=True)
    finally:
        bench_env._torch_threads(previous)  # (the caller's count back)
    return [{name: rates[k] for name, (rates, _) in zip(loops, measured, strict=True)} for k in range(rounds)]


def fresh_pair(k: int, args: argparse.Namespace) -> dict[str, float]:
    """Pair ``k``: each contender in a fresh process, in order (reversed for odd ``k``)."""
    rates = {}
    order = list(CONTENDERS.items())
    for name, (backend, dtype) in order if k % 2 == 0 else order[::-1]:
        cmd = [sys.executable, __file__, "--child", backend, dtype, "--worlds", str(args.worlds),
               "--seconds", str(args.seconds), "--torch-threads", str(args.torch_threads)]  # fmt: skip
        out = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rates[name] = float(out.stdout.split()[-1])
    return {name: rates[name] for name in CONTENDERS}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--worlds", type=int, default=65536)
    parser.add_argument("--pairs", type=int, default=5, help="pairs (rounds with --same-process), default 5")
    parser.add_argument("--seconds", type=float, default=1.5)
    parser.add_argument("--torch-threads", type=int, default=1, help="torch's intra-op threads (default 1)")
    parser.add_argument(
        "--same-process",
        action="store_true",
        help="all contenders in this process, one repeat each in turn, for --pairs rounds",
    )
    parser.add_argument("--child", nargs=2, metavar=("BACKEND", "DTYPE"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.torch_threads < 1:
        parser.error(f"--torch-threads must be at least 1, got {args.torch_threads}")
    if args.worlds < 1 or args.pairs < 1 or not args.seconds > 0:
        parser.error(
            f"--worlds and --pairs must be at least 1 and --seconds above 0, got {args.worlds}, "
            f"{args.pairs} and {args.seconds}"
        )
    if str(HERE) not in sys.path:  # (bench_env, for the child and --same-process)
        sys.path.insert(0, str(HERE))
    if args.child:
        print(child(*args.child, args.worlds, args.seconds, args.torch_threads))
        return 0
    if args.same_process:
        rounds = same_process(args.worlds, args.pairs, args.seconds, args.torch_threads)
    ratios64, ratios32 = [], []
    for k in range(args.pairs):
        rates = rounds[k] if args.same_process else fresh_pair(k, args)
        ratios32.append(rates["torch float32"] / rates["numpy"])
        ratios64.append(rates["torch float64"] / rates["numpy"])
        shown = "  ".join(f"{name} {rate:,.0f}" for name, rate in rates.items())
        kind = "round" if args.same_process else "pair"
        print(f"{kind} {k + 1}: {shown}  float32/numpy {ratios32[-1]:.3f}", flush=True)
    above = sum(r > 1 for r in ratios32), sum(r > 1 for r in ratios64)
    where = "one process" if args.same_process else "fresh processes"
    print(f"B={args.worlds}, torch on {args.torch_threads} thread(s), {where}: "
          f"median float32/numpy {statistics.median(ratios32):.3f} (min {min(ratios32):.3f}, above 1 in {above[0]} of "
          f"{len(ratios32)}), float64/numpy {statistics.median(ratios64):.3f} (above 1 in {above[1]})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
