"""HAC sandwich covariance of the gray-box estimates for coloured residuals (issue 13).

With per-sample losses ``l_t = sum_c w_c (r_ct / s_c)^2`` and ``V_N = 1/N sum_t l_t``, the
score of sample ``t`` is ``g_t = grad l_t = sum_c 2 w_c r_ct J_ct / s_c^2`` (``J_c`` the
Jacobian of channel ``c``'s model output), so ``grad V_N = 1/N sum_t g_t``, which is 0 at an
interior optimum. From ``theta_hat - theta_0 ~ -H^-1 grad V_N(theta_0)``, ``H`` the Hessian of
``V_N``,

``cov = m / (m - p) H^-1 (Omega / N) H^-1``,

``Omega`` the long-run covariance of ``g_t`` (:func:`bikeopt.estimation.longrun
.long_run_covariance`, autocovariances within each run only, ``N`` samples over all runs).

Small-sample convention: the factor ``m / (m - p)`` (``m`` weighted residuals, ``p`` the
columns of the scores, as in :func:`bikeopt.estimation.uncertainty.covariances`) is the HC1 /
Newey-West degrees-of-freedom correction of MacKinnon & White (1985) and of statsmodels'
``use_correction=True``. With one channel, bandwidth 0 and residuals of constant magnitude
``sigma`` on ``y = X theta + e``: ``g_t = 2 e_t x_t``, ``Omega = 4 sigma^2 X'X / N``,
``H = 2 X'X / N`` and the sandwich is ``N sigma^2 / (N - p) (X'X)^-1``, which is the white
formula ``2 V_N / (m - p) H^-1`` exactly (``V_N = sigma^2``, ``m = N``).

Effective number of samples: ``N_eff = N p_f / tr(Omega_0^-1 Omega)``, ``Omega_0`` the lag-0
estimate and ``p_f`` the free parameters. ``tr(C_0^-1 C) = tr(Omega_0^-1 Omega)`` for the
lag-0 and HAC sandwiches ``C_0``, ``C``, so ``N / N_eff`` is the mean factor by which the
autocorrelation of the scores inflates the variance, invariant to linear reparametrization;
``N_eff = N`` for white scores, ``N (1 - rho) / (1 + rho)`` for AR(1) scores.

A parameter at a bound is left out (its score need not vanish), as in
:mod:`bikeopt.estimation.uncertainty`: its rows and columns are NaN.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.signal import fftconvolve

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.longrun import (
    RULES,
    as_runs,
    check_kernel,
    kernel_weights,
    long_run_covariance,
    max_lag_for,
    select_bandwidth,
)
from bikeopt.estimation.uncertainty import inverse


@dataclass(frozen=True, eq=False)
class HACCovariance:
    """Sandwich covariance of the estimates and how it was formed.

    Attributes
    ----------
    cov : ndarray, shape (p, p)
        ``m / (m - p) H^-1 (Omega / N) H^-1`` [parameter units squared]; NaN rows and
        columns for parameters at a bound.
    omega : ndarray, shape (p, p)
        Long-run covariance of the scores (NaN for parameters at a bound).
    bandwidth : float
        ``S`` used [samples].
    kernel : str
    rule : str
        ``andrews``, ``newey-west`` or ``given``.
    n_samples : int
        ``N`` over all runs.
    run_lengths : tuple of int
    n_effective : float
        ``N p_f / tr(Omega_0^-1 Omega)`` (module docstring).
    inflation : ndarray, shape (p,)
        ``cov_ii`` over the lag-0 sandwich's ``cov_ii`` (NaN at a bound).
    correction : float
        ``m / (m - p)``.
    at_bound : ndarray of bool, shape (p,)
    """

    cov: np.ndarray
    omega: np.ndarray
    bandwidth: float
    kernel: str
    rule: str
    n_samples: int
    run_lengths: tuple
    n_effective: float
    inflation: np.ndarray
    correction: float
    at_bound: np.ndarray

    @property
    def std(self) -> np.ndarray:
        """Standard deviations, shape (p,)."""
        return np.sqrt(np.diag(self.cov))

    def critical_value(self, level: float = 0.95, fixed_b: bool = False) -> float:
        """Two-sided critical value for an interval of coverage ``level``.

        The normal ``z``, or with ``fixed_b`` the fixed-b value of :func:`fixed_b_critical_value`
        for this kernel, bandwidth and these run lengths.

        Parameters
        ----------
        level : float
            Two-sided coverage in (0, 1), e.g. 0.95.
        fixed_b : bool
            Use the fixed-b critical value (slower: simulated, 2000 seeded draws) instead
            of the normal one.

        Returns
        -------
        float
        """
        if fixed_b:
            # Seeded and smooth in the bandwidth: a whole number of samples is close enough,
            # and the simulation (about 0.5 s) is then done once per run layout.
            return _fixed_b(self.run_lengths, self.kernel, float(round(self.bandwidth)), level)
        return normal_critical_value(level)

    def interval(self, theta, level: float = 0.95, fixed_b: bool = False
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Wald interval ``theta +- c std``, ``c`` from :meth:`critical_value`.

        Parameters
        ----------
        theta : array_like, shape (p,)
            The estimates [parameter units].
        level : float
            Two-sided coverage in (0, 1), e.g. 0.95.
        fixed_b : bool
            Use the fixed-b critical value (slower: simulated, 2000 seeded draws) instead
            of the normal one.

        Returns
        -------
        lower, upper : ndarray, shape (p,)
            NaN for parameters at a bound.
        """
        theta = np.asarray(theta, dtype=float)
        half = self.critical_value(level, fixed_b) * self.std
        return theta - half, theta + half


