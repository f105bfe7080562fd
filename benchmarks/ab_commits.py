"""Two checkouts of odg_env side by side: the speed ratio of one loop, in alternating fresh processes.

On a machine whose speed drifts, only a comparison made in the same minutes means anything. This script
runs the same timed loop against two checkouts in turn (``old``, then ``new``, ``--pairs`` times), each
in a fresh process that imports odg_env from that checkout (``PYTHONPATH``), and prints each pair's
env-steps/s and their ratio, then the median ratio::

    git worktree add /tmp/old <commit>
    python benchmarks/ab_commits.py --old /tmp/old --new . --loop sharded --pairs 8

Loops (``bench_env.py``'s own, 3v3, random actions; one timed repeat of at least ``--seconds``
seconds each, after ``bench_env.py``'s warm-up):

* ``core``: ``BatchedODG`` of ``--worlds`` worlds (default 4096), on ``--backend`` (``numpy``, or
  ``torch`` with ``--dtype`` and ``--torch-threads`` intra-op threads, default 1);
* ``sharded``: ``ShardedODG`` of ``--worlds`` worlds (default 8192) in 2 shards, ``copy=False``;
* ``parallel``: the PettingZoo ``parallel_env``, resetting when the episode ends.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

LOOPS = ("core", "sharded", "parallel")


def child(
    loop: str, worlds: int, seconds: float, backend: str = "numpy", dtype: str | None = None, threads: int = 1
) -> float:
    """Env-steps/s of ``loop`` (``bench_env.py``'s loops) with the odg_env this process imports."""
    import bench_env  # (beside this file; it imports odg_env from PYTHONPATH)

    if backend == "torch":
        bench_env._torch_threads(threads)

    from odg_env import ODGConfig, parallel_env
    from odg_env.sim import ShardedODG

    config = ODGConfig()
    if loop == "parallel":
        run = bench_env.parallel_env_loop(parallel_env(), seed=0)
    elif loop == "core":
        run = bench_env.core_loop(config, worlds, 0, backend, dtype)
    else:
        with ShardedODG(config, worlds, workers=2, copy=False) as sim:
            rates, _ = bench_env.measure(bench_env.masked_reset_loop(sim, config, worlds, 0), 1, seconds)
        return rates[0]
    rates, _ = bench_env.measure(run, 1, seconds)
    return rates[0]


def measure(checkout: Path, args: argparse.Namespace) -> float:
    env = {**os.environ, "PYTHONPATH": str(checkout.resolve())}
    cmd = [
        sys.executable,
        __file__,
        "--child",
        args.loop,
        "--worlds",
        str(args.worlds),
        "--seconds",
        str(args.seconds),
        "--backend",
        args.backend,
        "--torch-threads",
        str(args.torch_threads),
        *(["--dtype", args.dtype] if args.dtype else []),
    ]
    out = subprocess.run(cmd, env=env, cwd="/", capture_output=True, text=True, check=False)
    if out.returncode != 0:  # (its error, e.g. an odg_env too old for an option, is the reader's to see)
        raise RuntimeError(f"the child process for {checkout} failed (exit {out.returncode}):\n{out.stderr}")
    return float(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--old", type=Path, help="the checkout to compare against (its repository root)")
    parser.add_argument("--new", type=Path, default=Path(__file__).resolve().parent.parent)
    parser.add_argument("--loop", choices=LOOPS, default="core")
    parser.add_argument(
        "--worlds", type=int, default=None, help="B (default 4096 for core, 8192 for sharded)"
    )
    parser.add_argument("--pairs", type=int, default=6)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--backend", choices=("numpy", "torch"), default="numpy", help="core loop only")
    parser.add_argument("--dtype", choices=("float32", "float64"), default=None, help="torch's float dtype")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch's intra-op threads (default 1)")
    parser.add_argument("--child", choices=LOOPS, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.torch_threads < 1:
        parser.error(f"--torch-threads must be at least 1, got {args.torch_threads}")
    if args.loop != "core" and (args.backend != "numpy" or args.dtype):
        parser.error(f"--backend and --dtype apply to the core loop only, not {args.loop!r}")
    if args.backend == "numpy" and args.dtype not in (None, "float64"):
        parser.error(f"the numpy backend computes in float64, got --dtype {args.dtype}")
    if args.worlds is None:
        args.worlds = 8192 if (args.child or args.loop) == "sharded" else 4096
    if args.child:
        print(child(args.child, args.worlds, args.seconds, args.backend, args.dtype, args.torch_threads))
        return 0
    if args.old is None:
        parser.error("--old is required")
    for path in (args.old, args.new):
        if not (path / "odg_env" / "__init__.py").is_file():
            parser.error(f"{path} is not an odg_env checkout (no odg_env/__init__.py)")
    if args.pairs < 1 or args.seconds <= 0:
        parser.error(f"--pairs must be >= 1 and --seconds > 0, got {args.pairs} and {args.seconds}")
    ratios = []
    on = (
        f" ({args.backend} {args.dtype or 'default dtype'}, {args.torch_threads} thread(s))"
        if args.backend == "torch"
        else ""
    )
    print(
        f"loop {args.loop}{on}, B={args.worlds if args.loop != 'parallel' else 1}: old {args.old}, new {args.new}"
    )
    for i in range(args.pairs):
        old, new = measure(args.old, args), measure(args.new, args)
        ratios.append(new / old)
        print(f"pair {i + 1}: old {old:12,.0f}  new {new:12,.0f}  new/old {new / old:.3f}", flush=True)
    print(f"median new/old {statistics.median(ratios):.3f} (min {min(ratios):.3f}, max {max(ratios):.3f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
