"""Perturbation pulse trains: generation (seeded) and detection in a recorded ``w``.

Lateral experiments (thesis 2.3.3): unilateral pulls on a rope at the seat post, one every few
seconds. Steering experiments (thesis 4.1.1): bilateral (random sign), fixed-magnitude steer
torque pulses on the upper motor. The generator holds every pulse piecewise constant on the
simulation grid (5 ms), so the simulated and recorded disturbance are the same signal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError


@dataclass(frozen=True)
class PulseSettings:
    """How a run's perturbations are drawn.

    Attributes
    ----------
    shape : {"half-sine", "rectangular"}
        Pulse shape: a half sine of the given duration (a rope pull rises and falls smoothly)
        or a rectangle (a motor torque switched on and off).
    amplitude : (float, float)
        Range of the peak magnitude, drawn uniformly [N or N m]; equal ends fix the magnitude.
    duration : (float, float)
        Range of the pulse duration, drawn uniformly [s].
    interval : (float, float)
        Range of the time between successive onsets, drawn uniformly [s] (the seeded jitter).
    first : float
        Earliest onset of the first pulse [s] (it is drawn in ``[first, first + interval[0]]``).
    bilateral : bool
        Random sign per pulse (steering) instead of always positive (unilateral pulls).
    quiet_end : float
        No pulse starts within this time of the end [s], so every response is recorded whole.
    """

    shape: str
    amplitude: tuple
    duration: tuple
    interval: tuple
    first: float = 2.0
    bilateral: bool = False
    quiet_end: float = 3.0

    def __post_init__(self):
        if self.shape not in ("half-sine", "rectangular"):
            raise BikeoptInputError("shape", self.shape, "'half-sine' or 'rectangular'",
                                    "pulse settings")
        for name in ("amplitude", "duration", "interval"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise BikeoptInputError(name, (lo, hi), "a range 0 < low <= high",
                                        "pulse settings")
        if self.duration[1] >= self.interval[0]:
            raise BikeoptInputError("duration", self.duration, "pulses shorter than the "
                                    f"shortest interval {self.interval[0]} s", "pulse settings")

    def to_json(self) -> dict:
        """The settings as a JSON object (ranges as two-element lists)."""
        return {"shape": self.shape, "amplitude": list(self.amplitude),
                "duration": list(self.duration), "interval": list(self.interval),
                "first": self.first, "bilateral": self.bilateral, "quiet_end": self.quiet_end}


LATERAL_PULSES = PulseSettings(shape="half-sine", amplitude=(60.0, 140.0), duration=(0.15, 0.3),
                               interval=(3.5, 5.5))
"""Default lateral pulls [N]: half-sine, 60-140 N peak, 0.15-0.3 s, every 3.5-5.5 s."""

STEERING_PULSES = PulseSettings(shape="rectangular", amplitude=(5.0, 5.0), duration=(0.2, 0.2),
                                interval=(3.5, 5.5), bilateral=True)
"""Default steering pulses [N m]: rectangular, 5 N m, 0.2 s, random sign, every 3.5-5.5 s."""


@dataclass(frozen=True)
class Pulse:
    """One perturbation pulse.

    Attributes
    ----------
    onset : float
        Start time [s] from the start of the run.
    duration : float
        Length of the pulse [s].
    peak : float
        Signed peak magnitude [N for a lateral pull, N m for a steer torque].
    """

    onset: float
    duration: float
    peak: float


def draw_pulses(rng: np.random.Generator, settings: PulseSettings, run_duration: float
                ) -> tuple[Pulse, ...]:
    """Onsets, durations and peaks of one run's pulses.

    Parameters
    ----------
    rng : numpy.random.Generator
        Seeded generator (the only source of randomness).
    settings : PulseSettings
        Shape, ranges and spacing of the pulses.
    run_duration : float
        Length of the run [s].

    Returns
    -------
    tuple of Pulse
        In order of onset; none starts within ``settings.quiet_end`` of the end.
    """
    pulses = []
    onset = settings.first + rng.uniform(0.0, settings.interval[0])
    while onset + settings.quiet_end <= run_duration:
        d = rng.uniform(*settings.duration)
        a = rng.uniform(*settings.amplitude)
        sign = rng.choice((-1.0, 1.0)) if settings.bilateral else 1.0
        pulses.append(Pulse(onset=float(onset), duration=float(d), peak=float(sign * a)))
        onset += rng.uniform(*settings.interval)
    return tuple(pulses)


def pulse_train(pulses, settings: PulseSettings, n: int, dt: float) -> np.ndarray:
    """The disturbance ``w`` on the grid ``t_k = k dt``, shape (n,).

    Each value holds over its step (zero-order hold): ``w_k`` is the pulse shape at ``t_k``.

    Parameters
    ----------
    pulses : iterable of Pulse
        The pulses (:func:`draw_pulses`); overlapping pulses add.
    settings : PulseSettings
        Gives the pulse shape (half-sine or rectangular).
    n : int
        Number of samples.
    dt : float
        Sample interval [s].

    Returns
    -------
    ndarray, shape (n,)
        ``w`` [N or N m, the unit of the pulses' peaks].
    """
    t = np.arange(n) * dt
    w = np.zeros(n)
    for p in pulses:
        inside = (t >= p.onset) & (t < p.onset + p.duration)
        if settings.shape == "half-sine":
            w[inside] += p.peak * np.sin(np.pi * (t[inside] - p.onset) / p.duration)
        else:
            w[inside] += p.peak
    return w


def find_pulses(w, sample_rate: float, min_gap: float = 0.1) -> np.ndarray:
    """Locate perturbation pulses in a recorded (noisy) ``w``.

    A sample belongs to a pulse where ``|w - median(w)|`` exceeds the larger of 8 noise
    standard deviations (estimated robustly from the sample-to-sample differences) and a quarter
    of the largest excursion; excursions closer than ``min_gap`` [s] are one pulse.

    Parameters
    ----------
    w : array_like, shape (N,)
        The recorded perturbation [N or N m].
    sample_rate : float
        Sample rate of ``w`` [Hz].
    min_gap : float
        Excursions separated by less than this [s] are merged into one pulse.

    Returns
    -------
    ndarray, shape (n_pulses, 2)
        Start and stop sample index (stop exclusive) of each pulse.
    """
    w = np.asarray(w, dtype=float)
    if w.size < 3:
        return np.empty((0, 2), dtype=int)
    x = w - np.median(w)
    d = np.diff(w)
    noise = 1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(2.0)
    peak = float(np.max(np.abs(x)))
    threshold = max(8.0 * noise, 0.25 * peak)
    if peak == 0.0 or peak <= 8.0 * noise:
        return np.empty((0, 2), dtype=int)
    above = np.abs(x) > threshold
    edges = np.flatnonzero(np.diff(np.concatenate(([0], above.astype(np.int8), [0]))))
    spans = edges.reshape(-1, 2)
    gap = int(round(min_gap * sample_rate))
    merged = [list(spans[0])]
    for start, stop in spans[1:]:
        if start - merged[-1][1] < gap:
            merged[-1][1] = stop
        else:
            merged.append([start, stop])
    return np.array(merged, dtype=int)
