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
from bikeopt.estimation.multistart import bounds, run_start


@dataclass(frozen=True, eq=False)
class Uncertainty:
    """Covariances and CVs of the free parameters.

    Attributes
    ----------
    names : tuple of str
        Parameter names.
    theta : ndarray, shape (p,)
        The estimate.
    thesis_cov, asymptotic_cov : ndarray, shape (p, p)
        Eq. 3.14's ``V_N H^-1`` and the white-noise ``2 V_N / (m - p) H^-1``; NaN rows and
        columns for parameters at a bound.
    at_bound : tuple of str
        Parameters at a bound.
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
        cv = std_of(cov) / np.abs(self.theta)
        return dict(zip(self.names, map(float, cv), strict=True))

    @property
    def cv_thesis(self) -> dict:
        """Eq. 3.16 with eq. 3.14's covariance."""
        return self._cv(self.thesis_cov)

    @property
    def cv_asymptotic(self) -> dict:
        """Eq. 3.16 with the white-noise covariance."""
        return self._cv(self.asymptotic_cov)

    @property
    def std_asymptotic(self) -> dict:
        """Standard deviations of the white-noise covariance."""
        return dict(zip(self.names, map(float, std_of(self.asymptotic_cov)), strict=True))

    @property
    def std_thesis(self) -> dict:
        """Standard deviations of eq. 3.14's covariance."""
        return dict(zip(self.names, map(float, std_of(self.thesis_cov)), strict=True))


def std_of(cov) -> np.ndarray:
    """Square roots of a covariance's diagonal; NaN where an indefinite Hessian made it negative.

    Parameters
    ----------
    cov : ndarray, shape (p, p)

    Returns
    -------
    ndarray, shape (p,)
    """
    d = np.diag(cov)
    return np.sqrt(np.where(d >= 0, d, np.nan))


def inverse(H, rtol: float = 1e-12) -> np.ndarray:
    """``H^-1``; for an exactly singular ``H``, infinite where the null space loads.

    ``numpy.linalg.inv`` raises on an exactly singular Hessian (an exact trade-off fitted on
    little data). Then the pseudo-inverse of the equilibrated ``H`` (eigenvalues below
    ``rtol`` of the largest dropped) serves the rest, and every row and column of a parameter
    on the null space is infinite: the data do not determine it.

    Parameters
    ----------
    H : ndarray, shape (p, p)
    rtol : float

    Returns
    -------
    ndarray, shape (p, p)
    """
    try:
        return np.linalg.inv(H)
    except np.linalg.LinAlgError:
        d = np.sqrt(np.abs(np.diag(H)))
        d[d == 0] = 1.0
        w, V = np.linalg.eigh(0.5 * (H + H.T) / np.outer(d, d))
        keep = w > rtol * max(w.max(), 0.0)
        out = (V[:, keep] / w[keep]) @ V[:, keep].T / np.outer(d, d)
        null = np.abs(V[:, ~keep]).max(axis=1, initial=0.0) > np.sqrt(rtol)
        out[null, :] = out[:, null] = np.inf
        return out


def at_bounds(theta, lower, upper, rtol=1e-6, atol=1e-8) -> np.ndarray:
    """Which parameters sit at (or within tolerance of) a bound.

    Parameters
    ----------
    theta, lower, upper : array_like, shape (p,)
        Values and bounds (may be infinite).
    rtol, atol : float
        Tolerance ``atol + rtol * max(1, |theta|)``.

    Returns
    -------
    ndarray of bool, shape (p,)
    """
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

    Returns
    -------
    Uncertainty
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
        inv[np.ix_(free, free)] = inverse(Hr)
    with np.errstate(invalid="ignore"):
        thesis, white = value * inv, 2.0 * value / (n_residuals - p) * inv
    return Uncertainty(names=tuple(names), theta=theta, thesis_cov=thesis, asymptotic_cov=white,
                       at_bound=tuple(n for n, b in zip(names, bound, strict=True) if b),
                       hessian_condition=cond)


@dataclass(frozen=True, eq=False)
class MonteCarlo:
    """Predicted against observed spread of estimates over noise realizations.

    Attributes
    ----------
    names : tuple of str
    estimates : ndarray, shape (n_realizations, p)
    observed_std : dict
        Sample standard deviation of the estimates.
    asymptotic_std, thesis_std : dict
        Mean over realizations of the predicted standard deviations.
    failed : int
        Realizations whose fit did not converge (left out).
    """

    names: tuple
    estimates: np.ndarray
    observed_std: dict
    asymptotic_std: dict
    thesis_std: dict
    failed: int

    def ratio(self, which: str = "asymptotic") -> dict:
        """Predicted over observed standard deviation, by parameter.

        Parameters
        ----------
        which : {"asymptotic", "thesis"}
            The predicted standard deviations compared.

        Returns
        -------
        dict
        """
        pred = self.asymptotic_std if which == "asymptotic" else self.thesis_std
        return {n: pred[n] / self.observed_std[n] for n in self.names}


def monte_carlo(cost_factory, truth, noise_std: dict, n_realizations: int, seed: int,
                ipopt_options=None) -> MonteCarlo:
    """Refit on independent noise realizations and compare predicted and observed spread.

    Parameters
    ----------
    cost_factory : callable
        ``cost_factory(noise) -> GrayBoxCost`` where ``noise`` maps a channel to a callable
        ``f(shape) -> ndarray`` of noise to add to that channel's targets.
    truth : array_like, shape (p,)
        True free gains (each fit starts there: the question is the spread, not the search).
    noise_std : dict
        Standard deviation of white measurement noise per fitted channel [rad].
    n_realizations : int
    seed : int
    ipopt_options : dict, optional
        For the refits.

    Returns
    -------
    MonteCarlo
    """
    rng = np.random.default_rng(seed)
    truth = np.asarray(truth, dtype=float)
    rows, asym, thes, failed = [], [], [], 0
    for _ in range(n_realizations):
        draw = {c: (lambda shape, s=s: rng.normal(scale=s, size=shape))
                for c, s in noise_std.items()}
        cost = cost_factory(draw)
        lower, upper = bounds(cost)
        rec = run_start(cost, 0, truth, lower, upper, ipopt_options)
        if rec.status != "converged":
            failed += 1
            continue
        theta = np.array(rec.x)
        n_terms = sum(1 for t in cost.terms if t.weight > 0)
        unc = covariances(cost.free, theta, rec.cost, cost.hessian(theta),
                          n_terms * cost.n_samples, lower, upper)
        rows.append(theta)
        asym.append(np.sqrt(np.diag(unc.asymptotic_cov)))
        thes.append(np.sqrt(np.diag(unc.thesis_cov)))
    est = np.array(rows)
    names = tuple(cost.free)

    def as_dict(v):
        return dict(zip(names, map(float, v), strict=True))

    return MonteCarlo(names=names, estimates=est, observed_std=as_dict(est.std(axis=0, ddof=1)),
                      asymptotic_std=as_dict(np.mean(asym, axis=0)),
                      thesis_std=as_dict(np.mean(thes, axis=0)), failed=failed)
