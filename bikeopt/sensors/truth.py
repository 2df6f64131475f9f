"""Ground-truth bicycle trajectories for the synthetic raw logs.

A :class:`Truth` is what a synthetic experiment knows exactly: time, speed, roll, steer, heading,
their rates, the rider's steer torque and the lateral perturbation. It can be made from any
run-like object (``time``, ``speed``, ``signals`` with the lateral channels of
docs/architecture.md) with :meth:`Truth.from_run`, or simulated by :func:`demo_truth`, a seeded
perturbed bicycle used by the tests and the ``sensors synth`` command.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.linalg import expm, solve_continuous_are
from scipy.signal import butter, lfilter

from bikeopt.errors import BikeoptInputError, require_positive
from bikeopt.model import bicycle

SIGNALS = ("phi", "delta", "psi", "phidot", "deltadot", "psidot", "T_delta", "w")
"""Signals of a :class:`Truth`, besides ``time`` and ``speed``."""


@dataclass(frozen=True, eq=False)
class Truth:
    """A ground-truth trajectory.

    Attributes
    ----------
    time : ndarray, shape (N,)
        Uniformly spaced sample times [s].
    speed : ndarray, shape (N,)
        Forward speed [m/s].
    phi, delta, psi : ndarray, shape (N,)
        Roll, steer (fork) and heading [rad].
    phidot, deltadot, psidot : ndarray, shape (N,)
        Their rates [rad/s].
    T_delta : ndarray, shape (N,)
        Rider steer torque ``T_H`` at the handlebar [N m].
    w : ndarray, shape (N,)
        Lateral perturbation force at the seat post [N].
    condition : str
        ``"haptics-on"`` or ``"haptics-off"``.
    """

    time: np.ndarray
    speed: np.ndarray
    phi: np.ndarray
    delta: np.ndarray
    psi: np.ndarray
    phidot: np.ndarray
    deltadot: np.ndarray
    psidot: np.ndarray
    T_delta: np.ndarray
    w: np.ndarray
    condition: str = "haptics-on"

    def __post_init__(self):
        t = np.asarray(self.time, dtype=float)
        if t.ndim != 1 or t.size < 4:
            raise BikeoptInputError("time", t.shape, "a 1-D array of at least 4 samples", "truth")
        steps = np.diff(t)
        if not np.all(np.isfinite(t)) or np.any(steps <= 0) or np.ptp(steps) > 1e-6 * steps[0]:
            raise BikeoptInputError("time", t[:5].tolist(), "uniformly increasing samples",
                                    "truth")
        object.__setattr__(self, "time", t)
        for name in ("speed",) + SIGNALS:
            a = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), t.shape).copy()
            if not np.all(np.isfinite(a)):
                raise BikeoptInputError(name, "non-finite values", "finite samples", "truth")
            object.__setattr__(self, name, a)
        if self.condition not in ("haptics-on", "haptics-off"):
            raise BikeoptInputError("condition", self.condition,
                                    "'haptics-on' or 'haptics-off'", "truth")

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return float(self.time[1] - self.time[0])

    @classmethod
    def from_run(cls, run) -> Truth:
        """Truth from a run-like object (``time``, ``speed``, ``condition``, ``signals``).

        ``signals`` must hold ``phi, delta, psi, phidot, deltadot, T_delta, w``; the heading
        rate is the derivative of a cubic spline through ``psi`` unless ``psidot`` is given.

        Parameters
        ----------
        run : Run or object
            Anything with ``time`` [s], ``speed`` [m/s, scalar or per sample] and ``signals``
            (name -> array, SI units); ``condition`` (default ``"haptics-on"``) and
            ``run_id`` (for error messages) are optional.

        Returns
        -------
        Truth
        """
        sig = run.signals
        missing = [k for k in SIGNALS if k != "psidot" and k not in sig]
        if missing:
            raise BikeoptInputError("signals", sorted(sig), f"channels {missing} as well",
                                    f"run {getattr(run, 'run_id', '?')}")
        time = np.asarray(run.time, dtype=float)
        psidot = sig["psidot"] if "psidot" in sig else CubicSpline(time, sig["psi"])(time, 1)
        return cls(time=time, speed=np.asarray(run.speed, dtype=float), psidot=psidot,
                   condition=getattr(run, "condition", "haptics-on"),
                   **{k: sig[k] for k in SIGNALS if k != "psidot"})

    def resampled(self, rate: float) -> Truth:
        """The trajectory on a uniform grid at ``rate`` Hz.

        States and speed are interpolated by cubic splines; the perturbation ``w`` is held
        (zero-order hold, as the simulations apply it).

        Parameters
        ----------
        rate : float
            New sample rate [Hz], > 0.

        Returns
        -------
        Truth
            Starting at the same time, up to the last original sample.
        """
        rate = require_positive("rate", rate, "truth")
        t = np.arange(0.0, self.time[-1] - self.time[0] + 0.5 / rate, 1.0 / rate) + self.time[0]
        t = t[t <= self.time[-1] + 1e-9]
        values = {k: CubicSpline(self.time, getattr(self, k))(t) for k in ("speed",) + SIGNALS
                  if k != "w"}
        # The perturbation is held over each sample, as the simulations apply it.
        index = np.clip(np.floor((t - self.time[0]) / self.dt + 1e-9).astype(int), 0,
                        self.time.size - 1)
        values["w"] = self.w[index]
        return Truth(time=t, condition=self.condition, **values)

    def derivatives(self):
        """``(speed_rate, phiddot, psiddot)`` from cubic splines through the rates, shape (N,)."""
        return tuple(CubicSpline(self.time, getattr(self, k))(self.time, 1)
                     for k in ("speed", "phidot", "psidot"))

    def shifted(self, lead_in: float) -> Truth:
        """Prepend ``lead_in`` seconds of steady straight running.

        During the lead-in the rates, the torque and the perturbation are zero and the angles
        and the speed hold their first values; the time axis then starts at 0.

        Parameters
        ----------
        lead_in : float
            Length of the lead-in [s], rounded to whole samples.

        Returns
        -------
        Truth
            ``self`` if the lead-in rounds to no sample.
        """
        n = int(round(lead_in / self.dt))
        if n == 0:
            return self
        t = np.concatenate([self.time[0] - self.dt * np.arange(n, 0, -1), self.time])

        def pad(a, value=0.0):
            return np.concatenate([np.full(n, value), a])

        values = {k: pad(getattr(self, k)) for k in SIGNALS}
        values["psi"] = pad(self.psi, self.psi[0])
        values["phi"] = pad(self.phi, self.phi[0])
        values["delta"] = pad(self.delta, self.delta[0])
        return Truth(time=t - t[0], speed=pad(self.speed, self.speed[0]),
                     condition=self.condition, **values)


def demo_truth(seed: int = 0, duration: float = 30.0, speed: float = 4.5,
               condition: str = "haptics-on", rate: float = 1000.0) -> Truth:
    """A seeded perturbed ride of the steer-by-wire bicycle (Table 3.6 matrices).

    The rider is a linear-quadratic regulator on ``[phi', delta', phi, delta, psi]`` (weights
    5, 0.1, 300, 5, 30; torque weight 0.3) plus a remnant torque (white noise low-passed at
    3 Hz, about 0.65 N m RMS); lateral pulls of 80-160 N lasting 0.3 s arrive every 3-4 s.
    Roll then reaches 2-3 deg and steer 5-16 deg (more at low speed), most of the power between
    0.3 and 3 Hz. The first second is unperturbed.

    Parameters
    ----------
    seed : int
        Seed of the random pulse times, signs, amplitudes and remnant.
    duration : float
        Length [s].
    speed : float
        Constant forward speed [m/s].
    condition : {"haptics-on", "haptics-off"}
    rate : float
        Sample rate [Hz].

    Returns
    -------
    Truth
    """
    duration = require_positive("duration", duration, "demo truth")
    rate = require_positive("rate", rate, "demo truth")
    haptics = {"haptics-on": "on", "haptics-off": "off"}.get(condition)
    if haptics is None:
        raise BikeoptInputError("condition", condition, "'haptics-on' or 'haptics-off'")
    bike = bicycle.steer_by_wire(haptics)
    A, B, H = bike.state_space(speed, heading=True)
    Q = np.diag([5.0, 0.1, 300.0, 5.0, 30.0])
    R = np.array([[0.3]])
    K = np.linalg.solve(R, B.T @ solve_continuous_are(A, B, Q, R))[0]
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    n = int(round(duration * rate)) + 1
    w = np.zeros(n)
    t0 = 1.0 + rng.uniform(0.0, 1.0)
    while t0 + 0.3 < duration:
        k = int(t0 * rate)
        w[k:k + int(0.3 * rate)] = rng.choice([-1.0, 1.0]) * rng.uniform(80.0, 160.0)
        t0 += rng.uniform(3.0, 4.0)
    b, a = butter(2, 3.0, fs=rate)
    remnant = 8.0 * lfilter(b, a, rng.normal(size=n))
    remnant[: int(rate)] = 0.0
    # Exact zero-order-hold discretization of the closed loop with inputs [w, remnant].
    F = np.zeros((7, 7))
    F[:5, :5] = A - B @ K[None, :]
    F[:5, 5] = H[:, 0]
    F[:5, 6] = B[:, 0]
    E = expm(F * dt)
    Ad, Hd, Bd = E[:5, :5], E[:5, 5], E[:5, 6]
    X = np.empty((n, 5))
    x = np.zeros(5)
    for k in range(n):
        X[k] = x
        x = Ad @ x + Hd * w[k] + Bd * remnant[k]
    torque = remnant - X @ K
    psidot = X @ A[4]
    return Truth(time=np.arange(n) * dt, speed=np.full(n, float(speed)), phi=X[:, 2],
                 delta=X[:, 3], psi=X[:, 4], phidot=X[:, 0], deltadot=X[:, 1], psidot=psidot,
                 T_delta=torque, w=w, condition=condition)
