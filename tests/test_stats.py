"""Tests of the league's statistics (odg_env.eval.stats and odg_env.eval.ratings).

Coverage is checked by simulation: many binomial experiments with a known rate, the fraction of
intervals that hold it compared with the nominal 95%.
"""

from __future__ import annotations

import numpy as np
import pytest

from odg_env.eval.ratings import alpha_rank, bradley_terry, nash_averaging
from odg_env.eval.stats import (
    aggregate_seeds,
    bootstrap_ci,
    bootstrap_rate_interval,
    cell_bootstrap,
    clopper_pearson_interval,
    exact_coverage,
    paired_difference,
    probability_of_improvement,
    rank_with_ties,
    simulated_coverage,
    wilson_interval,
)

NOMINAL = 0.95
EXPERIMENTS = 2000
RATES = (0.0, 0.01, 0.05, 0.5, 0.95, 1.0)
TRIALS = (20, 100, 1000)
#: Monte Carlo standard error of a coverage near 95% from 2,000 experiments: 0.0049.
MC_SE = float(np.sqrt(NOMINAL * (1 - NOMINAL) / EXPERIMENTS))


def _coverage(interval, p: float, n: int, rng: np.random.Generator, experiments: int = EXPERIMENTS) -> float:
    return simulated_coverage(interval, p, n, rng, experiments)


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

    boot = bootstrap_rate_interval

    assert bootstrap_ci(np.zeros(n)) == (0.0, 0.0)
    assert _coverage(boot, 0.01, n, rng) < 0.5  # measured 0.18
    assert _coverage(boot, 0.05, n, rng) < 0.8  # measured 0.63
    assert _coverage(boot, 0.95, n, rng) < 0.8
    assert _coverage(boot, 0.5, n, rng) > 0.9  # in the middle it is fine
    assert _coverage(wilson_interval, 0.01, n, rng) > 0.95


_exact_coverage = exact_coverage


@pytest.mark.parametrize("n", [20, 100])
def test_exact_coverage_over_a_fine_grid_of_rates(n):
    rates = np.linspace(0.0005, 0.9995, 1999)
    cp = _exact_coverage(clopper_pearson_interval, n, rates)
    assert cp.min() >= NOMINAL - 1e-9  # the defining property (measured min 0.958 and 0.950)
    wilson = _exact_coverage(wilson_interval, n, rates)
    # Wilson is right on average but dips in a narrow band near the edges (p about 0.2 / n):
    # measured min 0.843 (n = 20, p = 0.0085) and 0.861 (n = 100); mean 0.953 and 0.951.
    assert abs(wilson.mean() - NOMINAL) < 0.01
    assert 0.8 < wilson.min() < 0.9
    assert np.mean(wilson < 0.93) < 0.08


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


# ---------------------------------------------------------------------------------------------------------
# Paired differences
# ---------------------------------------------------------------------------------------------------------


def _paired_worlds(rng, n, p_a, p_b, shared=0.6):
    """Binary outcomes of two submissions on the same n worlds: a world's difficulty is shared."""
    u = rng.random(n)
    own_a, own_b = rng.random(n), rng.random(n)
    ua = np.where(rng.random(n) < shared, u, own_a)
    ub = np.where(rng.random(n) < shared, u, own_b)
    return (ua < p_a).astype(float), (ub < p_b).astype(float)


def test_paired_difference_detects_a_known_difference():
    rng = np.random.default_rng(1)
    a, b = _paired_worlds(rng, 400, 0.7, 0.5)
    res = paired_difference(a, b)
    assert res.low > 0 and res.low < 0.2 < res.high
    assert res.p_value < 1e-4 and res.mcnemar_p_value is not None and res.mcnemar_p_value < 1e-4
    assert res.prob_a_better > 0.5
    assert res.a_only == int(np.sum((a == 1) & (b == 0))) and res.b_only == int(np.sum((a == 0) & (b == 1)))
    swapped = paired_difference(b, a)
    assert swapped.mean == pytest.approx(-res.mean) and swapped.p_value == pytest.approx(res.p_value)


