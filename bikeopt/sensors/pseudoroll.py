"""Pseudo-absolute roll measurements for the online roll filters (thesis B.2, eq. B.5-B.8).

The roll filters of :mod:`bikeopt.sensors.fusion` correct the integrated roll rate with a
pseudo measurement of the roll itself. The thesis's is that of Sanjurjo et al.,
``phi_m = W phi_d + (1 - W) phi_omega`` (eq. B.5-B.8): the steady-turn roll from the yaw rate
and the speed, blended with the roll from the ratio of two body rates. :class:`PseudoRoll`
also offers a kinematic one (:func:`bikeopt.sensors.kinematics.kinematic_roll`): gravity from
the accelerometer after removing the IMU's acceleration, which the gyroscope, the speed and
the IMU position give because the rear wheel does not slip sideways. It assumes no force
balance, so it is not biased by lateral pulls (docs/sensors.md, "Pseudo measurements").
The naive accelerometer roll of eq. A.3 is there for comparison (Fig. B.1a).

All rates are in the bicycle frame (x forward, y right, z down).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError, require_positive
from bikeopt.model.bicycle import GRAVITY
from bikeopt.sensors.kinematics import kinematic_roll
from bikeopt.sensors.orientation import as_vectors
from bikeopt.sensors.torque import spline_derivatives

PSEUDO_SOURCES = ("sanjurjo", "kinematic", "accelerometer")
RATE_KNOT_SPACING = 0.02
"""Knot spacing [s] of the least-squares spline that differentiates the gyroscope."""


def speed_roll(omega_z, speed, g: float = GRAVITY) -> np.ndarray:
    """Eq. B.5: ``phi_d = atan(omega_z v / g)``, the roll of a steady turn [rad].

    Parameters
    ----------
    omega_z : array_like, shape (N,)
        Body yaw rate, bicycle frame [rad/s].
    speed : array_like, shape (N,) or float
        Forward speed [m/s].
    g : float
        Gravitational acceleration [m/s^2].

    Returns
    -------
    ndarray, shape (N,)
        ``phi_d`` [rad].
    """
    return np.arctan(np.asarray(omega_z, dtype=float) * np.asarray(speed, dtype=float) / g)


def rate_roll(omega_y, omega_z) -> np.ndarray:
    """Eq. B.6: ``phi_omega = atan(omega_y / omega_z)`` [rad] (``+-pi/2`` when ``omega_z = 0``).

    Parameters
    ----------
    omega_y, omega_z : array_like, shape (N,)
        Body pitch and yaw rates, bicycle frame [rad/s].

    Returns
    -------
    ndarray, shape (N,)
        ``phi_omega`` [rad], in ``[-pi/2, pi/2]``.
    """
    wy, wz = np.asarray(omega_y, dtype=float), np.asarray(omega_z, dtype=float)
    return np.arctan2(wy * np.where(wz < 0, -1.0, 1.0), np.abs(wz))


def weight(phi_hat, phi_bar2: float = 0.05):
    """Eq. B.8: ``W = exp(-phi_hat^2 / phi_bar^2)``; ``phi_bar2`` is ``phi_bar^2`` [rad^2].

    Parameters
    ----------
    phi_hat : array_like or float
        Current roll estimate [rad].
    phi_bar2 : float
        ``phi_bar^2`` [rad^2], > 0.

    Returns
    -------
    ndarray or float
        ``W`` in (0, 1], same shape as ``phi_hat``.
    """
    return np.exp(-np.square(phi_hat) / phi_bar2)


def accelerometer_roll(accel) -> np.ndarray:
    """The naive roll of eq. A.3 from the specific force, bicycle frame [rad].

    Gravity as seen by the sensor is ``-accel``; ``atan(G_y / G_z)`` is the roll only when
    gravity is the sole acceleration (at rest, not in a turn).

    Parameters
    ----------
    accel : array_like, shape (N, 3)
        Specific force, bicycle frame [m/s^2].

    Returns
    -------
    ndarray, shape (N,)
        Roll [rad].
    """
    a = as_vectors(accel, "accel")
    return np.arctan2(-a[:, 1], -a[:, 2])


def angular_acceleration(time, gyro, knot_spacing: float = RATE_KNOT_SPACING) -> np.ndarray:
    """``omega'`` from a least-squares cubic spline through each gyroscope axis.

    The spline is the steer's (:func:`bikeopt.sensors.torque.spline_derivatives`); with knots
    every 20 ms it passes the rear frame's motion (below about 10 Hz) and keeps most of the
    differentiated gyroscope noise out.

    Parameters
    ----------
    time : array_like, shape (N,)
        Sample times [s].
    gyro : array_like, shape (N, 3)
        Body angular velocity [rad/s].
    knot_spacing : float
        Knot spacing of the spline [s].

    Returns
    -------
    ndarray, shape (N, 3)
        Angular acceleration [rad/s^2].
    """
    w = as_vectors(gyro, "gyro")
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

        Returns
        -------
        PseudoRoll
        """
        phi_bar2 = require_positive("phi_bar2", phi_bar2, "pseudo roll")
        if source == "sanjurjo":
            w = as_vectors(gyro, "gyro")
            speed = _speed(speed, w.shape[0])
            return cls(speed_roll(w[:, 2], speed), rate_roll(w[:, 1], w[:, 2]), phi_bar2)
        if source == "kinematic":
            w = as_vectors(gyro, "gyro")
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
        """Eq. B.7 with ``W`` evaluated at the given roll estimates, shape (N,).

        Parameters
        ----------
        phi_hat : array_like, shape (N,) or float
            Roll estimates [rad] at which the weight of eq. B.8 is evaluated.

        Returns
        -------
        ndarray, shape (N,)
            ``phi_m = W phi_d + (1 - W) phi_omega`` [rad].
        """
        W = weight(phi_hat, self.phi_bar2)
        return W * self.primary + (1.0 - W) * self.secondary


def _speed(speed, n: int) -> np.ndarray:
    if speed is None:
        raise BikeoptInputError("speed", None, "the forward speed [m/s]", "pseudo roll")
    try:
        return np.broadcast_to(np.asarray(speed, dtype=float), (n,))
    except ValueError:
        raise BikeoptInputError("speed", np.shape(speed), f"a number or shape ({n},)",
                                "pseudo roll") from None