def normal_critical_value(level: float) -> float:
    """``z`` with ``P(|Z| <= z) = level`` for a standard normal ``Z``.

    Parameters
    ----------
    level : float
        Two-sided coverage in (0, 1), e.g. 0.95 (``z = 1.96``).

    Returns
    -------
    float
    """
    if not 0.0 < level < 1.0:
        raise BikeoptInputError("level", level, "a coverage in (0, 1)")
    return float(stats.norm.ppf(0.5 + 0.5 * level))


FIXED_B_GRID = 1000
"""Samples of the simulated series in :func:`fixed_b_critical_value` (runs scaled to it)."""


@functools.lru_cache(maxsize=256)
def _fixed_b(run_lengths: tuple, kernel: str, bandwidth: float, level: float) -> float:
    # 2000 draws (0.1 s) of seed 0 are within 0.04 of 10,000 draws at S = 500 and 2204 on
    # 12,000 samples (another seed's 2000 draws differ by up to 0.16); docs/uncertainty.md.
    return fixed_b_critical_value(run_lengths, kernel, bandwidth, level, n_draws=2000)


def fixed_b_critical_value(run_lengths, kernel: str, bandwidth: float, level: float = 0.95,
                           n_draws: int = 10000, seed: int = 0) -> float:
    """Fixed-b critical value of a HAC t statistic (Kiefer & Vogelsang 2005), by simulation.

    Kiefer & Vogelsang (2005), Econometric Theory 21, 1130-1164, keep ``b = S / N`` fixed as
    ``N`` grows: the t statistic then tends to ``W(1) / sqrt(Q_k(b))``, a functional of a
    Brownian bridge, whose quantiles exceed the normal ones and account for the HAC estimate's
    own randomness and for its downward bias at large ``b`` (few effective samples). The
    limit is simulated here directly: white Gaussian scores on runs of the given relative
    lengths (scaled to :data:`FIXED_B_GRID` samples in all, bandwidth scaled alike, so every
    run keeps its ``b_i = S / N_i``), centred on their overall mean as an estimated parameter
    centres the scores, the same kernel sum within runs, and the ``level`` quantile of
    ``|t|``. For one run and the Bartlett kernel this reproduces Kiefer & Vogelsang's Table 1
    polynomial (tests/test_robust.py); with several runs it is the same construction with
    independent runs. Seeded, so repeated calls return the same value.

    Parameters
    ----------
    run_lengths : sequence of int
        ``N_i`` per run.
    kernel : {"bartlett", "parzen", "qs"}
    bandwidth : float
        ``S`` [samples of the real runs].
    level : float
        Two-sided coverage.
    n_draws : int
        Simulated series (at 10000 the value varies by about 0.02 between seeds for
        ``b <= 0.3``, 0.05-0.1 at ``b = 1``; docs/uncertainty.md).
    seed : int

    Returns
    -------
    float
    """
    check_kernel(kernel)
    normal_critical_value(level)
    lengths = np.asarray([int(k) for k in run_lengths])
    if lengths.size == 0 or np.any(lengths < 2):
        raise BikeoptInputError("run_lengths", run_lengths, "lengths >= 2")
    if not (np.isfinite(bandwidth) and bandwidth >= 0):
        raise BikeoptInputError("bandwidth", bandwidth, "a finite number >= 0 [samples]")
    scale = min(1.0, FIXED_B_GRID / lengths.sum())
    sim = np.maximum(2, np.round(lengths * scale)).astype(int)
    S = bandwidth * scale
    rng = np.random.default_rng(seed)
    t = np.empty(n_draws)
    for lo in range(0, n_draws, 2000):
        u = rng.standard_normal((min(2000, n_draws - lo), sim.sum()))
        mean = u.mean(axis=1, keepdims=True)
        g = u - mean
        quad, start = np.zeros(u.shape[0]), 0
        for k in sim:
            x = g[:, start:start + k]
            w = kernel_weights(kernel, S, max_lag_for(kernel, S, k))
            kv = np.concatenate([w[::-1], w[1:]])
            quad += np.sum(x * fftconvolve(x, kv[None, :], mode="same", axes=1), axis=1)
            start += k
        t[lo:lo + u.shape[0]] = np.sqrt(sim.sum()) * mean[:, 0] / np.sqrt(quad / sim.sum())
    return float(np.quantile(np.abs(t), level))