def test_paired_difference_covers_zero_when_there_is_none_by_simulation():
    rng = np.random.default_rng(2)
    covered = rejected_mcnemar = 0
    trials = 400
    for _ in range(trials):
        a, b = _paired_worlds(rng, 100, 0.3, 0.3)
        res = paired_difference(a, b)
        covered += res.low <= 0.0 <= res.high
        rejected_mcnemar += res.mcnemar_p_value is not None and res.mcnemar_p_value < 0.05
    se = np.sqrt(0.95 * 0.05 / trials)
    assert covered / trials >= 0.95 - 3 * se  # measured 0.944 with 2,000 trials
    assert rejected_mcnemar / trials <= 0.05 + 3 * se  # the exact test is conservative (0.033)


def test_paired_interval_of_binary_outcomes_keeps_coverage_near_the_edge():
    """Near 100%, most pairs agree: the t interval collapses, Agresti-Min's does not."""
    rng = np.random.default_rng(8)
    trials, n, p_a, p_b = 400, 20, 1.0, 0.97
    covered = covered_t = 0
    for _ in range(trials):
        a, b = _paired_worlds(rng, n, p_a, p_b)
        res = paired_difference(a, b)
        # the same outcomes as real numbers take the t interval
        res_t = paired_difference(a * 2.0, b * 2.0)
        covered += res.low <= p_a - p_b <= res.high
        covered_t += res_t.low <= 2.0 * (p_a - p_b) <= res_t.high
    assert covered / trials >= 0.95 - 3 * np.sqrt(0.95 * 0.05 / trials)  # measured 1.00
    assert covered_t / trials < 0.6  # measured 0.46


def test_paired_difference_known_values():
    # Differences 1, 0, 0, -1, 1: mean 0.2, sd 0.83666, t(4) 97.5% quantile 2.776445.
    a = np.array([1, 1, 0, 0, 1])
    b = np.array([0, 1, 0, 1, 0])
    res = paired_difference(a, b)
    # binary: Agresti-Min, p12 = 2.5 / 7, p21 = 1.5 / 7, centre 1 / 7, var = (4 / 7 - 1 / 49) / 7
    half = 1.959963984540054 * np.sqrt((4 / 7 - 1 / 49) / 7)
    assert res.method == "agresti-min"
    assert (res.low, res.high) == pytest.approx((1 / 7 - half, 1 / 7 + half), rel=1e-9)
    # real-valued outcomes: Student-t on the differences (t(4) 97.5% quantile 2.776445)
    res_t = paired_difference(a + 0.25 * (a == 1), b + 0.25 * (b == 1))
    half_t = 2.7764451051977987 * 1.25 * 0.8366600265340756 / np.sqrt(5)
    assert res_t.method == "t" and res_t.mcnemar_p_value is None
    assert (res_t.low, res_t.high) == pytest.approx((0.25 - half_t, 0.25 + half_t), rel=1e-9)
    # t = 0.2 / (0.83666 / sqrt 5) = 0.534522; scipy.stats.ttest_rel(a, b).pvalue = 0.6213082950374971
    assert res.p_value == pytest.approx(0.6213082950374971, rel=1e-9)
    # McNemar: 2 discordant for a, 1 for b: p = 2 * P(Bin(3, 1/2) <= 1) = 2 * 4/8 = 1.
    assert res.mcnemar_p_value == 1.0
    assert res.prob_a_better == pytest.approx((2 + 0.5 * 2) / 5)
    same = paired_difference(a, a)
    assert (same.mean, same.p_value, same.mcnemar_p_value) == (0.0, 1.0, 1.0)
    assert same.low < 0.0 < same.high  # all pairs agree: still an interval, not one point
    real = paired_difference(a + 0.5, a + 0.5)
    assert (real.mean, real.low, real.high, real.p_value) == (0.0, 0.0, 0.0, 1.0)
    assert paired_difference([0.5, 2.0], [0.5, 1.0]).mcnemar_p_value is None


def test_paired_difference_input_errors():
    with pytest.raises(ValueError, match="same shape"):
        paired_difference([1, 0, 1], [1, 0])
    with pytest.raises(ValueError, match="at least 2"):
        paired_difference([1], [0])
    with pytest.raises(ValueError, match="outcomes_b must be finite"):
        paired_difference([1, 0], [0, np.nan])
    with pytest.raises(TypeError, match="outcomes_a"):
        paired_difference(["x", "y"], [0, 1])


