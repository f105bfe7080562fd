"""Ratings and a game-theoretic summary of a league's win-rate matrix.

The league fills a matrix: ``wins[i, j]`` of ``games[i, j]`` episodes won by defender team ``i`` (the
rows) against attacker team ``j`` (the columns). Three summaries of it live here:

- :func:`bradley_terry`: one strength per player on a common Elo scale, fitted to all cells at once,
  with bootstrap or Laplace intervals. It answers "how strong is each team against the field it met" and gives
  a win probability for any pairing, including pairings that were not played (the model's assumption:
  one number per player explains every pairing, ``P(i beats j) = 1 / (1 + 10^(-(R_i - R_j) / 400))``).
  Its weakness: a team's rating depends on whom it met; beating many weak anchors raises it.
- :func:`nash_averaging`: the maximum-entropy Nash equilibrium of the zero-sum game the matrix
  defines (Balduzzi et al. 2018, "Re-evaluating evaluation"), and each team's payoff against the
  other side's equilibrium mixture. It does not reward beating weak or redundant opponents: an
  opponent that no equilibrium plays gets no weight, and adding copies of a team changes nobody's
  payoff. Its weakness: it measures only the worst case that the field can construct, and a small
  change of the matrix can change the support of the equilibrium (its bootstrap, e.g. with
  :func:`odg_env.eval.stats.cell_bootstrap`, shows how much).
- :func:`alpha_rank`: the evolutionary alternative (Omidshafiei et al. 2019): each team's mass in
  the stationary distribution of a two-population invasion process. Unique without an equilibrium
  selection, but it depends on its ranking intensity ``alpha``, and unlike Nash averaging it can give
  mass to a team that is dominated by some (not all) others.

All take numpy arrays and return small frozen dataclasses; numpy is the only dependency of
:func:`bradley_terry` and :func:`alpha_rank`; :func:`nash_averaging` solves linear programs and a small
convex problem with ``scipy.optimize``, imported when it is called (scipy comes with the ``train``
extra), because an exact solver for the equilibrium polytope's maximum-entropy point is not worth
writing by hand.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odg_env._extras import raise_missing_extra

#: Elo points per unit of log-strength: a difference of 400 means 10:1 odds.
ELO_PER_LOGIT = 400.0 / math.log(10.0)


@dataclass(frozen=True)
class Rating:
    """A player's Elo-scaled rating with its bootstrap percentile interval."""

    rating: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.rating:.0f} [{self.low:.0f}, {self.high:.0f}]"


@dataclass(frozen=True)
class BradleyTerryRatings:
    """The result of :func:`bradley_terry`.

    Attributes:
        rows: Rating of each row player (defender team; every player of a square matrix), by name.
        cols: Rating of each column player (attacker team), by name; empty for a square matrix.
        reference: What rating 0 is: ``"mean"`` (the mean over all players) or ``"row:NAME"`` /
            ``"col:NAME"`` (that player's rating, fixed at 0 in every bootstrap resample too).
        confidence: Coverage of the intervals.
        prior_sd: Standard deviation of the Gaussian prior on the ratings, in Elo points.
    """

    rows: dict[str, Rating]
    cols: dict[str, Rating]
    reference: str
    confidence: float
    prior_sd: float

    def win_probability(self, row: str, col: str) -> float:
        """Modelled probability that row player ``row`` beats column player ``col``."""
        others = self.cols if self.cols else self.rows
        if row not in self.rows:
            raise ValueError(f"row must name a row player, got {row!r}")
        if col not in others:
            raise ValueError(f"col must name a column player, got {col!r}")
        diff = self.rows[row].rating - others[col].rating
        return 1.0 / (1.0 + 10.0 ** (-diff / 400.0))


def _names(names: Sequence[str] | None, count: int, default: str, arg: str) -> list[str]:
    if names is None:
        return [f"{default}{i}" for i in range(count)]
    if isinstance(names, str) or not all(isinstance(n, str) for n in names):
        raise TypeError(f"{arg} must be a sequence of str, got {names!r}")
    out = list(names)
    if len(out) != count:
        raise ValueError(f"{arg} must have {count} entries, got {len(out)}")
    if len(set(out)) != len(out):
        raise ValueError(f"{arg} must be unique, got {out!r}")
    return out


