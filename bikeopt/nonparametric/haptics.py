"""Chapter 2: haptic feedback on against off, per speed (thesis 2.3.5 and 2.4).

Per rider and speed, from the included runs of both subsets (a rider's runs of one condition
and speed are averaged: PSC values and IRFs):

- ``PSC_x``, ``PSC_y`` of the steer angle below 5 Hz (eq. 2.7), of the measured steer angle
  (default) or of the chapter-2 FIR model output (``psc_signal="fir"``: the unfiltered IRF
  convolved with ``w``, smoothed by the eighth-order Butterworth filter);
- ``VAF_phi`` between the off and on roll IRFs, variance form (eq. 2.8), off as the reference;
- the relative delay of the steer IRFs by maximum cross-correlation (negative: "on" lags);

then an independent two-sample t-test of ``PSC_x`` (on against off) and a one-sample t-test of
the delays against zero, per speed. VAF and delay need a rider with both conditions at that
speed; riders lacking one are left out of those two metrics (and counted).
"""

from __future__ import annotations

import types
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.nonparametric.filters import smooth
from bikeopt.nonparametric.fir import fir_predict
from bikeopt.nonparametric.metrics import (
    PSC_BAND,
    PSD_SEGMENT,
    SpectralCentroid,
    power_spectral_centroid,
    relative_delay,
    vaf,
)
from bikeopt.nonparametric.riders import MeanRider, mean_rider
from bikeopt.nonparametric.stats import TTest, one_sample, two_sample

ON, OFF = "haptics-on", "haptics-off"
PSC_SIGNALS = ("measured", "fir")


@dataclass(frozen=True, eq=False)
class SpeedComparison:
    """Chapter-2 metrics at one speed.

    Attributes
    ----------
    speed : float
        [m/s].
    psc : Mapping[str, Mapping[str, SpectralCentroid]]
        ``psc[condition][rider]``.
    psc_test : TTest or None
        Two-sample test of PSC_x, on (first) against off; None with fewer than 2 riders in a
        condition.
    vaf_phi : Mapping[str, float]
        Per rider, [%] (eq. 2.8).
    delay : Mapping[str, float]
        Per rider, [s].
    delay_test : TTest or None
        One-sample test of the delays in ms against 0; None with fewer than 2 riders.
    unpaired : tuple of str
        Riders with only one condition at this speed.
    """

    speed: float
    psc: Mapping
    psc_test: TTest | None
    vaf_phi: Mapping
    delay: Mapping
    delay_test: TTest | None
    unpaired: tuple


@dataclass(frozen=True, eq=False)
class HapticsAnalysis:
    """The chapter-2 comparison.

    Attributes
    ----------
    sample_rate : float
        [Hz].
    psc_signal : str
        ``"measured"`` or ``"fir"``.
    speeds : tuple of SpeedComparison
    mean : MeanRider
        Over all riders, keys ``(condition, speed, output)`` for ``delta`` and ``phi``
        (Fig. 2.4).
    excluded : tuple of str
        Run ids left out by the FIR-fit VAF threshold.
    """

    sample_rate: float
    psc_signal: str
    speeds: tuple
    mean: MeanRider
    excluded: tuple


def analyse_haptics(firset, dataset, *, psc_signal: str = "measured", band: float = PSC_BAND,
                    segment: float = PSD_SEGMENT) -> HapticsAnalysis:
    """Compare haptics on and off per speed (see the module notes).

    Parameters
    ----------
    firset : FirSet
        FIR models of ``dataset`` (must include ``delta`` and ``phi``).
    dataset : bikeopt.data.Dataset
        A lateral dataset with both conditions.
    psc_signal : {"measured", "fir"}
    band, segment : float
        PSC band edge [Hz] and Welch segment [s].

    Returns
    -------
    HapticsAnalysis
    """
    where = "haptics analysis"
    if psc_signal not in PSC_SIGNALS:
        raise BikeoptInputError("psc_signal", psc_signal, f"one of {list(PSC_SIGNALS)}", where)
    for o in ("delta", "phi"):
        if o not in firset.settings.outputs:
            raise BikeoptInputError("outputs", firset.settings.outputs,
                                    "FIR outputs including 'delta' and 'phi'", where)
    included = firset.included
    conditions = {r.condition for r in included}
    if conditions != {ON, OFF}:
        raise BikeoptInputError("conditions", sorted(conditions), f"included runs of both "
                                f"{ON!r} and {OFF!r}", where)
    by_id = {r.run_id: r for r in dataset.runs}
    fs = firset.sample_rate

    psc_runs, irf_runs = {}, {}
    for r in included:
        run = by_id[r.run_id]
        x = run["delta"]
        if psc_signal == "fir":
            x = smooth(fir_predict(r.irf["delta"], run["w"], 1.0 / fs), fs)
        psc = power_spectral_centroid(x, fs, band, segment)
        key = (r.speed, r.condition, r.rider)
        psc_runs.setdefault(key, []).append((psc.x, psc.y))
        for o in ("delta", "phi"):
            irf_runs.setdefault(key + (o,), []).append(r.filtered[o])
    irf = {k: np.mean(v, axis=0) for k, v in irf_runs.items()}
    psc_rider = {k: SpectralCentroid(*np.mean(v, axis=0)) for k, v in psc_runs.items()}

    comparisons = []
    for speed in sorted({r.speed for r in included}):
        psc = {c: {rider: p for (v, cc, rider), p in sorted(psc_rider.items())
                   if v == speed and cc == c} for c in (ON, OFF)}
        on, off = ([p.x for p in psc[c].values()] for c in (ON, OFF))
        psc_test = two_sample(on, off) if min(len(on), len(off)) >= 2 else None
        both = sorted(set(psc[ON]) & set(psc[OFF]))
        unpaired = tuple(sorted(set(psc[ON]) ^ set(psc[OFF])))
        vaf_phi = {rd: vaf(irf[speed, OFF, rd, "phi"], irf[speed, ON, rd, "phi"], "variance")
                   for rd in both}
        delay = {rd: relative_delay(irf[speed, ON, rd, "delta"], irf[speed, OFF, rd, "delta"],
                                    fs) for rd in both}
        delays_ms = [1e3 * d for d in delay.values()]
        delay_test = one_sample(delays_ms) if len(delays_ms) >= 2 else None
        comparisons.append(SpeedComparison(
            speed=speed, psc=types.MappingProxyType(psc), psc_test=psc_test,
            vaf_phi=types.MappingProxyType(vaf_phi), delay=types.MappingProxyType(delay),
            delay_test=delay_test, unpaired=unpaired))

    per_rider: dict = {}
    for (speed, cond, rider, o), h in irf.items():
        per_rider.setdefault(rider, {})[cond, speed, o] = h
    return HapticsAnalysis(sample_rate=fs, psc_signal=psc_signal, speeds=tuple(comparisons),
                           mean=mean_rider(per_rider),
                           excluded=tuple(e.run_id for e in firset.exclusions))
