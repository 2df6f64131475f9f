"""The two-state angle and rate-bias Kalman filter behind roll (eq. B.10-B.12) and heading.

State ``[x, b]``: an angle and the bias of the rate that drives it. Model
``[x, b]_k = [[1, -dt], [0, 1]] [x, b]_{k-1} + [dt, 0] u_{k-1}`` with the measured rate ``u``,
process covariance ``diag(q_angle, q_bias) dt`` and a direct measurement of the angle with
variance ``r``. The measurement may be the blend of two sources of eq. B.7,
``z_k = W a_k + (1 - W) c_k`` with ``W = exp(-x_{k-1}^2 / phi_bar^2)`` at the previous
estimate (eq. B.8); one source is the case ``a = c``.

``smooth=True`` adds the Rauch-Tung-Striebel backward pass (fixed-interval smoother): every
estimate then uses the whole record, the offline counterpart of the online filter. It keeps the
forward pass's measurements (its ``W``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError, require_positive


@dataclass(frozen=True, eq=False)
class AngleBias:
    """Estimates of :func:`angle_bias_kalman`, shape (N,) each.

    Attributes
    ----------
    angle, bias : ndarray
        Posterior (or smoothed) angle [rad] and rate bias [rad/s].
    angle_variance, bias_variance : ndarray
        Their variances [rad^2], [(rad/s)^2].
    """

    angle: np.ndarray
    bias: np.ndarray
    angle_variance: np.ndarray
    bias_variance: np.ndarray


def angle_bias_kalman(rate, primary, secondary, dt: float, q_angle: float, q_bias: float,
                      r: float, angle0: float = 0.0, bias0: float = 0.0,
                      p0=((0.0, 0.0), (0.0, 0.0)), phi_bar2: float | None = None,
                      smooth: bool = False, where: str = "kalman filter") -> AngleBias:
    """Filter (and optionally smooth) an angle from its rate and an absolute measurement.

    Parameters
    ----------
    rate : array_like, shape (N,)
        Measured rate ``u`` [rad/s]; sample ``k - 1`` drives the prediction to ``k``.
    primary, secondary : array_like, shape (N,)
        Measurement sources [rad], blended by ``W`` (eq. B.7-B.8); with ``phi_bar2=None``
        only ``primary`` is used.
    dt : float
        [s].
    q_angle, q_bias : float
        Process noise intensities [rad^2/s], [(rad/s)^2/s].
    r : float
        Measurement variance [rad^2].
    angle0, bias0 : float
        Initial state [rad], [rad/s].
    p0 : array_like, shape (2, 2)
        Initial covariance.
    phi_bar2 : float or None
        ``phi_bar^2`` of eq. B.8 [rad^2]; None: ``W = 1``.
    smooth : bool
        Return the RTS-smoothed estimates; needs ``q_angle, q_bias > 0``.
    where : str
        Context for error messages.

    Returns
    -------
    AngleBias
    """
    dt = require_positive("dt", dt, where)
    r = require_positive("r", r, where)
    for name, value in (("q_angle", q_angle), ("q_bias", q_bias)):
        if not (math.isfinite(value) and value >= 0):
            raise BikeoptInputError(name, value, "a finite value >= 0", where)
        if smooth and value == 0:
            raise BikeoptInputError(name, value, "> 0 for the smoother (the backward pass "
                                    "inverts the predicted covariance)", where)
    P = np.asarray(p0, dtype=float)
    if P.shape != (2, 2) or not np.allclose(P, P.T) or np.any(np.linalg.eigvalsh(P) < -1e-15):
        raise BikeoptInputError("p0", P.tolist(), "a symmetric positive semidefinite 2x2 matrix",
                                where)
    u = np.asarray(rate, dtype=float)
    n = u.size
    p, s = (np.asarray(a, dtype=float) for a in (primary, secondary))
    if u.ndim != 1 or p.shape != (n,) or s.shape != (n,):
        raise BikeoptInputError("measurement", (p.shape, s.shape), f"({n},) like the rate",
                                where)
    x_out, b_out, pv_out, bv_out, cov_out = (np.empty(n) for _ in range(5))
    qa, qb = q_angle * dt, q_bias * dt
    inv = 0.0 if phi_bar2 is None else 1.0 / require_positive("phi_bar2", phi_bar2, where)
    x, b = float(angle0), float(bias0)
    p00, p01, p11 = float(P[0, 0]), float(P[0, 1]), float(P[1, 1])
    prev = [0.0] + u[:-1].tolist()  # u_{k-1} (the first step has no previous sample)
    p, s = p.tolist(), s.tolist()
    exp = math.exp
    for k in range(n):
        W = exp(-x * x * inv)
        z = W * p[k] + (1.0 - W) * s[k]
        if k:
            # Predict with F = [[1, -dt], [0, 1]].
            x = x + dt * (prev[k] - b)
            p00, p01, p11 = (p00 - 2.0 * dt * p01 + dt * dt * p11 + qa, p01 - dt * p11,
                             p11 + qb)
        # Update with H = [1, 0].
        S = p00 + r
        k0, k1 = p00 / S, p01 / S
        innovation = z - x
        x += k0 * innovation
        b += k1 * innovation
        p00, p01, p11 = (1.0 - k0) * p00, (1.0 - k0) * p01, p11 - k1 * p01
        x_out[k], b_out[k], pv_out[k], bv_out[k], cov_out[k] = x, b, p00, p11, p01
    if smooth:
        _rts(x_out, b_out, pv_out, cov_out, bv_out, u, dt, qa, qb)
    return AngleBias(x_out, b_out, pv_out, bv_out)


def _rts(x, b, p00, p01, p11, u, dt: float, qa: float, qb: float) -> None:
    """Rauch-Tung-Striebel backward pass over the filtered arrays, in place."""
    x_s, b_s = x[-1], b[-1]
    s00, s01, s11 = p00[-1], p01[-1], p11[-1]
    u = u.tolist()
    for k in range(x.size - 2, -1, -1):
        a00, a01, a11 = p00[k], p01[k], p11[k]
        # Prediction k -> k+1 (mean x0, covariance M) with F = [[1, -dt], [0, 1]].
        x0 = x[k] + dt * (u[k] - b[k])
        m00 = a00 - 2.0 * dt * a01 + dt * dt * a11 + qa
        m01 = a01 - dt * a11
        m11 = a11 + qb
        det = m00 * m11 - m01 * m01
        # Gain C = P F^T M^-1, with P F^T = [[a00 - dt a01, a01], [a01 - dt a11, a11]].
        f00, f01, f10, f11 = a00 - dt * a01, a01, a01 - dt * a11, a11
        c00 = (f00 * m11 - f01 * m01) / det
        c01 = (f01 * m00 - f00 * m01) / det
        c10 = (f10 * m11 - f11 * m01) / det
        c11 = (f11 * m00 - f10 * m01) / det
        d0, d1 = x_s - x0, b_s - b[k]
        x_s = x[k] + c00 * d0 + c01 * d1
        b_s = b[k] + c10 * d0 + c11 * d1
        # P_s = P + C (S - M) C^T.
        e00, e01, e11 = s00 - m00, s01 - m01, s11 - m11
        g00, g01 = c00 * e00 + c01 * e01, c00 * e01 + c01 * e11
        g10, g11 = c10 * e00 + c11 * e01, c10 * e01 + c11 * e11
        s00 = a00 + g00 * c00 + g01 * c01
        s01 = a01 + g00 * c10 + g01 * c11
        s11 = a11 + g10 * c10 + g11 * c11
        x[k], b[k], p00[k], p01[k], p11[k] = x_s, b_s, s00, s01, s11
