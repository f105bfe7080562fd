"""Statistics of evaluation samples: intervals for rates, paired comparisons, seed aggregates, ranks.

Everything here is pure (arrays in, small frozen dataclasses or floats out), seeded through
``np.random.Generator`` where it resamples, and numpy-only except the two rliable aggregates. The
ratings of a league matrix (Bradley-Terry, Nash averaging, alpha-Rank) are in
:mod:`odg_env.eval.ratings`.

- :func:`bootstrap_ci` (and :class:`Estimate`): the percentile bootstrap of a mean, used by the
  evaluation runner, the leaderboard and :mod:`fa_maddpg`'s reproduction tables. Good for means of
  continuous returns; **not** for win rates near 0% or 100%: with 0 or ``n`` wins every resample is
  the same and the interval has zero width. Measured coverage of a nominal 95% (2,000 simulated
  experiments each): 0.18 at p = 0.01 and 0.63 at p = 0.05 with n = 20, 0.61 at p = 0.01 with n = 100.
- :func:`wilson_interval`: the Wilson score interval of a binomial rate, the league's default for
  win rates. It inverts the score test, never has zero width and is nearly centred on nominal
  coverage; its coverage oscillates with ``p`` and dips where ``n p`` is small. On the tests' grid
  (p in {0, 0.01, 0.05, 0.5, 0.95, 1}, n in {20, 100, 1000}) its exact coverage (a sum of binomial
  probabilities) is 0.921 to 1.0, the lowest at n = 100, p = 0.01 and 0.925 at n = 20, p = 0.05
  (simulated with 2,000 experiments: 0.914 to 1.0). On a fine grid of p it averages 0.95 but dips
  to 0.84 (n = 20) and 0.86 (n = 100) in a narrow band near p = 0.2 / n and 1 - 0.2 / n: for claims
  about cells near 0% or 100% with few episodes, prefer Clopper-Pearson.
- :func:`clopper_pearson_interval`: the exact (beta-quantile) interval; coverage at least nominal
  for every ``p`` and ``n`` (exact coverage on the grid 0.954 to 1.0; simulated 0.946 to 1.0), at the
  price of width. Use it where a claim must hold conservatively (e.g. "this defender wins at least
  x% against the anchor"). Computed with numpy
  only: Newton steps, bracketed by bisection, on the regularized incomplete beta function (a
  continued fraction); it matches scipy's ``beta.ppf`` to about 1e-13 for n <= 1000 (1e-9 relative at
  n = 1e5, where the log-gamma terms lose digits).
- :func:`paired_difference`: two submissions on the same worlds (same seeds and opponents), compared
  per world. Pairing removes the variance the worlds share, so fewer episodes resolve a difference
  than two separate intervals need. Binary outcomes get the Agresti-Min adjusted Wald interval of the
  difference of paired proportions (coverage measured 0.944 to 1.0 for n in {20, 100, 1000}, rates
  from 0.02 to 1) and the exact McNemar test; the plain t interval on 0/1 differences collapses when
  all pairs agree (coverage 0.46 at 100% against 97% with n = 20). Real-valued outcomes get the
  Student-t interval of the differences. Assumes the worlds are independent of each other.
- :func:`aggregate_seeds` and :func:`probability_of_improvement`: a submission trained with several
  seeds, summarised as rliable recommends (Agarwal et al. 2021, "Deep RL at the edge of the
  statistical precipice"): the interquartile mean (robust to one bad seed, more efficient than the
  median), mean, median and optimality gap, with stratified bootstrap percentile intervals, and the
  probability that a seed of one submission beats a seed of another. Few seeds make wide intervals:
  that is the honest answer. Needs rliable (the ``train`` extra).
- :func:`cell_bootstrap`: an interval for any aggregate score of the league's win matrix (e.g. a
  defender's mean win rate over attackers), resampling the episodes within every cell.
- :func:`rank_with_ties`: a ranking that shows ties: ``rank = 1 + the number of entries whose
  interval lies entirely above``, ordered by name among equal ranks, so that differences the data
  cannot resolve do not become an order, and the order never depends on insertion order.
"""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odg_env._extras import raise_missing_extra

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


