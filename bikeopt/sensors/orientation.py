"""Roll and heading from the IMU (thesis appendix B.1-B.2, eq. B.3-B.12).

All angular rates here are in the bicycle frame (x forward, y right, z down), i.e. already
rotated by ``R_IMU`` (:mod:`bikeopt.sensors.calibration`).

Offline (B.1): integrate the Euler-angle rates of eq. B.3-B.4 and remove the drift with a
zero-phase high-pass filter (0.05 Hz) or by subtracting a fitted line.

Online (B.2): fuse the integrated roll rate with the pseudo-absolute roll of Sanjurjo et al.,
``phi_m = W phi_d + (1 - W) phi_omega`` (eq. B.5-B.8), by the complementary filter of eq. B.9
or by the two-state Kalman filter of eq. B.10-B.12 with a gyroscope-bias state. Heading is fused
the same way with the magnetometer (:mod:`bikeopt.sensors.magnetometer`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.signal import butter, sosfiltfilt

from bikeopt.bicycle import GRAVITY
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
        [rad/s].
    """
    w = _vectors(gyro, "gyro")
    phi = np.asarray(phi, dtype=float)
    turn = w[:, 1] * np.sin(phi) + w[:, 2] * np.cos(phi)
    theta = np.asarray(theta, dtype=float)
    return w[:, 0] + turn * np.tan(theta), turn / np.cos(theta)


def integrate(rate, dt: float, detrend: str = "linear", cutoff: float = 0.05) -> np.ndarray:
    """Integrate a rate and remove the drift (B.1).

    Parameters
    ----------
    rate : array_like, shape (N,)
        [rad/s].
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

    Returns
    -------
    phi, psi : ndarray, shape (N,)
        [rad]. Heading uses the detrended roll in eq. B.4.
    """
    w = _vectors(gyro, "gyro")
    phi = integrate(w[:, 0], dt, detrend, cutoff)
    _, psidot = euler_rates(w, phi)
    return phi, integrate(psidot, dt, detrend, cutoff)


def speed_roll(omega_z, speed, g: float = GRAVITY) -> np.ndarray:
    """Eq. B.5: ``phi_d = atan(omega_z v / g)``, the roll of a steady turn [rad]."""
    return np.arctan(np.asarray(omega_z, dtype=float) * np.asarray(speed, dtype=float) / g)


def rate_roll(omega_y, omega_z) -> np.ndarray:
    """Eq. B.6: ``phi_omega = atan(omega_y / omega_z)`` [rad] (``+-pi/2`` when ``omega_z = 0``)."""
    wy, wz = np.asarray(omega_y, dtype=float), np.asarray(omega_z, dtype=float)
    return np.arctan2(wy * np.where(wz < 0, -1.0, 1.0), np.abs(wz))


def weight(phi_hat, phi_bar2: float = 0.05):
    """Eq. B.8: ``W = exp(-phi_hat^2 / phi_bar^2)``; ``phi_bar2`` is ``phi_bar^2`` [rad^2]."""
    return np.exp(-np.square(phi_hat) / phi_bar2)


def accelerometer_roll(accel) -> np.ndarray:
    """The naive roll of eq. A.3 from the specific force, bicycle frame [rad].

    Gravity as seen by the sensor is ``-accel``; ``atan(G_y / G_z)`` is the roll only when
    gravity is the sole acceleration (at rest, not in a turn).
    """
    a = _vectors(accel, "accel")
    return np.arctan2(-a[:, 1], -a[:, 2])


@dataclass(frozen=True)
class PseudoRoll:
    """The pseudo-absolute roll sources of eq. B.5-B.6, or the accelerometer's (A.3).

    Attributes
    ----------
    primary, secondary : ndarray, shape (N,)
        ``phi_d`` and ``phi_omega`` [rad]; weighted by ``W`` and ``1 - W`` (eq. B.7).
        For ``source="accelerometer"`` both are the accelerometer roll.
    phi_bar2 : float
        ``phi_bar^2`` of eq. B.8 [rad^2].
    """

    primary: np.ndarray
    secondary: np.ndarray
    phi_bar2: float = 0.05

    @classmethod
    def build(cls, gyro, speed=None, accel=None, source: str = "sanjurjo",
              phi_bar2: float = 0.05) -> PseudoRoll:
        """Pseudo measurements from bicycle-frame gyro and speed (``"sanjurjo"``, B.5-B.8) or
        from the accelerometer (``"accelerometer"``, the naive A.3 of Fig. B.1a)."""
        phi_bar2 = require_positive("phi_bar2", phi_bar2, "pseudo roll")
        if source == "sanjurjo":
            w = _vectors(gyro, "gyro")
            if speed is None:
                raise BikeoptInputError("speed", None, "the forward speed [m/s]", "pseudo roll")
            speed = np.broadcast_to(np.asarray(speed, dtype=float), w[:, 0].shape)
            return cls(speed_roll(w[:, 2], speed), rate_roll(w[:, 1], w[:, 2]), phi_bar2)
        if source == "accelerometer":
            if accel is None:
                raise BikeoptInputError("accel", None, "accelerometer readings", "pseudo roll")
            phi = accelerometer_roll(accel)
            return cls(phi, phi, phi_bar2)
        raise BikeoptInputError("source", source, "'sanjurjo' or 'accelerometer'", "pseudo roll")

    def fused(self, phi_hat) -> np.ndarray:
        """Eq. B.7 with ``W`` evaluated at the given roll estimates, shape (N,)."""
        W = weight(phi_hat, self.phi_bar2)
        return W * self.primary + (1.0 - W) * self.secondary


