"""The linearized Whipple-Carvallo bicycle (thesis eq. 3.1-3.9).

``M q'' + v C1 q' + (g K0 + v^2 K2) q = f`` with ``q = [phi, delta]`` (roll, steer; rad) and
``f = [T_phi, T_delta]`` (N m). The canonical matrices come from the 25 benchmark parameters by
the formulas of Meijaard et al. (2007), appendix A, or, for the steer-by-wire bicycle, from the
matrices printed in thesis Table 3.6 (its Table 3.5 parameters do not reproduce them; see
docs/conventions.md and docs/decisions.md).

State-space forms use the state ``x = [phi', delta', phi, delta]`` (4 states) or, with heading
(eq. 3.3), ``x = [phi', delta', phi, delta, psi]`` (5 states).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from bikeopt.errors import BikeoptInputError, require_finite
from bikeopt.model.parameters import BenchmarkParameters, meijaard2007
from bikeopt.thesis.published import TABLE_3_6

GRAVITY = 9.81
"""Gravitational acceleration [m/s^2] used throughout (docs/conventions.md)."""


def canonical_matrices(p: BenchmarkParameters):
    """Canonical matrices of Meijaard et al. (2007), eq. (A 1)-(A 23).

    Parameters
    ----------
    p : BenchmarkParameters
        The 25 benchmark parameters.

    Returns
    -------
    M, C1, K0, K2 : ndarray, shape (2, 2)
        Mass [kg m^2 or kg m], speed-proportional damping, gravity-proportional stiffness and
        speed-squared-proportional stiffness matrices. ``K0`` excludes ``g``.
    """
    sl, cl = math.sin(p.lam), math.cos(p.lam)
    mT = p.mR + p.mB + p.mH + p.mF
    xT = (p.xB * p.mB + p.xH * p.mH + p.w * p.mF) / mT
    zT = (-p.rR * p.mR + p.zB * p.mB + p.zH * p.mH - p.rF * p.mF) / mT
    ITxx = (p.IRxx + p.IBxx + p.IHxx + p.IFxx + p.mR * p.rR**2 + p.mB * p.zB**2
            + p.mH * p.zH**2 + p.mF * p.rF**2)
    ITxz = p.IBxz + p.IHxz - p.mB * p.xB * p.zB - p.mH * p.xH * p.zH + p.mF * p.w * p.rF
    ITzz = (p.IRxx + p.IBzz + p.IHzz + p.IFxx + p.mB * p.xB**2 + p.mH * p.xH**2
            + p.mF * p.w**2)
    mA = p.mH + p.mF
    xA = (p.xH * p.mH + p.w * p.mF) / mA
    zA = (p.zH * p.mH - p.rF * p.mF) / mA
    IAxx = p.IHxx + p.IFxx + p.mH * (p.zH - zA) ** 2 + p.mF * (p.rF + zA) ** 2
    IAxz = p.IHxz - p.mH * (p.xH - xA) * (p.zH - zA) + p.mF * (p.w - xA) * (p.rF + zA)
    IAzz = p.IHzz + p.IFxx + p.mH * (p.xH - xA) ** 2 + p.mF * (p.w - xA) ** 2
    uA = (xA - p.w - p.c) * cl - zA * sl
    IAll = mA * uA**2 + IAxx * sl**2 + 2 * IAxz * sl * cl + IAzz * cl**2
    IAlx = -mA * uA * zA + IAxx * sl + IAxz * cl
    IAlz = mA * uA * xA + IAxz * sl + IAzz * cl
    mu = p.c / p.w * cl
    SR, SF = p.IRyy / p.rR, p.IFyy / p.rF
    ST = SR + SF
    SA = mA * uA + mu * mT * xT
    M12 = IAlx + mu * ITxz
    M = np.array([[ITxx, M12], [M12, IAll + 2 * mu * IAlz + mu**2 * ITzz]])
    K0 = np.array([[mT * zT, -SA], [-SA, -SA * sl]])
    K2 = np.array([[0.0, (ST - mT * zT) / p.w * cl], [0.0, (SA + SF * sl) / p.w * cl]])
    C1 = np.array([
        [0.0, mu * ST + SF * cl + ITxz / p.w * cl - mu * mT * zT],
        [-(mu * ST + SF * cl), IAlz / p.w * cl + mu * (SA + ITzz / p.w * cl)],
    ])
    return M, C1, K0, K2


def _frozen(a) -> tuple:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(a, dtype=float))


@dataclass(frozen=True)
class BicycleModel:
    """A linear bicycle: canonical matrices plus the geometry needed for heading and disturbance.

    Attributes
    ----------
    name : str
        Label (preset name).
    M, C1, K0, K2 : tuple of tuple of float, shape (2, 2)
        Canonical matrices of eq. 3.1 (``K0`` without ``g``); kept as tuples so the model is
        hashable and frozen. Use :attr:`matrices` for NumPy arrays.
    wheelbase : float
        ``w`` [m], for heading (eq. 3.3).
    trail : float
        ``c`` [m], for heading.
    steer_axis_tilt : float
        ``lambda`` [rad], for heading.
    l_g : float
        Height of the lateral force above the ground [m]: roll torque per newton (eq. 3.9).
    c_s : float
        Steer torque per unit disturbance [m] (eq. 3.9); for a steer-torque perturbation,
        ``l_g = 0`` and ``c_s = 1`` so ``w`` is itself a steer torque [N m].
    has_heading : bool
        Whether the model is used with the heading state.
    disturbance_unit : str
        Unit of the disturbance ``w``: ``"N"`` (lateral force) or ``"N m"`` (steer torque).
    g : float
        Gravitational acceleration [m/s^2] multiplying ``K0`` (default :data:`GRAVITY`).
    """

    name: str
    M: tuple
    C1: tuple
    K0: tuple
    K2: tuple
    wheelbase: float
    trail: float
    steer_axis_tilt: float
    l_g: float = 0.0
    c_s: float = 0.0
    has_heading: bool = True
    disturbance_unit: str = "N"
    g: float = field(default=GRAVITY)

    def __post_init__(self):
        where = f"bicycle {self.name!r}"
        for label in ("M", "C1", "K0", "K2"):
            a = np.asarray(getattr(self, label), dtype=float)
            if a.shape != (2, 2):
                raise BikeoptInputError(label, getattr(self, label), "a 2x2 matrix", where)
            if not np.all(np.isfinite(a)):
                raise BikeoptInputError(label, a.tolist(), "finite entries", where)
            object.__setattr__(self, label, _frozen(a))
        for label in ("wheelbase", "trail", "steer_axis_tilt", "l_g", "c_s", "g"):
            require_finite(label, getattr(self, label), where)
        if self.wheelbase <= 0:
            raise BikeoptInputError("wheelbase", self.wheelbase, "a length > 0 m", where)
        if abs(np.linalg.det(np.asarray(self.M))) < 1e-12:
            raise BikeoptInputError("M", self.M, "an invertible mass matrix", where)

    @property
    def matrices(self):
        """``(M, C1, K0, K2)`` as NumPy arrays, shape (2, 2) each."""
        return tuple(np.array(getattr(self, k)) for k in ("M", "C1", "K0", "K2"))

    def to_dict(self) -> dict:
        """Every field, JSON-ready (matrices as nested lists).

        Returns
        -------
        dict
        """
        data = asdict(self)
        for label in ("M", "C1", "K0", "K2"):
            data[label] = [list(row) for row in data[label]]
        return data

    @classmethod
    def from_dict(cls, data: dict) -> BicycleModel:
        """The inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : dict

        Returns
        -------
        BicycleModel
        """
        return cls(**data)

    def with_changes(self, **changes) -> BicycleModel:
        """A copy with some fields replaced (matrices may be given as arrays).

        Parameters
        ----------
        **changes
            Field names of :class:`BicycleModel` and their new values; the copy is validated
            like a new model.

        Returns
        -------
        BicycleModel
        """
        return replace(self, **changes)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Ordered state names of :meth:`state_space`."""
        base = ("phidot", "deltadot", "phi", "delta")
        return base + ("psi",) if self.has_heading else base

    @property
    def state_units(self) -> tuple[str, ...]:
        """Units of :attr:`state_names`."""
        base = ("rad/s", "rad/s", "rad", "rad")
        return base + ("rad",) if self.has_heading else base

    def state_space(self, speed: float, heading: bool | None = None):
        """Continuous state-space form at a forward speed (eq. 3.5-3.9).

        Parameters
        ----------
        speed : float
            Forward speed ``v`` [m/s].
        heading : bool, optional
            Include heading ``psi`` (5 states); default :attr:`has_heading`.

        Returns
        -------
        A : ndarray, shape (n, n)
            State matrix for ``x = [phi', delta', phi, delta(, psi)]``.
        B : ndarray, shape (n, 1)
            Steer-torque input ``T_delta`` [N m].
        H : ndarray, shape (n, 1)
            Disturbance input ``w`` (generalized force ``[l_g, c_s] w``).
        """
        v = require_finite("speed", speed, f"bicycle {self.name!r}")
        heading = self.has_heading if heading is None else heading
        M, C1, K0, K2 = self.matrices
        Minv = np.linalg.inv(M)
        n = 5 if heading else 4
        A = np.zeros((n, n))
        A[0:2, 0:2] = -Minv @ (v * C1)
        A[0:2, 2:4] = -Minv @ (self.g * K0 + v**2 * K2)
        A[2:4, 0:2] = np.eye(2)
        if heading:
            cl = math.cos(self.steer_axis_tilt)
            A[4, 1] = self.trail * cl / self.wheelbase
            A[4, 3] = v * cl / self.wheelbase
        B = np.zeros((n, 1))
        B[0:2, 0] = Minv[:, 1]
        H = np.zeros((n, 1))
        H[0:2, 0] = Minv @ np.array([self.l_g, self.c_s])
        return A, B, H

    def eigenvalues(self, speed: float) -> np.ndarray:
        """Eigenvalues [1/s] of the 4-state roll/steer dynamics at ``speed`` (eq. 3.2).

        Parameters
        ----------
        speed : float
            Forward speed ``v`` [m/s].

        Returns
        -------
        ndarray of complex, shape (4,)
            Eigenvalues of ``A`` of :meth:`state_space` without heading, in NumPy's order.
        """
        A, _, _ = self.state_space(speed, heading=False)
        return np.linalg.eigvals(A)


