"""Statistics of evaluation samples: the bootstrap confidence interval and the estimate it gives.

:func:`bootstrap_ci` is the one percentile-bootstrap interval of the project: the evaluation runner, the
leaderboard and the reproduction tables of :mod:`fa_maddpg` all use it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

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


# --------------------------------------------------------------------------------------------------
# Special functions (numpy only): the regularized incomplete beta function and its inverse.
# --------------------------------------------------------------------------------------------------

_lgamma = np.frompyfunc(math.lgamma, 1, 1)

#: Relative accuracy of the continued fraction of the incomplete beta function.
_CF_EPS = 1e-15
_CF_TINY = 1e-300


def _log_beta(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(_lgamma(a) + _lgamma(b) - _lgamma(a + b), dtype=np.float64)


def _beta_continued_fraction(
    a: NDArray[np.float64], b: NDArray[np.float64], x: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Continued fraction of the incomplete beta function (modified Lentz), elementwise.

    It converges quickly for ``x < (a + 1) / (a + b + 2)``, the only case :func:`_betainc` uses it for;
    the number of terms grows like ``sqrt(max(a, b))``.
    """

    def nonzero(v: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.where(np.abs(v) < _CF_TINY, _CF_TINY, v)

    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c = np.ones_like(x)
    d = 1.0 / nonzero(1.0 - qab * x / qap)
    h = d.copy()
    for m in range(1, 100_000):
        m2 = 2.0 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 / nonzero(1.0 + aa * d)
        c = nonzero(1.0 + aa / c)
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 / nonzero(1.0 + aa * d)
        c = nonzero(1.0 + aa / c)
        delta = d * c
        h *= delta
        if np.all(np.abs(delta - 1.0) < _CF_EPS):
            break
    return h


def _betainc(
    a: ArrayLike, b: ArrayLike, x: ArrayLike, log_beta: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """The regularized incomplete beta function ``I_x(a, b)`` for ``a, b > 0``, ``0 <= x <= 1``."""
    a_, b_, x_ = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (a, b, x)))
    lb = _log_beta(a_, b_) if log_beta is None else np.broadcast_to(log_beta, a_.shape)
    out = np.where(x_ >= 1.0, 1.0, 0.0)
    inner = (x_ > 0.0) & (x_ < 1.0)
    if not inner.any():
        return out
    a_, b_, x_, lb = a_[inner], b_[inner], x_[inner], lb[inner]
    swap = x_ > (a_ + 1.0) / (a_ + b_ + 2.0)
    # I_x(a, b) = 1 - I_{1-x}(b, a): the continued fraction is evaluated where it converges fast.
    ca, cb, cx = np.where(swap, b_, a_), np.where(swap, a_, b_), np.where(swap, 1.0 - x_, x_)
    log_front = ca * np.log(cx) + cb * np.log1p(-cx) - lb
    part = np.exp(log_front) * _beta_continued_fraction(ca, cb, cx) / ca
    out[inner] = np.clip(np.where(swap, 1.0 - part, part), 0.0, 1.0)
    return out


