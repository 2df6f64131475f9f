"""The 25 benchmark parameters of the Whipple-Carvallo bicycle (Meijaard et al. 2007).

Meijaard, Papadopoulos, Ruina and Schwab (2007), "Linearized dynamics equations for the balance
and steer of a bicycle: a benchmark and review", Proc. R. Soc. A 463:1955-1982,
doi:10.1098/rspa.2007.1857, Table 1. Gravity and forward speed are not part of the set: they are
arguments of the functions that need them.

Extra rigid bodies (a rider, the battery rack of thesis Table 3.5) are merged into the rear frame
with :func:`merge_into_rear_frame` by the parallel-axis theorem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from bikeopt.errors import BikeoptInputError, require_finite
from bikeopt.thesis.published import TABLE_3_5


def _p(unit: str, doc: str):
    return field(metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class BenchmarkParameters:
    """The 25 parameters of the benchmark bicycle, SI units (Meijaard 2007, Table 1).

    Coordinates follow Meijaard 2007: origin at the rear contact point, x forward, z down, so a
    centre of mass above the ground has a negative z. Inertia tensors are about each body's centre
    of mass in the x-y-z frame; ``I?xz`` is the tensor element (minus the product of inertia).
    Every field also carries its unit and description in ``dataclasses.fields(...)[i].metadata``
    (:meth:`units`).

    Attributes
    ----------
    w, c : float
        Wheelbase and trail [m].
    lam : float
        Steer axis tilt, ``pi/2`` minus the head angle [rad].
    rR, mR : float
        Rear wheel radius [m] and mass [kg].
    IRxx, IRyy : float
        Rear wheel moments of inertia about a diameter and about its axle [kg m^2].
    xB, zB, mB : float
        Rear body (rear frame and rider) centre of mass x, z [m] (z negative above the ground)
        and mass [kg].
    IBxx, IByy, IBzz, IBxz : float
        Rear body inertia tensor elements about its centre of mass [kg m^2].
    xH, zH, mH : float
        Front frame (fork and handlebar) centre of mass x, z [m] and mass [kg].
    IHxx, IHyy, IHzz, IHxz : float
        Front frame inertia tensor elements about its centre of mass [kg m^2].
    rF, mF : float
        Front wheel radius [m] and mass [kg].
    IFxx, IFyy : float
        Front wheel moments of inertia about a diameter and about its axle [kg m^2].
    name : str
        Label used in error messages; not compared by ``==``.
    """

    w: float = _p("m", "wheelbase")
    c: float = _p("m", "trail")
    lam: float = _p("rad", "steer axis tilt (pi/2 - head angle)")
    rR: float = _p("m", "rear wheel radius")
    mR: float = _p("kg", "rear wheel mass")
    IRxx: float = _p("kg m^2", "rear wheel moment of inertia about a diameter")
    IRyy: float = _p("kg m^2", "rear wheel moment of inertia about its axle")
    xB: float = _p("m", "rear body centre of mass, x")
    zB: float = _p("m", "rear body centre of mass, z (negative above ground)")
    mB: float = _p("kg", "rear body mass")
    IBxx: float = _p("kg m^2", "rear body inertia, xx")
    IByy: float = _p("kg m^2", "rear body inertia, yy")
    IBzz: float = _p("kg m^2", "rear body inertia, zz")
    IBxz: float = _p("kg m^2", "rear body inertia, xz tensor element")
    xH: float = _p("m", "front frame centre of mass, x")
    zH: float = _p("m", "front frame centre of mass, z (negative above ground)")
    mH: float = _p("kg", "front frame mass")
    IHxx: float = _p("kg m^2", "front frame inertia, xx")
    IHyy: float = _p("kg m^2", "front frame inertia, yy")
    IHzz: float = _p("kg m^2", "front frame inertia, zz")
    IHxz: float = _p("kg m^2", "front frame inertia, xz tensor element")
    rF: float = _p("m", "front wheel radius")
    mF: float = _p("kg", "front wheel mass")
    IFxx: float = _p("kg m^2", "front wheel moment of inertia about a diameter")
    IFyy: float = _p("kg m^2", "front wheel moment of inertia about its axle")
    name: str = field(default="custom", compare=False, metadata={"unit": "", "doc": "label"})

    def __post_init__(self):
        validate(self)

    def as_dict(self) -> dict[str, float]:
        """The 25 numeric parameters as a plain dict (names as in Meijaard 2007)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "name"}

    @classmethod
    def units(cls) -> dict[str, str]:
        """Unit of every parameter, keyed by name."""
        return {f.name: f.metadata["unit"] for f in fields(cls) if f.name != "name"}