# ---------------------------------------------------------------------------------------------------------
# Ranks with ties
# ---------------------------------------------------------------------------------------------------------


def test_rank_with_ties_shares_ranks_between_overlapping_intervals():
    ranked = rank_with_ties(
        [0.5, 0.6, 0.9, 0.1],
        [[0.4, 0.6], [0.5, 0.7], [0.8, 0.95], [0.0, 0.2]],
        names=["zeta", "alpha", "top", "last"],
    )
    assert [(e.name, e.rank, e.tied) for e in ranked] == [
        ("top", 1, False),
        ("alpha", 2, True),
        ("zeta", 2, True),  # overlaps alpha: a tie, shown by name, not by the unresolved score
        ("last", 4, False),
    ]


def test_rank_with_ties_without_intervals_is_competition_ranking():
    ranked = rank_with_ties([3.0, 1.0, 3.0, 2.0], names=["b", "d", "a", "c"])
    assert [(e.name, e.rank) for e in ranked] == [("a", 1), ("b", 1), ("c", 3), ("d", 4)]
    assert [e.name for e in rank_with_ties([1.0, 2.0])] == ["1", "0"]


def test_rank_with_ties_input_errors():
    with pytest.raises(ValueError, match="intervals must have shape"):
        rank_with_ties([1.0, 2.0], [[0.0, 1.0]])
    with pytest.raises(ValueError, match="contain their scores"):
        rank_with_ties([1.0], [[1.5, 2.0]])
    with pytest.raises(ValueError, match="names must be unique"):
        rank_with_ties([1.0, 2.0], names=["a", "a"])
    with pytest.raises(ValueError, match="names must have 2"):
        rank_with_ties([1.0, 2.0], names=["a"])
    with pytest.raises(TypeError, match="names"):
        rank_with_ties([1.0, 2.0], names=[1, 2])
    with pytest.raises(ValueError, match="scores must be a non-empty"):
        rank_with_ties([])


# ---------------------------------------------------------------------------------------------------------
# Several training seeds (rliable)
# ---------------------------------------------------------------------------------------------------------


def test_aggregate_seeds_matches_hand_computed_values():
    pytest.importorskip("rliable")
    # 8 seeds, 1 task: the IQM drops the 2 lowest and 2 highest: mean(3, 4, 5, 6) / 8 = 0.5625.
    scores = np.array([1, 2, 3, 4, 5, 6, 7, 8], dtype=float) / 8
    out = aggregate_seeds(scores, reps=500)
    assert out["iqm"].estimate == pytest.approx(4.5 / 8)
    assert out["mean"].estimate == pytest.approx(4.5 / 8)
    assert out["optimality_gap"].estimate == pytest.approx(1 - 4.5 / 8)
    # 4 seeds x 2 tasks: task means 2.5 and 25, the median of two task means is their mean.
    two = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0], [4.0, 40.0]])
    out2 = aggregate_seeds(two, reps=500, gamma=20.0)
    assert out2["mean"].estimate == pytest.approx(13.75)
    assert out2["median"].estimate == pytest.approx(13.75)
    # IQM of the 8 scores 1, 2, 3, 4, 10, 20, 30, 40: mean(3, 4, 10, 20) = 9.25
    assert out2["iqm"].estimate == pytest.approx(9.25)
    # optimality gap at 20: 20 - mean(1, 2, 3, 4, 10, 20, 20, 20) = 20 - 10 = 10
    assert out2["optimality_gap"].estimate == pytest.approx(10.0)
    for est in [*out.values(), *out2.values()]:
        assert est.low <= est.estimate <= est.high
    assert out["iqm"].high - out["iqm"].low > 0.1
    # Stratified: every resample keeps one task's seeds in that task, so the mean stays in [2.5, 25] / 2.
    assert out2["mean"].low >= 1.0 * (1 + 10) / 2 and out2["mean"].high <= (4 + 40) / 2
    assert aggregate_seeds(scores, reps=500, seed=3) == aggregate_seeds(scores, reps=500, seed=3)