@functools.lru_cache(maxsize=256)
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
    bad = ~np.isfinite(out) | (out != np.round(out))
    if bad.any():
        raise ValueError(f"{name} must be whole numbers, got {float(out[bad].flat[0])!r}")
    return out


def _counts(successes: object, n: object) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    k = _whole_numbers(successes, "successes")
    m = _whole_numbers(n, "n")
    try:
        k, m = np.broadcast_arrays(k, m)
    except ValueError:
        raise ValueError(f"successes and n must have the same shape, got {k.shape} and {m.shape}") from None
    if (m < 1).any():
        raise ValueError(f"n must be at least 1, got {m[m < 1].flat[0]:g}")
    bad = (k < 0) | (k > m)
    if bad.any():
        raise ValueError(
            f"successes must be in [0, n], got successes={k[bad].flat[0]:g}, n={m[bad].flat[0]:g}"
        )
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


# --------------------------------------------------------------------------------------------------
# Paired differences between two submissions on the same worlds.
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PairedDifference:
    """The mean of ``a - b`` over paired episodes, with its interval and tests.

    Attributes:
        mean: Mean paired difference ``mean(a - b)``.
        low: Lower bound of the interval of the mean difference (see ``method``).
        high: Upper bound of that interval.
        method: ``"agresti-min"`` for binary outcomes (the adjusted Wald interval of a difference of
            paired proportions), ``"t"`` otherwise (the Student-t interval of the paired differences).
        p_value: Two-sided p-value of the paired t-test of "no difference".
        prob_a_better: Fraction of pairs where ``a > b``, ties counted half.
        n: Number of pairs.
        confidence: Coverage of the interval.
        mcnemar_p_value: Two-sided exact McNemar p-value when both outcomes are binary (0/1), else
            None: the binomial test of the discordant pairs, ``a`` won and ``b`` lost against the reverse.
        a_only: Pairs where only ``a`` succeeded (binary outcomes; 0 otherwise).
        b_only: Pairs where only ``b`` succeeded (binary outcomes; 0 otherwise).
    """

    mean: float
    low: float
    high: float
    method: str
    p_value: float
    prob_a_better: float
    n: int
    confidence: float
    mcnemar_p_value: float | None
    a_only: int
    b_only: int


#: An interval of a rate: ``(successes, n) -> (low, high)``, vectorised over ``successes``.
RateInterval = Callable[[NDArray[np.int64], int], tuple[Any, Any]]


def simulated_coverage(
    interval: RateInterval, p: float, n: int, rng: np.random.Generator, experiments: int = 2000
) -> float:
    """The fraction of ``experiments`` simulated experiments (``k ~ Bin(n, p)``) whose interval holds ``p``.

    The interval is computed once per distinct ``k``, so a resampling interval stays cheap.
    """
    k = rng.binomial(n, p, size=experiments)
    distinct, index = np.unique(k, return_inverse=True)
    low, high = interval(distinct, n)
    return float(np.mean(((np.asarray(low) <= p) & (p <= np.asarray(high)))[index]))


def exact_coverage(interval: RateInterval, n: int, rates: ArrayLike) -> NDArray[np.float64]:
    """``P(low <= p <= high)`` for ``X ~ Bin(n, p)`` at every ``p`` of ``rates`` in (0, 1): no simulation."""
    from math import lgamma

    r = np.asarray(rates, dtype=np.float64)
    k = np.arange(n + 1)
    log_comb = np.array([lgamma(n + 1) - lgamma(i + 1) - lgamma(n - i + 1) for i in k])
    pmf = np.exp(log_comb + k * np.log(r[:, None]) + (n - k) * np.log1p(-r[:, None]))
    low, high = interval(k, n)
    return (pmf * ((np.asarray(low) <= r[:, None]) & (r[:, None] <= np.asarray(high)))).sum(axis=1)  # type: ignore[no-any-return]


