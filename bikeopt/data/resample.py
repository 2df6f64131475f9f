"""Resampling with anti-alias filtering (1000 Hz recordings -> the fits' 200 Hz).

The filter is a linear-phase FIR designed by the Kaiser window method
(:func:`scipy.signal.kaiserord`, :func:`scipy.signal.firwin`): pass band up to 80 % of the
output Nyquist frequency, stop band from the output Nyquist frequency on, 80 dB attenuation
(1000 -> 200 Hz: flat to 80 Hz within 1e-4, below -80 dB from 100 Hz; 253 taps). It is
applied by polyphase filtering (:func:`scipy.signal.resample_poly`), which removes the filter's
delay, so the result has zero phase: output sample ``i`` sits at the input time of sample
``i * down / up``. The ends are extended by point reflection (``padtype="antireflect"``, the odd
extension ``filtfilt`` uses), which keeps value and slope continuous, so a band-limited signal
is reproduced to about 1e-4 of its peak even at the first and last samples.
"""

from __future__ import annotations

import math
from fractions import Fraction
from functools import lru_cache

import numpy as np
from scipy import signal

from bikeopt.errors import BikeoptInputError

GENERATOR = "bikeopt.data.resample"
"""The name a resampled dataset's manifest gives as its generator."""

PASS_FRACTION = 0.8
"""Pass-band edge as a fraction of the output Nyquist frequency."""
ATTENUATION_DB = 80.0
"""Stop-band attenuation (and pass-band ripple 10^(-80/20) = 1e-4)."""

VERSION = 2
"""Bump whenever a change alters resampled values: resampled copies are keyed by it."""

HELD = ("w",)
"""Signals that are the model's zero-order-hold inputs: resampled as step means."""


def settings() -> dict:
    """Everything that shapes a resampled copy (the key of its cached product).

    Returns
    -------
    dict
    """
    return {"version": VERSION, "pass_fraction": PASS_FRACTION,
            "attenuation_db": ATTENUATION_DB, "held": list(HELD)}


def rational_ratio(rate_in: float, rate_out: float) -> tuple[int, int]:
    """``(up, down)`` with ``rate_out / rate_in = up / down`` exactly (to 1e-9), both <= 1000.

    Parameters
    ----------
    rate_in, rate_out : float
        Input and output sample rates [Hz], > 0.

    Returns
    -------
    up, down : int
        The reduced fraction, each at most 1000.

    Raises
    ------
    BikeoptInputError
        If a rate is not positive or the ratio is no such fraction.
    """
    for name, rate in (("rate_in", rate_in), ("rate_out", rate_out)):
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
            raise BikeoptInputError(name, rate, "a sample rate > 0 Hz", "resample")
    frac = Fraction(rate_out / rate_in).limit_denominator(1000)
    if abs(frac.numerator / frac.denominator - rate_out / rate_in) > 1e-9 * rate_out / rate_in \
            or frac.numerator > 1000:
        raise BikeoptInputError("rate_out", rate_out, f"a rate whose ratio to {rate_in} Hz is a "
                                "fraction up/down with up, down <= 1000", "resample")
    return frac.numerator, frac.denominator


@lru_cache(maxsize=16)
def antialias_filter(up: int, down: int) -> np.ndarray:
    """FIR taps (at the up-sampled rate, unit DC gain) of the anti-alias filter.

    Frequencies are normalised to the up-sampled rate; the output Nyquist frequency is
    ``1 / (2 max(up, down))`` of it. Cached: the returned array is read-only.

    Parameters
    ----------
    up, down : int
        Up- and down-sampling factors (:func:`rational_ratio`).

    Returns
    -------
    ndarray, shape (numtaps,)
        Odd number of symmetric (linear-phase) taps, read-only.
    """
    nyquist_out = 0.5 / max(up, down)  # in cycles per up-sampled sample
    width = (1.0 - PASS_FRACTION) * nyquist_out
    numtaps, beta = signal.kaiserord(ATTENUATION_DB, width / 0.5)
    numtaps |= 1  # odd, so the filter is symmetric about a whole sample (zero phase)
    cutoff = (1.0 + PASS_FRACTION) / 2 * nyquist_out
    taps = signal.firwin(numtaps, cutoff / 0.5, window=("kaiser", beta))
    taps.setflags(write=False)
    return taps


