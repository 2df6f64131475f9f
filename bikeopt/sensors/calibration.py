"""IMU misalignment from two static configurations (thesis appendix A, eq. A.1-A.6).

The accelerometer is at rest in two configurations (Fig. A.2): (1) the bicycle upright, so
gravity lies along the bicycle's ``z`` axis (down), ``g_1 = [0, 0, 1]``; (2) the bicycle standing
on its rear wheel against a vertical door, so gravity lies along ``-x``, ``g_2 = [-1, 0, 0]``.
The gravity direction seen by the sensor is the negative of the accelerometer's specific-force
reading, and eq. A.2 states ``G_i / |G_i| = R_xyz(phi_o, theta_o, psi_o) g_i``.

Configuration 1 gives roll and pitch; with those known, configuration 2 gives yaw. The solution
here inverts eq. A.2 exactly; it reduces to eq. A.3 for roll, and to eq. A.4-A.5 up to their
printed signs, which do not agree with eq. A.1 and the printed result A.6 (docs/sensors.md).
``R_IMU = R_xyz^T`` (eq. A.6) then maps sensor-frame vectors to the bicycle frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.model.bicycle import GRAVITY
from bikeopt.sensors import rawlog
from bikeopt.sensors.kinematics import rotation_xyz


@dataclass(frozen=True)
class Misalignment:
    """Mounting angles of the IMU on the rear frame.

    Attributes
    ----------
    phi, theta, psi : float
        Euler-angle offsets ``phi_o, theta_o, psi_o`` [rad] of eq. A.3-A.5.
    inconsistency : float
        How far the two configurations are from exactly perpendicular gravity directions in
        the bicycle frame [rad] (zero for an ideal calibration).
    """

    phi: float = 0.0
    theta: float = 0.0
    psi: float = 0.0
    inconsistency: float = 0.0

    @property
    def matrix(self) -> np.ndarray:
        """``R_IMU`` of eq. A.6, shape (3, 3): sensor frame -> bicycle frame."""
        return rotation_xyz(self.phi, self.theta, self.psi).T

    def to_bicycle(self, vectors) -> np.ndarray:
        """Rotate sensor-frame vectors, shape (N, 3) or (3,), into the bicycle frame.

        Parameters
        ----------
        vectors : array_like, shape (N, 3) or (3,)
            Readings in the sensor frame (any unit).

        Returns
        -------
        ndarray, same shape
            ``R_IMU v`` for each vector (eq. A.6), in the same unit.
        """
        return np.asarray(vectors, dtype=float) @ self.matrix.T


def misalignment(gravity_1, gravity_2, where: str = "calibration") -> Misalignment:
    """Solve eq. A.2 for the mounting angles.

    Parameters
    ----------
    gravity_1, gravity_2 : array_like, shape (3,)
        Gravity as the sensor sees it (``-`` the mean accelerometer reading) in configurations
        1 (upright) and 2 (standing on the rear wheel) [any unit; only directions matter].
    where : str
        Context for error messages.

    Returns
    -------
    Misalignment
    """
    G1, G2 = (_unit(g, f"configuration {i}", where) for i, g in ((1, gravity_1), (2, gravity_2)))
    angle = math.degrees(math.acos(float(np.clip(G1 @ G2, -1.0, 1.0))))
    if abs(angle - 90.0) > 20.0:
        raise BikeoptInputError("configurations", f"{angle:.1f} deg apart",
                                "gravity directions about 90 deg apart (upright, then standing "
                                "on the rear wheel)", where)
    phi = math.atan2(G1[1], G1[2])  # eq. A.3
    theta = math.atan2(-G1[0], math.hypot(G1[1], G1[2]))
    # Undo roll and pitch: u = R_y(theta)^T R_x(phi)^T G_2 = R_z(psi) g_2 = [-cos psi, sin psi, 0].
    u = rotation_xyz(phi, theta, 0.0).T @ G2
    psi = math.atan2(u[1], -u[0])
    return Misalignment(phi=phi, theta=theta, psi=psi,
                        inconsistency=abs(math.asin(float(np.clip(u[2], -1.0, 1.0)))))


def from_static_logs(upright, vertical, tolerance: float = 0.1) -> Misalignment:
    """Misalignment from the two static recordings (raw logs or column dicts).

    Parameters
    ----------
    upright, vertical : RawLog or dict
        Configurations 1 and 2, with the accelerometer columns.
    tolerance : float
        Largest accepted relative deviation of the mean acceleration magnitude from ``g``
        (a larger one means the bicycle was not at rest or the accelerometer is not in m/s^2).
    """
    means = []
    for label, log in (("upright", upright), ("vertical", vertical)):
        where = getattr(log, "path", f"{label} calibration")
        acc = np.stack([np.asarray(log[c], dtype=float) for c in rawlog.ACCELEROMETER], axis=-1)
        mean = acc.mean(axis=0)
        magnitude = float(np.linalg.norm(mean))
        if abs(magnitude - GRAVITY) > tolerance * GRAVITY:
            raise BikeoptInputError("mean acceleration", f"{magnitude:.4g} m/s^2",
                                    f"{GRAVITY} m/s^2 within {100 * tolerance:g} % (the "
                                    "bicycle at rest, readings in m/s^2)", where)
        means.append(-mean)
    return misalignment(*means, where=getattr(upright, "path", "calibration"))


def _unit(g, label: str, where: str) -> np.ndarray:
    g = np.asarray(g, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise BikeoptInputError(f"gravity ({label})", g.tolist(), "three finite numbers", where)
    norm = float(np.linalg.norm(g))
    if norm == 0.0:
        raise BikeoptInputError(f"gravity ({label})", g.tolist(), "a non-zero vector", where)
    return g / norm