def bootstrap_rate_interval(successes: NDArray[np.int64], n: int, reps: int = 1000) -> tuple[Any, Any]:
    """The percentile bootstrap (:func:`bootstrap_ci`) of ``k`` successes in ``n``, for every ``k``."""
    bounds = [
        bootstrap_ci(np.r_[np.ones(int(k)), np.zeros(n - int(k))], reps=reps, seed=int(k)) for k in successes
    ]
    return np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])


def _finite_vector(value: object, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value)
    if arr.dtype == np.bool_:
        arr = arr.astype(np.float64)
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise TypeError(f"{name} must be an array of numbers, got dtype {arr.dtype}")
    out = arr.astype(np.float64)
    if not np.isfinite(out).all():
        raise ValueError(f"{name} must be finite")
    return out


def _mcnemar_exact(a_only: int, b_only: int) -> float:
    """Two-sided exact McNemar p-value: ``2 P(X <= min)`` for ``X ~ Bin(a_only + b_only, 1/2)``."""
    total = a_only + b_only
    if total == 0:
        return 1.0
    tail = sum(math.comb(total, i) for i in range(min(a_only, b_only) + 1))
    return min(1.0, 2 * tail / 2**total)


def paired_difference(
    outcomes_a: ArrayLike, outcomes_b: ArrayLike, confidence: float = 0.95
) -> PairedDifference:
    """Compare two submissions on the same worlds: the paired difference of their outcomes.

    ``outcomes_a[i]`` and ``outcomes_b[i]`` are the results (e.g. 1 for a defenders' win, 0 otherwise)
    of the two submissions on the same world ``i`` (same seed, same opponent). Pairing removes the
    variance that the worlds share, so a real difference shows with fewer episodes than two independent
    intervals would need.

    The interval is, for binary (0/1) outcomes, the Agresti-Min adjusted Wald interval of the
    difference of paired proportions (half a pair added to each cell of the 2x2 table of outcomes),
    which keeps a positive width when all pairs agree (e.g. both lose everywhere); for other outcomes
    the Student-t interval of the paired differences ``d_i = a_i - b_i`` (``n - 1`` degrees of freedom;
    one point when every difference is the same). The p-value is the paired t-test's (1 when all
    differences are 0, 0 when they are all the same non-zero value). Both assume independent pairs and
    ``n`` large enough for the mean to be near normal (the tests check the coverage by simulation);
    for binary outcomes the exact McNemar test needs no normal approximation.

    Args:
        outcomes_a: Outcomes of submission ``a``, a 1-D array (or any shape, flattened) of numbers.
        outcomes_b: Outcomes of submission ``b``, the same shape, paired by index.
        confidence: Coverage of the interval, in (0, 1).
    """
    conf = _check_confidence(confidence)
    a = _finite_vector(outcomes_a, "outcomes_a")
    b = _finite_vector(outcomes_b, "outcomes_b")
    if a.shape != b.shape:
        raise ValueError(f"outcomes_a and outcomes_b must have the same shape, got {a.shape} and {b.shape}")
    if a.size < 2:
        raise ValueError(f"outcomes_a must hold at least 2 paired outcomes, got {a.size}")
    d = (a - b).ravel()
    n = d.size
    mean = float(d.mean())
    sd = float(d.std(ddof=1))
    if sd <= 1e-15 * max(1.0, abs(mean)):
        low = high = mean
        p_value = 1.0 if mean == 0.0 else 0.0
    else:
        se = sd / math.sqrt(n)
        half = _t_quantile(0.5 + conf / 2.0, float(n - 1)) * se
        low, high = mean - half, mean + half
        p_value = _t_sf(mean / se, float(n - 1))
    prob = float(np.mean(d > 0) + 0.5 * np.mean(d == 0))
    binary = bool(np.isin(a, (0.0, 1.0)).all() and np.isin(b, (0.0, 1.0)).all())
    a_only = int(np.sum(d > 0)) if binary else 0
    b_only = int(np.sum(d < 0)) if binary else 0
    if binary:
        # Agresti-Min (2005) adjusted Wald interval for paired proportions: half a pair added to each
        # cell of the 2x2 table. Unlike the t interval it does not collapse when all pairs agree.
        p12, p21 = (a_only + 0.5) / (n + 2.0), (b_only + 0.5) / (n + 2.0)
        centre = p12 - p21
        half = _normal_quantile(conf) * math.sqrt(max(p12 + p21 - centre * centre, 0.0) / (n + 2.0))
        low, high = max(-1.0, centre - half), min(1.0, centre + half)
    return PairedDifference(
        mean=mean,
        low=float(low),
        high=float(high),
        method="agresti-min" if binary else "t",
        p_value=float(p_value),
        prob_a_better=prob,
        n=n,
        confidence=conf,
        mcnemar_p_value=_mcnemar_exact(a_only, b_only) if binary else None,
        a_only=a_only,
        b_only=b_only,
    )