def test_aggregate_seeds_bootstrap_statistics_are_rliables():
    """The vectorised resample statistics equal rliable.metrics' functions on each resample."""
    metrics = pytest.importorskip("rliable.metrics")
    from odg_env.eval import stats

    rng = np.random.default_rng(5)
    x = rng.normal(size=(7, 3))
    y = rng.normal(0.5, 1.0, size=(5, 3))
    samples = stats._stratified_resamples(x, 20, rng)
    ys = stats._stratified_resamples(y, 20, rng)
    np.testing.assert_allclose(stats._batched_iqm(samples), [metrics.aggregate_iqm(s) for s in samples])
    np.testing.assert_allclose(
        stats._batched_improvement(samples, ys),
        [metrics.probability_of_improvement(s, t) for s, t in zip(samples, ys, strict=True)],
    )


def test_probability_of_improvement():
    pytest.importorskip("rliable")
    x = np.array([[5.0], [6.0], [7.0]])
    y = np.array([[1.0], [2.0], [6.0]])
    # Pairs x > y: 5>1, 5>2, 6>1, 6>2, 7>1, 7>2, 7>6 (7) and 6=6 (half): 7.5 / 9.
    poi = probability_of_improvement(x, y, reps=300)
    assert poi.estimate == pytest.approx(7.5 / 9)
    assert poi.low <= poi.estimate <= poi.high <= 1.0
    assert probability_of_improvement(y, x, reps=300).estimate == pytest.approx(1.5 / 9)
    far = probability_of_improvement(np.arange(10.0) + 100, np.arange(10.0), reps=300)
    assert (far.estimate, far.low, far.high) == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(np.zeros((3, 2)), np.zeros((3, 1)))


def test_seed_aggregation_without_rliable_names_the_train_extra(monkeypatch):
    import sys

    from odg_env._extras import MissingExtraError

    monkeypatch.setitem(sys.modules, "rliable", None)
    with pytest.raises(MissingExtraError, match=r"train extra"):
        aggregate_seeds([1.0, 2.0])
    with pytest.raises(MissingExtraError, match=r"train extra"):
        probability_of_improvement([1.0, 2.0], [0.0, 1.0])


# ---------------------------------------------------------------------------------------------------------
# Bradley-Terry ratings
# ---------------------------------------------------------------------------------------------------------

ELO = 400 / np.log(10)


def _simulated_league(rng, s_def, s_att, games):
    p = 1 / (1 + np.exp(-(np.asarray(s_def)[:, None] - np.asarray(s_att)[None, :])))
    g = np.full(p.shape, games)
    return rng.binomial(g, p), g


def _standard_error(rating):
    return (rating.high - rating.low) / 3.92


def test_bradley_terry_recovers_known_strengths_of_a_bipartite_league():
    s_def = np.array([-1.0, 0.0, 0.5, 1.5])
    s_att = np.array([-4.0, 0.2, 0.8, 1.2])  # a weak anchor: defenders win ~99% against it
    wins, games = _simulated_league(np.random.default_rng(3), s_def, s_att, 200)
    r = bradley_terry(
        wins, games, row_names=["w", "x", "y", "z"], col_names=["anchor", "b", "c", "d"], reps=400, seed=1
    )
    true = ELO * (np.r_[s_def, s_att] - np.r_[s_def, s_att].mean())
    fitted = [*r.rows.values(), *r.cols.values()]
    assert [v.rating for v in r.rows.values()] == sorted(v.rating for v in r.rows.values())
    assert [v.rating for v in r.cols.values()] == sorted(v.rating for v in r.cols.values())
    assert sum(v.rating for v in fitted) == pytest.approx(0.0, abs=1e-6)
    for est, t in zip(fitted, true, strict=True):
        assert est.low < est.rating < est.high
        # within 4 standard errors (the 95% interval is 3.92 wide), plus 15 Elo of the prior's shrinkage
        assert abs(est.rating - t) <= 4 * _standard_error(est) + 15
    assert r.win_probability("z", "anchor") == pytest.approx(1 / (1 + np.exp(-(1.5 + 4.0))), abs=0.01)
    assert r.reference == "mean"


