"""The honest likelihood of a fit: Gaussian residuals counted by their effective number.

A closed loop driven by remnant colours its output error over seconds, so ``N`` residual
samples carry the information of far fewer independent ones. For one run and channel with
residuals ``e_t`` (``N`` samples) the *effective number of samples* is

``n_eff = N gamma_0 / Omega``, ``gamma_0 = 1/N sum e_t^2``,
``Omega = sum_j k(j / S) gamma_j``

(Bartlett's formula: the sample size for which white residuals would give the same variance
of their mean; for an AR(1) with coefficient ``phi`` it is ``N (1 - phi) / (1 + phi)``).
``Omega`` is the kernel long-run variance of :mod:`bikeopt.estimation.longrun` (quadratic
spectral kernel) at the bandwidth of :func:`long_run` (``plateau``: Andrews's automatic
bandwidth, doubled while the estimate still grows). Residuals are not demeaned: the
likelihood has them zero-mean, and a bias is misfit. A run's ``n_eff`` is capped at ``N``
(negatively correlated residuals do not add information about their variance).

The Gaussian log-likelihood of channel ``c`` at the estimate, with its variance at its maximum
``sigma_c^2 = 1/N_c sum e^2``, is ``l_c = -N_c / 2 (log(2 pi sigma_c^2) + 1)``; scaled to the
effective samples it is ``l*_c = (n_eff_c / N_c) l_c`` (docs/model_selection.md says why and how
the same scale is used for every model compared).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.longrun import (
    as_runs,
    check_kernel,
    long_run_covariance,
    select_bandwidth,
)

BANDWIDTHS = ("plateau", "andrews", "newey-west")
PLATEAU_GAIN = 0.05
"""``plateau`` stops doubling the bandwidth when the long-run variance grows by less than this."""
PLATEAU_MAX = 0.25
"""...nor doubles it beyond this fraction of the longest run."""


def long_run(scores, kernel: str = "qs", bandwidth="plateau") -> tuple[np.ndarray, float]:
    """Long-run covariance of scores (or residuals) and the bandwidth used [samples].

    Andrews's AR(1) plug-in bandwidth is fitted to a first-order autocorrelation; closed-loop
    residuals oscillate and decay with the loop's slowest modes (seconds), and at that
    bandwidth the estimate still misses much of their long-run variance (Monte Carlo in
    docs/model_selection.md: half of it). ``plateau`` starts at Andrews's bandwidth (at least
    1 sample) and doubles it while the mean of ``Omega_jj / gamma0_jj`` grows by more than
    :data:`PLATEAU_GAIN`, up to :data:`PLATEAU_MAX` of the longest run.

    Parameters
    ----------
    scores : ndarray, shape (N, p) or (N,), or list of them (one per run)
    kernel : {"bartlett", "parzen", "qs"}
    bandwidth : {"plateau", "andrews", "newey-west"} or float
        A rule or a bandwidth >= 0 [samples].

    Returns
    -------
    omega : ndarray, shape (p, p)
        Per sample (times ``N``: the covariance of the scores' sum).
    bandwidth : float
        [samples].
    """
    runs = as_runs(scores)
    if isinstance(bandwidth, str) and bandwidth not in BANDWIDTHS:
        raise BikeoptInputError("bandwidth", bandwidth, f"one of {BANDWIDTHS} or a number of "
                                "samples >= 0")
    if not isinstance(bandwidth, str):
        return long_run_covariance(runs, kernel, float(bandwidth)), float(bandwidth)
    if bandwidth != "plateau":
        s = select_bandwidth(runs, kernel, bandwidth)
        return long_run_covariance(runs, kernel, s), s
    gamma0 = np.diag(long_run_covariance(runs, kernel, 0.0))
    keep = gamma0 > 0
    top = PLATEAU_MAX * max(g.shape[0] for g in runs)
    s = max(1.0, select_bandwidth(runs, kernel, "andrews"))
    omega = long_run_covariance(runs, kernel, s)
    while 2.0 * s <= top:
        wider = long_run_covariance(runs, kernel, 2.0 * s)
        now, then = (float(np.mean(np.diag(o)[keep] / gamma0[keep])) for o in (omega, wider))
        if not then > (1.0 + PLATEAU_GAIN) * now:
            break
        omega, s = wider, 2.0 * s
    return omega, s


def effective_samples(e, kernel: str = "qs", bandwidth="plateau") -> float:
    """``n_eff = N gamma_0 / Omega`` of one run's residuals, at most ``N``.

    Parameters
    ----------
    e : array_like, shape (N,)
        Residuals of one run and channel [units of the channel].
    kernel : {"bartlett", "parzen", "qs"}
        Kernel of the long-run variance.
    bandwidth : {"plateau", "andrews", "newey-west"} or float
        Rule of :func:`long_run`, or a bandwidth >= 0 [samples].

    Returns
    -------
    float
        Effective number of samples, in ``(0, N]``; ``N`` for residuals that are all zero.
    """
    check_kernel(kernel)
    e = np.asarray(e, dtype=float)
    if e.ndim != 1 or e.size < 2:
        raise BikeoptInputError("residuals", f"shape {e.shape}", "one run's residuals, "
                                "shape (N,) with N >= 2")
    if not np.all(np.isfinite(e)):
        raise BikeoptInputError("residuals", "non-finite entries", "finite residuals (a fit "
                                "whose loop is stable at its estimate)")
    gamma0 = float(np.mean(e * e))
    if gamma0 == 0.0:
        return float(e.size)
    omega = float(long_run(e, kernel, bandwidth)[0][0, 0])
    if not omega > 0:
        return float(e.size)
    return float(min(e.size, e.size * gamma0 / omega))


@dataclass(frozen=True)
class ChannelEvidence:
    """The residuals of one fitted channel over all runs, summarised.

    Attributes
    ----------
    channel : str
    n : int
        Samples over all runs.
    n_eff : float
        Effective samples over all runs (the sum of the runs' :func:`effective_samples`).
    variance : float
        ``sigma^2 = 1/n sum e^2`` [channel unit squared].
    loglik_white : float
        ``-n/2 (log(2 pi sigma^2) + 1)``: the likelihood that takes the residuals as white.
    """

    channel: str
    n: int
    n_eff: float
    variance: float
    loglik_white: float

    def loglik(self, ratio: float) -> float:
        """The log-likelihood scaled to ``ratio * n`` effective samples.

        Parameters
        ----------
        ratio : float
            Effective over actual samples, in (0, 1].

        Returns
        -------
        float
        """
        return ratio * self.loglik_white

    def to_dict(self) -> dict:
        """The fields, JSON-ready."""
        return {"channel": self.channel, "n": self.n, "n_eff": self.n_eff,
                "variance": self.variance, "loglik_white": self.loglik_white}


def channel_evidence(channel: str, residuals, kernel: str = "qs",
                     bandwidth="plateau") -> ChannelEvidence:
    """Pool one channel's residuals over runs (each run's ``n_eff`` on its own).

    Parameters
    ----------
    channel : str
    residuals : sequence of array_like, shape (N_run,) each
        One array per run [channel unit].
    kernel, bandwidth
        As for :func:`effective_samples`.

    Returns
    -------
    ChannelEvidence
    """
    runs = [np.asarray(e, dtype=float) for e in residuals]
    if not runs:
        raise BikeoptInputError("residuals", [], "at least one run", channel)
    n = int(sum(e.size for e in runs))
    n_eff = float(sum(effective_samples(e, kernel, bandwidth) for e in runs))
    variance = float(sum(np.sum(e * e) for e in runs) / n)
    if not variance > 0:
        raise BikeoptInputError(f"residuals of {channel}", 0.0, "residuals that are not all "
                                "zero (a likelihood needs noise: exact data fit perfectly)")
    loglik = -0.5 * n * (math.log(2.0 * math.pi * variance) + 1.0)
    return ChannelEvidence(channel, n, n_eff, variance, loglik)


def fit_residuals(cost, theta) -> dict:
    """Unscaled output errors ``yhat - y`` of every fit term, by channel, one array per run.

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like, shape (p,)
        Free gains in the order of ``cost.free``.

    Returns
    -------
    dict of str -> list of ndarray
    """
    outputs = cost.outputs(np.asarray(theta, dtype=float))
    names = cost.loop.output_names
    out = {}
    for t in cost.terms:
        if t.kind != "fit" or t.weight <= 0:
            continue
        col = names.index(t.channel)
        out[t.channel] = [np.asarray(o[:, col] - r.targets[t.channel])
                          for r, o in zip(cost.runs, outputs, strict=True)]
    return out


def evidence_of(cost, theta, kernel: str = "qs", bandwidth="plateau") -> tuple:
    """:class:`ChannelEvidence` of every fitted channel at ``theta``.

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like, shape (p,)
    kernel, bandwidth
        As for :func:`effective_samples`.

    Returns
    -------
    tuple of ChannelEvidence
        In the order of the cost's fit terms.
    """
    return tuple(channel_evidence(c, e, kernel, bandwidth)
                 for c, e in fit_residuals(cost, theta).items())


def inflation(cost, theta, channels, kernel: str = "qs", bandwidth="plateau"
              ) -> tuple[float, np.ndarray]:
    """``c = tr(H^-1 Omega) / p``: how much the white likelihood overstates the information.

    For the white Gaussian log-likelihood ``l = sum_c l_c`` (variances fixed at their
    estimates) the per-sample score is ``g_t = -sum_c e_ct de_ct/dtheta / sigma_c^2`` and the
    Gauss-Newton Hessian ``H = sum_t sum_c de de' / sigma_c^2``. With white residuals the
    long-run covariance of the scores, ``Omega = N x`` :func:`long_run_covariance` of ``g``
    (within runs only), equals ``H`` and every eigenvalue of ``H^-1 Omega`` is 1; coloured
    residuals raise them. The likelihood-ratio statistic is then ``sum lambda_i chi2_1``, and
    dividing the log-likelihood by ``c``, their mean, gives it the mean ``p`` of ``chi2_p``
    (Takeuchi's correction as one scale, like the quasi-AIC's ``c_hat``).

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like, shape (p,)
    channels : sequence of ChannelEvidence
        At ``theta`` (their variances ``sigma_c^2``).
    kernel, bandwidth
        As for :func:`effective_samples`.

    Returns
    -------
    c : float
        Mean eigenvalue, at least 1 (coloured residuals carry less information than white
        ones, never more).
    eigenvalues : ndarray, shape (p,)
        Of ``H^-1 Omega``, sorted.
    """
    theta = np.asarray(theta, dtype=float)
    r, J = cost.jacobian(theta)
    sigma2 = {c.channel: c.variance for c in channels}
    pos, scores, H = 0, [], np.zeros((theta.size, theta.size))
    for run in cost.runs:
        n = run.w.size
        g = np.zeros((n, theta.size))
        for t in cost.terms:
            rows = slice(pos, pos + n)
            pos += n
            if t.kind != "fit" or t.weight <= 0:
                continue
            f = t.scale / math.sqrt(t.weight)  # back to the channel's unit
            e, de = r[rows] * f, J[rows] * f
            g -= e[:, None] * de / sigma2[t.channel]
            H += de.T @ de / sigma2[t.channel]
        scores.append(g)
    omega = long_run(scores, kernel, bandwidth)[0] * cost.n_samples
    try:
        lam = np.sort(np.linalg.eigvals(np.linalg.solve(H, omega)).real)
    except np.linalg.LinAlgError:
        raise BikeoptInputError("information", "singular", "parameters that the data "
                                "determine (the Gauss-Newton Hessian is singular)") from None
    return float(max(1.0, np.mean(lam))), lam


def criteria(channels, ratios: dict, p: int) -> dict:
    """AIC, AICc and BIC of the likelihood scaled by ``ratios`` (channel -> n_eff / n).

    Parameters
    ----------
    channels : sequence of ChannelEvidence
    ratios : dict of str -> float
        Effective over actual samples per channel (the same for every model compared).
    p : int
        Free parameters.

    Returns
    -------
    dict
        ``loglik`` (scaled), ``n_eff`` (the effective samples it stands for), ``aic``,
        ``aicc`` (NaN when ``n_eff <= p + 1``) and ``bic``.
    """
    loglik = sum(c.loglik(ratios[c.channel]) for c in channels)
    n_eff = sum(ratios[c.channel] * c.n for c in channels)
    aic = -2.0 * loglik + 2.0 * p
    aicc = aic + 2.0 * p * (p + 1) / (n_eff - p - 1) if n_eff > p + 1 else float("nan")
    return {"loglik": loglik, "n_eff": n_eff, "aic": aic, "aicc": aicc,
            "bic": -2.0 * loglik + p * math.log(n_eff)}
