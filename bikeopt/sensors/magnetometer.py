"""Magnetometer: hard-iron sphere fit (thesis eq. B.14-B.16) and tilt-compensated heading
(eq. B.17-B.20).

The readings ``B_p = R_xyz(phi, theta, psi) B_ref + V`` lie on a sphere of radius ``B`` centred
on the hard-iron offset ``V`` (eq. B.15). The thesis minimized the squared residual of eq. B.15
by gradient descent; here the algebraic form ``|B_p|^2 = 2 B_p . V + (B^2 - |V|^2)``, linear in
``V`` and the constant, gives a closed-form least-squares start, refined by Gauss-Newton
(``scipy.optimize.least_squares``) on the geometric residual ``|B_p - V| - B``. The fit needs
readings in many orientations (a calibration recording, Fig. B.3); readings that span only a
plane, as in riding, do not determine the sphere and are rejected.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from bikeopt.errors import BikeoptInputError


@dataclass(frozen=True)
class HardIronFit:
    """Result of :func:`fit_hard_iron`.

    Attributes
    ----------
    offset : tuple of 3 float
        Hard-iron vector ``V`` [uT], sensor axes (eq. B.16).
    radius : float
        Field strength ``B`` [uT] (sphere radius).
    rms_residual : float
        RMS of ``|B_p - V| - B`` [uT].
    """

    offset: tuple
    radius: float
    rms_residual: float

    def corrected(self, readings) -> np.ndarray:
        """``B_p - V``, shape (N, 3) [uT] (eq. B.17).

        Parameters
        ----------
        readings : array_like, shape (N, 3) or (3,)
            Raw magnetometer readings ``B_p``, sensor frame [uT].

        Returns
        -------
        ndarray, same shape
            The readings with the hard-iron offset removed [uT].
        """
        return np.asarray(readings, dtype=float) - np.asarray(self.offset)


def fit_hard_iron(readings, min_spread: float = 0.05, where: str = "magnetometer") -> HardIronFit:
    """Fit the sphere of eq. B.15 to magnetometer readings.

    Parameters
    ----------
    readings : array_like, shape (N, 3)
        Raw magnetometer readings, sensor axes [uT].
    min_spread : float
        Smallest accepted ratio of the smallest to the largest principal standard deviation of
        the readings (0 for a plane); below it the orientations do not cover the sphere.
    where : str
        Context for error messages (a file name).

    Returns
    -------
    HardIronFit
    """
    m = np.asarray(readings, dtype=float)
    if m.ndim != 2 or m.shape[1] != 3 or m.shape[0] < 10:
        raise BikeoptInputError("readings", m.shape, "an (N, 3) array with N >= 10", where)
    if not np.all(np.isfinite(m)):
        raise BikeoptInputError("readings", "non-finite values", "finite readings", where)
    spread = np.sqrt(np.clip(np.linalg.eigvalsh(np.cov(m.T)), 0.0, None))
    if spread[-1] == 0.0 or spread[0] / spread[-1] < min_spread:
        ratio = 0.0 if spread[-1] == 0.0 else spread[0] / spread[-1]
        raise BikeoptInputError("orientation spread", f"{ratio:.3g}",
                                f">= {min_spread} (turn the IMU through all orientations; "
                                "readings in a plane do not determine the sphere)", where)
    A = np.column_stack([2.0 * m, np.ones(len(m))])
    solution, *_ = np.linalg.lstsq(A, np.einsum("ij,ij->i", m, m), rcond=None)
    center = solution[:3]
    radius = float(np.sqrt(max(solution[3] + center @ center, 0.0)))

    def residual(p):
        return np.linalg.norm(m - p[:3], axis=1) - p[3]

    fit = least_squares(residual, np.concatenate([center, [radius]]), method="lm")
    r = residual(fit.x)
    return HardIronFit(offset=tuple(float(v) for v in fit.x[:3]), radius=float(abs(fit.x[3])),
                       rms_residual=float(np.sqrt(np.mean(r**2))))


def tilt_compensated_heading(field, phi) -> np.ndarray:
    """Eq. B.20: ``psi = atan2(B_fz sin(phi) - B_fy cos(phi), B_fx)`` (zero pitch).

    Parameters
    ----------
    field : array_like, shape (N, 3)
        Hard-iron-corrected field in the bicycle frame, ``R_IMU (B_p - V)`` [any unit].
    phi : array_like, shape (N,)
        Roll estimate [rad].

    Returns
    -------
    ndarray, shape (N,)
        Heading from magnetic north [rad], unwrapped (continuous through +-pi).
    """
    f = np.asarray(field, dtype=float)
    if f.ndim != 2 or f.shape[1] != 3:
        raise BikeoptInputError("field", f.shape, "an (N, 3) array")
    phi = np.asarray(phi, dtype=float)
    return np.unwrap(np.arctan2(f[:, 2] * np.sin(phi) - f[:, 1] * np.cos(phi), f[:, 0]))


def relative_heading(heading, reference_samples: int = 100) -> np.ndarray:
    """Heading relative to the start: minus the mean of its first ``reference_samples``.

    The thesis subtracts the first value; a short mean keeps its noise out of the offset.

    Parameters
    ----------
    heading : array_like, shape (N,)
        Heading [rad], unwrapped.
    reference_samples : int
        Samples averaged for the reference (at least 1, at most N).

    Returns
    -------
    ndarray, shape (N,)
        Heading relative to the start [rad].
    """
    heading = np.asarray(heading, dtype=float)
    n = max(1, min(int(reference_samples), heading.size))
    return heading - heading[:n].mean()
