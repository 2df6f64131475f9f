"""Mean rider, median rider and non-parametric outputs (thesis 3.2 steps 3-4).

IRFs are organised per rider as a mapping ``key -> (T,) array``, where a key names one IRF of
that rider, e.g. ``(speed, output)``. For a group of riders (one subset and condition):

- the **mean rider** is, for every key, the mean of the riders' IRFs that have that key;
- the **median rider** is the rider whose IRFs best match the mean rider. Each of the rider's
  IRFs gets its VAF against the mean IRF of its key (energy form, eq. 3.13, with the mean as the
  reference: ``100 (1 - sum (h_mean - h)^2 / sum h_mean^2)``); the rider's **score** is the
  arithmetic mean of these VAFs over all its keys (all outputs and speeds, equally weighted).
  Only riders with the most keys are eligible (a rider whose runs were excluded at some speed
  cannot win on fewer, easier terms); the eligible rider with the highest score wins, ties going
  to the first in sorted order.
- the **non-parametric output** of a run is the median rider's IRF (at the run's speed)
  convolved with the run's measured disturbance (:func:`nonparametric_output`).
"""

from __future__ import annotations

import types
from collections.abc import Hashable, Mapping
from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.nonparametric.fir import fir_predict
from bikeopt.nonparametric.metrics import vaf

MEDIAN_VAF_FORM = "energy"
"""VAF form used to rank riders against the mean rider."""


@dataclass(frozen=True)
class MeanRider:
    """Mean and spread of a group's IRFs.

    Attributes
    ----------
    mean : Mapping[key, ndarray (T,)]
        Mean IRF over the riders having the key.
    std : Mapping[key, ndarray (T,)]
        Sample standard deviation (``ddof = 1``; zeros for a single rider).
    count : Mapping[key, int]
        Number of riders averaged.
    """

    mean: Mapping
    std: Mapping
    count: Mapping


@dataclass(frozen=True)
class MedianRider:
    """The rider closest to the mean rider.

    Attributes
    ----------
    rider : str
        The median rider.
    score : float
        Its combined VAF [%] (mean over keys, energy form).
    scores : Mapping[str, float]
        Combined VAF [%] of every rider.
    vafs : Mapping[str, Mapping[key, float]]
        VAF [%] of every rider's IRF against the mean IRF of its key.
    eligible : tuple of str
        Riders with the most keys (the candidates).
    """

    rider: str
    score: float
    scores: Mapping
    vafs: Mapping
    eligible: tuple


def _check_irfs(irfs, where):
    if not isinstance(irfs, Mapping) or not irfs:
        raise BikeoptInputError("irfs", type(irfs).__name__,
                                "a non-empty mapping rider -> {key: IRF}", where)
    lengths = {}
    for rider, per_key in irfs.items():
        if not isinstance(per_key, Mapping) or not per_key:
            raise BikeoptInputError(f"irfs[{rider!r}]", type(per_key).__name__,
                                    "a non-empty mapping key -> IRF", where)
        for key, h in per_key.items():
            h = np.asarray(h, dtype=float)
            if h.ndim != 1 or not np.all(np.isfinite(h)):
                raise BikeoptInputError(f"irfs[{rider!r}][{key!r}]", h.shape,
                                        "a finite 1-D IRF", where)
            if lengths.setdefault(key, h.shape[0]) != h.shape[0]:
                raise BikeoptInputError(f"irfs[{rider!r}][{key!r}]", h.shape,
                                        f"length {lengths[key]} like the other riders", where)


def mean_rider(irfs: Mapping[str, Mapping[Hashable, np.ndarray]]) -> MeanRider:
    """The mean rider of a group: per key, mean and standard deviation over riders.

    Parameters
    ----------
    irfs : Mapping[str, Mapping[key, array_like (T,)]]
        ``irfs[rider][key]``; riders may lack keys.

    Returns
    -------
    MeanRider
    """
    _check_irfs(irfs, "mean rider")
    stacks: dict = {}
    for per_key in irfs.values():
        for key, h in per_key.items():
            stacks.setdefault(key, []).append(np.asarray(h, dtype=float))
    mean, std, count = {}, {}, {}
    for key, hs in stacks.items():
        a = np.vstack(hs)
        mean[key] = a.mean(axis=0)
        std[key] = a.std(axis=0, ddof=1) if len(hs) > 1 else np.zeros(a.shape[1])
        count[key] = len(hs)
    return MeanRider(mean=types.MappingProxyType(mean), std=types.MappingProxyType(std),
                     count=types.MappingProxyType(count))


def median_rider(irfs: Mapping[str, Mapping[Hashable, np.ndarray]],
                 mean: MeanRider | None = None) -> MedianRider:
    """The median rider of a group (see the module notes for the exact rule).

    Parameters
    ----------
    irfs : Mapping[str, Mapping[key, array_like (T,)]]
        ``irfs[rider][key]``.
    mean : MeanRider, optional
        The group's mean rider (computed from ``irfs`` if not given).

    Returns
    -------
    MedianRider
    """
    _check_irfs(irfs, "median rider")
    if mean is None:
        mean = mean_rider(irfs)
    vafs, scores = {}, {}
    for rider in sorted(irfs):
        per_key = {}
        for key, h in irfs[rider].items():
            if key not in mean.mean:
                raise BikeoptInputError("key", key, "a key of the mean rider", "median rider")
            per_key[key] = vaf(mean.mean[key], h, form=MEDIAN_VAF_FORM)
        vafs[rider] = types.MappingProxyType(per_key)
        finite = [v for v in per_key.values() if np.isfinite(v)]
        scores[rider] = float(np.mean(finite)) if finite else float("-inf")
    most = max(len(irfs[r]) for r in irfs)
    eligible = tuple(r for r in sorted(irfs) if len(irfs[r]) == most)
    best = max(eligible, key=lambda r: (scores[r], -eligible.index(r)))
    return MedianRider(rider=best, score=scores[best], scores=types.MappingProxyType(scores),
                       vafs=types.MappingProxyType(vafs), eligible=eligible)


def nonparametric_output(irfs: Mapping[str, np.ndarray], w, sample_rate: float
                         ) -> dict[str, np.ndarray]:
    """The non-parametric outputs of a run: IRFs convolved with its measured disturbance.

    Parameters
    ----------
    irfs : Mapping[str, array_like (T,)]
        Output name -> IRF (the median rider's, filtered) at the run's sample rate.
    w : array_like, shape (N,)
        The run's measured perturbation.
    sample_rate : float
        [Hz]; the convolution sum is scaled by ``dt = 1 / sample_rate`` (eq. 2.3).

    Returns
    -------
    dict[str, ndarray (N,)]
        ``y(t) = sum_tau h(tau) w(t - tau) dt`` per output, zero initial conditions.
    """
    if not (np.isfinite(sample_rate) and sample_rate > 0):
        raise BikeoptInputError("sample_rate", sample_rate, "a rate > 0 Hz",
                                "non-parametric output")
    return {name: fir_predict(h, w, 1.0 / sample_rate) for name, h in irfs.items()}
