"""The covariance of an estimate under the rider's noise model, exactly and without simulation.

The closed loop is linear in its data: the targets are the model's outputs plus noise, and the
noise has two sources in bikeopt's model of a rider (the synthetic generator's, docs/data.md):
a white remnant ``e_k`` on the neural command at every 5 ms step, which the loop colours, and
white sensor noise ``n_c`` on each fitted channel. With ``V_N = 1/N sum_t l_t`` and the score
``g_t = sum_c 2 (w_c / s_c^2) r_ct J_ct`` (``J_c`` the exact output Jacobian), the score's sum
over the data is linear in the noise, so its covariance is exact:

``Var(sum_t g_t) = 4 sum_c (w_c / s_c^2)^2 sigma_c^2 J_c' J_c + sigma_r^2 M' M``

with ``M`` the remnant-to-score map: column ``j`` is one backward (adjoint) pass of the loop
with the output weights ``2 (w_c / s_c^2) J_cj`` (the remnant enters where the reflexive gains
do). Then ``cov = H^-1 Var(sum g) H^-1 / N^2`` (the linearised parametric bootstrap, computed
in closed form). The noise levels come from the data's residuals at the estimate:

- ``sigma_c^2``: the residual's spectral level in a band above the loop's bandwidth and below
  the resampling filter's edge (30-70 % of the Nyquist frequency), ``PSD * fs / 2``;
- ``sigma_r^2``: the residual's remaining variance over the variance of the channel's response
  to a unit white remnant (simulated through the fitted loop), pooled over the fitted channels.

This is exact when the data come from the model (the coverage benchmark); a HAC sandwich
(:mod:`bikeopt.estimation.robust`) needs no noise model but, on these residuals (white sensor
noise over a slow remnant response), its plug-in bandwidth is far too short (docs/uncertainty.md).
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.noise import NoiseModel

BAND = (0.3, 0.7)
"""Band of the sensor-noise level, as fractions of the Nyquist frequency."""

REMNANT_SEED = 12345
"""Seed of the unit remnant that measures each channel's response variance."""


def _sensor_level(r: np.ndarray, rate: float) -> float:
    f, psd = signal.welch(r, fs=rate, nperseg=min(1024, r.size))
    nyq = rate / 2.0
    band = (f >= BAND[0] * nyq) & (f <= BAND[1] * nyq)
    return float(np.mean(psd[band]) * rate / 2.0)


def estimate(cost, theta, meat=None) -> NoiseModel:
    """Noise levels of the targets at the estimate (module docstring).

    Parameters
    ----------
    cost : GrayBoxCost
        The fitted cost.
    theta : array_like, shape (p,)
        The estimate.
    meat : GrayBoxCost, optional
        The same runs' measured signals, whose residuals are used when given.

    Returns
    -------
    NoiseModel
    """
    source = meat or cost
    rate = 1.0 / cost.loop.dt
    K = cost.full_gains(theta)
    names = cost.loop.output_names
    channels = [t.channel for t in cost.terms if t.kind == "fit"]
    levels, ratios = {c: [] for c in channels}, []
    rng = np.random.default_rng(REMNANT_SEED)
    for run, out in zip(source.runs, cost.outputs(theta), strict=True):
        unit = rng.standard_normal(run.w.size)
        U = np.zeros_like(cost.loop.inputs(run.w))
        U[:, 1] = unit
        shaken = cost.loop.run(U, K)
        for c in channels:
            r = run.targets[c] - out[:, names.index(c)]
            s2 = _sensor_level(r, rate)
            levels[c].append(s2)
            response = float(np.var(shaken[:, names.index(c)]))
            if response > 0:
                ratios.append(max(float(np.var(r)) - s2, 0.0) / response)
    if not ratios:
        raise BikeoptInputError("channels", channels, "fitted channels that respond to the "
                                "remnant")
    return NoiseModel(remnant_std=float(np.sqrt(np.mean(ratios))), sample_rate=rate,
                    sensor_std={c: float(np.sqrt(np.mean(v))) for c, v in levels.items()})


def score_covariance(cost, theta, noise: NoiseModel) -> np.ndarray:
    """``Var(sum_t g_t)`` under the noise model (module docstring).

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like, shape (p,)
    noise : NoiseModel

    Returns
    -------
    ndarray, shape (p, p)
    """
    K = cost.full_gains(theta)
    names = cost.loop.output_names
    fit_terms = [k for k, t in enumerate(cost.terms) if t.kind == "fit" and t.weight > 0]
    cols = [names.index(cost.terms[k].channel) for k in fit_terms]
    p = len(cost.free)
    total = np.zeros((p, p))
    for out in cost.outputs(theta):
        J = cost.loop.gain_sensitivities(out, K, cols)[:, :, cost._idx]  # (N, terms, p)
        og = np.zeros((out.shape[0], len(names)))
        M = np.empty((out.shape[0], p))
        coef = [2.0 * cost.terms[k].weight / cost.terms[k].scale**2 for k in fit_terms]
        for n, k in enumerate(fit_terms):
            sigma = noise.sensor_std[cost.terms[k].channel]
            total += coef[n] ** 2 * sigma**2 * J[:, n, :].T @ J[:, n, :]
        for j in range(p):
            og[:] = 0.0
            for n, col in enumerate(cols):
                og[:, col] += coef[n] * J[:, n, j]
            M[:, j] = cost.loop.injection_gradient(og, K)[:, 0]
        total += noise.remnant_std**2 * M.T @ M
    return total


def covariance(cost, theta, hessian, at_bound=None, meat=None):
    """The estimate's covariance under the noise model, with and without the bound gains.

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like, shape (p,)
    hessian : ndarray, shape (p, p)
        Exact Hessian of ``V_N`` at ``theta``.
    at_bound : array_like of bool, shape (p,), optional
        Gains at a bound: left out of ``cov`` (NaN rows and columns).
    meat : GrayBoxCost, optional
        Measured signals of the same runs, for the noise levels.

    Returns
    -------
    cov : ndarray, shape (p, p)
        Gains at a bound left out.
    cov_free : ndarray, shape (p, p)
        Every gain free (the local curvature's variance of a gain at its bound).
    noise : NoiseModel
    """
    noise = estimate(cost, theta, meat)
    S = score_covariance(cost, theta, noise)
    p = S.shape[0]
    free = np.ones(p, bool) if at_bound is None else ~np.asarray(at_bound, dtype=bool)

    def sandwich(mask):
        out = np.full((p, p), np.nan)
        if mask.any():
            idx = np.ix_(mask, mask)
            Hi = np.linalg.inv(np.asarray(hessian)[idx])
            c = Hi @ S[idx] @ Hi / cost.n_samples**2
            out[idx] = 0.5 * (c + c.T)
        return out

    return sandwich(free), sandwich(np.ones(p, bool)), noise
