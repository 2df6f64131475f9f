"""Covariance and coefficients of variation of gray-box estimates (thesis eq. 3.14-3.16).

Two covariances are reported, both from the exact Hessian ``H`` of ``V_N`` at the optimum:

- the thesis's form, eq. 3.14: ``cov = V_N H^-1``;
- the standard asymptotic least-squares form: with ``m`` weighted residuals, ``p`` free
  parameters and ``V_N = r'r / N``, ``sigma^2 = N V_N / (m - p)`` and
  ``cov = sigma^2 (J'J)^-1 ~ 2 V_N / (m - p) H^-1`` (using ``H ~ (2/N) J'J`` at the optimum).

``CV_i = sqrt(cov_ii) / |theta_i|`` (eq. 3.16). A gain at a bound has no two-sided curvature
information; it is removed from the Hessian (the reduced Hessian of the remaining gains), its
variance is reported as NaN and the result says which gains were at a bound.
:func:`monte_carlo` refits on independent noise realizations to show which covariance predicts
the real spread.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError


@dataclass(frozen=True, eq=False)
class Uncertainty:
    """Covariances and CVs of the free parameters.

    Attributes
    ----------
    names : tuple of str
    thesis_cov, asymptotic_cov : ndarray, shape (p, p)
        NaN rows and columns for parameters at a bound.
    at_bound : tuple of str
    hessian_condition : float
        Condition number of the reduced Hessian.
    """

    names: tuple
    theta: np.ndarray
    thesis_cov: np.ndarray
    asymptotic_cov: np.ndarray
    at_bound: tuple
    hessian_condition: float

    def _cv(self, cov):
        cv = np.sqrt(np.diag(cov)) / np.abs(self.theta)
        return dict(zip(self.names, map(float, cv), strict=True))

    @property
    def cv_thesis(self) -> dict:
        """Eq. 3.16 with eq. 3.14's covariance."""
        return self._cv(self.thesis_cov)

    @property
    def cv_asymptotic(self) -> dict:
        return self._cv(self.asymptotic_cov)

    @property
    def std_asymptotic(self) -> dict:
        return dict(zip(self.names, map(float, np.sqrt(np.diag(self.asymptotic_cov))),
                        strict=True))

    @property
    def std_thesis(self) -> dict:
        return dict(zip(self.names, map(float, np.sqrt(np.diag(self.thesis_cov))), strict=True))


def at_bounds(theta, lower, upper, rtol=1e-6, atol=1e-8) -> np.ndarray:
    """Which parameters sit at (or within tolerance of) a bound."""
    theta, lower, upper = (np.asarray(a, dtype=float) for a in (theta, lower, upper))
    tol = atol + rtol * np.maximum(1.0, np.abs(theta))
    return (np.abs(theta - lower) <= tol) | (np.abs(upper - theta) <= tol)


def covariances(names, theta, value: float, hessian, n_residuals: int, lower=None, upper=None
                ) -> Uncertainty:
    """Both covariances from ``V_N`` and its Hessian at the optimum.

    Parameters
    ----------
    names : sequence of str
        Parameter names.
    theta : array_like, shape (p,)
    value : float
        ``V_N(theta)``.
    hessian : array_like, shape (p, p)
        Exact Hessian of ``V_N``.
    n_residuals : int
        Number of weighted residuals ``m`` in ``V_N = r'r / N``.
    lower, upper : array_like, shape (p,), optional
        Bounds, to detect parameters at a bound.
    """
    theta = np.asarray(theta, dtype=float)
    H = np.asarray(hessian, dtype=float)
    p = theta.size
    if H.shape != (p, p) or not np.all(np.isfinite(H)):
        raise BikeoptInputError("hessian", f"shape {H.shape}", f"a finite {p}x{p} matrix")
    if n_residuals <= p:
        raise BikeoptInputError("n_residuals", n_residuals, f"more residuals than the {p} "
                                "parameters")
    bound = (at_bounds(theta, lower, upper) if lower is not None else np.zeros(p, dtype=bool))
    free = ~bound
    inv = np.full((p, p), np.nan)
    cond = float("nan")
    if free.any():
        Hr = H[np.ix_(free, free)]
        cond = float(np.linalg.cond(Hr))
        inv[np.ix_(free, free)] = np.linalg.inv(Hr)
    return Uncertainty(names=tuple(names), theta=theta, thesis_cov=value * inv,
                       asymptotic_cov=2.0 * value / (n_residuals - p) * inv,
                       at_bound=tuple(n for n, b in zip(names, bound, strict=True) if b),
                       hessian_condition=cond)
