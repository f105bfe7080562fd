"""Tests of the league's statistics (odg_env.eval.stats and odg_env.eval.ratings).

Coverage is checked by simulation: many binomial experiments with a known rate, the fraction of
intervals that hold it compared with the nominal 95%.
"""

from __future__ import annotations

import numpy as np
import pytest

from odg_env.eval.stats import bootstrap_ci, clopper_pearson_interval, wilson_interval

NOMINAL = 0.95
EXPERIMENTS = 2000
RATES = (0.0, 0.01, 0.05, 0.5, 0.95, 1.0)
TRIALS = (20, 100, 1000)
#: Monte Carlo standard error of a coverage near 95% from 2,000 experiments: 0.0049.
MC_SE = float(np.sqrt(NOMINAL * (1 - NOMINAL) / EXPERIMENTS))


def _coverage(interval, p: float, n: int, rng: np.random.Generator) -> float:
    k = rng.binomial(n, p, size=EXPERIMENTS)
    distinct, index = np.unique(k, return_inverse=True)
    low, high = interval(distinct, n)
    return float(np.mean(((low <= p) & (p <= high))[index]))


@pytest.mark.parametrize("n", TRIALS)
def test_clopper_pearson_covers_at_least_nominal_by_simulation(n):
    rng = np.random.default_rng(100 + n)
    for p in RATES:
        # Exact: coverage >= 95% for every p; allowed 3 Monte Carlo standard errors below.
        assert _coverage(clopper_pearson_interval, p, n, rng) >= NOMINAL - 3 * MC_SE, (p, n)


@pytest.mark.parametrize("n", TRIALS)
def test_wilson_covers_close_to_nominal_by_simulation(n):
    rng = np.random.default_rng(200 + n)
    for p in RATES:
        # Wilson is not exact: its coverage dips to about 92% where n * p is near 1 (n=100, p=0.01)
        # or near 1 (n=20, p=0.05); stated tolerance 4.5 points.
        assert _coverage(wilson_interval, p, n, rng) >= NOMINAL - 0.045, (p, n)


def test_percentile_bootstrap_undercovers_near_the_edges():
    """The motivation: the bootstrap interval of k successes in 0 or n is one point, [0, 0] or [1, 1]."""
    rng = np.random.default_rng(7)
    n = 20

    def boot(ks, n):
        bounds = [bootstrap_ci(np.r_[np.ones(k), np.zeros(n - k)], reps=1000, seed=int(k)) for k in ks]
        return np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])

    assert bootstrap_ci(np.zeros(n)) == (0.0, 0.0)
    assert _coverage(boot, 0.01, n, rng) < 0.5  # measured 0.18
    assert _coverage(boot, 0.05, n, rng) < 0.8  # measured 0.63
    assert _coverage(boot, 0.95, n, rng) < 0.8
    assert _coverage(boot, 0.5, n, rng) > 0.9  # in the middle it is fine
    assert _coverage(wilson_interval, 0.01, n, rng) > 0.95


def test_interval_edges_have_closed_forms():
    n, alpha = 20, 0.05
    low, high = clopper_pearson_interval(0, n)
    assert low == 0.0 and high == pytest.approx(1 - (alpha / 2) ** (1 / n), rel=1e-12)
    low, high = clopper_pearson_interval(n, n)
    assert high == 1.0 and low == pytest.approx((alpha / 2) ** (1 / n), rel=1e-12)
    # Wilson at zero successes: [0, z^2 / (n + z^2)], never zero width.
    z = 1.959963984540054
    assert wilson_interval(0, n) == pytest.approx((0.0, z * z / (n + z * z)), rel=1e-12)
    assert wilson_interval(n, n) == pytest.approx((n / (n + z * z), 1.0), rel=1e-12)


def test_wilson_bounds_solve_the_score_equation():
    k, n = np.array([1, 7, 13, 50]), np.array([10, 20, 40, 60])
    z = 1.959963984540054
    for bound in wilson_interval(k, n):
        # (p_hat - p)^2 = z^2 p (1 - p) / n at both bounds
        np.testing.assert_allclose((k / n - bound) ** 2, z * z * bound * (1 - bound) / n, rtol=1e-10)


def test_clopper_pearson_bounds_are_binomial_tail_quantiles():
    """At the lower bound P(X >= k) = alpha / 2, at the upper P(X <= k) = alpha / 2 (X ~ Bin(n, bound))."""
    from math import comb

    for k, n in [(1, 10), (3, 20), (17, 20), (40, 100), (5, 1000)]:
        low, high = clopper_pearson_interval(k, n)
        upper_tail = sum(comb(n, i) * low**i * (1 - low) ** (n - i) for i in range(k, n + 1))
        lower_tail = sum(comb(n, i) * high**i * (1 - high) ** (n - i) for i in range(k + 1))
        assert upper_tail == pytest.approx(0.025, rel=1e-9)
        assert lower_tail == pytest.approx(0.025, rel=1e-9)


def test_clopper_pearson_matches_scipy():
    stats = pytest.importorskip("scipy.stats")
    n = 300
    k = np.arange(n + 1)
    low, high = clopper_pearson_interval(k, n, confidence=0.9)
    np.testing.assert_allclose(low[1:], stats.beta.ppf(0.05, k[1:], n - k[1:] + 1), rtol=1e-11)
    np.testing.assert_allclose(high[:-1], stats.beta.ppf(0.95, k[:-1] + 1, n - k[:-1]), rtol=1e-11)


def test_intervals_are_vectorised_nested_and_ordered():
    k = np.array([[0, 5], [10, 20]])
    n = np.array([20, 20])
    for f in (wilson_interval, clopper_pearson_interval):
        low, high = f(k, n)
        assert low.shape == high.shape == (2, 2)
        assert (low >= 0).all() and (low < k / n + 1e-12).all() and (k / n <= high + 1e-12).all()
        assert (high <= 1).all()
        low99, high99 = f(k, n, 0.99)
        assert (low99 <= low).all() and (high99 >= high).all()
        assert isinstance(f(3, 10)[0], float)
    # Clopper-Pearson is wider than Wilson.
    assert clopper_pearson_interval(3, 10)[0] < wilson_interval(3, 10)[0]


@pytest.mark.parametrize("f", [wilson_interval, clopper_pearson_interval])
def test_interval_input_errors_name_the_argument(f):
    with pytest.raises(ValueError, match="successes"):
        f(11, 10)
    with pytest.raises(ValueError, match="successes"):
        f(-1, 10)
    with pytest.raises(ValueError, match="successes"):
        f(1.5, 10)
    with pytest.raises(ValueError, match="n must be at least 1"):
        f(0, 0)
    with pytest.raises(TypeError, match="successes"):
        f("3", 10)
    with pytest.raises(TypeError, match="n"):
        f(3, True)
    with pytest.raises(ValueError, match="confidence"):
        f(3, 10, confidence=1.0)
    with pytest.raises(TypeError, match="confidence"):
        f(3, 10, confidence="0.95")
    with pytest.raises(ValueError, match="same shape"):
        f(np.array([1, 2]), np.array([3, 4, 5]))
