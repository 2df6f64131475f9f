"""From a closed-loop simulation at 5 ms to a 1000 Hz recording, exactly consistent.

The rider models run at ``dt = 5`` ms (docs/conventions.md). A synthetic run is made in three steps:

1. the perturbation ``w`` and the remnant are sequences on the 5 ms grid, held over each step;
2. the closed loop (:meth:`bikeopt.loop.closedloop.ClosedLoop.simulate`) is run at 5 ms from rest,
   which gives the plant state ``x_k`` and the inputs ``[a_k, (T_int,k,) w_k]`` of every step;
3. the record at ``dt / up`` (1 ms) is the continuous plant between the steps with those inputs
   held: ``x(t_k + j dt/up) = Phi_j x_k + Gamma_j u_k`` with ``(Phi_j, Gamma_j)`` the exact
   zero-order-hold matrices over ``j dt/up`` (:func:`bikeopt.model.plant.zoh`). This equals running
   the plant discretized at 1 ms (``Phi_1^j``), and every ``up``-th sample is the 5 ms simulation.

The steering plant (chapter 4) has no heading state; heading is kinematic
(eq. 3.3, ``psi' = (v delta + c delta') cos(lambda) / w``) and does not feed back, so the
recording appends it as an extra state driven by the same inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle as bicycles
from bikeopt.model import riders
from bikeopt.model.delays import DelaySet
from bikeopt.model.neuromuscular import NeuromuscularParameters, schwab2013
from bikeopt.model.plant import continuous_plant, zoh
from bikeopt.model.ridermodel import RiderModel

DT = 0.005
"""Simulation step [s] of the rider models."""


def plant_bicycle(kind: str, condition: str) -> bicycles.BicycleModel:
    """The bicycle of a synthetic run.

    Steer-by-wire with haptics on or off (lateral), or the chapter-4 steering-perturbation
    variant (haptics on).

    Parameters
    ----------
    kind : {"lateral", "steering"}
        The experiment: lateral force perturbation (chapter 3) or steering perturbation
        (chapter 4).
    condition : {"haptics-on", "haptics-off"}
        Bicycle condition of a lateral run (ignored for steering runs, always haptics on).

    Returns
    -------
    BicycleModel
    """
    return bicycles.plant(condition if kind == "lateral" else "steering")


DEFAULT_MODELS = {"lateral": "vdrop", "steering": "cocontraction"}
"""The rider model of each kind's default datasets (thesis 3.3.3 and 4.1.2)."""

KIND_MODELS = {"lateral": ("zero-delay", "variable-delay", "vdrop", "dop"),
               "steering": ("cocontraction",)}
"""Rider models the generator can simulate for each kind of experiment."""


def scaled_delays(delays: DelaySet, scale: float) -> DelaySet:
    """Every channel's delay times ``scale``, rounded to the nearest whole 5 ms step.

    Parameters
    ----------
    delays : DelaySet
        The model's delays.
    scale : float
        Factor (1: unchanged).

    Returns
    -------
    DelaySet
    """
    if scale == 1.0:
        return delays
    # floor(x + 0.5), not round(): Python rounds halves to even (32.5 ms would become 30 ms)
    steps = [math.floor(d * scale / DT + 0.5) for d in delays.seconds]
    return DelaySet(delays.channels, tuple(n * DT for n in steps))


def rider_model(kind: str, model: str | None = None, delay_scale: float = 1.0) -> RiderModel:
    """The rider model of a synthetic run: by default VDROP (lateral) or cocontraction.

    A predictor (VDROP, DOP) has a haptics-on internal model in both lateral conditions (the
    rider does not re-learn the haptics-off bicycle, thesis 3.3.3).

    Parameters
    ----------
    kind : {"lateral", "steering"}
        The experiment: lateral force perturbation (chapter 3) or steering perturbation
        (chapter 4).
    model : str, optional
        One of :data:`KIND_MODELS` for the kind (default :data:`DEFAULT_MODELS`).
    delay_scale : float
        The riders' sensory delays relative to the model's (thesis) delays, each rounded to
        the 5 ms grid (:func:`scaled_delays`).

    Returns
    -------
    RiderModel
    """
    m = riders.model(model or DEFAULT_MODELS[kind])
    if m.predictor:
        m = m.with_internal_model(bicycles.learned("haptics-off"))
    if delay_scale != 1.0:
        m = m.with_delays(scaled_delays(m.delays, delay_scale))
    return m


@dataclass(frozen=True, eq=False)
class Loop:
    """One run's closed loop at its gains, with its spectral radius (< 1: stable).

    Attributes
    ----------
    closed_loop : ClosedLoop
        Plant and rider model at the run's speed, ``dt = 5`` ms.
    gains : dict
        Gain name -> value (units of :data:`bikeopt.model.ridermodel.GAIN_UNITS`).
    spectral_radius : float
        Largest eigenvalue magnitude of the closed-loop map at ``gains`` [-].
    """

    closed_loop: ClosedLoop
    gains: dict
    spectral_radius: float