def from_parameters(params: BenchmarkParameters, *, l_g: float = 0.0, c_s: float = 0.0,
                    name: str | None = None, has_heading: bool = True) -> BicycleModel:
    """Build a :class:`BicycleModel` from the 25 benchmark parameters.

    Parameters
    ----------
    params : BenchmarkParameters
        The benchmark parameters; their canonical matrices come from
        :func:`canonical_matrices`, the heading geometry from ``w``, ``c`` and ``lam``.
    l_g : float
        Height of the lateral force above the ground [m] (roll torque per newton, eq. 3.9).
    c_s : float
        Steer torque per unit disturbance [m] (eq. 3.9).
    name : str, optional
        Label of the model; default ``params.name``.
    has_heading : bool
        Whether the model is used with the heading state.

    Returns
    -------
    BicycleModel
    """
    M, C1, K0, K2 = canonical_matrices(params)
    return BicycleModel(name=name or params.name, M=M, C1=C1, K0=K0, K2=K2,
                        wheelbase=params.w, trail=params.c, steer_axis_tilt=params.lam,
                        l_g=l_g, c_s=c_s, has_heading=has_heading)


def benchmark() -> BicycleModel:
    """The Meijaard 2007 benchmark bicycle (no disturbance input)."""
    return from_parameters(meijaard2007(), name="benchmark")


