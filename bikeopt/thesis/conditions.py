"""The thesis's identification conditions as builders of problems (thesis 3.2 step 5, 4.1).

Chapter 3 fits each rider model in three *model conditions* to the same haptics-on data:

- ``haptics-on``: the normal bicycle, the rider with torque feedback;
- ``no-torque-feedback``: the normal bicycle, the torque pathway severed (``K_Tdelta = 0``);
- ``haptics-off``: the steer-by-wire bicycle with the decoupled handlebar (eq. 3.4), the rider
  with torque feedback and an internal model that stays haptics-on.

Chapter 4 fits the cocontraction model to every rider's own steering-perturbation runs. The
problem files in ``problems/`` assemble their problems from these pieces.
"""

from __future__ import annotations

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.cost import effort_term, fit_term
from bikeopt.estimation.experiment import NonparametricOutputs
from bikeopt.estimation.problem import IdentificationProblem
from bikeopt.model import bicycle
from bikeopt.model.ridermodel import RiderModel
from bikeopt.thesis.published import (
    MODEL_CONDITIONS,
    lateral_gains,
    published_speeds,
    table_4_1,
)

DESCRIPTIONS = {
    "haptics-on": "haptics on, with T_delta feedback",
    "no-torque-feedback": "haptics on, without T_delta feedback",
    "haptics-off": "haptics off, with T_delta feedback",
}
"""Chapter 3's model conditions (thesis 3.2 step 5, :data:`MODEL_CONDITIONS`) in words."""

LATERAL_COST = (fit_term("delta", 0.8, 0.4, "3.12"), fit_term("psi", 0.16, 0.4, "3.12"),
                effort_term("T_delta", 0.04, 10.0, "3.12"))
"""Thesis eq. 3.12: steer 0.8 and heading 0.16 (scales 0.4 rad), torque effort 0.04 (10 N m)."""

STEERING_COST = (fit_term("delta", 0.16, 0.4, "4.1"), fit_term("phi", 0.8, 0.4, "4.1"),
                 effort_term("T_delta", 0.04, 10.0, "4.1"))
"""Thesis eq. 4.1: roll 0.8 and steer 0.16 (scales 0.4 rad), torque effort 0.04 (10 N m)."""

NO_TORQUE_START_BOX = {"K_phidot": (-60.0, 0.0), "K_deltadot": (0.0, 10.0),
                       "K_phi": (-80.0, 0.0), "K_delta": (0.0, 20.0), "K_psi": (-60.0, 0.0)}
"""Without torque feedback only small gains stabilise the loop (thesis Tables 3.2-3.4 report
|K| below 50 there); starts are drawn from this box so that enough of them are stable."""

LATERAL_DATA = NonparametricOutputs(dataset="default:lateral", subset="train",
                                    condition="haptics-on", rider="median")
"""Chapter 3's data (3.2 steps 1-4): the training subset's median rider, haptics-on runs, its
IRFs convolved with each of its runs' disturbance."""


def _bicycle_condition(condition: str) -> str:
    """The experimental condition whose bicycle a model condition uses."""
    if condition not in MODEL_CONDITIONS:
        raise BikeoptInputError("condition", condition, f"one of {list(MODEL_CONDITIONS)}")
    return "haptics-off" if condition == "haptics-off" else "haptics-on"


def plant(condition: str):
    """The bicycle of a model condition: haptics off (eq. 3.4) or the normal one (Table 3.6).

    Parameters
    ----------
    condition : str
        One of :data:`MODEL_CONDITIONS`.

    Returns
    -------
    BicycleModel
    """
    return bicycle.plant(_bicycle_condition(condition))


def rider(model: RiderModel, condition: str) -> RiderModel:
    """A lateral rider model as the condition has it.

    The predictor's internal model is the haptics-on bicycle in every condition (the rider does
    not re-learn the bicycle); ``no-torque-feedback`` removes the torque pathway and starts from
    the smaller box of :data:`NO_TORQUE_START_BOX`.

    Parameters
    ----------
    model : RiderModel
        A lateral model (``zero_delay()``, ``variable_delay()``, ``vdrop()``, ``dop()``).
    condition : str

    Returns
    -------
    RiderModel
    """
    learned = bicycle.learned(_bicycle_condition(condition))
    if model.predictor:
        model = model.with_internal_model(learned)
    if condition == "no-torque-feedback":
        model = model.without("K_Tdelta")
        model = model.with_start_box(**{g: b for g, b in NO_TORQUE_START_BOX.items()
                                        if g in model.free_gains})
    return model


def lateral_problem(model: RiderModel, condition: str, speed: float, table: str | None = None,
                    data=LATERAL_DATA, **changes) -> IdentificationProblem:
    """A chapter-3 problem: ``model`` in ``condition`` at ``speed`` on :data:`LATERAL_DATA`.

    Parameters
    ----------
    model : RiderModel
    condition : str
        One of :data:`MODEL_CONDITIONS`.
    speed : float
        [m/s].
    table : str, optional
        Thesis table of the published estimates (``3.2``, ``3.3``, ``3.4``, ``D.1``).
    data : Experiment
    **changes
        Other :class:`IdentificationProblem` fields (``cost``, ``description``, ...).

    Returns
    -------
    IdentificationProblem
    """
    # The published values are for comparison: at a speed the table does not print (a new
    # experiment at 3 m/s) the problem simply has none.
    published = (lateral_gains(table, condition, speed)
                 if table and speed in published_speeds(table, condition) else {})
    fields = dict(name=f"{model.kind}/{condition}/{speed:g}", plant=plant(condition),
                  speed=speed, rider=rider(model, condition), cost=LATERAL_COST, data=data,
                  condition=condition, published=tuple(published.items()),
                  description=f"{model.kind}, {DESCRIPTIONS[condition]}"
                              + (f" (thesis Table {table})" if table else ""))
    fields.update(changes)
    return IdentificationProblem(**fields)


def steering_problem(model: RiderModel, rider_name: str, speed: float,
                     dataset: str = "default:steering") -> IdentificationProblem:
    """A chapter-4 cocontraction fit to one rider's own runs (eq. 4.1).

    Parameters
    ----------
    model : RiderModel
        The cocontraction model.
    rider_name : str
    speed : float
        [m/s].
    dataset : str

    Returns
    -------
    IdentificationProblem
    """
    published = table_4_1(speed) if speed in (2.68, 3.68, 4.49, 5.63) else {}
    return IdentificationProblem(
        name=f"{model.kind}/{rider_name}/{speed:g}", plant=bicycle.plant("steering"),
        speed=speed, rider=model, cost=STEERING_COST,
        data=NonparametricOutputs(dataset=dataset, subset="train", condition="haptics-on",
                                  rider=rider_name),
        condition="steering", published=tuple(published.items()),
        description=f"{model.kind} model, rider {rider_name} (thesis Table 4.1 means)")