def _resolve_bandwidth(runs, kernel, bandwidth):
    if isinstance(bandwidth, str):
        if bandwidth not in RULES:
            raise BikeoptInputError("bandwidth", bandwidth, f"one of {RULES} or a number >= 0")
        return select_bandwidth(runs, kernel, bandwidth), bandwidth
    try:
        s = float(bandwidth)
    except (TypeError, ValueError):
        raise BikeoptInputError("bandwidth", bandwidth, f"one of {RULES} or a number >= 0"
                                ) from None
    if not (np.isfinite(s) and s >= 0):
        raise BikeoptInputError("bandwidth", bandwidth, "a finite number >= 0 [samples]")
    return s, "given"


def hac_covariance(scores, hessian, kernel: str = "qs", bandwidth="andrews",
                   n_residuals: int | None = None, at_bound=None) -> HACCovariance:
    """HAC sandwich covariance of the estimates (module docstring for the formulas).

    Parameters
    ----------
    scores : ndarray, shape (N, p), or list of arrays (N_i, p), one per independent run
        Per-sample scores ``g_t = grad l_t`` at the optimum (:func:`scores_from_residuals`).
    hessian : array_like, shape (p, p)
        Exact Hessian of ``V_N`` at the optimum.
    kernel : {"bartlett", "parzen", "qs"}
    bandwidth : {"andrews", "newey-west"} or float
        A rule of :func:`bikeopt.estimation.longrun.select_bandwidth`, or ``S >= 0`` in samples
        (0: lag 0 only, the white assumption; Bartlett ``S = L + 1`` is Newey-West lag ``L``).
    n_residuals : int, optional
        ``m`` weighted residuals (default ``N``: one channel); ``m = n_channels N`` matches
        :func:`bikeopt.estimation.uncertainty.covariances`.
    at_bound : array_like of bool, shape (p,), optional
        Parameters at a bound, left out (:func:`bikeopt.estimation.uncertainty.at_bounds`).

    Returns
    -------
    HACCovariance
    """
    check_kernel(kernel)
    runs = as_runs(scores)
    p = runs[0].shape[1]
    n = sum(g.shape[0] for g in runs)
    H = np.asarray(hessian, dtype=float)
    if H.shape != (p, p) or not np.all(np.isfinite(H)):
        raise BikeoptInputError("hessian", f"shape {H.shape}", f"a finite {p}x{p} matrix")
    m = n if n_residuals is None else int(n_residuals)
    if m <= p:
        raise BikeoptInputError("n_residuals", n_residuals, f"more than the {p} parameters")
    bound = np.zeros(p, bool) if at_bound is None else np.asarray(at_bound, dtype=bool)
    if bound.shape != (p,):
        raise BikeoptInputError("at_bound", f"shape {bound.shape}", f"shape ({p},)")
    free = ~bound
    # Centred on the overall mean: scores of another cost (the measured signals at a
    # non-parametric estimate) or of a gain at a bound do not average to zero, and their mean
    # is a bias, not a variance (the fixed-b reference is centred the same way).
    mean = np.concatenate(runs)[:, free].mean(axis=0)
    runs_f = [g[:, free] - mean for g in runs]
    S, rule = _resolve_bandwidth(runs_f, kernel, bandwidth) if free.any() else (0.0, "given")
    cov, omega = np.full((p, p), np.nan), np.full((p, p), np.nan)
    inflation = np.full(p, np.nan)
    n_eff = float("nan")
    corr = m / (m - p)
    if free.any():
        idx = np.ix_(free, free)
        om = long_run_covariance(runs_f, kernel, S)
        om0 = long_run_covariance(runs_f, kernel, 0.0)
        Hi = inverse(H[idx])
        with np.errstate(invalid="ignore"):  # an exact null space: inf * 0
            c = corr * Hi @ om @ Hi / n
            c0 = corr * Hi @ om0 @ Hi / n
        cov[idx], omega[idx] = 0.5 * (c + c.T), om
        inflation[free] = np.diag(c) / np.diag(c0)
        try:
            n_eff = float(n * free.sum() / np.trace(np.linalg.solve(om0, om)))
        except np.linalg.LinAlgError:  # a score column identically zero
            n_eff = float("nan")
    return HACCovariance(cov=cov, omega=omega, bandwidth=float(S), kernel=kernel, rule=rule,
                         n_samples=n, run_lengths=tuple(g.shape[0] for g in runs),
                         n_effective=n_eff, inflation=inflation, correction=corr,
                         at_bound=bound)