_SBW_GEOMETRY = dict(wheelbase=1.03, trail=0.0665, steer_axis_tilt=math.pi / 10.0)


def steer_by_wire(haptics: str = "on") -> BicycleModel:
    """The steer-by-wire bicycle of thesis Table 3.6 under lateral perturbation at the seat post.

    Parameters
    ----------
    haptics : {"on", "off"}
        ``"on"``: normal bicycle dynamics, ``c_s = 0.014408``. ``"off"``: the decoupled
        handlebar of eq. 3.4 (steer row reduced to the handlebar inertia 0.096 kg m^2),
        ``c_s = 0``. Both have ``l_g = 0.84`` m and heading geometry ``w = 1.03`` m,
        ``c = 0.0665`` m, ``lambda = pi/10``.

    Returns
    -------
    BicycleModel
    """
    if haptics in ("on", "off"):
        table = TABLE_3_6[f"haptics-{haptics}"]
        return BicycleModel(name=f"steer-by-wire (haptics {haptics})", M=table["M"],
                            C1=table["C1"], K0=table["K0"], K2=table["K2"], l_g=table["l_g"],
                            c_s=table["c_s"], **_SBW_GEOMETRY)
    raise BikeoptInputError("haptics", haptics, "'on' or 'off'")


def steering_perturbation() -> BicycleModel:
    """The chapter-4 variant: steer-torque perturbation on the haptics-on steer-by-wire bicycle.

    ``M[1,1] += 0.21`` kg m^2 for the passive rider's arms (thesis 4.1.2, Schwab et al.),
    ``l_g = 0``, ``c_s = 1`` so the disturbance is a steer torque [N m], and no heading state.
    """
    base = steer_by_wire("on")
    M = np.array(base.M)
    M[1, 1] += 0.21
    return replace(base, name="steer-by-wire, steering perturbation", M=_frozen(M), l_g=0.0,
                   c_s=1.0, has_heading=False, disturbance_unit="N m")


