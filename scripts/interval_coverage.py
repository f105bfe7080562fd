"""Measure the coverage of the league's rate intervals by simulation and print it as a Markdown table.

For every number of episodes ``n`` and true win rate ``p`` of the grid, ``--experiments`` binomial
experiments ``k ~ Bin(n, p)`` are drawn (``numpy.random.default_rng(--seed)``) and the fraction of
nominal-95% intervals holding ``p`` is reported for the Wilson interval (the league's), the
Clopper-Pearson interval and the percentile bootstrap (1,000 resamples; the old leaderboard's), with
:func:`odg_env.eval.stats.simulated_coverage`. A second table gives the exact coverage (a sum of binomial
probabilities, :func:`odg_env.eval.stats.exact_coverage`) over a fine grid of rates: its mean and
minimum. The tests (``tests/test_stats.py``) assert the same properties with tolerances.

Usage::

    python scripts/interval_coverage.py [--experiments 20000] [--seed 99]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from odg_env.eval.stats import (
    bootstrap_rate_interval,
    clopper_pearson_interval,
    exact_coverage,
    simulated_coverage,
    wilson_interval,
)

RATES = (0.0, 0.01, 0.05, 0.5, 0.95, 1.0)
TRIALS = (20, 100, 1000)
INTERVALS = {
    "Wilson": wilson_interval,
    "Clopper-Pearson": clopper_pearson_interval,
    "percentile bootstrap": bootstrap_rate_interval,
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiments", type=int, default=20_000, help="per cell (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=99, help="(default: %(default)s)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    se = np.sqrt(0.95 * 0.05 / args.experiments)
    print(
        f"Simulated coverage of nominal 95% intervals, {args.experiments:,} experiments per cell "
        f"(Monte Carlo standard error {se:.4f} near 0.95), seed {args.seed}:\n"
    )
    print("| n | p | " + " | ".join(INTERVALS) + " |")
    print("|---|---|" + "---|" * len(INTERVALS))
    for n in TRIALS:
        for p in RATES:
            cov = [simulated_coverage(f, p, n, rng, args.experiments) for f in INTERVALS.values()]
            print(f"| {n} | {p:g} | " + " | ".join(f"{c:.3f}" for c in cov) + " |")
    rates = np.linspace(0.0005, 0.9995, 1999)
    print("\nExact coverage over 1,999 rates in [0.0005, 0.9995]:\n")
    print("| n | Wilson mean | Wilson min | Clopper-Pearson mean | Clopper-Pearson min |")
    print("|---|---|---|---|---|")
    for n in TRIALS:
        w = exact_coverage(wilson_interval, n, rates)
        c = exact_coverage(clopper_pearson_interval, n, rates)
        print(f"| {n} | {w.mean():.3f} | {w.min():.3f} | {c.mean():.3f} | {c.min():.3f} |")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