def complementary_roll(gyro, pseudo: PseudoRoll, dt: float, alpha: float = 0.0022,
                       phi0: float = 0.0) -> np.ndarray:
    """Eq. B.9: ``phi_k = (1 - alpha)(phi_{k-1} + omega_x,k dt) + alpha phi_m,k``.

    ``phi_m,k`` is eq. B.7 with the weight of eq. B.8 at the previous estimate.

    Parameters
    ----------
    gyro : array_like, shape (N, 3)
        Bicycle-frame angular velocity [rad/s] (bias removed if known).
    pseudo : PseudoRoll
    dt : float
        [s].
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
    wx = _vectors(gyro, "gyro")[:, 0]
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
        Posterior roll [rad].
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
                p0=((0.0, 0.0), (0.0, 0.0))) -> KalmanRoll:
    """The roll Kalman filter with gyroscope-bias state (eq. B.10-B.12).

    Model: ``[phi, b_x]_k = [[1, -dt], [0, 1]] [phi, b_x]_{k-1} + [dt, 0] omega_x,k-1`` with
    process covariance ``Q_P = diag(q_phi, q_bias) dt`` (eq. B.11) and the measurement
    ``phi_m`` of eq. B.7 (weight at the previous estimate) with variance ``Q_S = r`` (B.12).

    Parameters
    ----------
    gyro : array_like, shape (N, 3)
        Bicycle-frame angular velocity [rad/s].
    pseudo : PseudoRoll
    dt : float
        [s].
    q_phi, q_bias : float
        Process noise intensities [rad^2/s], [(rad/s)^2/s] (thesis 9e-4 and 3e-4).
    r : float
        Measurement variance [rad^2] (thesis 0.5).
    phi0, bias0 : float
        Initial state [rad], [rad/s].
    p0 : array_like, shape (2, 2)
        Initial covariance (thesis: zero).

    Returns
    -------
    KalmanRoll
    """
    dt = require_positive("dt", dt, "kalman roll")
    r = require_positive("r", r, "kalman roll")
    for name, value in (("q_phi", q_phi), ("q_bias", q_bias)):
        if not (math.isfinite(value) and value >= 0):
            raise BikeoptInputError(name, value, "a finite value >= 0", "kalman roll")
    P = np.asarray(p0, dtype=float)
    if P.shape != (2, 2) or not np.allclose(P, P.T) or np.any(np.linalg.eigvalsh(P) < -1e-15):
        raise BikeoptInputError("p0", P.tolist(), "a symmetric positive semidefinite 2x2 matrix",
                                "kalman roll")
    wx = _vectors(gyro, "gyro")[:, 0]
    p, s = _check_pseudo(pseudo, wx.size)
    n = wx.size
    phi_out, bias_out, pv_out, bv_out = (np.empty(n) for _ in range(4))
    qp, qb = q_phi * dt, q_bias * dt
    inv = 1.0 / pseudo.phi_bar2
    phi, bias = float(phi0), float(bias0)
    p00, p01, p11 = float(P[0, 0]), float(P[0, 1]), float(P[1, 1])
    prev = [0.0] + wx[:-1].tolist()  # omega_x,k-1 (the first step has no previous sample)
    exp = math.exp
    for k in range(n):
        W = exp(-phi * phi * inv)
        z = W * p[k] + (1.0 - W) * s[k]
        # Predict with F = [[1, -dt], [0, 1]].
        phi = phi + dt * (prev[k] - bias) if k else phi
        if k:
            p00, p01, p11 = (p00 - 2.0 * dt * p01 + dt * dt * p11 + qp, p01 - dt * p11,
                             p11 + qb)
        # Update with H = [1, 0].
        S = p00 + r
        k0, k1 = p00 / S, p01 / S
        innovation = z - phi
        phi += k0 * innovation
        bias += k1 * innovation
        p00, p01, p11 = (1.0 - k0) * p00, (1.0 - k0) * p01, p11 - k1 * p01
        phi_out[k], bias_out[k], pv_out[k], bv_out[k] = phi, bias, p00, p11
    return KalmanRoll(phi_out, bias_out, pv_out, bv_out)


def complementary_fuse(rate, absolute, dt: float, alpha: float, initial: float = 0.0):
    """Eq. B.9 for any angle: ``x_k = (1 - alpha)(x_{k-1} + rate_k dt) + alpha absolute_k``.

    Used for heading with the magnetometer heading of eq. B.20 (thesis Fig. B.4: alpha =
    0.00027). It is a first-order linear recursion, evaluated with :func:`scipy.signal.lfilter`.
    """
    from scipy.signal import lfilter

    alpha = _fraction("alpha", alpha)
    rate = np.asarray(rate, dtype=float)
    absolute = np.asarray(absolute, dtype=float)
    if rate.shape != absolute.shape or rate.ndim != 1:
        raise BikeoptInputError("absolute", absolute.shape, f"the shape of rate {rate.shape}",
                                "complementary filter")
    u = (1.0 - alpha) * rate * dt + alpha * absolute
    out, _ = lfilter([1.0], [1.0, -(1.0 - alpha)], u, zi=[(1.0 - alpha) * initial])
    return out


def _vectors(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise BikeoptInputError(name, a.shape, "an (N, 3) array of x, y, z components")
    return a


def _fraction(name: str, value: float) -> float:
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise BikeoptInputError(name, value, "a number strictly between 0 and 1")
    return float(value)


def _check_pseudo(pseudo: PseudoRoll, n: int):
    if pseudo.primary.shape != (n,) or pseudo.secondary.shape != (n,):
        raise BikeoptInputError("pseudo", pseudo.primary.shape, f"({n},) like the gyro")
    return pseudo.primary.tolist(), pseudo.secondary.tolist()
