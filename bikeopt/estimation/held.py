"""Intervals that carry the range of a held parameter (type-B) as well as the noise (type-A).

A structural fit holds what the experiment does not determine (:mod:`bikeopt.model.held`).
If the held delay's truth is ``h`` rather than the held ``h0``, the estimate moves by
``A (h0 - h)`` to first order, with the implicit-function sensitivity

    A = d theta_hat / d h0 = -H_ff^-1 H_fh,

both blocks of the exact Hessian of ``V_N`` over the free and held parameters at the
estimate (one more Hessian, the held parameters freed for it). With the truth of every held
parameter uniform in its range and the noise Gaussian with the interval method's covariance,
the truth of parameter ``i`` lies at

    theta_hat_i + sum_j A_ij (U_j - h0_j) + e_i,   U_j ~ U[lower_j, upper_j],  e_i ~ N(0, s_i^2),

whose equal-tailed quantiles make the interval: exact for the linearized estimate, neither
the 100 % coverage of a Wald interval on the combined standard uncertainty when the range
dominates, nor the under-coverage of ignoring it (docs/structure.md). The quantiles come from
a seeded scrambled Sobol rule over the ranges (2^14 points) and a root find.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.optimize import brentq
from scipy.special import ndtr
from scipy.stats import qmc

from bikeopt.estimation.intervals import _correlation
from bikeopt.estimation.uncertainty import inverse

SOBOL_POINTS_LOG2 = 14
"""The quadrature over the held ranges has ``2^14`` points (quantiles to about 1e-4)."""


def sensitivity(cost, theta, at_bound) -> np.ndarray:
    """``d theta_hat / d h0`` of every free parameter to every held one.

    Parameters
    ----------
    cost : StructuralCost
        With :attr:`held` parameters.
    theta : array_like, shape (p,)
        The estimate.
    at_bound : array_like of bool, shape (p,)
        Parameters at a bound do not move (zero rows).

    Returns
    -------
    ndarray, shape (p, k)
        [parameter unit per held unit]; NaN everywhere when the loop diverges, not finite in
        the rows of parameters on an exact null space (``uncertainty.inverse``).
    """
    theta = np.asarray(theta, dtype=float)
    p, free = theta.size, ~np.asarray(at_bound, dtype=bool)
    extended = cost.with_held_free()
    H = extended.hessian(np.concatenate([theta, cost.held_values()]))
    A = np.zeros((p, H.shape[0] - p))
    if free.any():
        with np.errstate(invalid="ignore"):  # inf * 0 on a parameter the data leave free
            A[free] = -inverse(H[:p, :p][np.ix_(free, free)]) @ H[:p, p:][free]
    return A


def quantiles(a, lower, upper, std: float, level: float, seed: int = 0) -> tuple:
    """Equal-tailed ``level`` quantiles of ``sum_j a_j U_j + N(0, std^2)``.

    Parameters
    ----------
    a : array_like, shape (k,)
        Coefficients of the uniform terms.
    lower, upper : array_like, shape (k,)
        Their ranges (``U_j ~ U[lower_j, upper_j]``).
    std : float
        Standard deviation of the Gaussian term (0 allowed).
    level : float
        Coverage, e.g. 0.95.
    seed : int
        Seed of the scrambled Sobol rule.

    Returns
    -------
    tuple of (float, float)
    """
    a = np.asarray(a, dtype=float)
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    u = qmc.Sobol(d=a.size, scramble=True, seed=np.random.default_rng(seed)).random_base2(
        SOBOL_POINTS_LOG2)
    b = (lower + u * (upper - lower)) @ a
    tails = (0.5 * (1.0 - level), 0.5 * (1.0 + level))
    if not std > 0:
        return tuple(float(q) for q in np.quantile(b, tails))
    lo, hi = float(b.min()) - 10.0 * std, float(b.max()) + 10.0 * std
    return tuple(brentq(lambda x, q=q: float(np.mean(ndtr((x - b) / std))) - q, lo, hi,
                        xtol=1e-12 * max(hi - lo, 1e-300)) for q in tails)


def with_held(out, cost, theta, lower, upper, at_bound):
    """``out`` (an interval method's result) with the held parameters' ranges carried.

    Parameters whose interval is a profile interval or whose standard deviation is not finite
    keep theirs. The combined covariance ``cov + A diag(var_U) A'`` replaces ``cov``, and
    ``std`` its square roots; ``details["held"]`` records the held values, ranges and
    sensitivities, ``details["std_noise"]`` the type-A standard deviations.

    Parameters
    ----------
    out : Intervals
    cost : StructuralCost
    theta : ndarray, shape (p,)
    lower, upper : ndarray, shape (p,)
        Bounds of the free parameters (the intervals are clipped to them).
    at_bound : ndarray of bool, shape (p,)

    Returns
    -------
    Intervals
    """
    names = list(out.std)
    A = sensitivity(cost, theta, at_bound)
    if np.all(np.isnan(A)):
        return replace(out, details={**out.details, "held": "loop diverged at the estimate"})
    h0 = cost.held_values()
    span_lo = np.array([p.lower for p in cost.held]) - h0
    span_hi = np.array([p.upper for p in cost.held]) - h0
    var_u = np.array([p.variance for p in cost.held])
    lo, hi, std = dict(out.lower), dict(out.upper), dict(out.std)
    for i, g in enumerate(names):
        if g in out.profiled or not np.isfinite(std[g]) or not np.all(np.isfinite(A[i])):
            continue
        q_lo, q_hi = quantiles(A[i], span_lo, span_hi, std[g], out.level)
        lo[g], hi[g] = max(theta[i] + q_lo, lower[i]), min(theta[i] + q_hi, upper[i])
        std[g] = float(np.sqrt(std[g] ** 2 + np.sum(A[i] ** 2 * var_u)))
    cov = corr = None
    if out.cov is not None:
        with np.errstate(invalid="ignore"):
            cov = out.cov + (A * var_u) @ A.T
        corr = _correlation(cov)
    held = {p.name: {"value": float(v), "range": [p.lower, p.upper],
                     "sensitivity": dict(zip(names, map(float, A[:, j]), strict=True))}
            for j, (p, v) in enumerate(zip(cost.held, h0, strict=True))}
    return replace(out, lower=lo, upper=hi, std=std, cov=cov, correlation=corr,
                   details={**out.details, "held": held, "std_noise": dict(out.std)})