def make_loop(kind: str, condition: str, speed: float, gains: dict,
              neuromuscular: NeuromuscularParameters | None = None,
              rider: RiderModel | None = None) -> Loop:
    """Build the closed loop of a run and measure its stability.

    Parameters
    ----------
    kind : {"lateral", "steering"}
        The experiment: lateral force perturbation (chapter 3) or steering perturbation
        (chapter 4).
    condition : {"haptics-on", "haptics-off"}
        Bicycle condition of a lateral run (ignored for steering runs, always haptics on).
    speed : float
        Forward speed [m/s].
    gains : dict
        Gain name -> value of the run's rider; copied.
    neuromuscular : NeuromuscularParameters, optional
        The neuromuscular filter (default :func:`~bikeopt.model.neuromuscular.schwab2013`).
    rider : RiderModel, optional
        The rider (default :func:`rider_model` of the kind).

    Returns
    -------
    Loop
        The loop with its :meth:`ClosedLoop.spectral_radius` at ``gains``.
    """
    cl = ClosedLoop(plant_bicycle(kind, condition), speed, rider or rider_model(kind),
                    neuromuscular=neuromuscular, dt=DT)
    return Loop(closed_loop=cl, gains=dict(gains), spectral_radius=cl.spectral_radius(gains))


def run_loop(loop: Loop, w: np.ndarray, remnant: np.ndarray):
    """Simulate the loop from rest at 5 ms (:meth:`ClosedLoop.simulate`).

    Parameters
    ----------
    loop : Loop
        The run's closed loop and gains.
    w, remnant : ndarray, shape (N,)
        Disturbance [N or N m] and remnant on the neural command [N m], per step.

    Returns
    -------
    x : ndarray, shape (N, n)
        Plant state at every step (names: ``loop.closed_loop.plant.state_names``). The sensed
        states are the simulation's outputs; the torque rate ``T'``, which is not sensed, comes
        from the neuromuscular block alone (driven by ``a`` only, and stable, so re-running it
        is exact to rounding).
    outputs : dict of str -> ndarray, shape (N,)
        The simulation's signals by name (:attr:`ClosedLoop.output_names`).
    """
    cl = loop.closed_loop
    sim = cl.simulate(w, loop.gains, remnant=remnant)
    out = {name: np.asarray(sim[name]) for name in cl.output_names}
    p = cl.plant
    names = p.state_names  # ..., T, T' (T_delta or T_ref: the neuromuscular output)
    nm = slice(len(names) - 2, len(names))
    # x_{k+1} = A x_k + b a_k, T'_k = [0 1] x_k: a second-order filter of a (with its delay).
    num, den = signal.ss2tf(p.A[nm, nm], p.B[nm, :1], np.array([[0.0, 1.0]]), np.zeros((1, 1)))
    rate = signal.lfilter(num[0], den, out["a"])
    x = np.column_stack([out[n] for n in names[:-1]] + [rate])
    return x, out


def recording_plant(kind: str, condition: str, speed: float,
                    neuromuscular: NeuromuscularParameters | None = None):
    """Continuous plant of the recording, ``x' = A x + G u`` with ``u = [a, (T_int,) w]``.

    The steering plant gets the kinematic heading (eq. 3.3) appended as a last state.

    Parameters
    ----------
    kind : {"lateral", "steering"}
        The experiment: lateral force perturbation (chapter 3) or steering perturbation
        (chapter 4).
    condition : {"haptics-on", "haptics-off"}
        Bicycle condition of a lateral run (ignored for steering runs, always haptics on).
    speed : float
        Forward speed [m/s].
    neuromuscular : NeuromuscularParameters, optional
        The neuromuscular filter (default :func:`~bikeopt.model.neuromuscular.schwab2013`).

    Returns
    -------
    A : ndarray, shape (n, n)
    G : ndarray, shape (n, m)
    state_names : tuple of str
    """
    return record_plant(plant_bicycle(kind, condition), speed, neuromuscular)