def _beta_ppf(
    q: ArrayLike, a: ArrayLike, b: ArrayLike, start: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Quantile of the beta distribution, ``0 < q < 1``: Newton's method on :func:`_betainc`.

    Every step that would leave the bracket ``[lo, hi]`` known to hold the root is a bisection step
    instead, so it converges for all inputs; it stops at a relative step (or bracket) of ``1e-13``.
    ``start`` (in (0, 1)) is the first guess, the mean ``a / (a + b)`` by default.
    """
    q_, a_, b_ = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (q, a, b)))
    lb = _log_beta(a_, b_)
    lo, hi = np.zeros(q_.shape), np.ones(q_.shape)
    x = a_ / (a_ + b_) if start is None else np.broadcast_to(np.asarray(start, dtype=np.float64), q_.shape)
    for _ in range(200):
        f = _betainc(a_, b_, x, lb) - q_
        lo, hi = np.where(f < 0.0, x, lo), np.where(f < 0.0, hi, x)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            pdf = np.exp((a_ - 1.0) * np.log(x) + (b_ - 1.0) * np.log1p(-x) - lb)
            step = x - f / pdf
        new = np.where(np.isfinite(step) & (step >= lo) & (step <= hi), step, 0.5 * (lo + hi))
        done = (np.abs(new - x) <= 1e-13 * np.maximum(x, 1e-300)) | (hi - lo <= 1e-13 * np.maximum(x, 1e-300))
        x = new
        if done.all():
            break
    return np.asarray(x, dtype=np.float64)


def _t_sf(t: float, df: float) -> float:
    """Two-sided tail probability ``P(|T| >= |t|)`` of Student's t with ``df`` degrees of freedom."""
    return float(_betainc(df / 2.0, 0.5, df / (df + t * t)))


def _t_quantile(p: float, df: float) -> float:
    """The ``p`` quantile (``p > 0.5``) of Student's t with ``df`` degrees of freedom, by bisection."""
    lo, hi = 0.0, 1.0
    while _t_sf(hi, df) > 2.0 * (1.0 - p):
        hi *= 2.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if _t_sf(mid, df) > 2.0 * (1.0 - p):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------------------------------
# Intervals for rates.
# --------------------------------------------------------------------------------------------------


def _check_confidence(confidence: object) -> float:
    if isinstance(confidence, bool) or not isinstance(confidence, numbers.Real):
        raise TypeError(f"confidence must be a real number, got {type(confidence).__name__}")
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return float(confidence)


def _whole_numbers(value: object, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value)
    if arr.dtype == np.bool_ or not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise TypeError(f"{name} must be whole numbers (an int or an array of ints), got dtype {arr.dtype}")
    out = arr.astype(np.float64)
    if not np.isfinite(out).all() or (out != np.round(out)).any():
        raise ValueError(f"{name} must be whole numbers, got {value!r}")
    return out


def _counts(successes: object, n: object) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    k = _whole_numbers(successes, "successes")
    m = _whole_numbers(n, "n")
    try:
        k, m = np.broadcast_arrays(k, m)
    except ValueError:
        raise ValueError(f"successes and n must have the same shape, got {k.shape} and {m.shape}") from None
    if (m < 1).any():
        raise ValueError(f"n must be at least 1, got {n!r}")
    if (k < 0).any() or (k > m).any():
        raise ValueError(f"successes must be in [0, n], got successes={successes!r}, n={n!r}")
    return k, m, k.ndim == 0


def _normal_quantile(confidence: float) -> float:
    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def _wilson(
    k: NDArray[np.float64], m: NDArray[np.float64], conf: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    z = _normal_quantile(conf)
    z2 = z * z
    center = (k + z2 / 2.0) / (m + z2)
    half = z / (m + z2) * np.sqrt(k * (m - k) / m + z2 / 4.0)
    low = np.where(k == 0, 0.0, np.clip(center - half, 0.0, 1.0))
    high = np.where(k == m, 1.0, np.clip(center + half, 0.0, 1.0))
    return low, high


@overload
def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]: ...
@overload
def wilson_interval(successes: ArrayLike, n: ArrayLike, confidence: float = 0.95) -> tuple[Any, Any]: ...
def wilson_interval(successes: ArrayLike, n: ArrayLike, confidence: float = 0.95) -> tuple[Any, Any]:
    """Wilson score interval of a binomial rate ``successes / n``.

    The interval inverts the normal score test, so it does not collapse at 0 or ``n`` successes
    (``[0, z^2 / (n + z^2)]`` at zero) and keeps close to nominal coverage near the edges.

    Args:
        successes: Successes (whole numbers in ``[0, n]``), a number or an array.
        n: Trials (whole numbers, at least 1), broadcast against ``successes``.
        confidence: Nominal coverage, in (0, 1).

    Returns:
        ``(low, high)``: floats for scalar inputs, arrays of the broadcast shape otherwise.
    """
    conf = _check_confidence(confidence)
    k, m, scalar = _counts(successes, n)
    low, high = _wilson(k, m, conf)
    if scalar:
        return float(low), float(high)
    return low, high


@overload
def clopper_pearson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]: ...
@overload
def clopper_pearson_interval(
    successes: ArrayLike, n: ArrayLike, confidence: float = 0.95
) -> tuple[Any, Any]: ...
def clopper_pearson_interval(successes: ArrayLike, n: ArrayLike, confidence: float = 0.95) -> tuple[Any, Any]:
    """Clopper-Pearson ("exact") interval of a binomial rate ``successes / n``.

    The bounds are beta quantiles, ``Beta(alpha/2; k, n-k+1)`` and ``Beta(1-alpha/2; k+1, n-k)``, with
    ``low = 0`` at ``k = 0`` and ``high = 1`` at ``k = n``; its coverage is at least the nominal one for
    every true rate (it is conservative). The quantiles are computed with numpy only, by bisection on
    the regularized incomplete beta function (a continued fraction).

    Args:
        successes: Successes (whole numbers in ``[0, n]``), a number or an array.
        n: Trials (whole numbers, at least 1), broadcast against ``successes``.
        confidence: Nominal coverage, in (0, 1).

    Returns:
        ``(low, high)``: floats for scalar inputs, arrays of the broadcast shape otherwise.
    """
    conf = _check_confidence(confidence)
    k, m, scalar = _counts(successes, n)
    alpha = 1.0 - conf
    low = np.zeros(k.shape)
    high = np.ones(k.shape)
    pos, below = k > 0, k < m
    # One vectorised solve for both bounds, started at the Wilson bounds (close to the exact ones).
    w_low, w_high = _wilson(k, m, conf)
    kp, mp, kb, mb = k[pos], m[pos], k[below], m[below]
    both = _beta_ppf(
        np.concatenate([np.full(kp.shape, alpha / 2.0), np.full(kb.shape, 1.0 - alpha / 2.0)]),
        np.concatenate([kp, kb + 1.0]),
        np.concatenate([mp - kp + 1.0, mb - kb]),
        start=np.concatenate([w_low[pos], w_high[below]]).clip(1e-300, 1.0 - 1e-16),
    )
    low[pos], high[below] = both[: kp.size], both[kp.size :]
    if scalar:
        return float(low), float(high)
    return low, high
