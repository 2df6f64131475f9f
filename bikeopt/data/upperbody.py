"""An unmodelled upper body: the frame rolls relative to the rider's trunk (thesis 3.4).

The thesis's rider models treat rider and bicycle as one rigid body, and its roll VAFs never
exceed 85 %; its discussion (3.4, Fig. D.10) puts that down to the unconstrained upper body: with
a compliant rider-bicycle connection the frame leans further in the first overshoot after a
pull. The generator's ``thesis`` difficulty (:mod:`bikeopt.data.synthsettings`) imitates this
with an extra roll of the frame relative to the trunk, a damped torsional hinge driven by the
pull at the seat post::

    phi_r'' + 2 zeta omega phi_r' + omega^2 phi_r = omega^2 c w,   omega = 2 pi f

(``c`` the static compliance [rad/N], ``f`` [Hz], ``zeta`` [-]). The recorded roll angle and
roll rate are the closed loop's plus ``phi_r`` and ``phi_r'``. The term stays outside the loop:
the rider senses the roll of the head (vestibular system, vision), which follows the trunk, and
the steer dynamics are left as they are; neither the rider model nor the estimator's plant
contains it, so the gray-box fit cannot reproduce it while the FIR model of the roll angle can.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from bikeopt.errors import BikeoptInputError
from bikeopt.model.plant import zoh


@dataclass(frozen=True)
class UpperBody:
    """The frame's roll relative to the rider's trunk (module docstring).

    Attributes
    ----------
    compliance : float
        Static relative roll per unit pull ``c`` [rad/N] (>= 0; 0 switches it off).
    frequency : float
        Natural frequency ``f`` of the hinge [Hz], in (0, 50).
    damping : float
        Damping ratio ``zeta`` [-], > 0.
    """

    compliance: float
    frequency: float = 2.0
    damping: float = 0.3

    def __post_init__(self):
        where = "upper body"
        if not (math.isfinite(self.compliance) and 0 <= self.compliance < 1.0):
            raise BikeoptInputError("compliance", self.compliance, "a compliance in [0, 1) rad/N",
                                    where)
        if not (math.isfinite(self.frequency) and 0 < self.frequency < 50):
            raise BikeoptInputError("frequency", self.frequency, "a natural frequency in "
                                    "(0, 50) Hz", where)
        if not (math.isfinite(self.damping) and 0 < self.damping < 10):
            raise BikeoptInputError("damping", self.damping, "a damping ratio in (0, 10)", where)

    def to_json(self) -> dict:
        """The parameters as a JSON object."""
        return {"compliance": self.compliance, "frequency": self.frequency,
                "damping": self.damping}

    def system(self) -> tuple[np.ndarray, np.ndarray]:
        """Continuous ``(A, G)`` of the state ``[phi_r, phi_r']`` driven by ``w``.

        Returns
        -------
        A : ndarray, shape (2, 2)
        G : ndarray, shape (2, 1)
        """
        om = 2.0 * math.pi * self.frequency
        A = np.array([[0.0, 1.0], [-om * om, -2.0 * self.damping * om]])
        G = np.array([[0.0], [om * om * self.compliance]])
        return A, G


def relative_roll(upper: UpperBody, w: np.ndarray, dt: float) -> np.ndarray:
    """The hinge state at the steps ``t_k = k dt`` from rest, ``w`` held over each step.

    Parameters
    ----------
    upper : UpperBody
    w : ndarray, shape (N,)
        Lateral pull [N], one value per step.
    dt : float
        Step [s].

    Returns
    -------
    ndarray, shape (N, 2)
        ``[phi_r, phi_r']`` [rad, rad/s] at every step (row 0 is rest).
    """
    Phi, Gam = zoh(*upper.system(), dt)
    # x_{k+1} = Phi x_k + Gam w_k as two strictly proper transfer functions from w.
    num, den = signal.ss2tf(Phi, Gam, np.eye(2), np.zeros((2, 1)))
    return np.column_stack([signal.lfilter(num[i], den, w) for i in range(2)])
