"""Synthetic rider populations: published gains and seeded inter-subject scatter around them.

- Lateral riders (VDROP model): thesis Table 3.4, median rider, "haptics on with T_delta
  feedback" (used for condition ``haptics-on``) and "haptics off with T_delta feedback"
  (``haptics-off``) at 2.8, 3.6, 4.7 and 5.7 m/s. A rider's gains are the table's times
  ``1 + spread * z``, with one standard normal ``z`` per gain and rider, shared by all speeds and
  conditions (a stiff rider is stiff everywhere).
- Steering riders (cocontraction model): thesis Table 4.1, mean and standard deviation over 14
  riders at 2.68, 3.68, 4.49 and 5.63 m/s. A rider's gains are ``mean + sd * z``, again one ``z``
  per gain and rider.

A proposal is accepted only if every gain respects its bound (:data:`BOUNDS`) and every run's
closed loop is stable; otherwise the rider is drawn again from its own seeded stream, so the
accepted scatter is a truncated normal. The acceptance test lives in
:mod:`bikeopt.data.synthetic` (it needs the closed loop).
"""

from __future__ import annotations

import math

import numpy as np

LATERAL_GAINS = ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_psi", "K_Tdelta")
STEERING_GAINS = ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_Tdelta", "K_int_deltadot",
                  "K_int_delta")

LATERAL_SPEEDS = (2.8, 3.6, 4.7, 5.7)
"""Speeds of the chapter-3 fits [m/s] (thesis 3.2, Tables 3.2-3.4)."""
STEERING_SPEEDS = (2.68, 3.68, 4.49, 5.63)
"""Speeds of thesis Table 4.1 [m/s]."""
KINDS_SPEEDS = {"lateral": LATERAL_SPEEDS, "steering": STEERING_SPEEDS}

TABLE_3_4 = {
    "haptics-on": {
        2.8: (-111.62, 1.80, -248.74, 45.60, -94.18, 4.66),
        3.6: (-94.83, 3.33, -249.80, 58.12, -125.36, 4.24),
        4.7: (-120.38, 0.24, -249.40, 29.49, -222.31, 5.75),
        5.7: (-83.24, 0.65, -169.81, 8.29, -185.36, 4.49),
    },
    "haptics-off": {
        2.8: (-123.53, 8.62, -239.60, 22.82, -91.07, 7.93),
        3.6: (-97.15, 9.68, -249.84, 50.23, -119.20, 7.57),
        4.7: (-164.59, 22.39, -249.82, 14.70, -209.12, 13.87),
        5.7: (-146.38, 28.45, -246.85, 29.42, -211.40, 15.81),
    },
}
"""Thesis Table 3.4 (VDROP, median rider): gains in :data:`LATERAL_GAINS` order, per condition
and speed; units N m s/rad (rates), N m/rad (angles), - (K_Tdelta)."""

TABLE_4_1 = {
    2.68: ((-55.10, 24.88), (1.66, 1.72), (-89.90, 114.97), (6.60, 8.14), (-0.99, 0.29),
           (10.14, 2.57), (25.89, 24.41)),
    3.68: ((-37.16, 12.15), (3.81, 2.04), (-48.48, 14.75), (8.82, 8.94), (-1.04, 0.05),
           (9.54, 2.72), (30.19, 9.36)),
    4.49: ((-29.57, 8.52), (4.27, 1.25), (-43.72, 17.69), (12.13, 11.47), (-1.02, 0.08),
           (8.97, 2.61), (39.82, 14.24)),
    5.63: ((-23.72, 7.26), (5.67, 2.51), (-37.68, 16.46), (13.40, 14.29), (-1.00, 0.08),
           (7.79, 2.47), (52.89, 15.44)),
}
"""Thesis Table 4.1: (mean, standard deviation) of each gain of :data:`STEERING_GAINS` over the
14 riders, per speed (column order as fixed by CONVENTIONS.md)."""

BOUNDS = {
    "K_phidot": (-math.inf, math.inf),
    "K_deltadot": (0.0, math.inf),
    "K_phi": (-250.0, 250.0),
    "K_delta": (0.0, math.inf),
    "K_psi": (-250.0, 250.0),
    "K_Tdelta": (-math.inf, math.inf),
    "K_int_deltadot": (0.0, math.inf),
    "K_int_delta": (0.0, math.inf),
}
"""Bounds every drawn gain must respect: the estimation bounds of thesis 3.2.3 (spindle gains
>= 0, ``K_phi``, ``K_psi`` in [-250, 250]) and non-negative cocontraction stiffness and damping
(antagonist cocontraction cannot make the arm softer than passive)."""


def within_bounds(gains: dict) -> bool:
    """Whether every gain lies inside :data:`BOUNDS`."""
    return all(BOUNDS[k][0] <= v <= BOUNDS[k][1] for k, v in gains.items())


def lateral_proposal(z: np.ndarray, spread: float, conditions, speeds) -> dict:
    """Gains of one lateral rider for every (condition, speed), from standard normals ``z``.

    Parameters
    ----------
    z : ndarray, shape (6,)
        One standard normal per gain of :data:`LATERAL_GAINS`.
    spread : float
        Relative inter-subject standard deviation (0: every rider is the table's median rider).
    conditions, speeds : sequences
        Keys of :data:`TABLE_3_4`.

    Returns
    -------
    dict
        ``(condition, speed) -> {gain name: value}``.
    """
    out = {}
    for cond in conditions:
        for v in speeds:
            table = TABLE_3_4[cond][v]
            out[cond, v] = {g: float(k * (1.0 + spread * zi))
                            for g, k, zi in zip(LATERAL_GAINS, table, z, strict=True)}
    return out


def steering_proposal(z: np.ndarray, spread: float, speeds) -> dict:
    """Gains of one steering rider for every speed: ``mean + spread * sd * z``.

    ``spread = 1`` reproduces the published standard deviations; 0 gives the mean rider.

    Returns
    -------
    dict
        ``("haptics-on", speed) -> {gain name: value}``.
    """
    out = {}
    for v in speeds:
        out["haptics-on", v] = {g: float(m + spread * s * zi) for g, (m, s), zi
                                in zip(STEERING_GAINS, TABLE_4_1[v], z, strict=True)}
    return out