def scores_from_residuals(residuals, jacobians, weights, scales) -> np.ndarray:
    """Per-sample scores ``g_t = sum_c 2 w_c r_ct J_ct / s_c^2`` of one run.

    Parameters
    ----------
    residuals : sequence of ndarray, shape (N,)
        ``r_c`` = model output minus target per channel (the output itself for an effort
        term) [channel units].
    jacobians : sequence of ndarray, shape (N, p)
        ``d yhat_c / d theta`` per channel [channel units per parameter unit].
    weights, scales : sequence of float
        ``w_c`` [-] and ``s_c`` [channel units] of the cost terms.

    Returns
    -------
    ndarray, shape (N, p)
        Scores; their mean over all runs' samples is ``grad V_N``.
    """
    residuals, jacobians = list(residuals), list(jacobians)
    weights, scales = list(weights), list(scales)
    if not (len(residuals) == len(jacobians) == len(weights) == len(scales) > 0):
        raise BikeoptInputError("channels", (len(residuals), len(jacobians), len(weights),
                                             len(scales)),
                                "equal, non-zero numbers of residuals, Jacobians, weights and "
                                "scales")
    out = None
    for c, (r, J, w, s) in enumerate(zip(residuals, jacobians, weights, scales, strict=True)):
        r, J = np.asarray(r, dtype=float), np.asarray(J, dtype=float)
        if r.ndim != 1 or J.ndim != 2 or J.shape[0] != r.size:
            raise BikeoptInputError(f"jacobians[{c}]", f"shape {J.shape} for {r.shape} "
                                    "residuals", "an (N, p) Jacobian for N residuals")
        if out is not None and J.shape != out.shape:
            raise BikeoptInputError(f"jacobians[{c}]", f"shape {J.shape}",
                                    f"the shape {out.shape} of channel 0")
        if not (s > 0 and w >= 0):
            raise BikeoptInputError(f"weight, scale of channel {c}", (w, s),
                                    "a weight >= 0 and a scale > 0")
        term = (2.0 * w / s**2) * r[:, None] * J
        out = term if out is None else out + term
    return out


def scores_from_stacked(residuals, jacobian, run_lengths, n_terms: int) -> list[np.ndarray]:
    """Scores per run from :meth:`GrayBoxCost.jacobian`'s stacked weighted residuals.

    ``GrayBoxCost.jacobian`` returns ``e = sqrt(w) r / s`` and ``J_e = sqrt(w) J / s`` stacked
    run by run and, within a run, term by term (``N_i`` rows each); then
    ``g_t = 2 sum_c e_ct J_e,ct``.

    Parameters
    ----------
    residuals : ndarray, shape (n_terms * N,)
    jacobian : ndarray, shape (n_terms * N, p)
    run_lengths : sequence of int
        ``N_i`` per run, in the cost's run order.
    n_terms : int
        Cost terms per run (all of them, weight 0 included, as stacked).

    Returns
    -------
    list of ndarray, shape (N_i, p)
    """
    e = np.asarray(residuals, dtype=float)
    J = np.asarray(jacobian, dtype=float)
    lengths = [int(k) for k in run_lengths]
    if J.ndim != 2 or e.shape != (J.shape[0],) or e.size != n_terms * sum(lengths):
        raise BikeoptInputError("residuals, jacobian", f"shapes {e.shape}, {J.shape}",
                                f"{n_terms} x {sum(lengths)} stacked rows")
    out, start = [], 0
    for k in lengths:
        block = slice(start, start + n_terms * k)
        ek = e[block].reshape(n_terms, k)
        Jk = J[block].reshape(n_terms, k, J.shape[1])
        out.append(2.0 * np.einsum("ck,ckp->kp", ek, Jk))
        start += n_terms * k
    return out