def meijaard2007() -> BenchmarkParameters:
    """The benchmark bicycle of Meijaard et al. (2007), Table 1."""
    return BenchmarkParameters(
        w=1.02, c=0.08, lam=math.pi / 10.0,
        rR=0.3, mR=2.0, IRxx=0.0603, IRyy=0.12,
        xB=0.3, zB=-0.9, mB=85.0, IBxx=9.2, IByy=11.0, IBzz=2.8, IBxz=2.4,
        xH=0.9, zH=-0.7, mH=4.0, IHxx=0.05892, IHyy=0.06, IHzz=0.00708, IHxz=-0.00756,
        rF=0.35, mF=3.0, IFxx=0.1405, IFyy=0.28,
        name="Meijaard 2007 benchmark",
    )


def steer_by_wire_table35() -> BenchmarkParameters:
    """The Whipple parameters of the steer-by-wire bicycle from thesis Table 3.5.

    Without the battery rack; merge :func:`battery_rack_table35` to add it. These parameters do
    NOT reproduce the matrices of thesis Table 3.6 (they give M[0,0] of about 50, not 129.56), so
    the steer-by-wire presets in :mod:`bikeopt.model.bicycle` are defined by the printed matrices.

    One value differs from the print: Table 3.5 gives ``IFyy = 0.195`` kg m^2 with
    ``IFxx = 0.096``, which breaks the triangle inequality of a wheel (``IFyy <= 2 IFxx``), so
    ``IFyy`` is set to the thin-ring limit ``2 IFxx = 0.192``. The printed wheel "radius" of
    0.6858 m (27 in) is probably the diameter; it is kept as printed.
    """
    return BenchmarkParameters(**{**TABLE_3_5, "IFyy": 2 * TABLE_3_5["IFxx"]},
                               name="steer-by-wire, thesis Table 3.5")


@dataclass(frozen=True)
class RigidBody:
    """An extra rigid body rigidly attached to the rear frame (a rider, a battery rack).

    Attributes
    ----------
    mass : float
        Mass [kg].
    x, z : float
        Centre of mass in the benchmark frame [m] (z negative above the ground).
    Ixx, Iyy, Izz, Ixz : float
        Inertia tensor elements about the body's own centre of mass [kg m^2].
    name : str
        Label used in error messages.
    """

    mass: float
    x: float
    z: float
    Ixx: float
    Iyy: float
    Izz: float
    Ixz: float
    name: str = "body"

    def __post_init__(self):
        where = f"rigid body {self.name!r}"
        for name in ("mass", "x", "z", "Ixx", "Iyy", "Izz", "Ixz"):
            require_finite(name, getattr(self, name), where)
        if self.mass <= 0:
            raise BikeoptInputError("mass", self.mass, "a mass > 0 kg", where)
        # A point mass or a thin rod (a zero principal moment) is a valid extra body.
        _check_tensor(("Ixx", "Iyy", "Izz", "Ixz"), self.Ixx, self.Iyy, self.Izz, self.Ixz, where,
                      semidefinite=True)


def battery_rack_table35() -> RigidBody:
    """The battery rack of thesis Table 3.5 (4 kg at x = 0.4 m, z = -0.55 m)."""
    return RigidBody(mass=4.0, x=0.4, z=-0.55, Ixx=0.02, Iyy=0.04, Izz=0.02, Ixz=-0.02,
                     name="battery rack (Table 3.5)")


