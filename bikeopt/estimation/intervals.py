"""Confidence intervals of gray-box estimates, one contract for every method (issue 13).

Every fit reports ``interval_95`` (gain -> ``[lower, upper]``), the ``interval_method`` that
made it and every method's standard deviations, correlations and details. Methods:

``parametric`` (the default)
    The estimate's covariance under bikeopt's noise model of a rider, a white remnant on the
    neural command, white sensor noise and white noise on the recorded perturbation, with their
    levels estimated from the data (:mod:`bikeopt.estimation.parametric`): exact for the linear
    loop, no simulation, 1.96.
``sandwich``
    The HAC sandwich ``m / (m - p) H^-1 (Omega / N) H^-1`` from the long-run covariance of the
    per-sample scores (quadratic-spectral kernel, Andrews' plug-in bandwidth,
    :mod:`bikeopt.estimation.robust`) with fixed-b critical values (Kiefer & Vogelsang 2005):
    no noise model, but the plug-in bandwidth sees the white sensor noise and misses the slow
    remnant response, and the intervals come out too narrow (docs/uncertainty.md).
``white``
    The white-noise asymptotic covariance ``2 V_N / (m - p) H^-1`` with 1.96: independent
    residuals, which a closed loop driven by remnant does not have (for comparison).
``thesis``
    Eq. 3.14's ``V_N H^-1`` with 1.96: the form of the thesis's CVs (for comparison only).

A gain at a bound, or whose Wald interval would cross one, gets its profile interval
(:mod:`bikeopt.estimation.profile`) calibrated to the method's variance and critical value,
one-sided at the bound. For estimators on non-parametric outputs the residuals of the
*measured* signals of the same runs give the noise levels and scores (``meat``): the FIR step
smooths the non-parametric residuals, while to first order the estimate's error is the same.
The parametric bootstrap (:mod:`bikeopt.estimation.bootstrap`) is a separate, costlier run.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation import parametric
from bikeopt.estimation.profile import profile_interval
from bikeopt.estimation.robust import hac_covariance, normal_critical_value, scores_from_stacked
from bikeopt.estimation.uncertainty import Uncertainty, std_of

METHODS = ("parametric", "sandwich", "white", "thesis")
"""Interval methods computed with every fit (the bootstrap is a separate run)."""

LEVEL = 0.95


@dataclass(frozen=True)
class Intervals:
    """Intervals of every free gain by one method.

    Attributes
    ----------
    method : str
        A name of :data:`METHODS`.
    level : float
        Coverage the intervals aim at (0.95).
    lower, upper : dict
        Gain -> bound of its interval [gain units]; NaN where none could be formed.
    std : dict
        Gain -> standard deviation of the method's covariance (NaN at a bound).
    critical_value : float
        The multiple of ``std`` of the Wald intervals.
    profiled : tuple of str
        Gains whose interval is a profile interval (at or near a bound).
    details : dict
        How the covariance was formed (bandwidth, kernel, effective samples, ...).
    correlation : ndarray, shape (p, p)
        Correlation matrix of the free gains (NaN rows for gains at a bound).
    cov : ndarray, shape (p, p)
        The covariance behind :attr:`std` [gain units squared].
    cov_free : ndarray, shape (p, p), optional
        The same covariance with every gain free, ``H^-1 Var(grad V_N) H^-1`` (the bias
        correction's statistic covariance); None for the classical forms.
    score_cov : ndarray, shape (p, p), optional
        ``Var(sum_t g_t)`` of the noise model (``parametric`` only), for the quantities of
        :mod:`bikeopt.estimation.estimable`.
    held_draws : tuple of ndarray, optional
        ``(h, moves)``: the quadrature's held values, shape (n, k), and the estimate's moves
        over them, shape (n, p) (:func:`bikeopt.estimation.held.with_held`).
    """

    method: str
    level: float
    lower: dict
    upper: dict
    std: dict
    critical_value: float
    profiled: tuple = ()
    details: dict = field(default_factory=dict)
    correlation: np.ndarray = field(default=None, repr=False)
    cov: np.ndarray = field(default=None, repr=False)
    cov_free: np.ndarray = field(default=None, repr=False)
    score_cov: np.ndarray = field(default=None, repr=False)
    held_draws: tuple = field(default=None, repr=False)

    def pairs(self) -> dict:
        """Gain -> ``[lower, upper]`` (the ``interval_95`` of a result)."""
        return {g: [float(self.lower[g]), float(self.upper[g])] for g in self.lower}

    def to_dict(self) -> dict:
        """JSON-ready summary (the correlation as a nested dict by gain names)."""
        names = list(self.std)
        corr = None if self.correlation is None else {
            a: {b: float(self.correlation[i, j]) for j, b in enumerate(names)}
            for i, a in enumerate(names)}
        return {"method": self.method, "level": self.level, "interval": self.pairs(),
                "std": dict(self.std), "critical_value": self.critical_value,
                "profiled": list(self.profiled), "details": dict(self.details),
                "correlation": corr}


def _correlation(cov: np.ndarray) -> np.ndarray:
    d = std_of(cov)
    with np.errstate(invalid="ignore", divide="ignore"):
        return cov / np.outer(d, d)


def _wald(names, theta, cov, z, method, level, details) -> Intervals:
    std = std_of(cov)
    return Intervals(method=method, level=level,
                     lower=dict(zip(names, map(float, theta - z * std), strict=True)),
                     upper=dict(zip(names, map(float, theta + z * std), strict=True)),
                     std=dict(zip(names, map(float, std), strict=True)), critical_value=z,
                     details=details, correlation=_correlation(cov), cov=np.asarray(cov))


def _bounded(out: Intervals, cost, theta, hessian, lower, upper, at_bound, cov_free,
             profile) -> Intervals:
    """``out`` with the gains at or near a bound profiled (``profile``: all, none or these)."""
    names = list(out.std)
    lo, hi = dict(out.lower), dict(out.upper)
    near = [i for i, g in enumerate(names)
            if at_bound[i] or lo[g] < lower[i] or hi[g] > upper[i]]
    chosen = [i for i in near if profile is True or (profile and names[i] in profile)]
    for i in near:
        if i not in chosen:
            g = names[i]
            lo[g], hi[g] = max(lo[g], lower[i]), min(hi[g], upper[i])
    profiled = []
    for i in chosen:
        # The profile's calibration frees only gain i among the bound ones: a gain at a bound
        # takes its variance from the all-free covariance, any other from the reported one.
        cov_i = cov_free if at_bound[i] else out.cov
        prof = profile_interval(cost, theta, lower, upper, i, cov_i, z=out.critical_value,
                                hessian=hessian)
        lo[names[i]] = lower[i] if prof.lower_at_bound else prof.lower
        hi[names[i]] = upper[i] if prof.upper_at_bound else prof.upper
        profiled.append(names[i])
    return replace(out, lower=lo, upper=hi, profiled=tuple(profiled))


def model_based(cost, theta, hessian, lower, upper, at_bound, level=LEVEL, meat=None,
                profile=True, remnant: str = "white") -> Intervals:
    """The default intervals: the noise-model covariance (:mod:`bikeopt.estimation.parametric`).

    Parameters
    ----------
    cost : GrayBoxCost
        The fitted cost at its optimum ``theta``.
    theta : ndarray, shape (p,)
    hessian : ndarray, shape (p, p)
        Exact Hessian of ``V_N`` at ``theta``.
    lower, upper : ndarray, shape (p,)
        Bounds of the free gains.
    at_bound : ndarray of bool, shape (p,)
    level : float
    meat : GrayBoxCost, optional
        The same runs' measured signals (their residuals give the noise levels).
    profile : bool or collection of str
        Profile the gains at or near a bound (all, none, or those named; the others' intervals
        are clipped at the bound).
    remnant : {"white", "lowpass"}
        The remnant's model (:mod:`bikeopt.estimation.parametric`).

    Returns
    -------
    Intervals
    """
    cov, cov_free, noise, score_cov = parametric.covariance(cost, theta, hessian, at_bound,
                                                            meat, remnant)
    out = _wald(list(cost.free), theta, cov, normal_critical_value(level), "parametric", level,
                {"remnant_std": noise.remnant_std, "sensor_std": noise.sensor_std,
                 "input_std": noise.input_std,
                 **({"remnant_corner": noise.remnant_corner} if noise.remnant_corner else {}),
                 "noise from": "measured residuals" if meat else "fit residuals"})
    out = replace(out, cov_free=cov_free, score_cov=score_cov)
    return _bounded(out, cost, theta, hessian, lower, upper, at_bound, cov_free, profile)


def sandwich(cost, theta, hessian, lower, upper, at_bound, n_residuals: int, level=LEVEL,
             meat=None, profile=True) -> Intervals:
    """The HAC sandwich intervals (module docstring).

    Parameters
    ----------
    cost : GrayBoxCost
        The fitted cost at its optimum ``theta``.
    theta : ndarray, shape (p,)
        The estimate.
    hessian : ndarray, shape (p, p)
        Exact Hessian of ``V_N`` at ``theta``.
    lower, upper : ndarray, shape (p,)
        Bounds of the free gains.
    at_bound : ndarray of bool, shape (p,)
    n_residuals : int
        Weighted residuals ``m`` (the small-sample factor ``m / (m - p)``).
    level : float
    meat : GrayBoxCost, optional
        A cost on the same runs whose residuals give the scores (the measured signals for a
        non-parametric fit); default ``cost`` itself.
    profile : bool or collection of str
        Profile the gains at or near a bound (all, none, or those named; otherwise their
        interval is clipped at it).

    Returns
    -------
    Intervals
    """
    source = meat or cost
    e, J = source.jacobian(theta)
    scores = scores_from_stacked(e, J, [r.w.size for r in source.runs], len(source.terms))
    hac = hac_covariance(scores, hessian, n_residuals=n_residuals, at_bound=at_bound)
    free = hac if not np.any(at_bound) else hac_covariance(scores, hessian,
                                                           n_residuals=n_residuals)
    out = _wald(list(cost.free), theta, hac.cov, hac.critical_value(level, fixed_b=True),
                "sandwich", level,
                {"kernel": hac.kernel, "bandwidth_rule": hac.rule,
                 "bandwidth_samples": hac.bandwidth, "n_samples": hac.n_samples,
                 "n_effective": hac.n_effective, "critical_value": "fixed-b (Kiefer & "
                 "Vogelsang 2005)", "scores": "measured residuals" if meat else "fit residuals"})
    out = replace(out, cov_free=free.cov)
    return _bounded(out, cost, theta, hessian, lower, upper, at_bound, free.cov, profile)


def classical(unc: Uncertainty, theta, which: str, level=LEVEL) -> Intervals:
    """Wald intervals of the white-noise (``white``) or thesis (``thesis``) covariance.

    Parameters
    ----------
    unc : Uncertainty
        From :func:`bikeopt.estimation.uncertainty.covariances`.
    theta : ndarray, shape (p,)
    which : {"white", "thesis"}
    level : float

    Returns
    -------
    Intervals
    """
    if which not in ("white", "thesis"):
        raise BikeoptInputError("method", which, "'white' or 'thesis'")
    cov = unc.asymptotic_cov if which == "white" else unc.thesis_cov
    formula = "2 V_N / (m - p) H^-1" if which == "white" else "V_N H^-1 (eq. 3.14)"
    return _wald(list(unc.names), np.asarray(theta, dtype=float), cov,
                 normal_critical_value(level), which, level, {"covariance": formula})


def corrected(base: Intervals, correction, lower, upper) -> Intervals:
    """``base`` moved to a bias-corrected estimate (:mod:`bikeopt.estimation.correction`).

    Wald intervals of the corrected covariance with ``base``'s critical value; a gain without
    one (at a bound) keeps ``base``'s interval shifted by its correction. Both are clipped to
    the bounds.

    Parameters
    ----------
    base : Intervals
        The estimate's intervals (the default method's).
    correction : BiasCorrection
    lower, upper : array_like, shape (p,)

    Returns
    -------
    Intervals
    """
    names = list(base.std)
    theta = np.asarray(correction.estimate)
    out = _wald(names, theta, correction.cov, base.critical_value, base.method, base.level,
                {**base.details, "bias_correction": "indirect inference (noise-free replay)"})
    lo, hi = dict(out.lower), dict(out.upper)
    for i, g in enumerate(names):
        if not np.isfinite(out.std[g]):
            shift = theta[i] - correction.history[0][i]
            lo[g], hi[g] = base.lower[g] + shift, base.upper[g] + shift
        lo[g], hi[g] = max(lo[g], lower[i]), min(hi[g], upper[i])
    # Only a shifted base interval is still a profile; the others are Wald intervals.
    kept = tuple(g for g in base.profiled if not np.isfinite(out.std[g]))
    return replace(out, lower=lo, upper=hi, method=f"{base.method}, bias-corrected",
                   profiled=kept)
