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
Each ``g`` is a few exact Newton steps from ``theta_hat`` on the replayed cost
(:meth:`Replay.newton`); ``D`` comes from the implicit function theorem.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bikeopt.errors import BikeoptInputError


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


def correct(replay, theta_hat, cov, lower, upper, at_bound=None, iterations: int = 8,
            rtol: float = 1e-4) -> BiasCorrection:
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
    at_bound : array_like of bool, shape (p,), optional
        Gains at a bound: they keep their estimate and are left out of ``D``.
    iterations : int
        Fixed-point steps at most.
    rtol : float
        Stop when a step moves every gain by less than ``rtol * max(|theta|, 1)``.

    Returns
    -------
    BiasCorrection
    """
    theta_hat = np.asarray(theta_hat, dtype=float)
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if iterations < 1:
        raise BikeoptInputError("iterations", iterations, "at least 1")
    fixed = (np.zeros(theta_hat.size, bool) if at_bound is None
             else np.asarray(at_bound, dtype=bool))
    failures = []

    def g(theta):
        x, cost = replay.newton(replay.records(theta), theta_hat, fixed)
        if x is None:
            failures.append(f"replay at {np.round(theta, 6).tolist()} did not converge")
        return x, cost

    scale = np.maximum(np.abs(theta_hat), 1.0)
    theta, history, converged = theta_hat.copy(), [tuple(theta_hat)], False
    image, cost = None, None
    for _ in range(iterations):
        image, cost = g(theta)
        if image is None:
            break
        new = np.where(fixed, theta_hat, np.clip(theta + (theta_hat - image), lower, upper))
        history.append(tuple(new))
        moved = np.max(np.abs(new - theta) / scale)
        theta = new
        if moved < rtol:
            converged = True
            break
    p = theta.size
    bias = (image - theta) if image is not None else np.full(p, np.nan)
    D = _jacobian(cost, image, theta) if image is not None else np.full((p, p), np.nan)
    C = np.asarray(cov, dtype=float)
    good = ~fixed & np.isfinite(np.diag(C)) & np.all(np.isfinite(D), axis=0)
    cov_star = np.full((p, p), np.nan)
    if good.any():
        Di = np.linalg.inv(D[np.ix_(good, good)])
        cov_star[np.ix_(good, good)] = Di @ C[np.ix_(good, good)] @ Di.T
    return BiasCorrection(names=tuple(replay.problem.rider.free_gains), estimate=theta,
                          bias=bias, jacobian=D, cov=cov_star, iterations=len(history) - 1,
                          converged=converged, history=tuple(history),
                          failures=tuple(failures))


def _jacobian(cost, phi, theta) -> np.ndarray:
    """``dg/dtheta`` by the implicit function theorem, the targets taken as model outputs.

    ``g(theta) = argmin_phi V(phi; t(theta))`` with fit terms ``w (yhat(phi) - t)^2 / s^2``, so
    ``dg/dtheta = H^-1 (2/N) sum_c (w_c / s_c^2) J_c(phi)' dt_c/dtheta``; with ``t(theta)`` the
    model's own outputs at ``theta``, ``dt/dtheta = J(theta)``. The non-parametric step's own
    distortion of the targets is left out of the derivative (it moves the targets by a few
    percent; its derivative changes ``D`` by as much).
    """
    H = cost.hessian(phi)
    fit_terms = [k for k, t in enumerate(cost.terms) if t.kind == "fit"]
    cross = np.zeros_like(H)
    K_phi, K_theta = cost.full_gains(phi), cost.full_gains(theta)
    cols = [cost._col[k] for k in fit_terms]
    for i, out_phi in enumerate(cost.outputs(phi)):
        out_theta = cost.loop.run(cost._inputs[i], K_theta)
        J_phi = cost.loop.gain_sensitivities(out_phi, K_phi, cols)[:, :, cost._idx]
        J_theta = cost.loop.gain_sensitivities(out_theta, K_theta, cols)[:, :, cost._idx]
        for n, k in enumerate(fit_terms):
            t = cost.terms[k]
            cross += (2.0 * t.weight / t.scale**2 / cost.n_samples
                      * J_phi[:, n, :].T @ J_theta[:, n, :])
    return np.linalg.solve(H, cross)
