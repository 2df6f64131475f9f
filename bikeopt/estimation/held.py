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

Where the dependence is not linear (a held filter: with torque feedback the gains scale as
``1 / omega_c^2`` along the family of docs/structure.md), the estimate is re-optimised over
each held parameter's range (:func:`reoptimized`): IPOPT at the range's ends and at the
points halfway to them, each warm-started from its neighbour towards the held value, gives
``theta_hat(h_j)`` at five nodes, interpolated by a quartic; the draws of the quadrature move
the estimate by the sum of these curves. Where several parameters are re-optimised, the sum is
checked against refits at the ranges' two corners (all held parameters at their lower ends,
all at their upper ends), recorded in units of the noise's standard deviation. A held
parameter whose linear effect over its range is below :data:`LINEAR_ENOUGH` noise standard
deviations of every estimate keeps the linear sensitivity.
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

LINEAR_ENOUGH = 0.1
"""A held parameter whose linear effect over half its range is below this many noise standard
deviations of every free estimate is not re-optimised (a delay the outputs do not depend on)."""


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


def uniform_draws(lower, upper, seed: int = 0) -> np.ndarray:
    """The seeded scrambled Sobol points of the quadrature over the held ranges.

    Parameters
    ----------
    lower, upper : array_like, shape (k,)
    seed : int

    Returns
    -------
    ndarray, shape (2^SOBOL_POINTS_LOG2, k)
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    u = qmc.Sobol(d=lower.size, scramble=True, seed=np.random.default_rng(seed)).random_base2(
        SOBOL_POINTS_LOG2)
    return lower + u * (upper - lower)


def sample_quantiles(b, std: float, level: float) -> tuple:
    """Equal-tailed ``level`` quantiles of ``B + N(0, std^2)``, ``B`` given by its draws.

    Parameters
    ----------
    b : array_like, shape (n,)
        Equally weighted draws of ``B``.
    std : float
        Standard deviation of the Gaussian term (0 allowed).
    level : float

    Returns
    -------
    tuple of (float, float)
    """
    b = np.asarray(b, dtype=float)
    tails = (0.5 * (1.0 - level), 0.5 * (1.0 + level))
    if not std > 0:
        return tuple(float(q) for q in np.quantile(b, tails))
    lo, hi = float(b.min()) - 10.0 * std, float(b.max()) + 10.0 * std
    return tuple(brentq(lambda x, q=q: float(np.mean(ndtr((x - b) / std))) - q, lo, hi,
                        xtol=1e-12 * max(hi - lo, 1e-300)) for q in tails)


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
    return sample_quantiles(uniform_draws(lower, upper, seed) @ np.asarray(a, dtype=float),
                            std, level)


def reoptimized(cost, theta, A, std_noise, lower, upper, options=None) -> dict:
    """The estimate re-optimised over each held parameter's range (module docstring).

    Parameters
    ----------
    cost : StructuralCost
        With :attr:`held` parameters.
    theta : ndarray, shape (p,)
        The estimate at the held values.
    A : ndarray, shape (p, k)
        The linear sensitivities (:func:`sensitivity`).
    std_noise : ndarray, shape (p,)
        Noise standard deviations of the estimates (the significance of a move).
    lower, upper : ndarray, shape (p,)
        Bounds of the free parameters.
    options : dict, optional
        IPOPT options.

    Returns
    -------
    dict
        Held name -> ``{"nodes": [...], "estimates": [[...], ...], "coefficients": ndarray
        (5, p)}`` for every re-optimised parameter (quartic in ``(h - h0) / half-width``), or
        ``{"linear": reason}``.
    """
    from bikeopt.estimation.multistart import run_start

    h0 = cost.held_values()
    sd = np.where(np.isfinite(std_noise) & (std_noise > 0), std_noise, np.inf)
    out = {}
    for j, p in enumerate(cost.held):
        half = 0.5 * (p.upper - p.lower)
        effect = np.abs(np.nan_to_num(A[:, j], nan=0.0, posinf=0.0, neginf=0.0)) * half / sd
        if not np.max(effect, initial=0.0) > LINEAR_ENOUGH:
            out[p.name] = {"linear": f"moves no estimate by more than {LINEAR_ENOUGH} noise "
                                     "sd over its range"}
            continue
        nodes = {0: (h0[j], np.asarray(theta, dtype=float))}
        failed = None
        for side, end in ((-1, p.lower), (1, p.upper)):
            x = np.asarray(theta, dtype=float)
            for k, h in ((side, 0.5 * (h0[j] + end)), (2 * side, end)):
                rec = run_start(cost.with_held_at({p.name: h}), k, x, lower, upper, options)
                if rec.status != "converged":
                    failed = f"IPOPT at {p.name} = {h:.6g}: {rec.status} ({rec.reason})"
                    break
                x = np.array(rec.x)
                nodes[k] = (h, x)
            if failed:
                break
        if failed:
            out[p.name] = {"linear": failed}
            continue
        order = sorted(nodes)
        hs = np.array([nodes[k][0] for k in order])
        xs = np.array([nodes[k][1] for k in order])
        coeffs = np.polyfit((hs - h0[j]) / half, xs - np.asarray(theta, dtype=float), 4)
        out[p.name] = {"nodes": hs.tolist(), "estimates": xs.tolist(), "coefficients": coeffs}
    return out


def draws_of(cost, A, curves, seed: int = 0):
    """Draws of the held values and of the estimate's move over their ranges.

    Parameters
    ----------
    cost : StructuralCost
    A : ndarray, shape (p, k)
    curves : dict
        :func:`reoptimized`'s result.
    seed : int

    Returns
    -------
    h : ndarray, shape (n, k)
        Held values.
    moves : ndarray, shape (n, p)
        ``theta_hat(h) - theta_hat``: the re-optimised curves where there are any, else linear.
    """
    lo = np.array([p.lower for p in cost.held])
    hi = np.array([p.upper for p in cost.held])
    h = uniform_draws(lo, hi, seed)
    return h, moves_at(cost, A, curves, h)


def moves_at(cost, A, curves, h) -> np.ndarray:
    """The estimate's moves at held values ``h``: the sum of the curves, else linear.

    Parameters
    ----------
    cost : StructuralCost
    A : ndarray, shape (p, k)
    curves : dict
        :func:`reoptimized`'s result.
    h : ndarray, shape (n, k)
        Held values.

    Returns
    -------
    ndarray, shape (n, p)
    """
    h0 = cost.held_values()
    moves = np.zeros((h.shape[0], A.shape[0]))
    for j, p in enumerate(cost.held):
        c = curves.get(p.name, {}).get("coefficients")
        if c is None:
            moves += np.outer(h[:, j] - h0[j], np.nan_to_num(A[:, j], nan=0.0, posinf=0.0,
                                                            neginf=0.0))
        else:
            x = (h[:, j] - h0[j]) / (0.5 * (p.upper - p.lower))
            moves += np.polynomial.polynomial.polyval(x, np.asarray(c)[::-1]).T
    return moves


def corner_check(cost, theta, A, curves, lower, upper, std_noise, options=None):
    """Refits at the two corners of the held ranges against the sum of the curves.

    Parameters
    ----------
    cost : StructuralCost
    theta : ndarray, shape (p,)
    A : ndarray, shape (p, k)
    curves : dict
        :func:`reoptimized`'s result.
    lower, upper : ndarray, shape (p,)
    std_noise : ndarray, shape (p,)
    options : dict, optional

    Returns
    -------
    dict or None
        Per corner the largest ``|refit - predicted| / noise sd``; None when fewer than two
        parameters were re-optimised (the curves are then exact at the corners).
    """
    from bikeopt.estimation.multistart import run_start

    if sum("coefficients" in c for c in curves.values()) < 2:
        return None
    out = {}
    for label, ends in (("lower", [p.lower for p in cost.held]),
                        ("upper", [p.upper for p in cost.held])):
        predicted = np.asarray(theta, dtype=float) + moves_at(cost, A, curves,
                                                              np.array([ends]))[0]
        rec = run_start(cost.with_held_at(dict(zip([p.name for p in cost.held], ends,
                                                   strict=True))),
                        0, np.clip(predicted, lower, upper), lower, upper, options)
        if rec.status != "converged":
            out[label] = {"status": rec.status, "reason": rec.reason}
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.abs(np.array(rec.x) - predicted) / std_noise
        out[label] = {"max_abs_z": float(np.nanmax(np.where(np.isfinite(z), z, np.nan),
                                                   initial=0.0))}
    return out


def with_held(out, cost, theta, lower, upper, at_bound, options=None, reoptimize=True):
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
    options : dict, optional
        IPOPT options of the re-optimisation.
    reoptimize : bool
        Re-optimise over the ranges (:func:`reoptimized`); False: the linear sensitivity only.

    Returns
    -------
    Intervals
        With :attr:`Intervals.held_draws`, the quadrature's held values and moves of the
        estimate, for functions of the parameters (:mod:`bikeopt.estimation.estimable`).
    """
    names = list(out.std)
    A = sensitivity(cost, theta, at_bound)
    if np.all(np.isnan(A)):
        return replace(out, details={**out.details, "held": "loop diverged at the estimate"})
    noise_sd = np.array([out.std[g] for g in names], dtype=float)
    curves = (reoptimized(cost, theta, A, noise_sd, lower, upper, options) if reoptimize
              else {})
    h, moves = draws_of(cost, A, curves)
    lo, hi, std = dict(out.lower), dict(out.upper), dict(out.std)
    for i, g in enumerate(names):
        if g in out.profiled or not np.isfinite(std[g]) or not np.all(np.isfinite(A[i])):
            continue
        q_lo, q_hi = sample_quantiles(moves[:, i], std[g], out.level)
        lo[g], hi[g] = max(theta[i] + q_lo, lower[i]), min(theta[i] + q_hi, upper[i])
        std[g] = float(np.sqrt(std[g] ** 2 + np.var(moves[:, i])))
    cov = corr = None
    if out.cov is not None:
        with np.errstate(invalid="ignore"):
            cov = out.cov + np.cov(moves.T).reshape(len(names), len(names))
        corr = _correlation(cov)
    h0 = cost.held_values()
    held = {p.name: {"value": float(v), "range": [p.lower, p.upper], "kind": p.kind,
                     "sensitivity": dict(zip(names, map(float, A[:, j]), strict=True)),
                     **_curve_record(curves.get(p.name), names)}
            for j, (p, v) in enumerate(zip(cost.held, h0, strict=True))}
    details = {**out.details, "held": held, "std_noise": dict(out.std)}
    check = corner_check(cost, theta, A, curves, lower, upper, noise_sd, options) if curves \
        else None
    if check is not None:
        details["held_check"] = check
    return replace(out, lower=lo, upper=hi, std=std, cov=cov, correlation=corr,
                   details=details, held_draws=(h, moves))


def _curve_record(curve, names) -> dict:
    """The JSON record of one held parameter's re-optimisation."""
    if not curve:
        return {"reoptimized": False}
    if "linear" in curve:
        return {"reoptimized": False, "linear_because": curve["linear"]}
    return {"reoptimized": True, "nodes": curve["nodes"],
            "estimates_at_nodes": [dict(zip(names, x, strict=True))
                                   for x in curve["estimates"]]}
