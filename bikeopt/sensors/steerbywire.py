"""The double PD steer-by-wire controller (thesis eq. 2.1-2.2) and the handlebar it drives.

Sign convention (docs/sensors.md): ``torque_handlebar_Nm`` and ``torque_fork_Nm`` in a raw log are
the controller outputs ``T_PDH`` and ``T_PDF`` of eq. 2.1-2.2, as the bicycle's firmware logs
them. The fork motor applies ``+T_PDF`` to the fork (pulling it towards the handlebar); the
handlebar motor applies the reaction ``-T_PDH`` to the handlebar (pulling it towards the fork).
The upper handlebar assembly therefore obeys

    I_H theta'' + b_m theta' = T_H - T_PDH,

which is thesis eq. C.1 with the motor torque written as the torque acting on the handlebar.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import expm

from bikeopt.errors import BikeoptInputError, require_finite, require_positive

_PER_DEG = 180.0 / math.pi


@dataclass(frozen=True)
class DoublePDGains:
    """Gains of eq. 2.1-2.2.

    Defaults are those of a public version of the bicycle's Teensy firmware, which works in
    degrees: ``Kp_h = 0.9`` N m/deg, ``Kd_h = 0.012`` N m s/deg, ``Kp_f = 2`` N m/deg,
    ``Kd_f = 0.029`` N m s/deg, converted here to radians.

    Attributes
    ----------
    K_PH, K_PF : float
        Proportional gains, handlebar and fork [N m/rad].
    K_DH, K_DF : float
        Differential gains, handlebar and fork [N m s/rad].
    """

    K_PH: float = 0.9 * _PER_DEG
    K_DH: float = 0.012 * _PER_DEG
    K_PF: float = 2.0 * _PER_DEG
    K_DF: float = 0.029 * _PER_DEG

    def __post_init__(self):
        for name in ("K_PH", "K_DH", "K_PF", "K_DF"):
            value = require_finite(name, getattr(self, name), "double PD gains")
            if value < 0:
                raise BikeoptInputError(name, value, "a gain >= 0", "double PD gains")

    def for_condition(self, condition: str) -> DoublePDGains:
        """The gains for ``"haptics-on"``, or ``T_PDH = 0`` (feedback off) for ``"haptics-off"``.

        Parameters
        ----------
        condition : {"haptics-on", "haptics-off"}
            The experimental condition.

        Returns
        -------
        DoublePDGains
            These gains, or a copy with ``K_PH = K_DH = 0``.
        """
        if condition == "haptics-on":
            return self
        if condition == "haptics-off":
            return replace(self, K_PH=0.0, K_DH=0.0)
        raise BikeoptInputError("condition", condition, "'haptics-on' or 'haptics-off'")


def controller_torques(handlebar, fork, dt: float, gains: DoublePDGains):
    """``T_PDH`` and ``T_PDF`` of eq. 2.1-2.2 from sampled angles.

    The rate of the tracking error ``theta - delta`` is the backward difference over one sample
    (the firmware's "time derivative over a fixed interval of 1 ms"); the first sample uses zero.

    Parameters
    ----------
    handlebar, fork : array_like, shape (N,)
        Measured handlebar angle ``theta`` and fork angle ``delta`` [rad].
    dt : float
        Sample interval [s].
    gains : DoublePDGains

    Returns
    -------
    T_PDH, T_PDF : ndarray, shape (N,)
        Controller outputs [N m].
    """
    error = np.asarray(handlebar, dtype=float) - np.asarray(fork, dtype=float)
    rate = np.concatenate([[0.0], np.diff(error) / dt])
    return (gains.K_PH * error + gains.K_DH * rate, gains.K_PF * error + gains.K_DF * rate)


@dataclass(frozen=True)
class Handlebar:
    """The upper handlebar assembly of thesis Fig. C.1.

    Attributes
    ----------
    inertia : float
        ``I_H`` [kg m^2] about the steer axis. Thesis C.2: 0.0960.
    damping : float
        Viscous friction ``b_m`` [N m s/rad]. Thesis C.2: 0.2663 (printed "N s^-1").
    """

    inertia: float = 0.0960
    damping: float = 0.2663

    def __post_init__(self):
        require_positive("inertia", self.inertia, "handlebar")
        if require_finite("damping", self.damping, "handlebar") < 0:
            raise BikeoptInputError("damping", self.damping, "a value >= 0", "handlebar")


def simulate_handlebar(rider_torque, fork, dt: float, gains: DoublePDGains,
                       handlebar: Handlebar | None = None, quantize=None):
    """Simulate the handlebar under the rider torque and the handlebar motor at ``1/dt`` Hz.

    At each sample the controller reads the (optionally quantized) handlebar and fork angles,
    computes ``T_PDH`` (eq. 2.2, backward-difference rate) and holds ``T_H - T_PDH`` over the
    interval; the handlebar's linear dynamics are integrated exactly over it (matrix
    exponential), starting at rest aligned with the fork.

    Parameters
    ----------
    rider_torque : array_like, shape (N,)
        ``T_H`` [N m] at the samples, held over each interval.
    fork : array_like, shape (N,)
        Fork angle ``delta`` [rad] as the controller reads it.
    dt : float
        Sample interval [s].
    gains : DoublePDGains
    handlebar : Handlebar, optional
        Default: thesis C.2 values.
    quantize : callable, optional
        Applied to the true handlebar angle before the controller reads it (encoder model).

    Returns
    -------
    theta : ndarray, shape (N,)
        True handlebar angle [rad].
    T_PDH : ndarray, shape (N,)
        Handlebar controller output [N m] (the torque on the handlebar is ``-T_PDH``).
    """
    handlebar = handlebar or Handlebar()
    T_H = np.asarray(rider_torque, dtype=float)
    delta = np.asarray(fork, dtype=float)
    quantize = quantize or (lambda x: x)
    a = -handlebar.damping / handlebar.inertia
    F = np.zeros((3, 3))
    F[0, 1] = 1.0
    F[1, 1] = a
    F[1, 2] = 1.0 / handlebar.inertia
    E = expm(F * dt)
    a00, a01, a10, a11 = (float(E[0, 0]), float(E[0, 1]), float(E[1, 0]), float(E[1, 1]))
    b0, b1 = float(E[0, 2]), float(E[1, 2])
    kp, kd = gains.K_PH, gains.K_DH
    n = T_H.size
    theta = np.empty(n)
    torque = np.empty(n)
    x0, x1 = float(delta[0]), 0.0
    prev_error = None
    th_list, d_list = T_H.tolist(), delta.tolist()
    for k in range(n):
        theta[k] = x0
        error = float(quantize(x0)) - d_list[k]
        rate = 0.0 if prev_error is None else (error - prev_error) / dt
        prev_error = error
        tq = kp * error + kd * rate
        torque[k] = tq
        u = th_list[k] - tq
        x0, x1 = a00 * x0 + a01 * x1 + b0 * u, a10 * x0 + a11 * x1 + b1 * u
    return theta, torque
