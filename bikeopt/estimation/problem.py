"""Identification problems: everything needed to reproduce a gray-box fit, in one frozen object.

Problems live as plain Python files in ``problems/`` with a factory function ``problem(**kw)``
returning an :class:`IdentificationProblem`; the file may also define ``GRID`` (a dict of
keyword -> values, expanded by ``bikeopt run`` into one fit per combination). Loading a file does
no work beyond defining its functions.
"""

from __future__ import annotations

import hashlib
import importlib.util
import itertools
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.cost import LATERAL_COST, STEERING_COST, CostTerm, GrayBoxCost
from bikeopt.estimation.experiment import DataSpec, fit_runs
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders
from bikeopt.model.riders import RiderModel

CONDITIONS = {
    "haptics-on": "haptics on with T_delta feedback",
    "no-torque-feedback": "haptics on without T_delta feedback (K_Tdelta fixed at 0)",
    "haptics-off": "haptics off with T_delta feedback, internal model left haptics on",
    "steering": "steering perturbation (chapter 4)",
}
"""Model conditions of thesis 3.2.3 (and chapter 4)."""


NO_TORQUE_START_BOX = (("K_phidot", -60.0, 0.0), ("K_deltadot", 0.0, 10.0),
                      ("K_phi", -80.0, 0.0), ("K_delta", 0.0, 20.0), ("K_psi", -60.0, 0.0))
"""Without torque feedback only small gains stabilise the loop (thesis Tables 3.2-3.4 report
|K| below 50 there); starts are drawn from this box so that enough of them are stable."""


@dataclass(frozen=True)
class IdentificationProblem:
    """A gray-box identification problem.

    Attributes
    ----------
    name : str
        Label, e.g. ``vdrop/haptics-on/2.8``.
    model : str
        Rider model kind (see :data:`bikeopt.model.riders.KINDS`).
    condition : str
        Model condition, a key of :data:`CONDITIONS`.
    speed : float
        Forward speed [m/s].
    fixed : tuple of (str, float)
        Gains held fixed (a removed pathway is a gain fixed at 0).
    cost : tuple of CostTerm
        Cost terms with weights and scales (eq. 3.12 or 4.1 by default).
    data : DataSpec
        Which data is fitted.
    starts : int
        Number of IPOPT starts.
    seed : int
        Seed of the space-filling starts.
    tolerance : float
        Relative cost tolerance for counting starts that reached the best cost.
    dt : float
        Time step [s].
    start_box : tuple of (str, float, float)
        Boxes for the space-filling starts that replace the rider model's defaults.
    description : str
    """

    name: str
    model: str
    condition: str
    speed: float
    fixed: tuple = ()
    cost: tuple = LATERAL_COST
    data: DataSpec = field(default_factory=DataSpec)
    starts: int = 16
    seed: int = 0
    tolerance: float = 1e-6
    dt: float = 0.005
    start_box: tuple = ()
    description: str = ""

    def __post_init__(self):
        if self.condition not in CONDITIONS:
            raise BikeoptInputError("condition", self.condition, f"one of {sorted(CONDITIONS)}",
                                    self.name)
        if self.starts < 1:
            raise BikeoptInputError("starts", self.starts, "at least 1", self.name)
        object.__setattr__(self, "cost", tuple(self.cost))
        object.__setattr__(self, "fixed", tuple((str(k), float(v)) for k, v in self.fixed))
        object.__setattr__(self, "start_box", tuple((str(g), float(lo), float(hi))
                                                    for g, lo, hi in self.start_box))

    def with_changes(self, **changes) -> IdentificationProblem:
        return replace(self, **changes)

    def bicycle(self):
        """The plant of the condition."""
        if self.condition == "steering":
            return bicycle.steering_perturbation()
        return bicycle.steer_by_wire("off" if self.condition == "haptics-off" else "on")

    def rider(self) -> RiderModel:
        """The rider model with the condition's fixed gains and internal model."""
        rider = riders.model(self.model)
        if self.condition == "no-torque-feedback":
            rider = rider.without("K_Tdelta")
        if self.condition == "haptics-off" and rider.predictor:
            rider = rider.with_internal_model(bicycle.steer_by_wire("on"))
        if self.fixed:
            rider = rider.fix(**dict(self.fixed))
        box = dict((g, (lo, hi)) for g, lo, hi in NO_TORQUE_START_BOX
                   if self.condition == "no-torque-feedback")
        box.update((g, (lo, hi)) for g, lo, hi in self.start_box)
        if box:
            rider = replace(rider, start_box=tuple(
                (g, *box.get(g, (lo, hi))) for g, lo, hi in rider.start_box))
        return rider

    def loop(self) -> ClosedLoop:
        return ClosedLoop(self.bicycle(), self.speed, self.rider(), dt=self.dt)

    def build(self):
        """``(cost, data_info)``: the :class:`GrayBoxCost` on this problem's data."""
        loop = self.loop()
        # Every orientation output is loaded: the fitted ones and those only reported as VAFs.
        channels = ("phi", "delta", "psi", "T_delta")
        runs, info = fit_runs(self.data, self.speed, channels)
        if abs(info["sample_rate"] * self.dt - 1.0) > 1e-9:
            raise BikeoptInputError("data sample rate", info["sample_rate"],
                                    f"{1 / self.dt:g} Hz (the loop's time step)", self.name)
        return GrayBoxCost(loop, runs, self.cost, loop.rider.free_gains), info

    def cost_function(self) -> GrayBoxCost:
        return self.build()[0]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["cost"] = [asdict(t) for t in self.cost]
        return d


