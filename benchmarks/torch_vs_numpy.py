"""torch on one CPU thread against numpy, ``BatchedODG`` 3v3: alternating fresh processes, one ratio each.

The benchmark's goal "torch float32 1 thread / numpy at B = 65536 > 1" in a few minutes instead of a full
``bench_env.py`` run (``--torch-threads 2``: torch on two intra-op threads, numpy's step has one)::

    python benchmarks/torch_vs_numpy.py --worlds 65536 --pairs 5

Each pair times numpy, torch float32 and torch float64, each in a fresh process (``bench_env``'s
``core_loop`` with masked resets, three repeats of ``--seconds``, the median kept), in that order and
in the reverse order in the next pair, so that a drift of the machine's speed favours no contender; it
prints their env-steps/s and the float32/numpy ratio, and the last line the median ratios of the pairs.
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--worlds", type=int, default=65536)
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=1.5)
    parser.add_argument("--torch-threads", type=int, default=1, help="torch's intra-op threads (default 1)")
    parser.add_argument("--child", nargs=2, metavar=("BACKEND", "DTYPE"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.torch_threads < 1:
        parser.error(f"--torch-threads must be at least 1, got {args.torch_threads}")
    if args.child:
        sys.path.insert(0, str(HERE))
        print(child(*args.child, args.worlds, args.seconds, args.torch_threads))
        return 0
    ratios64, ratios32 = [], []
    for k in range(args.pairs):
        rates = {}
        order = list(CONTENDERS.items())
        for name, (backend, dtype) in order if k % 2 == 0 else order[::-1]:
            cmd = [sys.executable, __file__, "--child", backend, dtype, "--worlds", str(args.worlds),
                   "--seconds", str(args.seconds), "--torch-threads", str(args.torch_threads)]  # fmt: skip
            out = subprocess.run(cmd, capture_output=True, text=True, check=True)
            rates[name] = float(out.stdout.split()[-1])
        rates = {name: rates[name] for name in CONTENDERS}
        ratios32.append(rates["torch float32"] / rates["numpy"])
        ratios64.append(rates["torch float64"] / rates["numpy"])
        shown = "  ".join(f"{name} {rate:,.0f}" for name, rate in rates.items())
        print(f"pair {k + 1}: {shown}  float32/numpy {ratios32[-1]:.3f}", flush=True)
    print(f"B={args.worlds}, torch on {args.torch_threads} thread(s): median float32/numpy {statistics.median(ratios32):.3f} "
          f"(min {min(ratios32):.3f}), float64/numpy {statistics.median(ratios64):.3f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
