"""Identification problems: everything needed to reproduce a gray-box fit, as objects.

An :class:`IdentificationProblem` states the method of a fit the way a method section does:
the plant (a :class:`~bikeopt.model.bicycle.BicycleModel` at a speed), the neuromuscular
filter, the rider model (its delays, internal model, removed pathways, bounds and start boxes),
the data (an experiment of :mod:`bikeopt.estimation.experiment`) and the cost as explicit terms
labelled with their equation. How to solve it (starts, seed, tolerances, IPOPT options) is a
separate :class:`~bikeopt.estimation.settings.FitSettings`, passed to
:func:`~bikeopt.estimation.fit.fit`. Problems are frozen, picklable (they travel to worker
processes) and round-trip through :meth:`IdentificationProblem.to_dict` /
:meth:`IdentificationProblem.from_dict` (results keep the problem they came from).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

from bikeopt.errors import BikeoptInputError, require_positive
from bikeopt.estimation.cost import CostTerm, GrayBoxCost
from bikeopt.estimation.experiment import (
    Experiment,
    MeasuredSignals,
    NonparametricOutputs,
    experiment_from_dict,
)
from bikeopt.estimation.expressions import parse_expression, symbols_of
from bikeopt.estimation.given import GivenRuns
from bikeopt.estimation.structural import StructuralCost
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model.bicycle import BicycleModel
from bikeopt.model.neuromuscular import NeuromuscularParameters, schwab2013
from bikeopt.model.ridermodel import RiderModel

ESTIMATORS = {
    "thesis": "effort-regularised output error on the non-parametric outputs "
              "(thesis eq. 3.12 / 4.1)",
    "oe-nonparametric": "output error on the non-parametric outputs, no effort term",
    "oe-measured": "output error on the measured signals of the rider's runs, no effort term",
}
"""The estimators bikeopt offers side by side (docs/estimators.md): name -> description."""

TARGET_CHANNELS = ("phi", "delta", "psi", "T_delta")
"""Outputs loaded as targets: the fitted ones and those only reported as VAFs."""

SPEED_RANGE = (0.5, 15.0)
"""Speeds a problem may have [m/s]: the linear Whipple-Carvallo model describes upright
rolling; the thesis's experiments span 2.5-5.7 m/s."""


