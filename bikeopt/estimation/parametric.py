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
  response to ``sigma_u`` there) over the variance of the channels' response to a unit
  remnant there (all exactly, from the low-pass and the fitted loop's impulse responses),
  pooled over the fitted channels and runs as a ratio of sums.

The remnant's colour (``remnant="lowpass"``, :data:`REMNANTS`). The remnant is what the rider
adds that is not a linear response to the perturbation. Where it enters upstream of the
rider's own dynamics it reaches the command coloured: Levison, Baron and Kleinman (1969, "A
model for human controller remnant", IEEE Trans. Man-Machine Systems 10(4) 101-108) model it
as white observation noise, which the operator's lag and neuromuscular dynamics then filter.
A first-order low-pass on the command is the simplest such colour; with a white remnant model
the noise covariance of such data is too small (docs/realistic.md). The
``lowpass`` model takes the remnant as the stationary first-order process ``rho_k = alpha
rho_(k-1) + sqrt(1 - alpha^2) sigma_r e_k``, ``alpha = exp(-2 pi f_r dt)``, so ``Cov(rho)_ij =
sigma_r^2 alpha^|i-j|`` and its term of the score covariance is ``sigma_r^2 M' T M`` with ``T``
that Toeplitz matrix, applied as two first-order recursions (forward and backward, less the
diagonal counted twice; :func:`ar1_product`). The corner ``f_r`` is fitted to the residuals'
spectra below 20 Hz by the Whittle likelihood (:func:`remnant_corner`): per channel the Welch
spectrum against ``sigma_r^2 |H_c(f)|^2 A(f) + sigma_c^2 + sigma_u^2 |H_uc(f)|^2``, ``H_c`` the
loop's remnant-to-output response, ``A`` the process's unit spectrum and the other two the
sensor noise's and the perturbation noise's; ``sigma_r`` then comes from the variance as above
with the coloured response, so ``white`` is ``alpha = 0`` exactly.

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

REMNANTS = ("white", "lowpass")
"""Remnant models of the noise covariance (module docstring)."""

CORNER_RANGE = (0.05, 40.0)
"""Range [Hz] of the fitted remnant corner: below it the 60 s runs' spectra do not resolve it,
above it the remnant is white to the loop (its response lives below 5 Hz)."""

WELCH_SEGMENT = 2048
"""Welch segment [samples] of the corner's fit: 0.1 Hz resolution at 200 Hz, about ten
segments per 60 s run."""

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


def estimate(cost, theta, meat=None, remnant: str = "white") -> NoiseModel:
    """Noise levels of the targets at the estimate (module docstring).

    Parameters
    ----------
    cost : GrayBoxCost
        The fitted cost.
    theta : array_like, shape (p,)
        The estimate.
    meat : GrayBoxCost, optional
        The same runs' measured signals, whose residuals are used when given.
    remnant : {"white", "lowpass"}
        The remnant's model: white, or a first-order low-pass whose corner is fitted.

    Returns
    -------
    NoiseModel
    """
    if remnant not in REMNANTS:
        raise BikeoptInputError("remnant", remnant, f"one of {REMNANTS}", "noise model")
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
    raw_remnant, raw_input = impulse_responses(loop, K, n_max)
    residuals = [{c: run.targets[c] - out[:, names.index(c)] for c in channels}
                 for run, out in zip(source.runs, cost.outputs(theta), strict=True)]
    levels = {c: [_sensor_level(r[c], rate) for r in residuals] for c in channels}
    corner = 0.0
    if remnant == "lowpass":
        corner = remnant_corner(residuals, levels, raw_remnant, raw_input, names, sigma_u,
                                rate)
    alpha = pole(corner, rate)
    # The remnant's response through its own colour: unit stationary variance per step.
    coloured = (raw_remnant if alpha == 0.0 else
                signal.lfilter([np.sqrt(1.0 - alpha**2)], [1.0, -alpha], raw_remnant, axis=0))
    h_remnant, h_input = (signal.lfilter(taps, 1.0, h, axis=0) for h in (coloured, raw_input))
    keep = taps.size  # the filter's start-up is left out of the residual's variance
    rest, response = 0.0, 0.0
    for k, (run, res) in enumerate(zip(source.runs, residuals, strict=True)):
        n = run.w.size
        for c in channels:
            i = names.index(c)
            r = res[c]
            s2 = levels[c][k]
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
                      sensor_std={c: float(np.sqrt(np.mean(v))) for c, v in levels.items()},
                      remnant_corner=corner)


