"""Online roll and heading: rates fused with pseudo-absolute angles (thesis B.2, eq. B.9-B.12).

The integrated roll rate is fused with a pseudo measurement of the roll
(:class:`bikeopt.sensors.pseudoroll.PseudoRoll`) by the complementary filter of eq. B.9 or by
the two-state Kalman filter of eq. B.10-B.12 with a gyroscope-bias state, optionally smoothed
offline (:mod:`bikeopt.sensors.kalman`). Heading is fused the same ways with the magnetometer
heading (:mod:`bikeopt.sensors.magnetometer`).

All rates are in the bicycle frame (x forward, y right, z down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from bikeopt.errors import BikeoptInputError, require_positive
from bikeopt.sensors.kalman import AngleBias, angle_bias_kalman
from bikeopt.sensors.orientation import as_vectors
from bikeopt.sensors.pseudoroll import PseudoRoll


def complementary_roll(gyro, pseudo: PseudoRoll, dt: float, alpha: float = 0.0022,
                       phi0: float = 0.0) -> np.ndarray:
    """Eq. B.9: ``phi_k = (1 - alpha)(phi_{k-1} + omega_x,k dt) + alpha phi_m,k``.

    ``phi_m,k`` is eq. B.7 with the weight of eq. B.8 at the previous estimate.

    Parameters
    ----------
    gyro : array_like, shape (N, 3)
        Bicycle-frame angular velocity [rad/s] (bias removed if known).
    pseudo : PseudoRoll
        Pseudo measurement of the roll, shape (N,) like the gyro.
    dt : float
        Sample interval [s].
    alpha : float
        In (0, 1); thesis 0.0022 at 1 kHz.
    phi0 : float
        Estimate before the first sample [rad].

    Returns
    -------
    ndarray, shape (N,)
        Roll estimate [rad].
    """
    alpha = _fraction("alpha", alpha)
    wx = as_vectors(gyro, "gyro")[:, 0]
    p, s = _check_pseudo(pseudo, wx.size)
    inv = 1.0 / pseudo.phi_bar2
    out = np.empty(wx.size)
    phi = float(phi0)
    exp = math.exp
    for k, (w, a, b) in enumerate(zip((wx * dt).tolist(), p, s, strict=True)):
        W = exp(-phi * phi * inv)
        phi = (1.0 - alpha) * (phi + w) + alpha * (W * a + (1.0 - W) * b)
        out[k] = phi
    return out


@dataclass(frozen=True, eq=False)
class KalmanRoll:
    """Output of :func:`kalman_roll`.

    Attributes
    ----------
    phi : ndarray, shape (N,)
        Posterior roll [rad] (filtered, or smoothed with ``smooth=True``).
    bias : ndarray, shape (N,)
        Posterior roll-rate gyro bias ``b_x`` [rad/s].
    phi_variance, bias_variance : ndarray, shape (N,)
        Posterior variances [rad^2], [(rad/s)^2].
    """

    phi: np.ndarray
    bias: np.ndarray
    phi_variance: np.ndarray
    bias_variance: np.ndarray


def kalman_roll(gyro, pseudo: PseudoRoll, dt: float, q_phi: float = 9e-4, q_bias: float = 3e-4,
                r: float = 0.5, phi0: float = 0.0, bias0: float = 0.0,
                p0=((0.0, 0.0), (0.0, 0.0)), smooth: bool = False) -> KalmanRoll:
    """The roll Kalman filter with gyroscope-bias state (eq. B.10-B.12), optionally smoothed.

    Model: ``[phi, b_x]_k = [[1, -dt], [0, 1]] [phi, b_x]_{k-1} + [dt, 0] omega_x,k-1`` with
    process covariance ``Q_P = diag(q_phi, q_bias) dt`` (eq. B.11) and the measurement
    ``phi_m`` of eq. B.7 (weight at the previous estimate) with variance ``Q_S = r`` (B.12).
    ``smooth=True`` adds the Rauch-Tung-Striebel backward pass: every estimate then uses the
    whole record (offline only); the measurements are the forward pass's (its ``W``). The
    filter itself is :func:`bikeopt.sensors.kalman.angle_bias_kalman`.

    Parameters
    ----------
    gyro : array_like, shape (N, 3)
        Bicycle-frame angular velocity [rad/s].
    pseudo : PseudoRoll
        Pseudo measurement of the roll, shape (N,) like the gyro.
    dt : float
        Sample interval [s].
    q_phi, q_bias : float
        Process noise intensities [rad^2/s], [(rad/s)^2/s] (thesis 9e-4 and 3e-4).
    r : float
        Measurement variance [rad^2] (thesis 0.5).
    phi0, bias0 : float
        Initial state [rad], [rad/s].
    p0 : array_like, shape (2, 2)
        Initial covariance (thesis: zero).
    smooth : bool
        Return the fixed-interval (RTS) smoothed estimates; needs ``q_phi, q_bias > 0``.

    Returns
    -------
    KalmanRoll
        Posterior roll and bias with their variances, shape (N,) each.
    """
    wx = as_vectors(gyro, "gyro")[:, 0]
    _check_pseudo(pseudo, wx.size)
    for name, value in (("q_phi", q_phi), ("q_bias", q_bias)):
        if not (math.isfinite(value) and value >= 0) or (smooth and value == 0):
            raise BikeoptInputError(name, value, "a finite value >= 0 (> 0 for the smoother)",
                                    "kalman roll")
    est = angle_bias_kalman(wx, pseudo.primary, pseudo.secondary, dt, q_phi, q_bias, r, phi0,
                            bias0, p0, pseudo.phi_bar2, smooth, "kalman roll")
    return KalmanRoll(est.angle, est.bias, est.angle_variance, est.bias_variance)


def kalman_heading(psidot, psi_mag, dt: float, q_psi: float, q_bias: float, r: float,
                   bias_std: float, smooth: bool = True) -> AngleBias:
    """Heading from its rate and the magnetometer heading by the angle-bias Kalman filter.

    The same two-state model as the roll (:func:`bikeopt.sensors.kalman.angle_bias_kalman`)
    with ``psi'`` of eq. B.4 as the rate and the tilt-compensated heading of eq. B.20 as the
    measurement; the bias state takes up what is left of the gyroscope bias in ``psi'``, so
    the gyroscope can be trusted over many seconds without drifting. Starts at the first
    magnetometer heading with variance ``r``.

    Parameters
    ----------
    psidot : array_like, shape (N,)
        Heading rate [rad/s] (eq. B.4).
    psi_mag : array_like, shape (N,)
        Magnetometer heading [rad], unwrapped (eq. B.20).
    dt : float
        Sample interval [s].
    q_psi, q_bias : float
        Process noise intensities [rad^2/s], [(rad/s)^2/s].
    r : float
        Measurement variance [rad^2].
    bias_std : float
        Prior standard deviation of the rate bias [rad/s].
    smooth : bool
        RTS-smoothed (offline) estimates instead of the forward filter's.

    Returns
    -------
    AngleBias
        ``angle`` is the heading [rad] in the magnetometer's reference (from north).
    """
    psi_mag = np.asarray(psi_mag, dtype=float)
    if psi_mag.ndim != 1 or psi_mag.size == 0:
        raise BikeoptInputError("psi_mag", psi_mag.shape, "a non-empty (N,) array",
                                "kalman heading")
    r = require_positive("r", r, "kalman heading")
    if not (math.isfinite(bias_std) and bias_std >= 0):
        raise BikeoptInputError("bias_std", bias_std, "a finite value >= 0 [rad/s]",
                                "kalman heading")
    return angle_bias_kalman(psidot, psi_mag, psi_mag, dt, q_psi, q_bias, r, float(psi_mag[0]),
                             0.0, ((r, 0.0), (0.0, bias_std**2)), None, smooth,
                             "kalman heading")


def complementary_fuse(rate, absolute, dt: float, alpha: float, initial: float = 0.0):
    """Eq. B.9 for any angle: ``x_k = (1 - alpha)(x_{k-1} + rate_k dt) + alpha absolute_k``.

    Used for heading with the magnetometer heading of eq. B.20 (thesis Fig. B.4: alpha =
    0.00027). It is a first-order linear recursion, evaluated with :func:`scipy.signal.lfilter`.

    Parameters
    ----------
    rate : array_like, shape (N,)
        Angular rate [rad/s] (for heading, ``psi'`` of eq. B.4).
    absolute : array_like, shape (N,)
        Absolute measurement of the angle [rad], same shape as ``rate``.
    dt : float
        Sample interval [s].
    alpha : float
        Weight of the absolute measurement, in (0, 1).
    initial : float
        Estimate before the first sample [rad].

    Returns
    -------
    ndarray, shape (N,)
        The fused angle [rad].
    """
    alpha = _fraction("alpha", alpha)
    rate = np.asarray(rate, dtype=float)
    absolute = np.asarray(absolute, dtype=float)
    if rate.shape != absolute.shape or rate.ndim != 1:
        raise BikeoptInputError("absolute", absolute.shape, f"the shape of rate {rate.shape}",
                                "complementary filter")
    u = (1.0 - alpha) * rate * dt + alpha * absolute
    out, _ = lfilter([1.0], [1.0, -(1.0 - alpha)], u, zi=[(1.0 - alpha) * initial])
    return out


def _fraction(name: str, value: float) -> float:
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise BikeoptInputError(name, value, "a number strictly between 0 and 1")
    return float(value)


def _check_pseudo(pseudo: PseudoRoll, n: int):
    if pseudo.primary.shape != (n,) or pseudo.secondary.shape != (n,):
        raise BikeoptInputError("pseudo", pseudo.primary.shape, f"({n},) like the gyro")
    return pseudo.primary.tolist(), pseudo.secondary.tolist()
