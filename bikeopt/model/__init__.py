"""The models of the thesis's blocks: bicycle, neuromuscular filter, combined plant, delays, riders.

>>> from bikeopt.model import steer_by_wire, vdrop, discrete_plant     # doctest: +SKIP
>>> plant = discrete_plant(steer_by_wire("on"), 3.6)                 # exact ZOH at 5 ms

Modules: :mod:`~bikeopt.model.parameters` (the 25 benchmark parameters, extra bodies),
:mod:`~bikeopt.model.bicycle` (canonical matrices, presets, conditions),
:mod:`~bikeopt.model.eigen` (eigenvalues against speed), :mod:`~bikeopt.model.neuromuscular`
(eq. 3.10-3.11), :mod:`~bikeopt.model.plant` (the combined plant and its discretization),
:mod:`~bikeopt.model.delays` (sensory channels and delays), :mod:`~bikeopt.model.ridermodel`
(the rider model type: named gains, bounds, start boxes), :mod:`~bikeopt.model.riders` (the
thesis's five rider models).
"""

from bikeopt.model.bicycle import (
    BicycleModel,
    benchmark,
    from_parameters,
    learned,
    plant,
    steer_by_wire,
    steering_perturbation,
)
from bikeopt.model.delays import DelaySet
from bikeopt.model.neuromuscular import NeuromuscularParameters, schwab2013
from bikeopt.model.parameters import BenchmarkParameters, RigidBody, meijaard2007
from bikeopt.model.plant import DiscretePlant, continuous_plant, discrete_plant
from bikeopt.model.ridermodel import RiderModel
from bikeopt.model.riders import (
    cocontraction,
    dop,
    variable_delay,
    vdrop,
    zero_delay,
)

__all__ = ["BenchmarkParameters", "BicycleModel", "DelaySet", "DiscretePlant",
           "NeuromuscularParameters", "RiderModel", "RigidBody", "benchmark", "cocontraction",
           "continuous_plant", "discrete_plant", "dop", "from_parameters", "learned",
           "meijaard2007", "plant", "schwab2013", "steer_by_wire", "steering_perturbation",
           "variable_delay", "vdrop", "zero_delay"]