def pole(corner: float, rate: float) -> float:
    """``alpha = exp(-2 pi f_r / rate)`` of a first-order remnant, 0 for a white one.

    Parameters
    ----------
    corner : float
        ``f_r`` [Hz]; 0 for white.
    rate : float
        Sample rate [Hz].

    Returns
    -------
    float
    """
    return float(np.exp(-2.0 * np.pi * corner / rate)) if corner > 0 else 0.0


def remnant_corner(residuals, levels, h_remnant, h_input, names, sigma_u: float,
                   rate: float) -> float:
    """The first-order remnant's corner that best explains the residuals' spectra (Whittle).

    Parameters
    ----------
    residuals : list of dict
        Per run, channel -> residual at the estimate, shape (N,).
    levels : dict
        Channel -> per run the sensor noise's variance (white, at ``rate``).
    h_remnant, h_input : ndarray, shape (n, n_outputs)
        The loop's responses to a unit white remnant and a unit perturbation impulse.
    names : sequence of str
        The loop's output names (columns of the responses).
    sigma_u : float
        The perturbation record's white noise.
    rate : float
        Sample rate [Hz].

    Returns
    -------
    float
        ``f_r`` [Hz] within :data:`CORNER_RANGE`.
    """
    from scipy import optimize

    terms = []
    for k, res in enumerate(residuals):
        for c, r in res.items():
            nper = min(WELCH_SEGMENT, r.size)
            f, psd = signal.welch(r, fs=rate, nperseg=nper)
            band = (f > 0) & (f <= LOW_PASS)
            i = list(names).index(c)
            # Responses at the Welch frequencies: their DFT on a grid of which these are bins.
            m = int(np.ceil(h_remnant.shape[0] / nper))
            H = np.abs(np.fft.rfft(h_remnant[:, i], m * nper)[::m][: f.size]) ** 2
            Hu = np.abs(np.fft.rfft(h_input[:, i], m * nper)[::m][: f.size]) ** 2
            floor = 2.0 / rate * (levels[c][k] + sigma_u**2 * Hu)
            terms.append((psd[band], 2.0 / rate * H[band], floor[band],
                          np.exp(-2j * np.pi * f[band] / rate)))

    def whittle(x):
        log_var, log_corner = x
        a = pole(float(np.exp(log_corner)), rate)
        total = 0.0
        for obs, H, floor, z in terms:
            model = np.exp(log_var) * H * (1.0 - a**2) / np.abs(1.0 - a * z) ** 2 + floor
            total += float(np.sum(np.log(model) + obs / model))
        return total

    lo, hi = np.log(CORNER_RANGE)
    guess = [np.log(np.mean([np.mean(o / np.maximum(H, 1e-300)) for o, H, _, _ in terms])),
             np.log(1.0)]
    best = min((optimize.minimize(whittle, [guess[0], c0], method="Nelder-Mead",
                                  options={"xatol": 1e-4, "fatol": 1e-9, "maxiter": 2000})
                for c0 in (np.log(0.3), np.log(3.0), np.log(20.0))), key=lambda r: r.fun)
    return float(np.exp(np.clip(best.x[1], lo, hi)))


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


def ar1_product(M: np.ndarray, alpha: float) -> np.ndarray:
    """``T M`` for ``T_ij = alpha^|i-j|`` (a stationary first-order process's correlation).

    ``T = L + L' - I`` with ``L`` the lower-triangular ``alpha^(i-j)``: one forward and one
    backward first-order recursion.

    Parameters
    ----------
    M : ndarray, shape (N, p)
    alpha : float
        In [0, 1).

    Returns
    -------
    ndarray, shape (N, p)
    """
    if alpha == 0.0:
        return M
    a = [1.0, -alpha]
    forward = signal.lfilter([1.0], a, M, axis=0)
    backward = signal.lfilter([1.0], a, M[::-1], axis=0)[::-1]
    return forward + backward - M


def score_covariance(cost, theta, noise: NoiseModel) -> np.ndarray:
    """``Var(sum_t g_t)`` under the noise model (module docstring).

    A prewhitened term's score is ``(A'A J)' e`` in the raw residual ``e`` that the noise
    model describes (:meth:`GrayBoxCost.score_sensitivities`).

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
    for out, sens in zip(cost.outputs(theta), cost.score_sensitivities(theta),
                         strict=True):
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
        alpha = pole(noise.remnant_corner, 1.0 / loop.dt)
        if alpha == 0.0:
            total += noise.remnant_std**2 * M.T @ M
        else:
            TM = ar1_product(M, alpha)
            total += noise.remnant_std**2 * 0.5 * (M.T @ TM + TM.T @ M)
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


def covariance(cost, theta, hessian, at_bound=None, meat=None, remnant: str = "white"):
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
    remnant : {"white", "lowpass"}
        The remnant's model (module docstring).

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
    noise = estimate(cost, theta, meat, remnant)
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