def _matrix(value: object, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value)
    if arr.dtype == np.bool_ or not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise TypeError(f"{name} must be a 2-D array of numbers, got dtype {arr.dtype}")
    out = arr.astype(np.float64)
    if out.ndim != 2 or 0 in out.shape:
        raise ValueError(f"{name} must be a non-empty 2-D array, got shape {out.shape}")
    if not np.isfinite(out).all():
        raise ValueError(f"{name} must be finite")
    return out


def _real(value: object, name: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise TypeError(f"{name} must be a finite real number, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return float(value)


def _connected(num: int, i: NDArray[np.intp], j: NDArray[np.intp]) -> bool:
    parent = list(range(num))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in zip(i.tolist(), j.tolist(), strict=True):
        parent[find(a)] = find(b)
    return len({find(a) for a in range(num)}) == 1


def _fit(
    i: NDArray[np.intp],
    j: NDArray[np.intp],
    wins: NDArray[np.float64],
    games: NDArray[np.float64],
    num: int,
    precision: float,
) -> NDArray[np.float64]:
    """MAP log-strengths for a batch of win counts (``wins``: reps x cells), by damped Newton steps.

    The log-posterior (binomial likelihood of every cell plus a Gaussian prior of precision
    ``precision``) is strictly concave; each Newton step is halved until it does not decrease it.
    """
    reps = wins.shape[0]
    s = np.zeros((reps, num))
    inc = np.zeros((i.size, num))
    inc[np.arange(i.size), i] = 1.0
    inc[np.arange(i.size), j] -= 1.0

    def objective(v: NDArray[np.float64]) -> NDArray[np.float64]:
        d = v @ inc.T
        # w log sigmoid(d) + (g - w) log sigmoid(-d), written stably
        ll = -(wins * np.logaddexp(0.0, -d) + (games - wins) * np.logaddexp(0.0, d)).sum(axis=1)
        return np.asarray(ll - 0.5 * precision * (v * v).sum(axis=1), dtype=np.float64)

    current = objective(s)
    eye = np.eye(num)
    # where each cell's Hessian weight goes, in a flat (reps, num, num) array: +w at (i, i) and (j, j),
    # -w at (i, j) and (j, i)
    signs = np.array([1.0, 1.0, -1.0, -1.0])
    cell_slots = np.stack([i * num + i, j * num + j, i * num + j, j * num + i])
    flat = (np.arange(reps)[:, None, None] * num * num + cell_slots[None, :, :]).ravel()
    for _ in range(100):
        d = s @ inc.T
        p = 1.0 / (1.0 + np.exp(-d))
        grad = (wins - games * p) @ inc - precision * s
        weight = games * p * (1.0 - p)
        # the Hessian of the likelihood is a weighted graph Laplacian: scatter each cell's weight
        values = (weight[:, None, :] * signs[None, :, None]).ravel()
        laplacian = np.bincount(flat, weights=values, minlength=reps * num * num).reshape(reps, num, num)
        hess = laplacian + precision * eye
        step = np.linalg.solve(hess, grad[:, :, None])[:, :, 0]
        scale = np.ones(reps)
        for _halving in range(40):
            trial = s + scale[:, None] * step
            value = objective(trial)
            worse = value < current - 1e-12 * np.abs(current)
            if not worse.any():
                break
            scale = np.where(worse, scale / 2.0, scale)
        s, current = trial, np.maximum(value, current)
        if np.max(np.abs(scale[:, None] * step)) < 1e-10:
            break
    return s


def _posterior_precision(
    i: NDArray[np.intp],
    j: NDArray[np.intp],
    s: NDArray[np.float64],
    games: NDArray[np.float64],
    precision: float,
) -> NDArray[np.float64]:
    """Negative Hessian of the log-posterior at log-strengths ``s`` (one fit): Laplacian plus prior."""
    num = s.size
    p = 1.0 / (1.0 + np.exp(-(s[i] - s[j])))
    weight = games * p * (1.0 - p)
    hess = precision * np.eye(num)
    np.add.at(hess, (i, i), weight)
    np.add.at(hess, (j, j), weight)
    np.add.at(hess, (i, j), -weight)
    np.add.at(hess, (j, i), -weight)
    return hess


def bradley_terry(
    wins: ArrayLike,
    games: ArrayLike,
    *,
    row_names: Sequence[str] | None = None,
    col_names: Sequence[str] | None = None,
    square: bool = False,
    reference: str | None = None,
    prior_sd: float = 400.0,
    reps: int = 1000,
    confidence: float = 0.95,
    seed: int | np.random.Generator = 0,
    interval: str = "bootstrap",
) -> BradleyTerryRatings:
    """Fit Bradley-Terry ratings (Elo-scaled) to a win matrix, with bootstrap intervals.

    Model: ``P(i beats j) = sigmoid(s_i - s_j)``, one log-strength ``s`` per player, reported as
    ``R = 400 / ln(10) * s`` (Elo points). The fit maximises the binomial likelihood of all cells
    plus a Gaussian prior ``s ~ N(0, prior_sd)`` on every player (a weak regularisation: without it a
    0% or 100% cell sends a rating to infinity). Ratings are then shifted so that ``reference`` is 0.

    Two layouts:

    - bipartite (default, the league's): rows are defender teams, columns attacker teams,
      ``wins[i, j]`` the defenders' wins. Rows and columns are different players on one scale;
      the difference ``R_row - R_col`` gives the defenders' win probability. Because only such
      differences are observed, the role's advantage (defending may be easier than attacking) is
      part of every rating: compare defenders with defenders and attackers with attackers, and rows
      with columns only through win probabilities.
    - square (``square=True``): all-vs-all, ``wins[i, j]`` the wins of ``i`` against ``j`` in the
      ``games[i, j]`` games they played (``games[j, i]`` counts other games, e.g. with sides swapped);
      the diagonal must be 0 games.

    The intervals (``interval="bootstrap"``, the default) are percentile intervals of a
    within-cell bootstrap: every resample draws each cell's wins from ``Binomial(games, wins / games)``
    (the same as resampling that cell's win/loss episodes with replacement) and refits. A fractional
    win (a draw counted half) is resampled as if the cell's rate were a win/loss rate. Like every
    percentile bootstrap it is too narrow for a player whose cells sit at 0% or 100% (they never vary);
    ``interval="laplace"`` instead gives the normal approximation of the posterior, ``rating +- z sd``
    with the covariance the inverse Hessian of the log-posterior at the fit, which widens as cells
    approach the edges. Measured coverage of the true ratings (95% nominal, 200 simulated leagues):
    with 100 games per cell, 4 x 4 teams, win rates 5% to 99%: bootstrap 0.93 to 0.96, Laplace 0.935
    to 0.98; with 20 games per cell and an attacker that loses 95% and 99.8%: bootstrap 0.71 for that
    attacker (0.90 to 0.97 for the others), Laplace 0.92 to 0.98.

    Args:
        wins: Wins of the row player, shape ``(rows, cols)``, in ``[0, games]``.
        games: Episodes played per cell, whole numbers ``>= 0``, same shape.
        row_names: Names of the row players (``d0, d1, ...``; ``p0, p1, ...`` for square matrices).
        col_names: Names of the column players (``a0, a1, ...``); must be None or equal to
            ``row_names`` for a square matrix.
        square: Whether the matrix is all-vs-all (rows and columns are the same players).
        reference: The player rated 0 (``"NAME"``, or ``"row:NAME"`` / ``"col:NAME"`` when a name is on
            both sides); None: the mean over all players is 0.
        prior_sd: Prior standard deviation of a rating, in Elo points (400: a 10:1 odds player is one
            standard deviation from the mean).
        reps: Bootstrap resamples (0: no intervals, ``low = high = rating``).
        confidence: Coverage of the intervals.
        seed: Seed or generator of the bootstrap.
        interval: ``"bootstrap"`` or ``"laplace"`` (see above; ``reps`` is then unused).

    Raises:
        ValueError: Bad shapes or counts, a player without games, or players in separate groups that
            never met (their relative rating would come from the prior only).
    """
    w = _matrix(wins, "wins")
    g = _matrix(games, "games")
    if w.shape != g.shape:
        raise ValueError(f"wins and games must have the same shape, got {w.shape} and {g.shape}")
    if (g < 0).any() or (g != np.round(g)).any():
        raise ValueError("games must be whole numbers >= 0")
    if (w < 0).any() or (w > g).any():
        raise ValueError("wins must be in [0, games] in every cell")
    if not isinstance(square, bool):
        raise TypeError(f"square must be a bool, got {square!r}")
    sd = _real(prior_sd, "prior_sd", positive=True)
    conf = _real(confidence, "confidence")
    if not 0.0 < conf < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if isinstance(reps, bool) or not isinstance(reps, numbers.Integral) or reps < 0:
        raise ValueError(f"reps must be an int >= 0, got {reps!r}")
    if interval not in ("bootstrap", "laplace"):
        raise ValueError(f"interval must be 'bootstrap' or 'laplace', got {interval!r}")
    rows, cols = w.shape
    if square:
        if rows != cols:
            raise ValueError(f"a square wins matrix must be square, got shape {w.shape}")
        if (np.diag(g) != 0).any():
            raise ValueError("games must be 0 on the diagonal of a square matrix (no self-play)")
        rnames = _names(row_names, rows, "p", "row_names")
        if col_names is not None and list(col_names) != rnames:
            raise ValueError("col_names must be None or equal to row_names for a square matrix")
        cnames: list[str] = []
        num, offset = rows, 0
    else:
        rnames = _names(row_names, rows, "d", "row_names")
        cnames = _names(col_names, cols, "a", "col_names")
        num, offset = rows + cols, rows
    ci, cj = np.nonzero(g > 0)
    pi, pj = ci.astype(np.intp), (cj + offset).astype(np.intp)
    played = np.zeros(num, dtype=bool)
    played[pi] = played[pj] = True
    all_names = [f"row:{n}" for n in rnames] + [f"col:{n}" for n in cnames]
    if not played.all():
        missing = [all_names[k] for k in np.nonzero(~played)[0]]
        raise ValueError(f"every player needs games, these have none: {missing}")
    if not _connected(num, pi, pj):
        raise ValueError("games must connect all players (some groups never met, directly or not)")
    if reference is None:
        ref_index: int | None = None
        ref_label = "mean"
    else:
        if not isinstance(reference, str):
            raise TypeError(f"reference must be a player name (str) or None, got {reference!r}")
        hits = [k for k, n in enumerate(all_names) if reference in (n, n.partition(":")[2])]
        if len(hits) != 1:
            raise ValueError(
                f"reference must name one player, got {reference!r} (players: {all_names}; use row:NAME or"
                " col:NAME for a name on both sides)"
            )
        ref_index, ref_label = hits[0], all_names[hits[0]]
    precision = (ELO_PER_LOGIT / sd) ** 2
    cw, cg = w[ci, cj], g[ci, cj]

    def anchored(s: NDArray[np.float64]) -> NDArray[np.float64]:
        shift = s.mean(axis=1, keepdims=True) if ref_index is None else s[:, ref_index : ref_index + 1]
        return np.asarray(ELO_PER_LOGIT * (s - shift), dtype=np.float64)

    fit = _fit(pi, pj, cw[None, :], cg[None, :], num, precision)
    point = anchored(fit)[0]
    if interval == "laplace":
        cov = np.linalg.inv(_posterior_precision(pi, pj, fit[0], cg, precision))
        # the anchoring is linear, R = ELO * A s: Cov(R) = ELO^2 A Cov(s) A^T
        shift = np.full((num, num), 1.0 / num) if ref_index is None else np.zeros((num, num))
        if ref_index is not None:
            shift[:, ref_index] = 1.0
        anchor = np.eye(num) - shift
        sd_r = ELO_PER_LOGIT * np.sqrt(np.clip(np.diag(anchor @ cov @ anchor.T), 0.0, None))
        z = NormalDist().inv_cdf(0.5 + conf / 2.0)
        low, high = point - z * sd_r, point + z * sd_r
    elif reps > 0:
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        rate = cw / cg
        boot = np.concatenate(
            [
                anchored(
                    _fit(
                        pi, pj, rng.binomial(cg.astype(np.int64), rate, size=(n, cg.size)), cg, num, precision
                    )
                )
                for n in _block_sizes(int(reps), num)
            ]
        )
        tail = 100.0 * (1.0 - conf) / 2.0
        low, high = np.percentile(boot, [tail, 100.0 - tail], axis=0)
    else:
        low = high = point
    result = [Rating(float(point[k]), float(low[k]), float(high[k])) for k in range(num)]
    return BradleyTerryRatings(
        rows=dict(zip(rnames, result[:rows], strict=True)),
        cols=dict(zip(cnames, result[offset:], strict=True)) if not square else {},
        reference=ref_label,
        confidence=conf,
        prior_sd=sd,
    )


def _block_sizes(reps: int, num: int) -> list[int]:
    """Bootstrap fits per batch, so that the batched Hessians stay under about 64 MiB."""
    per = max(1, (8 * 2**20) // (num * num))
    return [min(per, reps - start) for start in range(0, reps, per)]


# --------------------------------------------------------------------------------------------------
# Nash averaging
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NashAveraging:
    """The result of :func:`nash_averaging`.

    Attributes:
        value: The game's value: the defenders' expected payoff when both sides play their equilibrium.
        row_mixture: The defenders' maximum-entropy equilibrium mixture, by name (sums to 1).
        col_mixture: The attackers' maximum-entropy equilibrium mixture, by name.
        row_payoff: Each defender team's expected payoff against the attackers' mixture (at most
            ``value``; equal to it on the support of ``row_mixture``): its Nash-averaged skill.
        col_payoff: Each attacker team's expected payoff (``total`` minus the defenders') against the
            defenders' mixture (at most ``total - value``; equal on the support of ``col_mixture``).
        tol: The tolerance the equilibria were computed with.
    """

    value: float
    row_mixture: dict[str, float]
    col_mixture: dict[str, float]
    row_payoff: dict[str, float]
    col_payoff: dict[str, float]
    tol: float


def _scipy_optimize() -> Any:
    try:
        import scipy.optimize
    except ModuleNotFoundError as err:
        raise_missing_extra(err, "train", "odg_env.eval.ratings.nash_averaging")
    return scipy.optimize


def _max_entropy_maximin(m: NDArray[np.float64], tol: float, opt: Any) -> tuple[float, NDArray[np.float64]]:
    """The value and the maximum-entropy maximin mixture of the player choosing a row of ``m``.

    The player maximises ``min_j (m^T p)_j``. Steps: (1) a linear program gives the value ``v``;
    (2) one linear program per strategy ``i`` maximises ``p_i`` over the (tolerance-relaxed)
    equilibrium set ``P = {p in simplex : m^T p >= v - tol}``: ``i`` is in the support of some
    equilibrium iff that maximum exceeds ``1000 * tol``, and the maximum-entropy point of ``P`` has
    exactly that support (entropy's slope is infinite at 0); (3) SLSQP maximises the entropy over
    ``P`` restricted to that support, from the mean of the step-2 solutions (feasible and interior).
    """
    rows, cols = m.shape
    # (1) value: maximise v subject to m^T p >= v, sum p = 1, p >= 0 (variables p, v)
    lp = opt.linprog(
        c=np.r_[np.zeros(rows), -1.0],
        A_ub=np.c_[-m.T, np.ones(cols)],
        b_ub=np.zeros(cols),
        A_eq=np.r_[np.ones(rows), 0.0][None, :],
        b_eq=[1.0],
        bounds=[(0.0, 1.0)] * rows + [(None, None)],
        method="highs",
    )
    if not lp.success:
        raise RuntimeError(f"the linear program of the game value failed: {lp.message}")
    value = float(lp.x[-1])
    floor = value - tol
    # (2) the support of the maximal-support equilibria
    best = np.empty(rows)
    points = []
    for i in range(rows):
        c = np.zeros(rows)
        c[i] = -1.0
        res = opt.linprog(
            c=c,
            A_ub=-m.T,
            b_ub=np.full(cols, -floor),
            A_eq=np.ones((1, rows)),
            b_eq=[1.0],
            bounds=[(0.0, 1.0)] * rows,
            method="highs",
        )
        if not res.success:
            raise RuntimeError(f"the linear program of the equilibrium support failed: {res.message}")
        best[i] = -res.fun
        points.append(res.x)
    support = np.nonzero(best > 1000.0 * tol)[0]
    start = np.mean([points[i] for i in support], axis=0)[support]
    ms = m[support]
    if support.size == 1:
        p = np.zeros(rows)
        p[support] = 1.0
        return value, p

    def neg_entropy(x: NDArray[np.float64]) -> float:
        x = np.maximum(x, 1e-300)
        return float(np.sum(x * np.log(x)))

    def neg_entropy_grad(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(np.log(np.maximum(x, 1e-300)) + 1.0, dtype=np.float64)

    res = opt.minimize(
        neg_entropy,
        start,
        jac=neg_entropy_grad,
        method="SLSQP",
        bounds=[(0.0, 1.0)] * support.size,
        constraints=[
            {"type": "eq", "fun": lambda x: np.sum(x) - 1.0, "jac": lambda x: np.ones((1, x.size))},
            {"type": "ineq", "fun": lambda x: ms.T @ x - floor, "jac": lambda x: ms.T},
        ],
        options={"ftol": 1e-14, "maxiter": 1000},
    )
    x = np.clip(res.x if res.success else start, 0.0, None)
    x /= x.sum()
    if (ms.T @ x < value - 10.0 * tol).any():
        x = start  # the entropy step failed: fall back to a maximal-support equilibrium
    p = np.zeros(rows)
    p[support] = x
    return value, p


def nash_averaging(
    payoff: ArrayLike,
    *,
    row_names: Sequence[str] | None = None,
    col_names: Sequence[str] | None = None,
    total: float = 1.0,
    tol: float = 1e-9,
) -> NashAveraging:
    """Nash averaging of a defenders-by-attackers matrix (Balduzzi et al. 2018, "Re-evaluating evaluation").

    ``payoff[i, j]`` is defender team ``i``'s expected score against attacker team ``j`` (its win rate;
    a draw counts half) and the attackers' score is ``total - payoff``: a zero-sum game between the
    two sides' meta-players, each choosing a mixture of teams. Its equilibria form a product of two
    polytopes (the defenders' maximin and the attackers' minimax mixtures); the one reported is the
    unique maximum-entropy equilibrium, which spreads mass equally over copies of a team and gives
    mass only to teams that some equilibrium plays. A team's Nash-averaged skill is its payoff against
    the other side's equilibrium mixture: an opponent that no equilibrium plays (dominated, e.g. a weak
    anchor) gets no weight, so beating it earns nothing, and adding a copy of a team leaves everyone's
    payoff unchanged (when the original equilibrium is unique; the tests check both).

    Computation (scipy, imported on the first call): the game value by a linear program, the support
    of the maximum-entropy equilibrium by one linear program per team, and the entropy maximisation
    over the equilibrium polytope by SLSQP; the equilibrium constraints are relaxed by ``tol``, masses
    of teams outside the support are exactly 0, payoffs are exact for the mixtures returned.

    Args:
        payoff: Defenders' scores, shape ``(defenders, attackers)``, finite.
        row_names: Defender team names (``d0, d1, ...``).
        col_names: Attacker team names (``a0, a1, ...``).
        total: The defenders' and attackers' scores sum to it in every cell (1 for win rates).
        tol: Tolerance of the equilibrium constraints (a support needs mass ``> 1000 * tol``).

    Raises:
        odg_env._extras.MissingExtraError: scipy (the ``train`` extra) is not installed.
    """
    a = _matrix(payoff, "payoff")
    rnames = _names(row_names, a.shape[0], "d", "row_names")
    cnames = _names(col_names, a.shape[1], "a", "col_names")
    tot = _real(total, "total")
    tol_ = _real(tol, "tol", positive=True)
    if tol_ >= 1e-3:
        raise ValueError(f"tol must be below 1e-3, got {tol!r}")
    opt = _scipy_optimize()
    scale = max(1.0, float(np.abs(a).max()))
    value, p = _max_entropy_maximin(a / scale, tol_, opt)
    _, q = _max_entropy_maximin(-a.T / scale, tol_, opt)
    row_payoff = a @ q
    col_payoff = tot - a.T @ p
    return NashAveraging(
        value=float(value * scale),
        row_mixture=dict(zip(rnames, p.tolist(), strict=True)),
        col_mixture=dict(zip(cnames, q.tolist(), strict=True)),
        row_payoff=dict(zip(rnames, row_payoff.tolist(), strict=True)),
        col_payoff=dict(zip(cnames, col_payoff.tolist(), strict=True)),
        tol=tol_,
    )


# --------------------------------------------------------------------------------------------------
# alpha-Rank
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AlphaRank:
    """The result of :func:`alpha_rank`: each team's share of the stationary distribution.

    Attributes:
        row_mass: Each defender team's stationary mass (summed over the attackers' strategies).
        col_mass: Each attacker team's stationary mass.
        alpha: The ranking intensity used.
        population: The population size used.
    """

    row_mass: dict[str, float]
    col_mass: dict[str, float]
    alpha: float
    population: int


def _fixation(delta: NDArray[np.float64], alpha: float, population: int) -> NDArray[np.float64]:
    """Fixation probability of a mutant whose payoff exceeds the resident's by ``delta`` (Fermi rule).

    ``(1 - exp(-alpha delta)) / (1 - exp(-population alpha delta))``, ``1 / population`` at ``delta = 0``,
    written with ``expm1`` and without overflow for large ``alpha``.
    """
    x = alpha * delta
    out = np.full(x.shape, 1.0 / population)
    pos, neg = x > 0, x < 0
    out[pos] = np.expm1(-x[pos]) / np.expm1(-population * x[pos])
    xn = x[neg]
    out[neg] = np.exp((population - 1) * xn) * np.expm1(xn) / np.expm1(population * xn)
    return out


def alpha_rank(
    payoff: ArrayLike,
    *,
    row_names: Sequence[str] | None = None,
    col_names: Sequence[str] | None = None,
    total: float = 1.0,
    alpha: float = 50.0,
    population: int = 50,
) -> AlphaRank:
    """alpha-Rank of a defenders-by-attackers matrix (Omidshafiei et al. 2019), numpy only.

    Two populations, defenders and attackers, each playing one team at a time; a mutant team takes
    over its population with the Fermi fixation probability of its payoff advantage against the
    other population's current team (``payoff`` for defenders, ``total - payoff`` for attackers),
    ranking intensity ``alpha`` and population size ``population``. The teams' masses in the
    stationary distribution of this Markov chain over (defender, attacker) pairs rank them: a team
    that others keep invading gets little mass. Unlike Nash averaging it needs no equilibrium and is
    unique for every ``alpha``; as ``alpha`` grows it concentrates on the sink strongly connected
    components of the response graph. The stationary distribution is the solution of a linear system
    (least squares), so very large ``alpha`` (sharp payoff differences times ``alpha`` above ~700)
    underflows; with win rates in [0, 1] the default 50 is well inside.

    Args:
        payoff: Defenders' scores, shape ``(defenders, attackers)``.
        row_names: Defender team names (``d0, d1, ...``).
        col_names: Attacker team names (``a0, a1, ...``).
        total: The defenders' and attackers' scores sum to it in every cell (1 for win rates).
        alpha: Ranking intensity (> 0).
        population: Population size (>= 2).
    """
    a = _matrix(payoff, "payoff")
    rows, cols = a.shape
    rnames = _names(row_names, rows, "d", "row_names")
    cnames = _names(col_names, cols, "a", "col_names")
    _real(total, "total")
    alpha_ = _real(alpha, "alpha", positive=True)
    if isinstance(population, bool) or not isinstance(population, numbers.Integral) or population < 2:
        raise ValueError(f"population must be an int >= 2, got {population!r}")
    pop = int(population)
    states = rows * cols
    if states == 1:
        return AlphaRank({rnames[0]: 1.0}, {cnames[0]: 1.0}, alpha_, pop)
    eta = 1.0 / max(1, (rows - 1) + (cols - 1))
    trans = np.zeros((states, states))
    ii, jj = np.divmod(np.arange(states), cols)
    for s in range(states):
        i, j = ii[s], jj[s]
        if rows > 1:
            others = np.delete(np.arange(rows), i)
            # a defender mutant i' against attacker j: payoff a[i', j] against the resident's a[i, j]
            trans[s, others * cols + j] = eta * _fixation(a[others, j] - a[i, j], alpha_, pop)
        if cols > 1:
            others = np.delete(np.arange(cols), j)
            # an attacker mutant j' against defender i: the attackers' payoff is total - a
            trans[s, i * cols + others] = eta * _fixation(a[i, j] - a[i, others], alpha_, pop)
        trans[s, s] = 1.0 - trans[s].sum()
    # stationary distribution: pi (T - I) = 0, sum(pi) = 1
    system = np.vstack([(trans - np.eye(states)).T, np.ones((1, states))])
    rhs = np.zeros(states + 1)
    rhs[-1] = 1.0
    pi = np.linalg.lstsq(system, rhs, rcond=None)[0]
    pi = np.clip(pi, 0.0, None)
    pi /= pi.sum()
    grid = pi.reshape(rows, cols)
    return AlphaRank(
        row_mass=dict(zip(rnames, grid.sum(axis=1).tolist(), strict=True)),
        col_mass=dict(zip(cnames, grid.sum(axis=0).tolist(), strict=True)),
        alpha=alpha_,
        population=pop,
    )
