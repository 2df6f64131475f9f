"""Comparison metrics: VAF (two forms), power spectral centroid, relative delay (thesis 2.3.5).

VAF forms (docs/conventions.md "Cost and metrics"), both in percent:

- ``"energy"`` (eq. 3.13): ``100 (1 - sum (y - yhat)^2 / sum y^2)``;
- ``"variance"`` (eq. 2.8): ``100 (1 - var(y - yhat) / var(y))``, blind to constant offsets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from bikeopt.errors import BikeoptInputError

VAF_FORMS = ("energy", "variance")
PSC_BAND = 5.0
"""Upper frequency of the power spectral centroid [Hz] (eq. 2.7: samples below 5 Hz)."""
PSD_SEGMENT = 10.0
"""Welch segment length for the PSD of eq. 2.7 [s] (0.1 Hz resolution)."""


def _pair(y, yhat, where):
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    if y.ndim != 1 or y.shape[0] < 2:
        raise BikeoptInputError("y", y.shape, "a 1-D signal of at least 2 samples", where)
    if yhat.shape != y.shape:
        raise BikeoptInputError("yhat", yhat.shape, f"shape {y.shape} like y", where)
    for name, a in (("y", y), ("yhat", yhat)):
        if not np.all(np.isfinite(a)):
            raise BikeoptInputError(name, "non-finite samples", "finite values", where)
    return y, yhat


def vaf(y, yhat, form: str = "energy") -> float:
    """Variance accounted for by ``yhat`` of ``y`` [%].

    Parameters
    ----------
    y : array_like, shape (N,)
        Reference signal (the measurement, or ``h_off`` in eq. 2.8).
    yhat : array_like, shape (N,)
        Approximation (the model output, or ``h_on`` in eq. 2.8).
    form : {"energy", "variance"}
        eq. 3.13 or eq. 2.8.

    Returns
    -------
    float
        100 for a perfect match; unbounded below. NaN when ``y`` has no energy (or variance).
    """
    if form not in VAF_FORMS:
        raise BikeoptInputError("form", form, f"one of {list(VAF_FORMS)}", "VAF")
    y, yhat = _pair(y, yhat, "VAF")
    if form == "energy":
        num, den = np.sum((y - yhat) ** 2), np.sum(y**2)
    else:
        num, den = np.var(y - yhat), np.var(y)
    return float(100.0 * (1.0 - num / den)) if den > 0 else float("nan")


@dataclass(frozen=True)
class SpectralCentroid:
    """Power spectral centroid of eq. 2.7.

    Attributes
    ----------
    x : float
        ``sum f S / sum S`` over frequencies below the band edge [Hz].
    y : float
        ``sum S^2 / sum S`` [units of S: signal^2 / Hz].
    """

    x: float
    y: float


def power_spectral_centroid(x, sample_rate: float, band: float = PSC_BAND,
                            segment: float = PSD_SEGMENT) -> SpectralCentroid:
    """Power spectral centroid ``(PSC_x, PSC_y)`` of a signal (eq. 2.7).

    The PSD ``S`` is Welch's estimate (:func:`scipy.signal.welch`, Hann window, half overlap,
    mean removed) with segments of ``segment`` seconds (the whole record if shorter); the sums
    run over the frequencies ``0 < f < band``.

    Parameters
    ----------
    x : array_like, shape (N,)
        Signal, e.g. the steer angle [rad].
    sample_rate : float
        [Hz].
    band : float
        Upper frequency [Hz], default 5.
    segment : float
        Welch segment length [s], default 10.

    Returns
    -------
    SpectralCentroid
    """
    where = "power spectral centroid"
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.shape[0] < 8:
        raise BikeoptInputError("x", x.shape, "a 1-D signal of at least 8 samples", where)
    if not np.all(np.isfinite(x)):
        raise BikeoptInputError("x", "non-finite samples", "finite values", where)
    if not (np.isfinite(sample_rate) and sample_rate > 0):
        raise BikeoptInputError("sample_rate", sample_rate, "a rate > 0 Hz", where)
    if not (np.isfinite(band) and 0 < band <= sample_rate / 2):
        raise BikeoptInputError("band", band, f"a frequency in (0, {sample_rate / 2:g}] Hz",
                                where)
    if not (np.isfinite(segment) and segment > 0):
        raise BikeoptInputError("segment", segment, "a duration > 0 s", where)
    nperseg = min(x.shape[0], int(round(segment * sample_rate)))
    f, s = signal.welch(x, fs=sample_rate, nperseg=nperseg)
    keep = (f > 0) & (f < band)
    if not np.any(keep):
        raise BikeoptInputError("segment", segment, f"segments long enough to resolve "
                                f"frequencies below {band} Hz", where)
    f, s = f[keep], s[keep]
    total = np.sum(s)
    if total <= 0:
        raise BikeoptInputError("x", "a signal", f"one with power below {band} Hz", where)
    return SpectralCentroid(x=float(np.sum(f * s) / total), y=float(np.sum(s**2) / total))


def relative_delay(h_on, h_off, sample_rate: float) -> float:
    """Delay between two impulse responses by maximum cross-correlation (thesis 2.3.5) [s].

    Sign as in thesis Fig. 2.5(b): negative when ``h_on`` lags ``h_off``. If
    ``h_on(t) = h_off(t - d)`` the result is ``-d`` (to the nearest sample).

    Parameters
    ----------
    h_on, h_off : array_like, shape (T,)
        Steer-angle IRFs of the haptics-on and haptics-off conditions.
    sample_rate : float
        [Hz].

    Returns
    -------
    float
        Delay [s], a whole number of samples.
    """
    h_on, h_off = _pair(h_on, h_off, "relative delay")
    if not (np.isfinite(sample_rate) and sample_rate > 0):
        raise BikeoptInputError("sample_rate", sample_rate, "a rate > 0 Hz", "relative delay")
    c = signal.correlate(h_on, h_off, mode="full", method="fft")
    lags = signal.correlation_lags(h_on.shape[0], h_off.shape[0], mode="full")
    # c[lag] = sum_t h_on(t + lag) h_off(t): peaks at lag = +d when h_on is h_off delayed by d.
    return float(-lags[int(np.argmax(c))] / sample_rate)
