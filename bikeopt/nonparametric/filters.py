"""Low-pass filters of the non-parametric pipeline (thesis 2.3.4 and 3.2 step 2).

Both filters are Butterworth low-passes at 10 Hz applied forward and backward
(:func:`scipy.signal.sosfiltfilt`), so they have zero phase: filtering must not shift the IRFs
in time, since chapter 2 compares the timing of the two conditions' responses. The design order
is 8 ("eighth-order Butterworth", 2.3.4); forward-backward application squares the magnitude
response (-6 dB at the cut-off, 16th-order roll-off).

- :func:`filter_irf` (3.2 step 2) filters an impulse response as the causal signal it is: zero
  before lag 0 and zero after its end, so the edges are padded with zeros, not reflected.
- :func:`smooth` (2.3.4) smooths a FIR model output over a whole run (odd-extension padding,
  as ``filtfilt`` does by default, because a run's signals need not start or end at zero).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import signal

from bikeopt.errors import BikeoptInputError

CUTOFF = 10.0
"""Cut-off frequency of both filters [Hz] (thesis 2.3.4, 3.2 step 2)."""
ORDER = 8
"""Butterworth design order (thesis 2.3.4)."""


@lru_cache(maxsize=32)
def _butter(order: int, cutoff: float, sample_rate: float) -> np.ndarray:
    return signal.butter(order, cutoff, btype="low", output="sos", fs=sample_rate)


def _design(sample_rate, cutoff, order, where):
    if not (np.isfinite(sample_rate) and sample_rate > 0):
        raise BikeoptInputError("sample_rate", sample_rate, "a finite rate > 0 Hz", where)
    if not (np.isfinite(cutoff) and 0 < cutoff < sample_rate / 2):
        raise BikeoptInputError("cutoff", cutoff,
                                f"a frequency in (0, {sample_rate / 2:g}) Hz (below Nyquist)",
                                where)
    if not (isinstance(order, (int, np.integer)) and 1 <= order <= 20):
        raise BikeoptInputError("order", order, "an integer filter order in [1, 20]", where)
    return _butter(int(order), float(cutoff), float(sample_rate))


def _as_signal(x, where):
    x = np.asarray(x, dtype=float)
    if x.ndim not in (1, 2) or x.shape[0] < 1:
        raise BikeoptInputError("x", x.shape, "shape (N,) or (N, m)", where)
    if not np.all(np.isfinite(x)):
        raise BikeoptInputError("x", "non-finite samples", "finite values", where)
    return x


def filter_irf(irf, sample_rate: float, cutoff: float = CUTOFF, order: int = ORDER) -> np.ndarray:
    """Zero-phase low-pass of impulse responses (3.2 step 2), zero-padded at both ends.

    Parameters
    ----------
    irf : array_like, shape (T,) or (T, m)
        Impulse response(s) at lags ``0, 1/sample_rate, ...`` (filtered along axis 0).
    sample_rate : float
        [Hz].
    cutoff : float
        [Hz], default 10.
    order : int
        Butterworth design order, default 8.

    Returns
    -------
    ndarray, same shape as ``irf``
        The part of the filtered response at lags ``0 .. T-1``; the filter's symmetric smear
        before lag 0 is dropped.
    """
    where = "IRF filter"
    sos = _design(sample_rate, cutoff, order, where)
    irf = _as_signal(irf, where)
    # Long enough for the filter's impulse response to die out (1 s is >= 10 periods of the
    # cut-off), so the zero padding really stands for "zero outside the IRF".
    pad = max(int(np.ceil(sample_rate * 10.0 / cutoff)), 3 * (2 * sos.shape[0] + 1))
    padded = np.pad(irf, [(pad, pad)] + [(0, 0)] * (irf.ndim - 1))
    return signal.sosfiltfilt(sos, padded, axis=0, padtype=None)[pad:pad + irf.shape[0]]


def smooth(x, sample_rate: float, cutoff: float = CUTOFF, order: int = ORDER) -> np.ndarray:
    """Zero-phase eighth-order Butterworth smoothing of a run's signal (2.3.4).

    Parameters
    ----------
    x : array_like, shape (N,) or (N, m)
        Signal(s), filtered along axis 0.
    sample_rate, cutoff, order
        As :func:`filter_irf`.

    Returns
    -------
    ndarray, same shape as ``x``
    """
    where = "smoothing filter"
    sos = _design(sample_rate, cutoff, order, where)
    x = _as_signal(x, where)
    padlen = min(3 * (2 * sos.shape[0] + 1), x.shape[0] - 1)
    return signal.sosfiltfilt(sos, x, axis=0, padlen=padlen)