PLANTS = ("haptics-on", "haptics-off", "steering")
"""Experimental conditions with a plant of their own: the steer-by-wire bicycle under lateral
perturbation with haptics on or off, and the chapter-4 steering perturbation."""


def plant(condition: str) -> BicycleModel:
    """The bicycle of an experimental condition (one of :data:`PLANTS`).

    Parameters
    ----------
    condition : {"haptics-on", "haptics-off", "steering"}

    Returns
    -------
    BicycleModel
    """
    if condition == "steering":
        return steering_perturbation()
    if condition in ("haptics-on", "haptics-off"):
        return steer_by_wire(condition.split("-")[1])
    raise BikeoptInputError("condition", condition, f"one of {PLANTS}")


def learned(condition: str) -> BicycleModel:
    """The bicycle a rider's internal model knows in an experimental condition.

    The haptics-on steer-by-wire bicycle for both lateral conditions (the rider does not
    re-learn the haptics-off bicycle, thesis 3.3.3); the plant itself otherwise.

    Parameters
    ----------
    condition : {"haptics-on", "haptics-off", "steering"}

    Returns
    -------
    BicycleModel
    """
    return plant("haptics-on" if condition == "haptics-off" else condition)


PRESETS = {
    "benchmark": lambda haptics="on": benchmark(),
    "steer-by-wire": steer_by_wire,
    "steering-perturbation": lambda haptics="on": steering_perturbation(),
}
"""Named bicycles for the CLI: name -> factory taking ``haptics``."""


def preset(name: str, haptics: str = "on") -> BicycleModel:
    """Look up a preset by name (see :data:`PRESETS`).

    Parameters
    ----------
    name : {"benchmark", "steer-by-wire", "steering-perturbation"}
        Key of :data:`PRESETS`.
    haptics : {"on", "off"}
        Handlebar haptics of the steer-by-wire bicycle (:func:`steer_by_wire`); the other
        presets ignore it.

    Returns
    -------
    BicycleModel

    Raises
    ------
    BikeoptInputError
        For an unknown name or a ``haptics`` other than ``"on"`` / ``"off"``.
    """
    if name not in PRESETS:
        raise BikeoptInputError("bicycle", name, f"one of {sorted(PRESETS)}")
    if haptics not in ("on", "off"):
        raise BikeoptInputError("haptics", haptics, "'on' or 'off'")
    return PRESETS[name](haptics)