# --------------------------------------------------------------------------------------------------
# Ranks that show ties.
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RankedEntry:
    """One entry of a ranking.

    Attributes:
        name: The entry's name.
        rank: ``1 +`` the number of entries ranked strictly above it (see :func:`rank_with_ties`).
        score: Its point estimate.
        low: Lower bound of its interval (the score when no intervals were given).
        high: Upper bound of its interval.
        tied: Whether another entry has the same rank.
    """

    name: str
    rank: int
    score: float
    low: float
    high: float
    tied: bool


def rank_with_ties(
    scores: ArrayLike,
    intervals: ArrayLike | None = None,
    names: Sequence[str] | None = None,
) -> tuple[RankedEntry, ...]:
    """Rank entries so that ties are shown as ties: ``rank = 1 + #entries whose interval lies above``.

    An entry is ranked below another only when the other's interval lies entirely above its own
    (``other.low > self.high``); entries whose intervals overlap share a rank unless a third entry
    separates them. Without intervals the rule is the standard competition ranking of the scores
    ("1224": equal scores share a rank). The result is ordered by rank, then by name, so that the
    display of tied entries is deterministic and does not depend on insertion order or on score
    differences the data cannot resolve.

    Args:
        scores: Point estimates, shape ``(n,)``; higher is better.
        intervals: Their intervals, shape ``(n, 2)`` (low, high), each containing its score; or None.
        names: Unique names of the entries (``"0"``, ``"1"``, ... by default).

    Returns:
        One :class:`RankedEntry` per entry, sorted by ``(rank, name)``.
    """
    x = _finite_vector(scores, "scores")
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"scores must be a non-empty 1-D array, got shape {x.shape}")
    if intervals is None:
        low, high = x, x
    else:
        iv = _finite_vector(intervals, "intervals")
        if iv.shape != (x.size, 2):
            raise ValueError(f"intervals must have shape ({x.size}, 2), got {iv.shape}")
        low, high = iv[:, 0], iv[:, 1]
        if (low > x).any() or (x > high).any():
            raise ValueError("intervals must contain their scores (low <= score <= high)")
    if names is None:
        labels = [str(i) for i in range(x.size)]
    else:
        if isinstance(names, str) or not all(isinstance(nm, str) for nm in names):
            raise TypeError(f"names must be a sequence of str, got {names!r}")
        labels = list(names)
        if len(labels) != x.size:
            raise ValueError(f"names must have {x.size} entries (one per score), got {len(labels)}")
        if len(set(labels)) != len(labels):
            raise ValueError(f"names must be unique, got {labels!r}")
    ranks = 1 + (low[None, :] > high[:, None]).sum(axis=1)
    counts = np.bincount(ranks)
    entries = [
        RankedEntry(
            labels[i], int(ranks[i]), float(x[i]), float(low[i]), float(high[i]), bool(counts[ranks[i]] > 1)
        )
        for i in range(x.size)
    ]
    return tuple(sorted(entries, key=lambda e: (e.rank, e.name)))


