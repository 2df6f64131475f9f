"""Eigenvalues against speed, weave and capsize speeds, and the self-stable speed range.

The weave speed is where the real part of the oscillatory (complex) mode crosses zero from above,
the capsize speed where the real (non-oscillatory) capsize eigenvalue crosses zero from below.
Both are located on a speed grid and then refined by Brent's method on the real part itself, so
they do not depend on the grid spacing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from bikeopt.errors import BikeoptInputError
from bikeopt.model.bicycle import BicycleModel

_IMAG_TOL = 1e-6  # relative to the eigenvalue magnitude: defective zero eigenvalues split ~1e-8
_SIGN_TOL = 1e-9  # real parts this close to zero are treated as zero, not as a sign


def speed_grid(start: float, stop: float, step: float) -> np.ndarray:
    """Speeds ``start, start+step, ..., stop`` [m/s] (``stop`` included when on the grid).

    Parameters
    ----------
    start, stop : float
        First and last speed [m/s], ``start < stop``.
    step : float
        Spacing [m/s], > 0; at most 1e6 speeds.

    Returns
    -------
    ndarray, shape (n,)
        The speeds [m/s].
    """
    for label, value in (("start", start), ("stop", stop), ("step", step)):
        if not np.isfinite(value):
            raise BikeoptInputError(f"speeds {label}", value, "a finite number")
    if step <= 0:
        raise BikeoptInputError("speeds step", step, "a step > 0 m/s")
    if stop <= start:
        raise BikeoptInputError("speeds", f"{start}:{stop}", "START < STOP")
    n = int(np.floor((stop - start) / step + 1e-9)) + 1
    if n > 1_000_000:
        raise BikeoptInputError("speeds", f"{start}:{stop}:{step}", "at most 1e6 speeds")
    return start + step * np.arange(n)


def _weave_real(bicycle: BicycleModel, v: float) -> float:
    """Largest real part among oscillatory eigenvalues, NaN if there are none."""
    ev = bicycle.eigenvalues(v)
    osc = ev[np.abs(ev.imag) > _IMAG_TOL * np.maximum(1.0, np.abs(ev))]
    return float(osc.real.max()) if osc.size else float("nan")


def _capsize_real(bicycle: BicycleModel, v: float) -> float:
    """Largest real part among real eigenvalues, NaN if there are none."""
    ev = bicycle.eigenvalues(v)
    real = ev[np.abs(ev.imag) <= _IMAG_TOL * np.maximum(1.0, np.abs(ev))]
    return float(real.real.max()) if real.size else float("nan")


def _max_real(bicycle: BicycleModel, v: float) -> float:
    return float(bicycle.eigenvalues(v).real.max())


def _crossings(f, speeds: np.ndarray, direction: int) -> list[float]:
    """Zeros of ``f`` where it changes sign in ``direction`` (+1 up, -1 down), refined."""
    values = np.array([f(v) for v in speeds])
    roots = []
    for i in range(len(speeds) - 1):
        a, b = values[i], values[i + 1]
        if not (np.isfinite(a) and np.isfinite(b)):
            continue
        if abs(a) < _SIGN_TOL or abs(b) < _SIGN_TOL:
            continue
        if np.sign(a) == -direction and np.sign(b) == direction:
            roots.append(brentq(f, speeds[i], speeds[i + 1], xtol=1e-14,
                                rtol=4 * np.finfo(float).eps, maxiter=200))
    return roots


@dataclass(frozen=True)
class EigenAnalysis:
    """Eigenvalues of a bicycle against speed.

    Attributes
    ----------
    bicycle : str
        Name of the bicycle.
    speeds : ndarray, shape (n,)
        Forward speeds [m/s].
    eigenvalues : ndarray, shape (n, 4), complex
        Eigenvalues [1/s] at each speed, sorted by real part.
    weave_speed : float or None
        Speed [m/s] where the weave mode becomes stable, None if it does not cross in the range.
    capsize_speed : float or None
        Speed [m/s] where the capsize mode becomes unstable, None if it does not cross.
    stable_ranges : list of (float, float)
        Speed intervals [m/s] where every eigenvalue has a negative real part.
    """

    bicycle: str
    speeds: np.ndarray
    eigenvalues: np.ndarray
    weave_speed: float | None
    capsize_speed: float | None
    stable_ranges: list

    def to_dict(self) -> dict:
        """JSON-ready summary (``null`` where a mode does not cross)."""
        return {
            "bicycle": self.bicycle,
            "weave_speed": self.weave_speed,
            "capsize_speed": self.capsize_speed,
            "stable_ranges": [list(r) for r in self.stable_ranges],
            "speeds": self.speeds.tolist(),
            "eigenvalues": {"real": self.eigenvalues.real.tolist(),
                            "imag": self.eigenvalues.imag.tolist()},
            "units": {"speeds": "m/s", "eigenvalues": "1/s"},
        }


def analyse(bicycle: BicycleModel, speeds: np.ndarray) -> EigenAnalysis:
    """Eigenvalues over ``speeds`` with weave, capsize and stable range refined by root finding.

    Parameters
    ----------
    bicycle : BicycleModel
        The bicycle (its 4-state roll/steer dynamics).
    speeds : ndarray, shape (n,)
        Increasing speeds [m/s], at least two.

    Returns
    -------
    EigenAnalysis
    """
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or speeds.size < 2 or np.any(np.diff(speeds) <= 0):
        raise BikeoptInputError("speeds", speeds.tolist()[:5], "at least two increasing speeds")
    eig = np.array([np.sort_complex(bicycle.eigenvalues(v)) for v in speeds])
    weave = _crossings(lambda v: _weave_real(bicycle, v), speeds, direction=-1)
    capsize = _crossings(lambda v: _capsize_real(bicycle, v), speeds, direction=+1)
    down = _crossings(lambda v: _max_real(bicycle, v), speeds, direction=-1)
    up = _crossings(lambda v: _max_real(bicycle, v), speeds, direction=+1)
    ranges = []
    start = speeds[0] if _max_real(bicycle, speeds[0]) < -_SIGN_TOL else None
    for v, kind in sorted([(v, "down") for v in down] + [(v, "up") for v in up]):
        if kind == "down":
            start = v
        elif start is not None:
            ranges.append((float(start), float(v)))
            start = None
    if start is not None:
        ranges.append((float(start), float(speeds[-1])))
    return EigenAnalysis(
        bicycle=bicycle.name, speeds=speeds, eigenvalues=eig,
        weave_speed=float(weave[0]) if weave else None,
        capsize_speed=float(capsize[0]) if capsize else None,
        stable_ranges=ranges,
    )
