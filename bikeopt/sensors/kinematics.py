"""Rear-frame rotations and what an IMU on the rear frame measures (thesis A.1, B.1-B.2).

Frames (docs/sensors.md, "Frames and signs"): the world frame is north-east-down-like with ``Z``
down; the bicycle frame is the rear frame's ``x`` forward, ``y`` right, ``z`` down (the
Whipple-Carvallo frame of docs/conventions.md), reached from the world by yaw ``psi`` about ``Z``,
pitch ``theta`` about ``y'`` and roll ``phi`` about ``x''`` (intrinsic Z-Y'-X'', thesis A.1).
The linear bicycle has no pitch, so the IMU kinematics below take ``theta = 0``; the rotation
matrix itself is general (calibration and magnetometer use all three angles).

The accelerometer measures specific force ``f = a - g`` (upright at rest it reads
``[0, 0, -9.81]`` m/s^2); the gyroscope measures the rear frame's angular velocity.
"""

from __future__ import annotations

import numpy as np

from bikeopt.model.bicycle import GRAVITY


def rotation_xyz(phi, theta, psi) -> np.ndarray:
    """The rotation matrix of thesis eq. A.1, ``R_x(phi) R_y(theta) R_z(psi)`` (world -> body).

    Parameters
    ----------
    phi, theta, psi : float or array_like, broadcastable
        Roll, pitch and yaw [rad].

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Maps a vector's world components to its body components: ``v_B = R @ v_G``.
    """
    phi, theta, psi = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (phi, theta, psi)))
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    sp, cp = np.sin(psi), np.cos(psi)
    R = np.empty(phi.shape + (3, 3))
    R[..., 0, 0] = ct * cp
    R[..., 0, 1] = ct * sp
    R[..., 0, 2] = -st
    R[..., 1, 0] = cp * st * sf - cf * sp
    R[..., 1, 1] = cf * cp + st * sf * sp
    R[..., 1, 2] = ct * sf
    R[..., 2, 0] = cf * cp * st + sf * sp
    R[..., 2, 1] = cf * st * sp - cp * sf
    R[..., 2, 2] = ct * cf
    return R


def body_rates(phi, theta, phidot, thetadot, psidot) -> np.ndarray:
    """Body angular velocity from Euler-angle rates (thesis eq. B.2).

    Parameters
    ----------
    phi, theta : array_like, shape (N,)
        Roll and pitch [rad].
    phidot, thetadot, psidot : array_like, shape (N,)
        Euler-angle rates [rad/s].

    Returns
    -------
    ndarray, shape (N, 3)
        ``[omega_x, omega_y, omega_z]`` in the body frame [rad/s].
    """
    phi, theta, phidot, thetadot, psidot = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (phi, theta, phidot, thetadot, psidot)))
    sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    return np.stack([phidot - st * psidot,
                     cf * thetadot + ct * sf * psidot,
                     -sf * thetadot + cf * ct * psidot], axis=-1)


def specific_force(speed, speed_rate, phi, phidot, phiddot, psidot, psiddot, position,
                   g: float = GRAVITY) -> np.ndarray:
    """Specific force at a point of the rear frame, in the bicycle frame (zero pitch).

    The rear contact point moves at ``speed`` along the heading (no side slip), and the rear
    frame rolls about the ground line through it. With ``omega`` the body angular velocity
    (eq. B.2 with ``theta = 0``) and ``r`` the sensor position relative to the rear contact point
    in the bicycle frame, the acceleration in body components is
    ``[v', v psi' cos(phi), -v psi' sin(phi)] + omega' x r + omega x (omega x r)``, and gravity
    in body components is ``g [0, sin(phi), cos(phi)]``.

    Parameters
    ----------
    speed, speed_rate : array_like, shape (N,) or scalar
        Forward speed ``v`` [m/s] and its rate [m/s^2].
    phi, phidot, phiddot : array_like, shape (N,)
        Roll [rad] and its first two derivatives.
    psidot, psiddot : array_like, shape (N,)
        Heading rate [rad/s] and heading acceleration [rad/s^2].
    position : array_like, shape (3,)
        Sensor position relative to the rear contact point, bicycle frame [m] (z down, so a
        sensor 0.9 m above the ground has ``z = -0.9``).
    g : float
        Gravitational acceleration [m/s^2].

    Returns
    -------
    ndarray, shape (N, 3)
        Specific force ``a - g`` in the bicycle frame [m/s^2] (centripetal, tangential and
        gravity terms included).
    """
    v, vd, phi, phid, phidd, psid, psidd = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (speed, speed_rate, phi, phidot, phiddot, psidot,
                                               psiddot)))
    sf, cf = np.sin(phi), np.cos(phi)
    r = np.asarray(position, dtype=float)
    omega = np.stack([phid, psid * sf, psid * cf], axis=-1)
    omega_dot = np.stack([phidd, psidd * sf + psid * phid * cf, psidd * cf - psid * phid * sf],
                         axis=-1)
    base = np.stack([vd, v * psid * cf - g * sf, -v * psid * sf - g * cf], axis=-1)
    return (base + np.cross(omega_dot, r)
            + np.cross(omega, np.cross(omega, np.broadcast_to(r, omega.shape))))


def kinematic_roll(gyro, gyro_rate, accel, speed, position) -> np.ndarray:
    """Roll from the specific force with the IMU's measured acceleration removed (zero pitch).

    The inverse of :func:`specific_force` written with measured quantities only. The rear
    contact point moves at ``v`` along the bicycle's ``x`` axis (no side slip, no pitch), so its
    acceleration in body components is ``v' e_x + omega x (v e_x) = [v', v omega_z,
    -v omega_y]``; the IMU adds ``omega' x r + omega x (omega x r)``. With ``a`` that sum and
    ``f`` the accelerometer reading, gravity in body components is ``a - f = g [0, sin(phi),
    cos(phi)]``, so ``phi = atan2(a_y - f_y, a_z - f_z)``. Unlike the steady-turn roll of
    eq. B.5 this assumes no force balance: lateral pulls, transients and rider motion do not
    bias it. ``v'`` only enters the ``x`` component and is not needed.

    Parameters
    ----------
    gyro : array_like, shape (N, 3)
        Body angular velocity ``omega``, bicycle frame [rad/s].
    gyro_rate : array_like, shape (N, 3)
        Its time derivative ``omega'`` [rad/s^2].
    accel : array_like, shape (N, 3)
        Specific force ``f``, bicycle frame [m/s^2] (upright at rest ``[0, 0, -g]``).
    speed : array_like, shape (N,) or scalar
        Forward speed of the rear contact point ``v`` [m/s].
    position : array_like, shape (3,)
        IMU position relative to the rear contact point, bicycle frame (z down) [m].

    Returns
    -------
    ndarray, shape (N,)
        Roll [rad], right side down positive (the magnitude of ``g`` is not needed).
    """
    w = np.asarray(gyro, dtype=float)
    wd = np.asarray(gyro_rate, dtype=float)
    f = np.asarray(accel, dtype=float)
    r = np.broadcast_to(np.asarray(position, dtype=float), w.shape)
    v = np.broadcast_to(np.asarray(speed, dtype=float), w.shape[:1])
    contact = np.zeros_like(w)
    contact[:, 1] = v * w[:, 2]
    contact[:, 2] = -v * w[:, 1]
    a = contact + np.cross(wd, r) + np.cross(w, np.cross(w, r))
    gravity = a - f
    return np.arctan2(gravity[:, 1], gravity[:, 2])
