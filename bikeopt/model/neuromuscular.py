"""Neuromuscular activation dynamics of the arms (thesis eq. 3.10-3.11).

``T'' = omega_c^2 (a - T) - 2 zeta omega_c T'``: a second-order low-pass with unit DC gain from
the neural command ``a`` [N m] to the steer torque ``T`` [N m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError, require_positive


@dataclass(frozen=True)
class NeuromuscularParameters:
    """Parameters of the neuromuscular filter.

    Attributes
    ----------
    omega_c : float
        Cut-off (natural) frequency [rad/s].
    zeta : float
        Damping ratio [-].
    source : str
        Where the values come from.
    """

    omega_c: float
    zeta: float
    source: str = "custom"

    def __post_init__(self):
        where = f"neuromuscular parameters ({self.source})"
        require_positive("omega_c", self.omega_c, where)
        require_positive("zeta", self.zeta, where)
        if self.omega_c > 2 * math.pi * 100:
            raise BikeoptInputError("omega_c", self.omega_c, "a cut-off below 100 Hz", where)

    def state_space(self):
        """Continuous ``(A, B)`` for the state ``[T, T']`` and input ``a``; shapes (2,2), (2,1)."""
        w, z = self.omega_c, self.zeta
        A = np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]])
        B = np.array([[0.0], [w * w]])
        return A, B


def schwab2013() -> NeuromuscularParameters:
    """``omega_c = 2 pi 2.17`` rad/s, ``zeta = 1/sqrt(2)``: the values of Schwab et al. (2013)."""
    return NeuromuscularParameters(omega_c=2 * math.pi * 2.17, zeta=1 / math.sqrt(2),
                                   source="Schwab et al. 2013")