def lateral(model: str, condition: str, speed: float, **kw) -> IdentificationProblem:
    """A chapter-3 problem with the cost of eq. 3.12."""
    return IdentificationProblem(name=f"{model}/{condition}/{speed:g}", model=model,
                                 condition=condition, speed=speed, **kw)


def steering(rider: str, speed: float, **kw) -> IdentificationProblem:
    """A chapter-4 cocontraction fit to one rider (cost of eq. 4.1)."""
    kw.setdefault("data", DataSpec(dataset="default:steering", rider=rider))
    return IdentificationProblem(name=f"cocontraction/{rider}/{speed:g}", model="cocontraction",
                                 condition="steering", speed=speed, cost=STEERING_COST, **kw)


def effort_free(terms) -> tuple:
    """The cost terms with the torque-effort weight set to 0 (for recovery checks)."""
    return tuple(replace(t, weight=0.0) if t.kind == "effort" else t for t in terms)


@dataclass(frozen=True)
class ProblemFile:
    """A loaded ``problems/*.py`` file.

    Attributes
    ----------
    path : Path
    sha256 : str
        Hash of the file's text (recorded in every result).
    factory : callable
        ``problem(**kw) -> IdentificationProblem``.
    grid : dict
        Keyword -> values; the file's ``GRID`` (empty if none).
    """

    path: Path
    sha256: str
    factory: object
    grid: dict

    def problems(self, **overrides) -> list[IdentificationProblem]:
        """One problem per grid point; an override replaces that keyword's grid values."""
        grid = dict(self.grid)
        for key, value in overrides.items():
            grid[key] = value if isinstance(value, (list, tuple)) else [value]
        keys = list(grid)
        combos = itertools.product(*(grid[k] for k in keys)) if keys else [()]
        return [self.factory(**dict(zip(keys, c, strict=True))) for c in combos]


def load_problem_file(path) -> ProblemFile:
    """Import a problem file (its module only defines functions and constants)."""
    path = Path(path)
    if not path.is_file():
        raise BikeoptInputError("PROBLEM", str(path), "an existing problems/*.py file")
    text = path.read_bytes()
    name = "bikeopt_problem_" + hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:8]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    factory = getattr(module, "problem", None)
    if not callable(factory):
        raise BikeoptInputError("PROBLEM", str(path), "a file defining problem(**kw)")
    return ProblemFile(path=path, sha256=hashlib.sha256(text).hexdigest(), factory=factory,
                       grid=dict(getattr(module, "GRID", {})))


def load_problem(path, **overrides) -> IdentificationProblem:
    """The single problem of a file (the first grid point after ``overrides``)."""
    return load_problem_file(path).problems(**overrides)[0]


__all__ = ["CONDITIONS", "CostTerm", "DataSpec", "IdentificationProblem", "ProblemFile",
           "effort_free", "lateral", "load_problem", "load_problem_file", "steering"]