def test_bradley_terry_stays_finite_at_zero_and_full_win_rates():
    wins = np.array([[20, 20], [0, 10]])
    games = np.full((2, 2), 20)
    r = bradley_terry(wins, games, reps=100)
    values = [
        v for rating in [*r.rows.values(), *r.cols.values()] for v in (rating.rating, rating.low, rating.high)
    ]
    assert np.isfinite(values).all()
    assert r.rows["d0"].rating > r.rows["d1"].rating
    assert r.win_probability("d0", "a0") > 0.9 and r.win_probability("d1", "a0") < 0.1
    # a weaker prior lets the unbeaten defender move further
    loose = bradley_terry(wins, games, reps=0, prior_sd=2000.0)
    assert loose.rows["d0"].rating - loose.rows["d1"].rating > r.rows["d0"].rating - r.rows["d1"].rating


def test_bradley_terry_square_matrix_and_reference():
    # All-vs-all among 3 players with strengths 0, 1, 2 (logits), 300 games per ordered pair.
    s = np.array([0.0, 1.0, 2.0])
    rng = np.random.default_rng(4)
    p = 1 / (1 + np.exp(-(s[:, None] - s[None, :])))
    games = np.full((3, 3), 300) - 300 * np.eye(3, dtype=int)
    wins = rng.binomial(games, p)
    r = bradley_terry(wins, games, square=True, row_names=["a", "b", "c"], reference="a", reps=200)
    assert r.cols == {} and r.reference == "row:a"
    assert r.rows["a"].rating == 0.0 and (r.rows["a"].low, r.rows["a"].high) == (0.0, 0.0)
    for name, t in zip("bc", ELO * s[1:], strict=True):
        assert abs(r.rows[name].rating - t) <= 4 * _standard_error(r.rows[name]) + 10
    assert r.win_probability("c", "a") > r.win_probability("b", "a") > 0.5


def test_bradley_terry_input_errors():
    w, g = np.array([[1, 2]]), np.array([[2, 2]])
    with pytest.raises(ValueError, match="wins must be in"):
        bradley_terry(np.array([[3, 2]]), g)
    with pytest.raises(ValueError, match="same shape"):
        bradley_terry(w, np.array([[2, 2, 2]]))
    with pytest.raises(ValueError, match="needs games"):
        bradley_terry(np.array([[1, 0]]), np.array([[2, 0]]))
    with pytest.raises(ValueError, match="connect"):
        bradley_terry(np.array([[1, 0], [0, 1]]), np.array([[2, 0], [0, 2]]))
    with pytest.raises(ValueError, match="diagonal"):
        bradley_terry(np.array([[0, 1], [1, 0]]), np.array([[1, 2], [2, 0]]), square=True)
    with pytest.raises(ValueError, match="reference"):
        bradley_terry(w, g, reference="nobody")
    with pytest.raises(ValueError, match="prior_sd"):
        bradley_terry(w, g, prior_sd=0.0)
    with pytest.raises(ValueError, match="row_names must have 1"):
        bradley_terry(w, g, row_names=["a", "b"])
    with pytest.raises(TypeError, match="wins"):
        bradley_terry([["a", "b"]], g)
    with pytest.raises(ValueError, match="reps"):
        bradley_terry(w, g, reps=-1)


# ---------------------------------------------------------------------------------------------------------
# Nash averaging
# ---------------------------------------------------------------------------------------------------------

RPS = np.array([[0.5, 0.0, 1.0], [1.0, 0.5, 0.0], [0.0, 1.0, 0.5]])
#: A game with a unique, fully mixed equilibrium (value 0.5): d = (3, 4, 6) / 13, a = (1, 1, 1) / 3.
MIXED = np.array([[0.5, 0.1, 0.9], [0.8, 0.5, 0.2], [0.3, 0.7, 0.5]])


def test_nash_averaging_of_rock_paper_scissors_is_uniform():
    pytest.importorskip("scipy")
    r = nash_averaging(RPS)
    assert r.value == pytest.approx(0.5, abs=1e-8)
    np.testing.assert_allclose(list(r.row_mixture.values()), [1 / 3] * 3, atol=1e-7)
    np.testing.assert_allclose(list(r.col_mixture.values()), [1 / 3] * 3, atol=1e-7)
    np.testing.assert_allclose(list(r.row_payoff.values()), [0.5] * 3, atol=1e-7)