def resample(x, rate_in: float, rate_out: float, axis: int = -1) -> np.ndarray:
    """Resample ``x`` from ``rate_in`` to ``rate_out`` [Hz] with anti-alias filtering.

    Parameters
    ----------
    x : array_like
        Samples; resampled along ``axis``.
    rate_in, rate_out : float
        Sample rates [Hz]; their ratio must be a fraction ``up/down`` (both <= 1000).
    axis : int
        Axis of ``x`` along which the samples run.

    Returns
    -------
    ndarray
        ``ceil(n * up / down)`` samples along ``axis``; sample ``i`` at input time
        ``t0 + i / rate_out``.
    """
    up, down = rational_ratio(rate_in, rate_out)
    x = np.asarray(x, dtype=float)
    if up == down:
        return x.copy()
    taps = antialias_filter(up, down)
    if x.shape[axis] < 2:
        raise BikeoptInputError("samples", x.shape[axis], "at least 2 to resample", "resample")
    return signal.resample_poly(x, up, down, axis=axis, window=np.array(taps),
                                padtype="antireflect")


def resample_time(time: np.ndarray, rate_in: float, rate_out: float) -> np.ndarray:
    """Times [s] of :func:`resample`'s output: the same start ``t0``.

    For a whole-number decimation these are exactly every ``down``-th input time.

    Parameters
    ----------
    time : ndarray, shape (N,)
        Input sample times [s], regular at ``1 / rate_in``.
    rate_in, rate_out : float
        Input and output sample rates [Hz] (:func:`rational_ratio`).

    Returns
    -------
    ndarray, shape (ceil(N * up / down),)
        Output sample times [s].
    """
    up, down = rational_ratio(rate_in, rate_out)
    n_out = -(-time.shape[0] * up // down)
    if up == 1:
        return np.array(time[::down][:n_out])
    return time[0] + np.arange(n_out) / rate_out


def step_mean(x, rate_in: float, rate_out: float) -> np.ndarray:
    """The mean of a record over each output step: the zero-order-hold input it implies.

    A discrete model with a zero-order hold over steps of ``1 / rate_out`` sees a constant
    input over each step; the record's mean over the step ``[t_k, t_k + 1 / rate_out)`` is
    that constant (exactly, for an input that was held; to first order, for one that was not).
    A zero-phase low-pass instead gives the record's value *around* ``t_k``, half a step earlier
    than the hold: for the 5 ms steps of the fits a 2 ms lag of the perturbation, which biased
    every gain by 4-6 % (docs/estimators.md). With ``rate_out / rate_in = up / down`` each
    input sample is held for ``up`` fine samples and ``down`` fine samples are averaged.

    Parameters
    ----------
    x : array_like, shape (N,)
        Samples at ``rate_in``, sample ``i`` at ``t0 + i / rate_in``.
    rate_in, rate_out : float
        [Hz].

    Returns
    -------
    ndarray, shape (ceil(N * up / down),)
        Sample ``k`` is the mean over ``[t0 + k / rate_out, t0 + (k + 1) / rate_out)`` (the
        last, incomplete step: over the samples it has).
    """
    up, down = rational_ratio(rate_in, rate_out)
    fine = np.repeat(np.asarray(x, dtype=float), up)
    n_out = -(-fine.size // down)
    padded = np.full(n_out * down, np.nan)
    padded[: fine.size] = fine
    return np.nanmean(padded.reshape(n_out, down), axis=1)


def resample_columns(columns: dict, rate_in: float, rate_out: float, held=HELD) -> dict:
    """Resample named signals of equal length: held inputs by step means, the rest filtered.

    Parameters
    ----------
    columns : dict of str -> array_like, shape (N,)
    rate_in, rate_out : float
        [Hz].
    held : sequence of str
        Names that are zero-order-hold inputs of the model (:func:`step_mean`); every other
        signal is anti-alias filtered (:func:`resample`).

    Returns
    -------
    dict of str -> ndarray
        Same names, resampled.
    """
    filtered = [n for n in columns if n not in held]
    out = {}
    if filtered:
        stacked = resample(np.vstack([np.asarray(columns[n], dtype=float) for n in filtered]),
                           rate_in, rate_out, axis=1)
        out.update(zip(filtered, stacked, strict=True))
    for n in columns:
        if n in held:
            out[n] = (np.asarray(columns[n], dtype=float).copy() if rate_in == rate_out
                      else step_mean(columns[n], rate_in, rate_out))
    return {n: out[n] for n in columns}


def resample_run(run, rate_out: float):
    """A :class:`~bikeopt.data.format.Run` resampled to ``rate_out`` [Hz] (every signal).

    Parameters
    ----------
    run : Run
        The run to resample.
    rate_out : float
        Output sample rate [Hz]; its ratio to ``run.sample_rate`` must be a fraction
        ``up/down`` with both <= 1000.

    Returns
    -------
    Run
        Same metadata, every signal anti-alias filtered and resampled (:func:`resample`).
    """
    signals = resample_columns(run.signals, run.sample_rate, rate_out)
    time = resample_time(run.time, run.sample_rate, rate_out)
    return run.with_signals(time, signals, float(rate_out))