def merge_into_rear_frame(params: BenchmarkParameters, *bodies: RigidBody) -> BenchmarkParameters:
    """Merge extra rigid bodies into the rear frame B by the parallel-axis theorem.

    The combined mass is the sum, the combined centre of mass the mass-weighted mean, and each
    inertia tensor is shifted to the combined centre of mass: for a body at offset ``(dx, dz)``,
    ``Ixx += m dz^2``, ``Iyy += m (dx^2 + dz^2)``, ``Izz += m dx^2`` and ``Ixz -= m dx dz``.

    Parameters
    ----------
    params : BenchmarkParameters
        The bicycle.
    *bodies : RigidBody
        Bodies to add to the rear frame.

    Returns
    -------
    BenchmarkParameters
        A new parameter set with the merged rear frame.
    """
    parts = [(params.mB, params.xB, params.zB, params.IBxx, params.IByy, params.IBzz,
              params.IBxz)]
    parts += [(b.mass, b.x, b.z, b.Ixx, b.Iyy, b.Izz, b.Ixz) for b in bodies]
    mass = sum(p[0] for p in parts)
    x = sum(p[0] * p[1] for p in parts) / mass
    z = sum(p[0] * p[2] for p in parts) / mass
    Ixx = Iyy = Izz = Ixz = 0.0
    for m, xi, zi, ixx, iyy, izz, ixz in parts:
        dx, dz = xi - x, zi - z
        Ixx += ixx + m * dz**2
        Iyy += iyy + m * (dx**2 + dz**2)
        Izz += izz + m * dx**2
        Ixz += ixz - m * dx * dz
    names = " + ".join(b.name for b in bodies)
    return replace(params, mB=mass, xB=x, zB=z, IBxx=Ixx, IByy=Iyy, IBzz=Izz, IBxz=Ixz,
                   name=f"{params.name} + {names}" if bodies else params.name)


def _check_tensor(names, Ixx, Iyy, Izz, Ixz, where, semidefinite=False):
    """Positive (semi)definite and triangle inequality on the principal moments."""
    tensor = np.array([[Ixx, 0.0, Ixz], [0.0, Iyy, 0.0], [Ixz, 0.0, Izz]])
    principal = np.linalg.eigvalsh(tensor)
    label = "/".join(names)
    values = dict(zip(names, (Ixx, Iyy, Izz, Ixz), strict=True))
    floor = -1e-12 * abs(principal).max() if semidefinite else 0.0
    if principal[0] <= floor:
        kind = "semidefinite" if semidefinite else "definite"
        raise BikeoptInputError(
            label, values, f"a positive {kind} inertia tensor (principal moments "
            f"{np.round(principal, 6).tolist()})", where)
    tol = 1e-12 * principal.sum()
    for i in range(3):
        others = principal.sum() - principal[i]
        if principal[i] > others + tol:
            raise BikeoptInputError(
                label, values, "principal moments obeying the triangle inequality "
                f"(each <= sum of the other two; got {np.round(principal, 6).tolist()})", where)


def validate(p: BenchmarkParameters) -> None:
    """Check a parameter set, raising :class:`BikeoptInputError` on the first bad value.

    Rules: every value finite; masses, wheel radii, wheelbase and wheel inertias positive;
    steer-axis tilt in (-pi/2, pi/2); body inertia tensors positive definite and obeying the
    triangle inequality (wheels are axisymmetric: ``I?yy <= 2 I?xx``).

    Parameters
    ----------
    p : BenchmarkParameters
        The parameter set to check (its ``name`` is the context of the error message).

    Raises
    ------
    BikeoptInputError
        Naming the first parameter that breaks a rule, its value and the rule.
    """
    where = f"bicycle parameters {p.name!r}"
    for f in fields(p):
        if f.name != "name":
            require_finite(f.name, getattr(p, f.name), where)
    for name in ("w", "rR", "rF"):
        if getattr(p, name) <= 0:
            raise BikeoptInputError(name, getattr(p, name), "a length > 0 m", where)
    for name in ("mR", "mB", "mH", "mF"):
        if getattr(p, name) <= 0:
            raise BikeoptInputError(name, getattr(p, name), "a mass > 0 kg", where)
    if not -math.pi / 2 < p.lam < math.pi / 2:
        raise BikeoptInputError("lam", p.lam, "a steer axis tilt in (-pi/2, pi/2) rad", where)
    for wheel in ("R", "F"):
        ixx, iyy = getattr(p, f"I{wheel}xx"), getattr(p, f"I{wheel}yy")
        for name, value in ((f"I{wheel}xx", ixx), (f"I{wheel}yy", iyy)):
            if value <= 0:
                raise BikeoptInputError(name, value, "a wheel inertia > 0 kg m^2", where)
        if iyy > 2.0 * ixx * (1 + 1e-12):
            raise BikeoptInputError(
                f"I{wheel}yy", iyy, f"at most 2 I{wheel}xx = {2 * ixx} kg m^2 (triangle "
                "inequality for an axisymmetric wheel)", where)
    for body in ("B", "H"):
        names = tuple(f"I{body}{a}" for a in ("xx", "yy", "zz", "xz"))
        _check_tensor(names, *(getattr(p, n) for n in names), where)