def test_nash_averaging_gives_a_dominated_team_no_mass_and_weak_anchors_no_weight():
    pytest.importorskip("scipy")
    base = nash_averaging(MIXED)
    np.testing.assert_allclose(list(base.row_mixture.values()), np.array([3, 4, 6]) / 13, atol=1e-6)
    # A weak attacker anchor that defender 0 beats always and the others often: dominated for the attackers.
    anchor = np.array([[1.0], [0.95], [0.9]])
    with_anchor = nash_averaging(np.hstack([MIXED, anchor]), col_names=["a0", "a1", "a2", "anchor"])
    assert with_anchor.col_mixture["anchor"] == 0.0
    np.testing.assert_allclose(
        list(with_anchor.row_payoff.values()), list(base.row_payoff.values()), atol=1e-6
    )
    # ... whereas the plain mean win rate rewards beating it: all three defenders average 0.5 before,
    # and their means are ordered by how they do against the anchor after.
    mean_before, mean_after = MIXED.mean(axis=1), np.hstack([MIXED, anchor]).mean(axis=1)
    np.testing.assert_allclose(mean_before, 0.5)
    assert mean_after[0] > mean_after[1] > mean_after[2]
    # A strictly dominated defender (worse than d1 against every attacker) gets exactly zero mass.
    weak = nash_averaging(np.vstack([MIXED, MIXED[1] - 0.1]))
    assert weak.row_mixture["d3"] == 0.0
    assert weak.row_payoff["d3"] == pytest.approx(0.4, abs=1e-6)


def test_nash_averaging_is_invariant_to_copies():
    pytest.importorskip("scipy")
    base = nash_averaging(MIXED)
    copied = nash_averaging(np.vstack([MIXED, MIXED[1]]), row_names=["d0", "d1", "d2", "d1-copy"])
    # the copy and its original share the original's mass equally ...
    assert copied.row_mixture["d1"] == pytest.approx(base.row_mixture["d1"] / 2, abs=1e-6)
    assert copied.row_mixture["d1-copy"] == pytest.approx(base.row_mixture["d1"] / 2, abs=1e-6)
    # ... and nobody's Nash-averaged payoff changes, on either side
    for name in base.row_payoff:
        assert copied.row_payoff[name] == pytest.approx(base.row_payoff[name], abs=1e-6)
    for name in base.col_payoff:
        assert copied.col_payoff[name] == pytest.approx(base.col_payoff[name], abs=1e-6)
    # copies of an attacker likewise
    cols = nash_averaging(np.hstack([MIXED, MIXED[:, [0, 0]]]))
    assert cols.col_mixture["a0"] == pytest.approx(base.col_mixture["a0"] / 3, abs=1e-6)
    for name in base.row_payoff:
        assert cols.row_payoff[name] == pytest.approx(base.row_payoff[name], abs=1e-6)