def record_plant(bike: bicycles.BicycleModel, speed: float,
                 neuromuscular: NeuromuscularParameters | None = None):
    """Continuous plant of a bicycle's recording (see :func:`recording_plant`).

    Parameters
    ----------
    bike : BicycleModel
    speed : float
        [m/s].
    neuromuscular : NeuromuscularParameters, optional

    Returns
    -------
    A : ndarray, shape (n, n)
        State matrix (n = 7 for both kinds: the steering plant's 6 states and heading).
    G : ndarray, shape (n, m)
        Input matrix of ``u = [a, (T_int,) w]`` (m = 2 lateral, 3 steering).
    state_names : tuple of str
        The n state names.
    """
    A, B, H, states, _ = continuous_plant(bike, speed, neuromuscular or schwab2013())
    G = np.column_stack([B, H])
    if bike.has_heading:
        return A, G, tuple(states)
    n = A.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    cl = math.cos(bike.steer_axis_tilt)
    Aa[n, 1] = bike.trail * cl / bike.wheelbase   # delta'
    Aa[n, 3] = speed * cl / bike.wheelbase        # delta
    Ga = np.vstack([G, np.zeros((1, G.shape[1]))])
    return Aa, Ga, tuple(states) + ("psi",)


def heading_on_grid(A: np.ndarray, G: np.ndarray, x: np.ndarray, u: np.ndarray, dt: float
                    ) -> np.ndarray:
    """Heading of the augmented steering plant at the steps, from rest: shape (N,).

    Heading has no dynamics of its own (its column of ``A`` is zero, so its ZOH diagonal is 1):
    ``psi_{k+1} = psi_k + Phi[-1, :-1] x_k + Gamma[-1] u_k``.

    Parameters
    ----------
    A, G : ndarray, shapes (n + 1, n + 1) and (n + 1, m)
        Continuous plant with heading last (:func:`recording_plant`, steering).
    x : ndarray, shape (N, n)
        Plant states without heading at the steps.
    u : ndarray, shape (N, m)
        Inputs held over each step.
    dt : float
        Step [s].

    Returns
    -------
    ndarray, shape (N,)
        Heading ``psi`` at the steps [rad], 0 at step 0.
    """
    Phi, Gam = zoh(A, G, dt)
    increments = x @ Phi[-1, :-1] + u @ Gam[-1]
    return np.concatenate(([0.0], np.cumsum(increments[:-1])))


def fine_states(A: np.ndarray, G: np.ndarray, x: np.ndarray, u: np.ndarray, dt: float,
                up: int) -> np.ndarray:
    """Plant states on the fine grid ``dt / up`` between the steps, inputs held.

    Parameters
    ----------
    A, G : ndarray, shapes (n, n) and (n, m)
        Continuous plant ``x' = A x + G u``.
    x : ndarray, shape (N, n)
        States at the steps ``t_k = k dt``.
    u : ndarray, shape (N, m)
        Inputs held over each step.
    dt : float
        Step [s].
    up : int
        Fine samples per step.

    Returns
    -------
    ndarray, shape (N * up, n)
        Row ``k * up + j`` is the state at ``t_k + j dt / up`` (row ``k * up`` is ``x[k]``).
    """
    n_steps, n = x.shape
    out = np.empty((n_steps, up, n))
    out[:, 0] = x
    for j in range(1, up):
        Phi, Gam = zoh(A, G, j * dt / up)
        out[:, j] = x @ Phi.T + u @ Gam.T
    return out.reshape(n_steps * up, n)


def record(closed_loop: ClosedLoop, gains, w: np.ndarray, remnant: np.ndarray, up: int) -> dict:
    """The noise-free record of a run at ``up`` samples per 5 ms step (steps 2-3 above).

    Parameters
    ----------
    closed_loop : ClosedLoop
        At ``dt = 5`` ms.
    gains : dict or sequence
    w, remnant : ndarray, shape (N,)
        Disturbance and remnant per step (held).
    up : int
        Record samples per step (5 for 1 kHz).

    Returns
    -------
    dict of str -> ndarray, shape (N * up,)
        ``w`` and the six lateral channels (heading kinematic for the steering plant).
    """
    loop = Loop(closed_loop=closed_loop, gains=closed_loop.rider.gain_dict(
        closed_loop.rider.gain_vector(gains)), spectral_radius=float("nan"))
    x, out = run_loop(loop, np.asarray(w, dtype=float), np.asarray(remnant, dtype=float))
    bike = closed_loop.bicycle
    A, G, _ = record_plant(bike, closed_loop.speed, closed_loop.neuromuscular)
    steering = not bike.has_heading
    u = np.column_stack([out["a"], out["T_int"], w] if steering else [out["a"], w])
    if steering:
        x = np.column_stack([x, heading_on_grid(A, G, x, u, DT)])
    fine = fine_states(A, G, x, u, DT, up)
    torque = fine[:, 4] + np.repeat(out["T_int"], up) if steering else fine[:, 5]
    return {"w": np.repeat(w, up), "phidot": fine[:, 0], "deltadot": fine[:, 1],
            "phi": fine[:, 2], "delta": fine[:, 3], "psi": fine[:, -1 if steering else 4],
            "T_delta": torque}
