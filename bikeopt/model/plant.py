"""The combined bicycle + neuromuscular plant and its exact zero-order-hold discretization.

Lateral problem (thesis 3.2.2): state ``x = [phi', delta', phi, delta, psi, T_delta, T_delta']``
(7), inputs ``[a, w]``, outputs ``y = [phi', delta', phi, delta, psi, T_delta]``.
Steering problem (chapter 4): state ``x = [phi', delta', phi, delta, T_ref, T_ref']`` (6), inputs
``[a, T_int, w]`` where ``T_int`` is the intrinsic steer torque that bypasses the neuromuscular
filter; the sensed torque is ``T_delta = T_ref + T_int``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from bikeopt.errors import require_positive
from bikeopt.model.bicycle import BicycleModel
from bikeopt.model.neuromuscular import NeuromuscularParameters, schwab2013


@dataclass(frozen=True, eq=False)
class DiscretePlant:
    """A discrete linear plant ``x_{k+1} = A x_k + B u_k + H w_k``.

    Attributes
    ----------
    A : ndarray, shape (n, n)
        State transition over one step ``dt``.
    B : ndarray, shape (n, m)
        Control inputs (``a``; for the steering plant ``[a, T_int]``).
    H : ndarray, shape (n,)
        Disturbance input ``w``.
    dt : float
        Time step [s].
    state_names : tuple of str
        Names of the n states, in order (module docstring).
    input_names : tuple of str
        Names of the m control inputs, in the column order of ``B``.
    """

    A: np.ndarray
    B: np.ndarray
    H: np.ndarray
    dt: float
    state_names: tuple
    input_names: tuple


def continuous_plant(bicycle: BicycleModel, speed: float,
                     neuromuscular: NeuromuscularParameters | None = None):
    """Continuous combined plant matrices ``(A, B, H)`` and the state and input names.

    With heading (lateral) the neuromuscular output drives the steer torque; without heading
    (steering perturbation) an extra input ``T_int`` adds a steer torque directly.

    Parameters
    ----------
    bicycle : BicycleModel
        The bicycle; its ``has_heading`` selects the lateral (7 states) or the steering
        (6 states) plant.
    speed : float
        Forward speed [m/s].
    neuromuscular : NeuromuscularParameters, optional
        The neuromuscular filter (default :func:`~bikeopt.model.neuromuscular.schwab2013`).

    Returns
    -------
    A : ndarray, shape (n, n)
        State matrix.
    B : ndarray, shape (n, m)
        Control inputs ``a`` (and ``T_int`` for the steering plant).
    H : ndarray, shape (n,)
        Disturbance input ``w``.
    state_names : tuple of str
        The n state names.
    input_names : tuple of str
        The m input names, ``("a",)`` or ``("a", "T_int")``.
    """
    nm = neuromuscular or schwab2013()
    Ab, Bb, Hb = bicycle.state_space(speed)
    nb = Ab.shape[0]
    Anm, Bnm = nm.state_space()
    n = nb + 2
    A = np.zeros((n, n))
    A[:nb, :nb] = Ab
    A[:nb, nb] = Bb[:, 0]  # T (neuromuscular output) is the steer torque
    A[nb:, nb:] = Anm
    inputs = ("a",) if bicycle.has_heading else ("a", "T_int")
    B = np.zeros((n, len(inputs)))
    B[nb:, 0] = Bnm[:, 0]
    if not bicycle.has_heading:
        B[:nb, 1] = Bb[:, 0]
    H = np.zeros(n)
    H[:nb] = Hb[:, 0]
    torque = ("T_delta", "T_delta_dot") if bicycle.has_heading else ("T_ref", "T_ref_dot")
    states = bicycle.state_names + torque
    return A, B, H, states, inputs


def zoh(A: np.ndarray, B: np.ndarray, dt: float):
    """Exact zero-order-hold discretization of ``x' = A x + B u`` by one matrix exponential.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Continuous state matrix [1/s].
    B : ndarray, shape (n, m)
        Continuous input matrix.
    dt : float
        Time step [s], > 0.

    Returns
    -------
    Ad : ndarray, shape (n, n)
        ``expm(A dt)``.
    Bd : ndarray, shape (n, m)
        ``integral_0^dt expm(A s) ds B``: the input held constant over the step.
    """
    require_positive("dt", dt)
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A * dt
    big[:n, n:] = B * dt
    e = expm(big)
    return e[:n, :n], e[:n, n:]


def discrete_plant(bicycle: BicycleModel, speed: float,
                   neuromuscular: NeuromuscularParameters | None = None,
                   dt: float = 0.005) -> DiscretePlant:
    """Combined plant discretized with its inputs ``[a(, T_int), w]`` by exact ZOH at ``dt``.

    Parameters
    ----------
    bicycle : BicycleModel
        The bicycle (:func:`continuous_plant`).
    speed : float
        Forward speed [m/s].
    neuromuscular : NeuromuscularParameters, optional
        The neuromuscular filter (default :func:`~bikeopt.model.neuromuscular.schwab2013`).
    dt : float
        Time step [s] (the thesis's 200 Hz by default).

    Returns
    -------
    DiscretePlant
    """
    A, B, H, states, inputs = continuous_plant(bicycle, speed, neuromuscular)
    Ad, BHd = zoh(A, np.column_stack([B, H]), dt)
    return DiscretePlant(A=Ad, B=BHd[:, :-1], H=BHd[:, -1], dt=dt, state_names=states,
                         input_names=inputs)