def test_nash_averaging_picks_the_maximum_entropy_equilibrium():
    pytest.importorskip("scipy")
    # Two identical defenders against one attacker: every split is an equilibrium; maximum entropy is 50/50.
    r = nash_averaging(np.array([[0.7], [0.7]]))
    assert r.row_mixture == pytest.approx({"d0": 0.5, "d1": 0.5}, abs=1e-6)
    assert r.value == pytest.approx(0.7) and r.col_payoff == pytest.approx({"a0": 0.3})
    # A pure saddle point: defender 1 dominates, attacker 0 dominates.
    saddle = nash_averaging(np.array([[0.2, 0.6], [0.4, 0.9]]))
    assert saddle.row_mixture == {"d0": 0.0, "d1": 1.0} and saddle.col_mixture == {"a0": 1.0, "a1": 0.0}
    assert saddle.value == pytest.approx(0.4)
    with pytest.raises(ValueError, match="payoff must be finite"):
        nash_averaging(np.array([[0.5, np.nan]]))
    with pytest.raises(ValueError, match="tol"):
        nash_averaging(RPS, tol=0.1)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("s_def", "s_att", "games", "bootstrap_min"),
    [
        ([-1.0, 0.0, 0.5, 1.5], [-3.0, 0.2, 0.8, 1.2], 100, 0.88),  # measured 0.93 to 0.96
        ([0.0, 3.0], [-3.0, 0.0, 1.0], 20, 0.6),  # an attacker at 95% / 99.8% losses: measured 0.71
    ],
)
def test_bradley_terry_interval_coverage_by_simulation(s_def, s_att, games, bootstrap_min):
    """Each player's true rating lies in its 95% interval in about 95% of simulated leagues."""
    s_def, s_att = np.array(s_def), np.array(s_att)
    true = ELO * (np.r_[s_def, s_att] - np.r_[s_def, s_att].mean())
    rng = np.random.default_rng(1)
    leagues = 200
    covered, covered_laplace = np.zeros(true.size), np.zeros(true.size)
    for k in range(leagues):
        wins, g = _simulated_league(rng, s_def, s_att, games)
        boot = bradley_terry(wins, g, reps=200, seed=k)
        laplace = bradley_terry(wins, g, interval="laplace")
        boot_all = [*boot.rows.values(), *boot.cols.values()]
        laplace_all = [*laplace.rows.values(), *laplace.cols.values()]
        for i, (b, lp) in enumerate(zip(boot_all, laplace_all, strict=True)):
            covered[i] += b.low <= true[i] <= b.high
            covered_laplace[i] += lp.low <= true[i] <= lp.high
    se = np.sqrt(0.95 * 0.05 / leagues)
    # Laplace: measured 0.92 to 0.98
    assert (covered_laplace / leagues).min() >= 0.95 - 3 * se - 0.01, covered_laplace / leagues
    assert (covered / leagues).min() >= bootstrap_min, covered / leagues


def test_bradley_terry_laplace_intervals_widen_at_the_edges():
    wins = np.array([[20, 20, 10], [20, 19, 10]])
    games = np.full((2, 3), 20)
    boot = bradley_terry(wins, games, reps=300)
    laplace = bradley_terry(wins, games, interval="laplace", reference="d1")
    assert laplace.rows["d1"].low == laplace.rows["d1"].rating == laplace.rows["d1"].high == 0.0
    mean_anchored = bradley_terry(wins, games, interval="laplace")
    assert mean_anchored.rows["d0"].rating == pytest.approx(boot.rows["d0"].rating)
    # d0 wins every game against a0 and a1: the bootstrap never varies those cells, Laplace widens
    width = {k: v.high - v.low for k, v in mean_anchored.rows.items()}
    boot_width = {k: v.high - v.low for k, v in boot.rows.items()}
    assert width["d0"] > boot_width["d0"]
    for r in mean_anchored.rows.values():
        assert r.low < r.rating < r.high
    with pytest.raises(ValueError, match="interval"):
        bradley_terry(wins, games, interval="wald")


@pytest.mark.slow
def test_interval_coverage_with_more_experiments_and_the_bootstrap_grid():
    """20,000 experiments per cell: tighter tolerances; the percentile bootstrap on the n <= 100 grid."""
    rng = np.random.default_rng(99)
    many = 20_000
    se = float(np.sqrt(NOMINAL * (1 - NOMINAL) / many))
    for n in TRIALS:
        for p in RATES:
            assert _coverage(clopper_pearson_interval, p, n, rng, many) >= NOMINAL - 3 * se, (p, n)
            assert _coverage(wilson_interval, p, n, rng, many) >= NOMINAL - 0.04, (p, n)

    boot = bootstrap_rate_interval

    # measured: 0.18 (n=20, p=0.01), 0.63 (n=20, p=0.05), 0.61 (n=100, p=0.01)
    assert _coverage(boot, 0.01, 100, rng) < 0.75
    assert _coverage(boot, 0.99, 100, rng) < 0.75