@dataclass(frozen=True)
class IdentificationProblem:
    """A gray-box identification problem.

    Attributes
    ----------
    name : str
        Label, e.g. ``vdrop/haptics-on/2.8`` (also the file name of its result).
    plant : BicycleModel
        The bicycle the rider controls (for example the haptics-off steer-by-wire bicycle).
    speed : float
        Forward speed [m/s].
    rider : RiderModel
        Rider model: gains (free and fixed: a removed pathway is a gain fixed at 0), sensory
        delays, internal model of its predictor, bounds and start boxes.
    cost : tuple of CostTerm
        The cost's terms, weights and scales, each labelled with its equation.
    data : Experiment or GivenRuns
        What is fitted.
    neuromuscular : NeuromuscularParameters
        The activation filter of eq. 3.10-3.11.
    dt : float
        Time step of the loop and of the fitted data [s].
    condition : str
        Label of the model condition (tables group by it), e.g. ``no-torque-feedback``.
    description : str
        What the problem is, for reports.
    published : tuple of (str, float)
        Published estimates to compare with (gain, value), e.g. from thesis Table 3.4.
    quantities : tuple of (str, str, str)
        Functions of the parameters to report with estimates and intervals besides those the
        fit finds itself, as ``(name, expression, unit)``: e.g. ``("K_phi/K_delta",
        "K_phi / K_delta", "-")``; expressions in the names of the free, held and fixed
        parameters (:func:`bikeopt.estimation.expressions.parse_expression`).
    """

    name: str
    plant: BicycleModel
    speed: float
    rider: RiderModel
    cost: tuple
    data: object
    neuromuscular: NeuromuscularParameters = field(default_factory=schwab2013)
    dt: float = 0.005
    condition: str = ""
    description: str = ""
    published: tuple = ()
    quantities: tuple = ()

    def __post_init__(self):
        where = f"problem {self.name!r}" if isinstance(self.name, str) else "problem"
        if not isinstance(self.name, str) or not self.name.strip():
            raise BikeoptInputError("name", self.name, "a non-empty label", "problem")
        for label, cls in (("plant", BicycleModel), ("rider", RiderModel),
                           ("neuromuscular", NeuromuscularParameters)):
            if not isinstance(getattr(self, label), cls):
                raise BikeoptInputError(label, type(getattr(self, label)).__name__,
                                        f"a {cls.__name__}", where)
        if not isinstance(self.data, (Experiment, GivenRuns)):
            raise BikeoptInputError("data", type(self.data).__name__, "an experiment "
                                    "(NonparametricOutputs, MeasuredSignals or GivenRuns)", where)
        speed = require_positive("speed", self.speed, where)
        if not SPEED_RANGE[0] <= speed <= SPEED_RANGE[1]:
            raise BikeoptInputError("speed", self.speed, f"a speed in [{SPEED_RANGE[0]:g}, "
                                    f"{SPEED_RANGE[1]:g}] m/s", where)
        require_positive("dt", self.dt, where)
        cost = tuple(self.cost)
        if not cost or not all(isinstance(t, CostTerm) for t in cost):
            raise BikeoptInputError("cost", self.cost, "one or more CostTerm", where)
        if not any(t.kind == "fit" and t.weight > 0 for t in cost):
            raise BikeoptInputError("cost", [t.describe() for t in cost], "at least one fit "
                                    "term with a weight > 0", where)
        if not self.rider.free_gains:
            raise BikeoptInputError("rider", f"{self.rider.kind} with every gain fixed",
                                    "at least one free gain to estimate", where)
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "cost", cost)
        object.__setattr__(self, "published", tuple((str(g), float(v))
                                                    for g, v in self.published))
        object.__setattr__(self, "quantities", checked_quantities(self.quantities, self.rider,
                                                                  where))

    @property
    def model(self) -> str:
        """The rider model's kind (``vdrop``, ``zero-delay``, ...)."""
        return self.rider.kind

    @property
    def estimator(self) -> str:
        """Which estimator this problem is (a key of :data:`ESTIMATORS`, or ``custom``).

        ``thesis``: non-parametric targets with an effort term; ``oe-nonparametric`` and
        ``oe-measured``: output error without one.
        """
        effort = any(t.kind == "effort" and t.weight > 0 for t in self.cost)
        source = self.data.source
        if source == "nonparametric":
            return "thesis" if effort else "oe-nonparametric"
        if source in ("measured", "simulated") and not effort:
            return "oe-measured"
        return "custom"

    def with_estimator(self, name: str) -> IdentificationProblem:
        """This problem as another estimator of :data:`ESTIMATORS`, on the same runs.

        ``thesis`` needs a problem that has its effort term; the output-error estimators drop
        it, and ``oe-measured`` fits the measured signals of the same runs. The name gets the
        estimator appended unless it is the problem's own.

        Parameters
        ----------
        name : str

        Returns
        -------
        IdentificationProblem
        """
        if name not in ESTIMATORS:
            raise BikeoptInputError("estimator", name, f"one of {sorted(ESTIMATORS)}",
                                    self.name)
        if name == self.estimator:
            return self
        if not isinstance(self.data, Experiment):
            raise BikeoptInputError("estimator", name, "a problem on a dataset (given runs "
                                    "have no other signals)", self.name)
        if name == "thesis":
            raise BikeoptInputError("estimator", name, f"a problem defined with its effort "
                                    f"term (this one is {self.estimator})", self.name)
        kind = NonparametricOutputs if name == "oe-nonparametric" else MeasuredSignals
        fields = {k: getattr(self.data, k) for k in ("dataset", "subset", "condition", "rider",
                                                     "fir")}
        return replace(self, name=f"{self.name}/{name}", data=kind(**fields),
                       cost=tuple(t for t in self.cost if t.kind != "effort"))

    def with_changes(self, **changes) -> IdentificationProblem:
        """A copy with some fields replaced (validated again).

        Parameters
        ----------
        **changes
            Field name -> new value.

        Returns
        -------
        IdentificationProblem
        """
        return replace(self, **changes)

    def loop(self) -> ClosedLoop:
        """The rider-bicycle loop of this problem."""
        return ClosedLoop(self.plant, self.speed, self.rider, neuromuscular=self.neuromuscular,
                          dt=self.dt)

    def build(self, products=None) -> tuple[GrayBoxCost, dict]:
        """The cost on this problem's data, and the data's provenance.

        A :class:`GrayBoxCost` of the free gains, or with delays or neuromuscular parameters
        free (``rider.structure``) a :class:`~bikeopt.estimation.structural.StructuralCost`.

        Parameters
        ----------
        products : DataProducts, optional
            The experiment's prepared data (prepared now if not given).

        Returns
        -------
        cost : GrayBoxCost
        info : dict
        """
        loop = self.loop()
        channels = tuple(c for c in TARGET_CHANNELS if c in loop.output_names)
        runs, info = self.data.load(self.speed, channels, products, rate=1.0 / self.dt)
        if self.rider.structure or self.rider.held:
            return StructuralCost(self.plant, self.speed, self.rider, self.neuromuscular,
                                  self.dt, runs, self.cost), info
        return GrayBoxCost(loop, runs, self.cost, loop.rider.free_gains), info

    def to_dict(self) -> dict:
        """Everything that defines the problem, JSON-ready."""
        return {"name": self.name, "model": self.model, "estimator": self.estimator,
                "condition": self.condition, "speed": self.speed, "dt": self.dt,
                "plant": self.plant.to_dict(), "rider": self.rider.to_dict(),
                "neuromuscular": asdict(self.neuromuscular),
                "cost": [asdict(t) for t in self.cost], "data": self.data.to_dict(),
                "description": self.description, "published": [list(p) for p in self.published],
                # Only when asked for, so that the records of problems without them keep their
                # identity.
                **({"quantities": [list(q) for q in self.quantities]} if self.quantities
                   else {})}

    @classmethod
    def from_dict(cls, data: dict) -> IdentificationProblem:
        """The inverse of :meth:`to_dict` (in-memory data come back without their arrays).

        Parameters
        ----------
        data : dict

        Returns
        -------
        IdentificationProblem
        """
        return cls(name=data["name"], plant=BicycleModel.from_dict(data["plant"]),
                   speed=data["speed"], rider=RiderModel.from_dict(data["rider"]),
                   cost=tuple(CostTerm(**t) for t in data["cost"]),
                   data=experiment_from_dict(data["data"]),
                   neuromuscular=NeuromuscularParameters(**data["neuromuscular"]),
                   dt=data["dt"], condition=data.get("condition", ""),
                   description=data.get("description", ""),
                   published=tuple(tuple(p) for p in data.get("published", ())),
                   quantities=tuple(tuple(q) for q in data.get("quantities", ())))

    def describe(self) -> list[str]:
        """The method, line by line (for ``bikeopt run`` and reports)."""
        rider = self.rider
        fixed = ", ".join(f"{g} = {v:g}" for g, v in rider.fixed) or "none"
        lines = [f"{self.name}: {self.description}".rstrip(": "),
                 f"  plant: {self.plant.name} at {self.speed:g} m/s",
                 f"  rider: {rider.kind}, delays "
                 + ", ".join(f"{c} {1000 * d:g} ms" for c, d in rider.delays.as_dict().items())
                 + (f", internal model {rider.internal_model.name}"
                    if rider.predictor and rider.internal_model is not None else ""),
                 f"  fixed gains: {fixed}",
                 *([ "  also estimated: " + ", ".join(
                     f"{p.name} in [{p.lower:g}, {p.upper:g}] {p.unit}" for p in rider.structure)]
                   if rider.structure else []),
                 *(["  held within a range (its intervals carry it): " + ", ".join(
                     f"{p.name} in [{1000 * p.lower:g}, {1000 * p.upper:g}] ms"
                     for p in rider.held)] if rider.held else []),
                 "  bounds: " + ", ".join(f"{g} in [{_b(lo)}, {_b(hi)}]"
                                          for g, lo, hi in rider.bounds if g in rider.free_gains),
                 f"  data: {self.data.describe()}",
                 f"  estimator: {self.estimator} ({ESTIMATORS.get(self.estimator, 'custom')})",
                 "  cost: V_N = 1/N sum_k [" + " + ".join(t.describe() for t in self.cost) + "]"]
        return lines


def _b(v: float) -> str:
    return f"{v:g}" if math.isfinite(v) else ("-inf" if v < 0 else "inf")


def checked_quantities(quantities, rider, where: str) -> tuple:
    """A problem's own quantities, validated: names, expressions in the rider's parameters.

    Parameters
    ----------
    quantities : sequence of (str, str, str)
        ``(name, expression, unit)``.
    rider : RiderModel
    where : str
        For the error message.

    Returns
    -------
    tuple of (str, str, str)
    """
    names = (*rider.gain_names, *(p.name for p in rider.structure),
             *(p.name for p in rider.held), "omega_c", "zeta")
    symbols = symbols_of(names)
    out = []
    for q in quantities:
        if (not isinstance(q, (tuple, list)) or len(q) != 3
                or not all(isinstance(x, str) and x.strip() for x in q)):
            raise BikeoptInputError("quantities", q, "(name, expression, unit) strings", where)
        parse_expression(q[1], symbols)
        out.append(tuple(q))
    if len({q[0] for q in out}) != len(out):
        raise BikeoptInputError("quantities", [q[0] for q in out], "distinct names", where)
    return tuple(out)
