"""The covariance of an estimate under the rider's noise model, exactly and without simulation.

The closed loop is linear in its data: the targets are the model's outputs plus noise, and the
noise has three sources in bikeopt's model of a rider (the synthetic generator's, docs/data.md):
a white remnant ``e_k`` on the neural command at every 5 ms step, which the loop colours, white
sensor noise ``n_c`` on each fitted channel, and white noise ``u_k`` on the recorded
perturbation, which drives the model (errors in variables) and so reaches the outputs through
the loop too. With ``V_N = 1/N sum_t l_t`` and the score ``g_t = sum_c 2 (w_c / s_c^2) r_ct
J_ct`` (``J_c`` the exact output Jacobian), the score's sum over the data is linear in the noise,
so its covariance is exact:

``Var(sum_t g_t) = 4 sum_c (w_c / s_c^2)^2 sigma_c^2 J_c' J_c + sigma_r^2 M' M
+ sigma_u^2 U' U``

with ``M`` the remnant-to-score map (column ``j`` is one backward, adjoint, pass of the loop
with the output weights ``2 (w_c / s_c^2) J_cj``; the remnant enters where the reflexive gains
do) and ``U`` the perturbation-to-score map (the same weights correlated with the loop's impulse
response to the perturbation, predictor included: the loop is time-invariant; the effort
term's score, which the noise on the recorded perturbation also moves, is left out of ``U``:
its weight is 0.04 against the fit terms' 1). Then ``cov =
H^-1 Var(sum g) H^-1 / N^2`` (the linearised parametric bootstrap, computed in closed form). The
noise levels come from the data at the estimate:

- ``sigma_c^2``: the residual's spectral level in a band above the loop's bandwidth and below
  the resampling filter's edge (30-70 % of the Nyquist frequency), ``PSD * fs / 2``;
- ``sigma_u^2``: the perturbation's own, robust to its pulses
  (:func:`bikeopt.estimation.noise.input_noise_std`);
- ``sigma_r^2``: the residuals' remaining variance below 20 Hz (less the sensor noise's and the
  response to ``sigma_u`` there) over the variance of the channels' response to a unit white
  remnant there (all exactly, from the low-pass and the fitted loop's impulse responses),
  pooled over the fitted channels and runs as a ratio of sums.

This is exact when the data come from the model (the coverage benchmark); a HAC sandwich
(:mod:`bikeopt.estimation.robust`) needs no noise model but, on these residuals (white sensor
noise over a slow remnant response), its plug-in bandwidth is far too short (docs/uncertainty.md).
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.noise import NoiseModel, input_noise_std
from bikeopt.estimation.uncertainty import inverse

BAND = (0.3, 0.7)
"""Band of the sensor-noise level, as fractions of the Nyquist frequency."""

LOW_PASS = 20.0
"""Corner [Hz] of the low-pass through which the remnant is measured: above the loop's
bandwidth (the remnant's response lives below 5 Hz), below the resampling filter's edge."""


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
    loop = cost.loop_at(theta)
    rate = 1.0 / loop.dt
    K = cost.full_gains(theta)
    names = loop.output_names
    channels = [t.channel for t in cost.terms if t.kind == "fit"]
    sigma_u = float(np.sqrt(np.mean([input_noise_std(run.w) ** 2 for run in source.runs])))
    n_max = max(r.w.size for r in source.runs)
    # The remnant is measured below LOW_PASS, where the sensor noise is white at its band level
    # whatever filter made the record (a resampler's transition band lowers the noise's total
    # variance, not its low-frequency level); every part's low-passed variance is exact.
    taps = signal.firwin(101, LOW_PASS, fs=rate)
    h_remnant, h_input = (signal.lfilter(taps, 1.0, h, axis=0)
                          for h in impulse_responses(loop, K, n_max))
    keep = taps.size  # the filter's start-up is left out of the residual's variance
    levels = {c: [] for c in channels}
    rest, response = 0.0, 0.0
    for run, out in zip(source.runs, cost.outputs(theta), strict=True):
        n = run.w.size
        for c in channels:
            i = names.index(c)
            r = run.targets[c] - out[:, i]
            s2 = _sensor_level(r, rate)
            levels[c].append(s2)
            low = signal.lfilter(taps, 1.0, r)[keep:]
            from_input = sigma_u**2 * float(np.sum(h_input[:n, i] ** 2))
            rest += n * max(float(np.var(low)) - s2 * float(np.sum(taps**2)) - from_input, 0.0)
            response += n * float(np.sum(h_remnant[:n, i] ** 2))
    if response <= 0:
        raise BikeoptInputError("channels", channels, "fitted channels that respond to the "
                                "remnant")
    # Pooled over channels and runs as a ratio of sums: a channel the remnant hardly moves
    # (heading under sensor noise) weighs little.
    return NoiseModel(remnant_std=float(np.sqrt(rest / response)), sample_rate=rate,
                      input_std=sigma_u,
                      sensor_std={c: float(np.sqrt(np.mean(v))) for c, v in levels.items()})


def impulse_responses(loop, K, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The loop's responses to a unit remnant and to a unit perturbation at step 0.

    Parameters
    ----------
    loop : ClosedLoop
    K : ndarray, shape (n_gains,)
        All gains in canonical order.
    n : int
        Steps.

    Returns
    -------
    remnant, perturbation : ndarray, shape (n, n_outputs)
        The perturbation's response includes the predictor's use of it.
    """
    e0 = np.zeros(n)
    e0[0] = 1.0
    return loop.run(loop.inputs(np.zeros(n), e0), K), loop.run(loop.inputs(e0), K)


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
    loop = cost.loop_at(theta)
    names = loop.output_names
    fit_terms = [k for k, t in enumerate(cost.terms) if t.kind == "fit" and t.weight > 0]
    cols = [names.index(cost.terms[k].channel) for k in fit_terms]
    p = len(cost.free)
    total = np.zeros((p, p))
    for out, sens in zip(cost.outputs(theta), cost.sensitivities(theta), strict=True):
        J = sens[:, fit_terms, :]  # (N, fit terms, p)
        og = np.zeros((out.shape[0], len(names)))
        M = np.empty((out.shape[0], p))
        coef = [2.0 * cost.terms[k].weight / cost.terms[k].scale**2 for k in fit_terms]
        for n, k in enumerate(fit_terms):
            sigma = noise.sensor_std[cost.terms[k].channel]
            total += coef[n] ** 2 * sigma**2 * J[:, n, :].T @ J[:, n, :]
        impulse = None
        if noise.input_std > 0:
            impulse = impulse_responses(loop, K, out.shape[0])[1]
            Uw = np.empty((out.shape[0], p))
        for j in range(p):
            og[:] = 0.0
            for n, col in enumerate(cols):
                og[:, col] += coef[n] * J[:, n, j]
            M[:, j] = loop.injection_gradient(og, K)[:, 0]
            if impulse is not None:
                Uw[:, j] = _transpose_response(og, impulse)
        total += noise.remnant_std**2 * M.T @ M
        if impulse is not None:
            total += noise.input_std**2 * Uw.T @ Uw
    return total


def _transpose_response(og: np.ndarray, impulse: np.ndarray) -> np.ndarray:
    """``sum_t og[t] . h[t - k]`` for every ``k``: the adjoint of a time-invariant loop whose
    impulse response to one input is ``h`` (rows steps, columns outputs), by FFT."""
    n = og.shape[0]
    size = 1 << int(np.ceil(np.log2(2 * n)))
    total = np.zeros(size)
    for c in range(og.shape[1]):
        if not np.any(og[:, c]):
            continue
        # correlation = convolution with the time-reversed weights
        total += np.fft.irfft(np.fft.rfft(og[::-1, c], size) * np.fft.rfft(impulse[:, c], size),
                              size)
    return total[:n][::-1]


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
    score_cov : ndarray, shape (p, p)
        ``Var(sum_t g_t)`` (:func:`score_covariance`), for functions of the parameters on an
        identified subspace (:mod:`bikeopt.estimation.estimable`).
    """
    noise = estimate(cost, theta, meat)
    S = score_covariance(cost, theta, noise)
    p = S.shape[0]
    free = np.ones(p, bool) if at_bound is None else ~np.asarray(at_bound, dtype=bool)

    def sandwich(mask):
        out = np.full((p, p), np.nan)
        if mask.any():
            idx = np.ix_(mask, mask)
            Hi = inverse(np.asarray(hessian)[idx])
            with np.errstate(invalid="ignore"):  # an exact null space: inf * 0
                c = Hi @ S[idx] @ Hi / cost.n_samples**2
            out[idx] = 0.5 * (c + c.T)
        return out

    return sandwich(free), sandwich(np.ones(p, bool)), noise, S