def test_nash_averaging_returns_equilibria_of_maximum_entropy_on_degenerate_games():
    """Win/draw/loss matrices have many equilibria: ours must be one, with the largest entropy."""
    optimize = pytest.importorskip("scipy.optimize")
    rng = np.random.default_rng(21)

    def entropy(p):
        p = p[p > 0]
        return float(-(p * np.log(p)).sum())

    for _ in range(6):
        rows, cols = rng.integers(2, 7, size=2)
        a = rng.choice([0.0, 0.5, 1.0], size=(rows, cols))
        r = nash_averaging(a)
        p = np.array(list(r.row_mixture.values()))
        q = np.array(list(r.col_mixture.values()))
        assert p.sum() == pytest.approx(1.0) and q.sum() == pytest.approx(1.0)
        assert (a.T @ p).min() >= r.value - 1e-7 and (a @ q).max() <= r.value + 1e-7
        # other equilibria of the defenders: vertices of their equilibrium polytope (random objectives)
        for _ in range(5):
            vertex = optimize.linprog(
                rng.normal(size=rows),
                A_ub=-a.T,
                b_ub=np.full(cols, -r.value + 1e-9),
                A_eq=np.ones((1, rows)),
                b_eq=[1.0],
                bounds=[(0, 1)] * rows,
                method="highs",
            ).x
            for other in (vertex, (vertex + p) / 2):
                assert entropy(other) <= entropy(p) + 1e-6


# ---------------------------------------------------------------------------------------------------------
# alpha-Rank
# ---------------------------------------------------------------------------------------------------------


def test_alpha_rank_on_textbook_games():
    r = alpha_rank(RPS)
    np.testing.assert_allclose(list(r.row_mass.values()), [1 / 3] * 3, atol=1e-9)
    np.testing.assert_allclose(list(r.col_mass.values()), [1 / 3] * 3, atol=1e-9)
    # a pure saddle point absorbs all mass
    saddle = alpha_rank(np.array([[0.2, 0.6], [0.4, 0.9]]))
    assert saddle.row_mass["d1"] == pytest.approx(1.0) and saddle.col_mass["a0"] == pytest.approx(1.0)
    # a defender worse than every other against every attacker is (almost) never the resident
    worst = np.vstack([MIXED, MIXED.min(axis=0) - 0.1])
    assert alpha_rank(worst).row_mass["d3"] < 1e-6
    # masses are distributions, and a 1 x 1 game is trivial
    assert sum(alpha_rank(MIXED).row_mass.values()) == pytest.approx(1.0)
    assert alpha_rank([[0.3]]).row_mass == {"d0": 1.0}
    with pytest.raises(ValueError, match="population"):
        alpha_rank(RPS, population=1)
    with pytest.raises(ValueError, match="alpha"):
        alpha_rank(RPS, alpha=0.0)


# ---------------------------------------------------------------------------------------------------------
# Aggregate scores of a league matrix
# ---------------------------------------------------------------------------------------------------------


def test_cell_bootstrap_interval_of_mean_win_rates_covers_by_simulation():
    rng = np.random.default_rng(31)
    true = np.array([[0.9, 0.6, 0.2], [0.5, 0.5, 0.5]])
    games = np.full(true.shape, 50)
    leagues, covered = 100, np.zeros(2)
    for k in range(leagues):
        wins = rng.binomial(games, true)
        out = cell_bootstrap(wins, games, lambda r: r.mean(axis=1), reps=200, seed=k)
        covered += [e.low <= t <= e.high for e, t in zip(out, true.mean(axis=1), strict=True)]
    se = np.sqrt(0.95 * 0.05 / leagues)
    assert (covered / leagues >= 0.95 - 3.5 * se).all(), covered / leagues


def test_cell_bootstrap_estimates_and_errors():
    wins = np.array([[10, 0], [5, 0]])
    games = np.array([[10, 10], [10, 0]])
    (d0, d1) = cell_bootstrap(wins, games, lambda r: np.nanmean(r, axis=1), reps=100)
    assert d0.estimate == pytest.approx(0.5) and d1.estimate == pytest.approx(0.5)
    # both of d0's cells sit at an edge: every resample is the same
    assert (d0.low, d0.high) == (0.5, 0.5)
    assert d1.low < 0.5 < d1.high
    (total,) = cell_bootstrap(wins, games, lambda r: np.nansum(r), reps=100)
    assert total.estimate == pytest.approx(1.5)
    with pytest.raises(ValueError, match="wins must be in"):
        cell_bootstrap(wins + 20, games, np.mean)
    with pytest.raises(TypeError, match="statistic"):
        cell_bootstrap(wins, games, "mean")
    with pytest.raises(ValueError, match="1-D"):
        cell_bootstrap(wins, games, lambda r: r, reps=10)
