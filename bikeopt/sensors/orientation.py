"""Roll and heading rates from body rates, and their offline integration (thesis B.1, eq. B.3-B.4).

All angular rates here are in the bicycle frame (x forward, y right, z down), i.e. already
rotated by ``R_IMU`` (:mod:`bikeopt.sensors.calibration`).

Offline (B.1): integrate the Euler-angle rates of eq. B.3-B.4 and remove the drift with a
zero-phase high-pass filter (0.05 Hz) or by subtracting a fitted line. The online estimates
(B.2) fuse the integrated rates with pseudo-absolute angles: the pseudo measurements are in
:mod:`bikeopt.sensors.pseudoroll`, the complementary and Kalman filters in
:mod:`bikeopt.sensors.fusion`.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.signal import butter, sosfiltfilt

from bikeopt.errors import BikeoptInputError, require_positive

DETRENDS = ("highpass", "linear")

def euler_rates(gyro, phi, theta=0.0):
    """Roll and heading rates from body rates (eq. B.3-B.4, exact for the given pitch).

    Parameters
    ----------
    gyro : array_like, shape (N, 3)
        Body angular velocity, bicycle frame [rad/s].
    phi : array_like, shape (N,)
        Roll [rad] used in eq. B.3-B.4.
    theta : array_like or float
        Pitch [rad]; the bicycle has none, so the default 0 gives ``phi' = omega_x`` and
        ``psi' = omega_y sin(phi) + omega_z cos(phi)``.

    Returns
    -------
    phidot, psidot : ndarray, shape (N,)
        Roll and heading rates [rad/s].
    """
    w = as_vectors(gyro, "gyro")
    phi = np.asarray(phi, dtype=float)
    turn = w[:, 1] * np.sin(phi) + w[:, 2] * np.cos(phi)
    theta = np.asarray(theta, dtype=float)
    return w[:, 0] + turn * np.tan(theta), turn / np.cos(theta)


def integrate(rate, dt: float, detrend: str = "linear", cutoff: float = 0.05) -> np.ndarray:
    """Integrate a rate and remove the drift (B.1).

    Parameters
    ----------
    rate : array_like, shape (N,)
        Angular rate [rad/s].
    dt : float
        Sample interval [s].
    detrend : {"highpass", "linear"}
        ``"highpass"``: zero-phase 2nd-order Butterworth high-pass at ``cutoff`` (applied
        forwards and backwards); ``"linear"``: subtract the least-squares line.
    cutoff : float
        High-pass cut-off [Hz] (thesis: 0.05 Hz).

    Returns
    -------
    ndarray, shape (N,)
        The angle [rad], zero-mean (``"linear"``) or with its content below ``cutoff`` removed.
    """
    dt = require_positive("dt", dt, "integrate")
    rate = np.asarray(rate, dtype=float)
    angle = cumulative_trapezoid(rate, dx=dt, initial=0.0)
    if detrend == "linear":
        t = np.arange(angle.size) * dt
        return angle - np.polyval(np.polyfit(t, angle, 1), t)
    if detrend == "highpass":
        cutoff = require_positive("cutoff", cutoff, "integrate")
        if cutoff >= 0.5 / dt:
            raise BikeoptInputError("cutoff", cutoff, f"below the Nyquist frequency {0.5 / dt} "
                                    "Hz", "integrate")
        sos = butter(2, cutoff, btype="highpass", fs=1.0 / dt, output="sos")
        return sosfiltfilt(sos, angle)
    raise BikeoptInputError("detrend", detrend, f"one of {DETRENDS}", "integrate")


def offline_orientation(gyro, dt: float, detrend: str = "linear", cutoff: float = 0.05):
    """Roll, then heading, by detrended integration of eq. B.3-B.4 (zero pitch).

    Parameters
    ----------
    gyro : array_like, shape (N, 3)
        Body angular velocity, bicycle frame [rad/s].
    dt : float
        Sample interval [s].
    detrend : {"highpass", "linear"}
        Drift removal of :func:`integrate`.
    cutoff : float
        High-pass cut-off [Hz] for ``detrend="highpass"``.

    Returns
    -------
    phi, psi : ndarray, shape (N,)
        [rad]. Heading uses the detrended roll in eq. B.4.
    """
    w = as_vectors(gyro, "gyro")
    phi = integrate(w[:, 0], dt, detrend, cutoff)
    _, psidot = euler_rates(w, phi)
    return phi, integrate(psidot, dt, detrend, cutoff)


def as_vectors(a, name: str) -> np.ndarray:
    """Three-axis readings as a float array, or an error naming ``name``.

    Parameters
    ----------
    a : array_like, shape (N, 3)
        x, y, z components of N samples (a gyroscope, accelerometer or magnetometer).
    name : str
        Name of the input, used in the error message.

    Returns
    -------
    ndarray, shape (N, 3)
        ``a`` as floats.

    Raises
    ------
    BikeoptInputError
        If ``a`` is not two-dimensional with three columns.
    """
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise BikeoptInputError(name, a.shape, "an (N, 3) array of x, y, z components")
    return a
