"""Statistics of evaluation samples: the bootstrap confidence interval and the estimate it gives.

:func:`bootstrap_ci` is the one percentile-bootstrap interval of the project: the evaluation runner, the
leaderboard and the reproduction tables of :mod:`fa_maddpg` all use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Resampled indices drawn at once (a 128 MiB int64 array); a larger bootstrap runs in blocks.
_ONE_DRAW = 2**24


def bootstrap_ci(
    values: NDArray[np.float64] | Sequence[float],
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap confidence interval of the mean (rliable's default method).

    Args:
        values: Samples, e.g. one per episode or one per training seed.
        reps: Bootstrap resamples.
        confidence: Coverage of the interval.
        seed: Seed of the resampling generator.
    """
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or len(x) == 0:
        raise ValueError(f"values must be a non-empty 1-D sequence, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("values must be finite")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if len(x) == 1:
        return float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    if reps * len(x) <= _ONE_DRAW:
        means = x[rng.integers(0, len(x), size=(reps, len(x)))].mean(axis=1)
    else:  # in blocks of resamples, so that memory stays bounded for long evaluations
        block = max(1, _ONE_DRAW // len(x))
        means = np.concatenate(
            [
                x[rng.integers(0, len(x), size=(min(block, reps - start), len(x)))].mean(axis=1)
                for start in range(0, reps, block)
            ]
        )
    tail = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(means, [tail, 100.0 - tail])
    return float(lo), float(hi)


@dataclass(frozen=True)
class Estimate:
    """A mean with its 95% bootstrap confidence interval."""

    mean: float
    low: float
    high: float

    @classmethod
    def of(cls, values: NDArray[np.float64], seed: int = 0) -> Estimate:
        lo, hi = bootstrap_ci(values, seed=seed)
        return cls(float(np.mean(values)), lo, hi)

    def __str__(self) -> str:
        return f"{self.mean:.3f} [{self.low:.3f}, {self.high:.3f}]"
