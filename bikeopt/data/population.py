"""Synthetic rider populations: published gains and seeded inter-subject scatter around them.

- Lateral riders: the gain table of their model (:data:`MODEL_TABLES`: Table 3.2 zero delay,
  3.3 variable delay, 3.4 VDROP, and 3.4 for DOP, which the thesis did not fit), median
  rider, "haptics on with T_delta feedback" (used for condition ``haptics-on``) and "haptics
  off with T_delta feedback" (``haptics-off``) at 2.8, 3.6, 4.7 and 5.7 m/s. A rider's gains
  are the table's times ``1 + spread * z``, with one standard normal ``z`` per gain and rider,
  shared by all speeds and conditions (a stiff rider is stiff everywhere).
- Steering riders (cocontraction model): thesis Table 4.1, mean and standard deviation over 14
  riders at 2.68, 3.68, 4.49 and 5.63 m/s. A rider's gains are ``mean + sd * z``, again one ``z``
  per gain and rider.

A proposal is accepted only if every gain respects its bound
(:data:`bikeopt.model.riders.GAIN_BOUNDS`) and every run's closed loop is stable; otherwise the
rider is drawn again from its own seeded stream, so the accepted scatter is a truncated normal.
The acceptance test lives in :mod:`bikeopt.data.synthruns` (it needs the closed loop).
"""

from __future__ import annotations

import numpy as np

from bikeopt.model.riders import GAIN_BOUNDS
from bikeopt.thesis.published import LATERAL_GAINS, STEERING_GAINS, lateral_gains, table_4_1

LATERAL_SPEEDS = (2.8, 3.6, 4.7, 5.7)
"""Speeds of the chapter-3 fits [m/s] (thesis 3.2, Tables 3.2-3.4)."""
STEERING_SPEEDS = (2.68, 3.68, 4.49, 5.63)
"""Speeds of thesis Table 4.1 [m/s]."""
KINDS_SPEEDS = {"lateral": LATERAL_SPEEDS, "steering": STEERING_SPEEDS}

MODEL_TABLES = {"zero-delay": "3.2", "variable-delay": "3.3", "vdrop": "3.4", "dop": "3.4"}
"""The thesis table whose gains each lateral rider model gets. The thesis fitted no DOP rider
(it only simulated one, Fig. 3.17); DOP riders get VDROP's gains (the DOP is VDROP without the
Smith correction). With a perfect internal model (haptics on) the two loops have the same
spectral radius at these gains (0.9925-0.9946 at the four speeds). With the haptics-on internal
model in the haptics-off plant the DOP loop is unstable at Table 3.4's gains and at every
common scaling of them from 0.25 to 2 (the thesis too found that the adapted DOP fails with an
imperfect internal model), so DOP haptics-off runs cannot be generated."""


def within_bounds(gains: dict) -> bool:
    """Whether every gain lies inside its bound (:data:`bikeopt.model.riders.GAIN_BOUNDS`).

    Parameters
    ----------
    gains : dict
        Gain name -> value.

    Returns
    -------
    bool
    """
    return all(GAIN_BOUNDS[k][0] <= v <= GAIN_BOUNDS[k][1] for k, v in gains.items())


def lateral_proposal(z: np.ndarray, spread: float, conditions, speeds, table: str = "3.4"
                     ) -> dict:
    """Gains of one lateral rider for every (condition, speed), from standard normals ``z``.

    Parameters
    ----------
    z : ndarray, shape (6,)
        One standard normal per gain of :data:`LATERAL_GAINS`.
    spread : float
        Relative inter-subject standard deviation (0: every rider is the table's median rider).
    conditions, speeds : sequences
        Conditions (``haptics-on``, ``haptics-off``) and speeds of thesis Tables 3.2-3.4.
    table : {"3.2", "3.3", "3.4"}
        The thesis table of the median rider's gains (:data:`MODEL_TABLES`).

    Returns
    -------
    dict
        ``(condition, speed) -> {gain name: value}``.
    """
    out = {}
    for cond in conditions:
        for v in speeds:
            median = lateral_gains(table, cond, v)
            out[cond, v] = {g: float(median[g] * (1.0 + spread * zi))
                            for g, zi in zip(LATERAL_GAINS, z, strict=True)}
    return out


def steering_proposal(z: np.ndarray, spread: float, speeds) -> dict:
    """Gains of one steering rider for every speed: ``mean + spread * sd * z``.

    ``spread = 1`` reproduces the published standard deviations; 0 gives the mean rider.

    Parameters
    ----------
    z : ndarray, shape (7,)
        One standard normal per gain of :data:`STEERING_GAINS`.
    spread : float
        Multiple of Table 4.1's standard deviations [-].
    speeds : sequence of float
        Speeds of thesis Table 4.1 [m/s].

    Returns
    -------
    dict
        ``("haptics-on", speed) -> {gain name: value}``.
    """
    out = {}
    for v in speeds:
        mean, sd = table_4_1(v, "mean"), table_4_1(v, "sd")
        out["haptics-on", v] = {g: float(mean[g] + spread * sd[g] * zi)
                                for g, zi in zip(STEERING_GAINS, z, strict=True)}
    return out
