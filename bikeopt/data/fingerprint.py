"""Numerical fingerprints of signals, compared within a tolerance instead of byte for byte.

The bytes of anything bikeopt computes in floating point depend on the CPU: NumPy and SciPy
dispatch their linear algebra to the OpenBLAS kernel of the processor (``Haswell``,
``SandyBridge``, ...), whose sums run in other orders, so the same generator settings give
datasets that differ in the last bits on two machines (measured: at most 2e-16 of a signal's
RMS in a generated run, 2e-13 in the FIR outputs computed from it). A SHA-256 of such bytes
tells nothing about whether two results agree. A fingerprint does: for one signal ``x`` of
``N`` samples it is three numbers,

- the mean,
- the RMS ``sqrt(mean(x**2))``,
- the projection ``sum(s_k x_k) / sqrt(N)`` on a fixed pseudo-random sign sequence ``s``
  (seeded by :data:`PROJECTION_SEED`, the same on every machine),

and two fingerprints agree when every number differs by at most :data:`RTOL` times the
signal's RMS. Mean and RMS alone miss a permutation or a time reversal of the samples; the
projection changes by about ``|dx| / sqrt(N)`` for any change ``dx``, whatever its shape, so an
edit of one sample by 1e-6 of the RMS in a 60,000-sample run moves it 1e3 times the tolerance
of 1e-9.

A *set* fingerprint sums the fingerprints of many runs channel by channel (and sums the RMS
as the scale of the tolerance): the form a fit's provenance stores for the whole dataset or
FIR result set it used, a few numbers per channel instead of a few per run.
"""

from __future__ import annotations

import functools
import math

import numpy as np

RTOL = 1e-9
"""Largest difference of two fingerprints that still agree, relative to the signal's RMS."""

PROJECTION_SEED = 20_221_222
"""Seed of the sign sequence of the projection (NumPy's PCG64: the same bits everywhere)."""

STATISTICS = ("mean", "rms", "projection")
"""The three numbers of a signal's fingerprint, in order."""


@functools.lru_cache(maxsize=16)
def _signs(n: int) -> np.ndarray:
    signs = np.random.default_rng(PROJECTION_SEED).integers(0, 2, n).astype(float) * 2.0 - 1.0
    signs.setflags(write=False)
    return signs


def signal_fingerprint(x) -> list[float]:
    """Mean, RMS and sign projection of one signal (module docstring).

    Parameters
    ----------
    x : array_like, shape (N,)
        Samples, any unit (the fingerprint is in the same unit).

    Returns
    -------
    list of float
        ``[mean, rms, projection]``.
    """
    x = np.asarray(x, dtype=float).ravel()
    n = x.shape[0]
    if n == 0:
        return [0.0, 0.0, 0.0]
    # Sums by NumPy's pairwise summation, not BLAS dot products: the kernel-dependent part is
    # then the last bit, far inside the tolerance.
    return [float(np.sum(x) / n), float(math.sqrt(np.sum(x * x) / n)),
            float(np.sum(_signs(n) * x) / math.sqrt(n))]


def fingerprint(columns: dict) -> dict:
    """The fingerprint of every signal of a run.

    Parameters
    ----------
    columns : dict of str to array_like, shape (N,)
        Signal name -> samples.

    Returns
    -------
    dict of str to list of float
        Signal name -> ``[mean, rms, projection]``, names sorted.
    """
    return {name: signal_fingerprint(columns[name]) for name in sorted(columns)}


def set_fingerprint(runs) -> dict:
    """Channel-wise sums of the fingerprints of many runs.

    Parameters
    ----------
    runs : iterable of dict
        Fingerprints of single runs (:func:`fingerprint`).

    Returns
    -------
    dict
        ``{"count": runs, "signals": {name: [sum of means, sum of RMS, sum of projections]}}``;
        a signal missing from a run counts as zero there.
    """
    count, sums = 0, {}
    for fp in runs:
        count += 1
        for name, values in fp.items():
            acc = sums.setdefault(name, [0.0, 0.0, 0.0])
            for k, v in enumerate(values):
                acc[k] += float(v)
    return {"count": count, "signals": {name: sums[name] for name in sorted(sums)}}


def arrays_fingerprint(arrays: dict) -> dict:
    """The set fingerprint of an archive of arrays keyed ``.../<signal>`` (an ``.npz``).

    Each array counts as one part; arrays are summed by the last component of their key, so
    ``rider01_v2.8_haptics-on/delta`` and ``rider02_v2.8_haptics-on/delta`` add up under
    ``delta``. Arrays of more than one dimension are fingerprinted flattened.

    Parameters
    ----------
    arrays : dict of str to array_like

    Returns
    -------
    dict
        As :func:`set_fingerprint`, ``count`` being the number of arrays.
    """
    return set_fingerprint({key.rsplit("/", 1)[-1]: signal_fingerprint(arrays[key])}
                           for key in sorted(arrays))


def disagreement(recorded, current, rtol: float = RTOL) -> str:
    """Why two fingerprints do not agree within ``rtol``, or ``""`` when they do.

    Works on the fingerprint of one run (:func:`fingerprint`) and on set fingerprints
    (:func:`set_fingerprint`). The tolerance of a signal is ``rtol`` times its RMS (its summed
    RMS in a set), so a silent signal (all zeros) must stay exactly zero.

    Parameters
    ----------
    recorded, current : dict
        The fingerprint stored earlier and the one of the data now.
    rtol : float
        Relative tolerance.

    Returns
    -------
    str
        The first difference in words (a signal missing, a run count, a statistic out of
        tolerance with both values), or ``""``.
    """
    if not isinstance(recorded, dict) or not isinstance(current, dict):
        return "no fingerprint recorded"
    if "signals" in recorded or "signals" in current:
        if recorded.get("count") != current.get("count"):
            return f"{current.get('count')} parts instead of {recorded.get('count')}"
        recorded, current = recorded.get("signals") or {}, current.get("signals") or {}
    if set(recorded) != set(current):
        return (f"signals {sorted(current)} instead of {sorted(recorded)}")
    for name in sorted(recorded):
        a, b = recorded[name], current[name]
        if not (isinstance(a, list) and isinstance(b, list) and len(a) == len(b) == 3):
            return f"{name}: not a fingerprint ({a!r}, {b!r})"
        scale = rtol * max(abs(float(a[1])), abs(float(b[1])))
        for stat, u, v in zip(STATISTICS, a, b, strict=True):
            if not abs(float(u) - float(v)) <= scale:
                return (f"{name} {stat} {float(v):.17g} instead of {float(u):.17g} (more than "
                        f"{rtol:g} of its RMS apart)")
    return ""