# --------------------------------------------------------------------------------------------------
# Several training seeds per submission: rliable's aggregates with stratified bootstrap intervals.
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IntervalEstimate:
    """A point estimate with its bootstrap interval."""

    estimate: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.estimate:.3f} [{self.low:.3f}, {self.high:.3f}]"


def _rliable_metrics(needed_by: str) -> Any:
    try:
        from rliable import metrics
    except ModuleNotFoundError as err:
        raise_missing_extra(err, "train", needed_by)
    return metrics


def _runs_by_tasks(value: object, name: str) -> NDArray[np.float64]:
    x = _finite_vector(value, name)
    shape = x.shape
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1:
        raise ValueError(f"{name} must have shape (seeds,) or (seeds, tasks), got {shape}")
    return x


def _check_reps(reps: object) -> int:
    if isinstance(reps, bool) or not isinstance(reps, numbers.Integral):
        raise TypeError(f"reps must be an int, got {type(reps).__name__}")
    if reps < 10:
        raise ValueError(f"reps must be at least 10, got {reps}")
    return int(reps)


def _stratified_resamples(x: NDArray[np.float64], reps: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """``reps`` stratified resamples of ``x`` (runs x tasks): each task's runs drawn with replacement."""
    runs, tasks = x.shape
    idx = rng.integers(0, runs, size=(reps, runs, tasks))
    return x[idx, np.arange(tasks)]


def _batched_iqm(samples: NDArray[np.float64]) -> NDArray[np.float64]:
    """IQM of each resample (``scipy.stats.trim_mean(..., 0.25, axis=None)``, as rliable defines it)."""
    flat = np.sort(samples.reshape(samples.shape[0], -1), axis=1)
    cut = int(0.25 * flat.shape[1])
    return np.asarray(flat[:, cut : flat.shape[1] - cut].mean(axis=1), dtype=np.float64)


def _batched_improvement(xs: NDArray[np.float64], ys: NDArray[np.float64]) -> NDArray[np.float64]:
    """``P(X > Y) + P(X = Y) / 2`` per task, averaged over tasks, of each resample (reps x runs x tasks)."""
    diff = xs[:, :, None, :] - ys[:, None, :, :]
    per_task = (diff > 0).mean(axis=(1, 2)) + 0.5 * (diff == 0).mean(axis=(1, 2))
    return np.asarray(per_task.mean(axis=1), dtype=np.float64)


def _percentile(values: NDArray[np.float64], conf: float) -> tuple[float, float]:
    tail = 100.0 * (1.0 - conf) / 2.0
    lo, hi = np.percentile(values, [tail, 100.0 - tail])
    return float(lo), float(hi)


def aggregate_seeds(
    scores: ArrayLike,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
    gamma: float = 1.0,
) -> dict[str, IntervalEstimate]:
    """Aggregate a submission's training seeds as rliable recommends (Agarwal et al. 2021).

    The point estimates are ``rliable.metrics``' aggregate IQM (the mean of the middle 50% of all
    scores), mean, median (of the per-task means) and optimality gap (``gamma`` minus the mean of the
    scores clipped at ``gamma``); the intervals are percentile intervals of the stratified bootstrap:
    each resample draws the seeds of every task with replacement, independently per task (rliable's
    ``StratifiedBootstrap`` without task resampling). The resampling is this module's own, seeded with
    a ``np.random.Generator`` (``rliable.library``'s needs the ``arch`` package and numpy's legacy
    ``RandomState``).

    Args:
        scores: Final scores, shape ``(seeds,)`` or ``(seeds, tasks)`` (e.g. tasks = opponents or
            configurations), already normalised so that tasks are comparable.
        reps: Bootstrap resamples.
        confidence: Coverage of the intervals.
        seed: Seed (or generator) of the resampling.
        gamma: Threshold of the optimality gap (scores above it count as ``gamma``).

    Returns:
        ``{"iqm": ..., "mean": ..., "median": ..., "optimality_gap": ...}``.

    Raises:
        odg_env._extras.MissingExtraError: rliable (the ``train`` extra) is not installed.
    """
    metrics = _rliable_metrics("odg_env.eval.stats.aggregate_seeds")
    x = _runs_by_tasks(scores, "scores")
    reps_ = _check_reps(reps)
    conf = _check_confidence(confidence)
    if isinstance(gamma, bool) or not isinstance(gamma, numbers.Real) or not math.isfinite(gamma):
        raise TypeError(f"gamma must be a finite real number, got {gamma!r}")
    g = float(gamma)
    points = {
        "iqm": metrics.aggregate_iqm(x),
        "mean": metrics.aggregate_mean(x),
        "median": metrics.aggregate_median(x),
        "optimality_gap": metrics.aggregate_optimality_gap(x, gamma=g),
    }
    # The same four statistics, vectorised over the resamples (the tests check them against rliable's).
    batched: dict[str, Callable[[NDArray[np.float64]], NDArray[np.float64]]] = {
        "iqm": _batched_iqm,
        "mean": lambda v: v.mean(axis=1).mean(axis=1),
        "median": lambda v: np.median(v.mean(axis=1), axis=1),
        "optimality_gap": lambda v: g - np.minimum(v, g).mean(axis=(1, 2)),
    }
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    boot = np.concatenate(
        [
            np.stack([f(block) for f in batched.values()], axis=1)
            for block in _blocks(x, reps_, rng, _stratified_resamples)
        ]
    )
    return {
        key: IntervalEstimate(float(points[key]), *_percentile(boot[:, i], conf))
        for i, key in enumerate(batched)
    }


def _blocks(
    x: NDArray[np.float64],
    reps: int,
    rng: np.random.Generator,
    draw: Callable[[NDArray[np.float64], int, np.random.Generator], NDArray[np.float64]],
) -> list[NDArray[np.float64]]:
    """The resamples in blocks of at most about ``_ONE_DRAW`` numbers, so that memory stays bounded."""
    per_block = max(1, _ONE_DRAW // (8 * x.size))
    return [draw(x, min(per_block, reps - start), rng) for start in range(0, reps, per_block)]


def probability_of_improvement(
    x_seeds: ArrayLike,
    y_seeds: ArrayLike,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
) -> IntervalEstimate:
    """Probability that a seed of ``x`` scores higher than a seed of ``y``, ``P(X > Y)``, with its interval.

    The point estimate is ``rliable.metrics.probability_of_improvement``: the Mann-Whitney U statistic
    per task divided by the number of pairs (ties count half), averaged over tasks. The interval is the
    percentile interval of a stratified bootstrap that resamples the seeds of ``x`` and of ``y``
    independently within each task (rliable's ``StratifiedIndependentBootstrap``). 0.5 means no
    improvement; rliable calls an improvement meaningful when the interval's lower bound exceeds 0.5.

    Args:
        x_seeds: Scores of ``x``, shape ``(seeds_x,)`` or ``(seeds_x, tasks)``.
        y_seeds: Scores of ``y``, shape ``(seeds_y,)`` or ``(seeds_y, tasks)``, the same tasks.
        reps: Bootstrap resamples.
        confidence: Coverage of the interval.
        seed: Seed (or generator) of the resampling.

    Raises:
        odg_env._extras.MissingExtraError: rliable (the ``train`` extra) is not installed.
    """
    metrics = _rliable_metrics("odg_env.eval.stats.probability_of_improvement")
    x = _runs_by_tasks(x_seeds, "x_seeds")
    y = _runs_by_tasks(y_seeds, "y_seeds")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x_seeds and y_seeds must have the same tasks, got shapes {x.shape} and {y.shape}")
    reps_ = _check_reps(reps)
    conf = _check_confidence(confidence)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    per_block = max(1, _ONE_DRAW // (8 * x.shape[0] * y.shape[0] * x.shape[1]))
    boot = np.concatenate(
        [
            _batched_improvement(
                _stratified_resamples(x, min(per_block, reps_ - start), rng),
                _stratified_resamples(y, min(per_block, reps_ - start), rng),
            )
            for start in range(0, reps_, per_block)
        ]
    )
    return IntervalEstimate(float(metrics.probability_of_improvement(x, y)), *_percentile(boot, conf))


# --------------------------------------------------------------------------------------------------
# Intervals for any statistic of a league's win-rate matrix.
# --------------------------------------------------------------------------------------------------


def cell_bootstrap(
    wins: ArrayLike,
    games: ArrayLike,
    statistic: Callable[[NDArray[np.float64]], ArrayLike],
    *,
    reps: int = 1000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
) -> tuple[IntervalEstimate, ...]:
    """Percentile-bootstrap intervals of any statistic of a win-rate matrix, resampling within cells.

    Each resample draws every cell's wins from ``Binomial(games, wins / games)`` (resampling the
    cell's win/loss episodes with replacement; a draw counted half is resampled as a rate) and
    applies ``statistic`` to the resampled rate matrix. Use it for aggregate scores, e.g. each
    defender's mean win rate over attackers, ``statistic=lambda r: r.mean(axis=1)``, or the payoffs of
    :func:`odg_env.eval.ratings.nash_averaging`. The episodes of different cells are assumed
    independent. The percentile interval of a single cell collapses at 0% and 100% (use
    :func:`wilson_interval` for one rate); an aggregate over several cells collapses only when all of
    them sit at the same edge.

    Args:
        wins: Row players' wins, shape ``(rows, cols)``, in ``[0, games]``.
        games: Episodes per cell, whole numbers ``>= 0`` (cells without games are NaN in the rates).
        statistic: Maps a rate matrix to a number or a 1-D array of numbers (one per entry).
        reps: Bootstrap resamples.
        confidence: Coverage of the intervals.
        seed: Seed (or generator) of the resampling.

    Returns:
        One :class:`IntervalEstimate` per entry of the statistic (the estimate: the statistic of the
        observed rates).
    """
    w = _finite_vector(wins, "wins")
    g = _finite_vector(games, "games")
    if w.ndim != 2 or w.shape != g.shape:
        raise ValueError(f"wins and games must be 2-D arrays of the same shape, got {w.shape} and {g.shape}")
    if (g < 0).any() or (g != np.round(g)).any():
        raise ValueError("games must be whole numbers >= 0")
    if (w < 0).any() or (w > g).any():
        raise ValueError("wins must be in [0, games] in every cell")
    if not callable(statistic):
        raise TypeError(f"statistic must be callable, got {type(statistic).__name__}")
    reps_ = _check_reps(reps)
    conf = _check_confidence(confidence)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    played = g > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        rates = np.where(played, w / np.where(played, g, 1.0), np.nan)

    def apply(r: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.asarray(statistic(r), dtype=np.float64)
        if out.ndim > 1:
            raise ValueError(f"statistic must return a number or a 1-D array, got shape {out.shape}")
        return out.reshape(-1)

    point = apply(rates)
    p = np.nan_to_num(rates)
    gi = g.astype(np.int64)
    draws = np.where(played, rng.binomial(gi, p, size=(reps_, *g.shape)) / np.where(played, g, 1.0), np.nan)
    boot = np.empty((reps_, point.size))
    for r in range(reps_):
        boot[r] = apply(draws[r])
    return tuple(IntervalEstimate(float(point[k]), *_percentile(boot[:, k], conf)) for k in range(point.size))
