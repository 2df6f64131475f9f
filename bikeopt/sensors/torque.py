"""Rider steer torque from the handlebar motor (thesis appendix C, eq. C.1-C.4).

Steer rate and acceleration come from piecewise cubic splines (C.1 section). An interpolating
spline through quantized 1 kHz encoder samples has useless second derivatives (the quantization
steps become accelerations of order ``q / dt^2``), so the default is a least-squares cubic
spline with knots every 20 ms, still a union of cubic polynomials but fitted, not interpolated;
``knot_spacing=None`` gives the thesis's interpolating spline.

The rider torque is ``T_H = I_H theta'' + b_m theta' + T_PDH`` (eq. C.1, with the logged
controller output ``T_PDH`` whose reaction ``-T_PDH`` acts on the handlebar; see
:mod:`bikeopt.sensors.steerbywire`). ``I_H`` and ``b_m`` come from spring-oscillation tests
``I_H theta'' + b_m theta' + 2 K alpha^2 theta = 0`` (eq. C.2) by least squares (eq. C.3-C.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, make_lsq_spline

from bikeopt.errors import BikeoptInputError, require_positive
from bikeopt.sensors.steerbywire import Handlebar

DEFAULT_KNOT_SPACING = 0.02
"""Knot spacing of the least-squares steer spline [s]."""


@dataclass(frozen=True, eq=False)
class SplineDerivatives:
    """An angle and its first two derivatives from a cubic spline, shape (N,) each.

    Attributes
    ----------
    angle : ndarray
        Spline value [rad].
    rate : ndarray
        First derivative [rad/s].
    acceleration : ndarray
        Second derivative [rad/s^2].
    """

    angle: np.ndarray
    rate: np.ndarray
    acceleration: np.ndarray


def spline_derivatives(time, angle, knot_spacing: float | None = DEFAULT_KNOT_SPACING,
                       where: str = "spline") -> SplineDerivatives:
    """Cubic-spline value, rate and acceleration of a sampled angle.

    Parameters
    ----------
    time : array_like, shape (N,)
        Increasing sample times [s].
    angle : array_like, shape (N,)
        [rad].
    knot_spacing : float or None
        Least-squares spline with interior knots this far apart [s]; ``None``: interpolating
        cubic spline (not-a-knot), as the thesis describes.
    where : str
        Context for error messages.

    Returns
    -------
    SplineDerivatives
    """
    t = np.asarray(time, dtype=float)
    y = np.asarray(angle, dtype=float)
    if t.ndim != 1 or t.shape != y.shape or t.size < 8:
        raise BikeoptInputError("angle", y.shape, f"the shape of time {t.shape}, >= 8 samples",
                                where)
    if knot_spacing is None:
        s = CubicSpline(t, y)
    else:
        knot_spacing = require_positive("knot_spacing", knot_spacing, where)
        span = t[-1] - t[0]
        n_int = int(span / knot_spacing)
        if n_int < 1 or span / (n_int + 1) < 2.0 * float(np.median(np.diff(t))):
            raise BikeoptInputError("knot_spacing", knot_spacing,
                                    f"at least two samples per knot interval and shorter than "
                                    f"the record ({span:g} s)", where)
        inner = np.linspace(t[0], t[-1], n_int + 1)[1:-1]
        knots = np.concatenate([[t[0]] * 4, inner, [t[-1]] * 4])
        s = make_lsq_spline(t, y, knots, k=3, method="norm-eq")
    return SplineDerivatives(s(t), s(t, 1), s(t, 2))


def rider_torque(time, handlebar_angle, handlebar_torque, handlebar: Handlebar | None = None,
                 knot_spacing: float | None = DEFAULT_KNOT_SPACING) -> np.ndarray:
    """Rider torque at the handlebar, eq. C.1.

    Parameters
    ----------
    time : array_like, shape (N,)
        [s].
    handlebar_angle : array_like, shape (N,)
        Handlebar encoder ``theta`` [rad].
    handlebar_torque : array_like, shape (N,)
        Logged controller output ``T_PDH`` [N m] (``torque_handlebar_Nm``).
    handlebar : Handlebar, optional
        ``I_H`` [kg m^2] and ``b_m`` [N m s/rad]; default the thesis's (C.2).
    knot_spacing : float or None
        See :func:`spline_derivatives`.

    Returns
    -------
    ndarray, shape (N,)
        ``T_H = I_H theta'' + b_m theta' + T_PDH`` [N m], with ``T_PDH`` passed through the
        same least-squares spline as the angle (unless ``knot_spacing`` is None).
    """
    handlebar = handlebar or Handlebar()
    d = spline_derivatives(time, handlebar_angle, knot_spacing, "rider torque")
    T = np.asarray(handlebar_torque, dtype=float)
    if T.shape != d.angle.shape:
        raise BikeoptInputError("handlebar_torque", T.shape, f"{d.angle.shape} like the angle",
                                "rider torque")
    if knot_spacing is not None:
        # The same least-squares spline on the motor torque gives all three terms of C.1 one
        # bandwidth; unsmoothed, the controller's 1 ms derivative of encoder steps would pass
        # straight into the rider torque.
        T = spline_derivatives(time, T, knot_spacing, "rider torque").angle
    return handlebar.inertia * d.acceleration + handlebar.damping * d.rate + T


@dataclass(frozen=True, eq=False)
class HandlebarFit:
    """Handlebar inertia and viscous friction from oscillation tests (eq. C.3-C.4).

    Attributes
    ----------
    handlebar : Handlebar
        Mean over the tests (the thesis averages 15 tests).
    inertia, damping : ndarray, shape (n_tests,)
        Per-test estimates [kg m^2], [N m s/rad].
    stiffness : float
        ``2 K alpha^2`` [N m/rad].
    """

    handlebar: Handlebar
    inertia: np.ndarray
    damping: np.ndarray
    stiffness: float


def fit_handlebar(tests, spring_stiffness: float = 555.0, moment_arm: float = 0.1,
                  knot_spacing: float | None = DEFAULT_KNOT_SPACING,
                  edge: float = 0.05) -> HandlebarFit:
    """Least-squares ``I_H`` and ``b_m`` from spring-oscillation tests (eq. C.2-C.4).

    Each test solves ``[theta'', theta'] [I_H, b_m]^T = -2 K alpha^2 theta`` over its samples
    (eq. C.3) by least squares (eq. C.4), with rates and accelerations from
    :func:`spline_derivatives`.

    Parameters
    ----------
    tests : sequence of (time, angle) pairs
        Free oscillations after release: times [s] and handlebar angles [rad], shape (N,).
    spring_stiffness : float
        ``K`` of each of the two springs [N/m] (thesis: 555 N/m).
    moment_arm : float
        ``alpha`` [m] (thesis Fig. C.3; not printed).
    knot_spacing : float or None
        See :func:`spline_derivatives`.
    edge : float
        Seconds dropped at each end, where spline derivatives are least accurate.

    Returns
    -------
    HandlebarFit
    """
    k = (2.0 * require_positive("spring_stiffness", spring_stiffness, "oscillation fit")
         * require_positive("moment_arm", moment_arm, "oscillation fit") ** 2)
    tests = list(tests)
    if not tests:
        raise BikeoptInputError("tests", 0, "at least one oscillation test", "oscillation fit")
    inertia, damping = [], []
    for i, (time, angle) in enumerate(tests):
        where = f"oscillation test {i + 1}"
        d = spline_derivatives(time, angle, knot_spacing, where)
        t = np.asarray(time, dtype=float)
        keep = (t >= t[0] + edge) & (t <= t[-1] - edge)
        A = np.column_stack([d.acceleration[keep], d.rate[keep]])
        if keep.sum() < 10 or np.linalg.matrix_rank(A) < 2:
            raise BikeoptInputError("angle", "no oscillation", "a free oscillation of the "
                                    "handlebar (moving angle, >= 10 samples)", where)
        (I, b), *_ = np.linalg.lstsq(A, -k * d.angle[keep], rcond=None)
        inertia.append(I)
        damping.append(b)
    inertia, damping = np.array(inertia), np.array(damping)
    if inertia.mean() <= 0 or damping.mean() < 0:
        raise BikeoptInputError("fit", (float(inertia.mean()), float(damping.mean())),
                                "a positive inertia and non-negative damping (check the spring "
                                "stiffness, moment arm and units)", "oscillation fit")
    return HandlebarFit(Handlebar(float(inertia.mean()), float(damping.mean())), inertia,
                        damping, k)
