"""Roll and heading from the IMU (thesis appendix B.1-B.2, eq. B.3-B.12).

All angular rates here are in the bicycle frame (x forward, y right, z down), i.e. already
rotated by ``R_IMU`` (:mod:`bikeopt.sensors.calibration`).

Offline (B.1): integrate the Euler-angle rates of eq. B.3-B.4 and remove the drift with a
zero-phase high-pass filter (0.05 Hz) or by subtracting a fitted line.

Online (B.2): fuse the integrated roll rate with the pseudo-absolute roll of Sanjurjo et al.,
``phi_m = W phi_d + (1 - W) phi_omega`` (eq. B.5-B.8), by the complementary filter of eq. B.9
or by the two-state Kalman filter of eq. B.10-B.12 with a gyroscope-bias state, optionally
smoothed offline (:mod:`bikeopt.sensors.kalman`). Heading is fused the same ways with the
magnetometer (:mod:`bikeopt.sensors.magnetometer`).

Besides the thesis's pseudo measurement, :class:`PseudoRoll` offers a kinematic one
(:func:`bikeopt.sensors.kinematics.kinematic_roll`): gravity from the accelerometer after
removing the IMU's acceleration, which the gyroscope, the speed and the IMU position give
because the rear wheel does not slip sideways. It assumes no force balance, so it is not
biased by lateral pulls (docs/sensors.md, "Pseudo measurements").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.signal import butter, sosfiltfilt

from bikeopt.errors import BikeoptInputError, require_positive
from bikeopt.model.bicycle import GRAVITY
from bikeopt.sensors.kalman import AngleBias, angle_bias_kalman
from bikeopt.sensors.kinematics import kinematic_roll
from bikeopt.sensors.torque import spline_derivatives

DETRENDS = ("highpass", "linear")
PSEUDO_SOURCES = ("sanjurjo", "kinematic", "accelerometer")
RATE_KNOT_SPACING = 0.02
"""Knot spacing [s] of the least-squares spline that differentiates the gyroscope."""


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


def angular_acceleration(time, gyro, knot_spacing: float = RATE_KNOT_SPACING) -> np.ndarray:
    """``omega'`` from a least-squares cubic spline through each gyroscope axis.

    The spline is the steer's (:func:`bikeopt.sensors.torque.spline_derivatives`); with knots
    every 20 ms it passes the rear frame's motion (below about 10 Hz) and keeps most of the
    differentiated gyroscope noise out.

    Parameters
    ----------
    time : array_like, shape (N,)
        [s].
    gyro : array_like, shape (N, 3)
        [rad/s].
    knot_spacing : float
        [s].

    Returns
    -------
    ndarray, shape (N, 3)
        [rad/s^2].
    """
    w = _vectors(gyro, "gyro")
    return np.stack([spline_derivatives(time, w[:, i], knot_spacing, "gyroscope rate").rate
                     for i in range(3)], axis=-1)


@dataclass(frozen=True)
class PseudoRoll:
    """A pseudo-absolute roll: eq. B.5-B.6, the kinematic roll, or the accelerometer's (A.3).

    Attributes
    ----------
    primary, secondary : ndarray, shape (N,)
        ``phi_d`` and ``phi_omega`` [rad]; weighted by ``W`` and ``1 - W`` (eq. B.7).
        For ``source="kinematic"`` or ``"accelerometer"`` both are that source's roll.
    phi_bar2 : float
        ``phi_bar^2`` of eq. B.8 [rad^2].
    """

    primary: np.ndarray
    secondary: np.ndarray
    phi_bar2: float = 0.05

    @classmethod
    def build(cls, gyro, speed=None, accel=None, source: str = "sanjurjo",
              phi_bar2: float = 0.05, gyro_rate=None, position=None) -> PseudoRoll:
        """Pseudo measurements from bicycle-frame signals.

        Parameters
        ----------
        gyro : array_like, shape (N, 3)
            Angular velocity [rad/s], bias removed if known.
        speed : array_like, shape (N,) or float
            Forward speed [m/s] (``"sanjurjo"``, ``"kinematic"``).
        accel : array_like, shape (N, 3)
            Specific force [m/s^2] (``"kinematic"``, ``"accelerometer"``).
        source : {"sanjurjo", "kinematic", "accelerometer"}
            Eq. B.5-B.8 of Sanjurjo et al.; the kinematic roll
            (:func:`~bikeopt.sensors.kinematics.kinematic_roll`); or the naive accelerometer
            roll of eq. A.3 (Fig. B.1a).
        phi_bar2 : float
            ``phi_bar^2`` of eq. B.8 [rad^2].
        gyro_rate : array_like, shape (N, 3)
            ``omega'`` [rad/s^2] (``"kinematic"``; :func:`angular_acceleration`).
        position : array_like, shape (3,)
            IMU position from the rear contact point, bicycle frame, z down [m]
            (``"kinematic"``).
        """
        phi_bar2 = require_positive("phi_bar2", phi_bar2, "pseudo roll")
        if source == "sanjurjo":
            w = _vectors(gyro, "gyro")
            speed = _speed(speed, w.shape[0])
            return cls(speed_roll(w[:, 2], speed), rate_roll(w[:, 1], w[:, 2]), phi_bar2)
        if source == "kinematic":
            w = _vectors(gyro, "gyro")
            speed = _speed(speed, w.shape[0])
            for name, value in (("accel", accel), ("gyro_rate", gyro_rate)):
                if value is None or np.shape(value) != w.shape:
                    raise BikeoptInputError(name, None if value is None else np.shape(value),
                                            f"an array of shape {w.shape} like the gyro",
                                            "kinematic pseudo roll")
            r = np.asarray(position if position is not None else np.nan, dtype=float)
            if r.shape != (3,) or not np.all(np.isfinite(r)):
                raise BikeoptInputError("position", position, "the IMU position [x, y, z] m "
                                        "from the rear contact point", "kinematic pseudo roll")
            phi = kinematic_roll(w, gyro_rate, accel, speed, r)
            return cls(phi, phi, phi_bar2)
        if source == "accelerometer":
            if accel is None:
                raise BikeoptInputError("accel", None, "accelerometer readings", "pseudo roll")
            phi = accelerometer_roll(accel)
            return cls(phi, phi, phi_bar2)
        raise BikeoptInputError("source", source, f"one of {list(PSEUDO_SOURCES)}",
                                "pseudo roll")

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
    smooth : bool
        Return the fixed-interval (RTS) smoothed estimates; needs ``q_phi, q_bias > 0``.

    Returns
    -------
    KalmanRoll
    """
    wx = _vectors(gyro, "gyro")[:, 0]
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
        [s].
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


def _speed(speed, n: int) -> np.ndarray:
    if speed is None:
        raise BikeoptInputError("speed", None, "the forward speed [m/s]", "pseudo roll")
    try:
        return np.broadcast_to(np.asarray(speed, dtype=float), (n,))
    except ValueError:
        raise BikeoptInputError("speed", np.shape(speed), f"a number or shape ({n},)",
                                "pseudo roll") from None


def _fraction(name: str, value: float) -> float:
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise BikeoptInputError(name, value, "a number strictly between 0 and 1")
    return float(value)


def _check_pseudo(pseudo: PseudoRoll, n: int):
    if pseudo.primary.shape != (n,) or pseudo.secondary.shape != (n,):
        raise BikeoptInputError("pseudo", pseudo.primary.shape, f"({n},) like the gyro")
    return pseudo.primary.tolist(), pseudo.secondary.tolist()
