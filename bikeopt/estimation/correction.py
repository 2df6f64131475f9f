"""Bias correction by indirect inference: invert the estimator's noise-free map.

An estimator is biased when, even on data without noise, it does not return the gains that
made the data: the torque-effort term of eq. 3.12 pulls the gains toward small steer torques
(+9 to +15 % on exact data), and the non-parametric step (3.08 s IRFs, 10 Hz low-pass) distorts
the targets (1-5 %). Both are deterministic functions of the gains. Let ``g(theta)`` be the
estimate the fit would return on the pipeline replayed without noise from gains ``theta``
(:class:`bikeopt.estimation.replay.Replay`). The corrected estimate solves
``g(theta*) = theta_hat`` by the fixed-point iteration
``theta_{k+1} = theta_k + (theta_hat - g(theta_k))``, ``theta_0 = theta_hat`` (one step of it is
the classical bootstrap bias correction; iterating it inverts the bias map when the bias
depends on the gains). Near the solution ``theta_hat - theta* ~ D (theta - theta*)`` with
``D = dg/dtheta``, so the corrected covariance is ``D^-1 C D^-T`` (``C`` the estimate's).
``D`` comes from forward differences of ``g``, each a warm-started refit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bikeopt.errors import BikeoptInputError

STEP = 1e-3
"""Relative step of the finite differences of ``g`` (of ``max(|theta|, 1)``)."""


@dataclass(frozen=True)
class BiasCorrection:
    """A corrected estimate.

    Attributes
    ----------
    names : tuple of str
    estimate : ndarray, shape (p,)
        ``theta*`` (clipped to the bounds).
    bias : ndarray, shape (p,)
        ``g(theta*) - theta*``: the estimator's bias at the corrected gains.
    jacobian : ndarray, shape (p, p)
        ``dg/dtheta`` at ``theta*``.
    cov : ndarray, shape (p, p)
        ``D^-1 C D^-T``.
    iterations : int
    converged : bool
        The last step moved every gain by less than the tolerance.
    history : tuple of tuple
        ``theta_k`` of every iteration.
    failures : tuple of str
        Refits that did not converge (their point was skipped).
    """

    names: tuple
    estimate: np.ndarray
    bias: np.ndarray
    jacobian: np.ndarray
    cov: np.ndarray
    iterations: int
    converged: bool
    history: tuple = ()
    failures: tuple = field(default=())

    def to_dict(self) -> dict:
        """JSON-ready summary by gain."""
        return {"method": "indirect inference (noise-free replay of the pipeline)",
                "estimate": dict(zip(self.names, map(float, self.estimate), strict=True)),
                "bias": dict(zip(self.names, map(float, self.bias), strict=True)),
                "iterations": self.iterations, "converged": self.converged,
                "failures": list(self.failures)}


def correct(replay, theta_hat, cov, lower, upper, iterations: int = 6, rtol: float = 1e-4,
            ipopt_options=None) -> BiasCorrection:
    """Correct ``theta_hat`` for the bias of the estimator ``replay`` replays.

    Parameters
    ----------
    replay : Replay
        The fit's pipeline.
    theta_hat : array_like, shape (p,)
        The estimate.
    cov : array_like, shape (p, p)
        Its covariance (the sandwich); NaN rows for gains at a bound are allowed.
    lower, upper : array_like, shape (p,)
        Bounds of the gains (the corrected estimate stays inside).
    iterations : int
        Fixed-point steps at most.
    rtol : float
        Stop when a step moves every gain by less than ``rtol * max(|theta|, 1)``.
    ipopt_options : dict, optional
        For the refits.

    Returns
    -------
    BiasCorrection
    """
    theta_hat = np.asarray(theta_hat, dtype=float)
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if iterations < 1:
        raise BikeoptInputError("iterations", iterations, "at least 1")
    failures = []

    def g(theta, x0):
        rec = replay.refit(replay.records(theta), x0, ipopt_options)
        if rec.status != "converged":
            failures.append(f"refit at {np.round(theta, 6).tolist()}: {rec.reason}")
            return None
        return np.array(rec.x)

    scale = np.maximum(np.abs(theta_hat), 1.0)
    theta, history, converged = theta_hat.copy(), [tuple(theta_hat)], False
    for _ in range(iterations):
        image = g(theta, theta_hat)
        if image is None:
            break
        new = np.clip(theta + (theta_hat - image), lower, upper)
        history.append(tuple(new))
        moved = np.max(np.abs(new - theta) / scale)
        theta = new
        if moved < rtol:
            converged = True
            break
    base = g(theta, theta_hat)
    p = theta.size
    D = np.full((p, p), np.nan)
    if base is not None:
        for j in range(p):
            h = STEP * scale[j] * (1.0 if theta[j] + STEP * scale[j] <= upper[j] else -1.0)
            step = theta.copy()
            step[j] += h
            moved = g(step, base)
            if moved is not None:
                D[:, j] = (moved - base) / h
    bias = (base - theta) if base is not None else np.full(p, np.nan)
    C = np.asarray(cov, dtype=float)
    good = np.isfinite(np.diag(C)) & np.all(np.isfinite(D), axis=0)
    cov_star = np.full((p, p), np.nan)
    if good.any():
        Di = np.linalg.inv(D[np.ix_(good, good)])
        cov_star[np.ix_(good, good)] = Di @ C[np.ix_(good, good)] @ Di.T
    return BiasCorrection(names=tuple(replay.problem.rider.free_gains), estimate=theta,
                          bias=bias, jacobian=D, cov=cov_star, iterations=len(history) - 1,
                          converged=converged, history=tuple(history),
                          failures=tuple(failures))
