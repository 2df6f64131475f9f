"""Candidate rider models for one problem's data: the thesis's lateral models side by side.

``bikeopt select PROBLEM.py --models zero-delay,variable-delay,vdrop,dop`` fits each of these
structures to the problem's runs with the problem's plant, cost and data; only the rider
changes, built as the problem's model condition has it (:func:`bikeopt.thesis.conditions.rider`).
"""

from __future__ import annotations

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.problem import IdentificationProblem
from bikeopt.model.delays import LATERAL_CHANNELS
from bikeopt.model.riders import model as rider_model
from bikeopt.thesis.conditions import rider as condition_rider
from bikeopt.thesis.published import MODEL_CONDITIONS

LATERAL_MODELS = ("zero-delay", "variable-delay", "vdrop", "dop")
"""The lateral rider models of thesis chapter 3 (and the DOP of its Fig. 3.17)."""

START_BOXES = {
    "variable-delay": {
        "haptics-on": {"K_phidot": (-80, 0), "K_deltadot": (0, 5), "K_phi": (-160, 0),
                       "K_delta": (0, 30), "K_psi": (-70, 0), "K_Tdelta": (0, 5)},
        "no-torque-feedback": {"K_phidot": (-30, 0), "K_deltadot": (0, 5), "K_phi": (-40, 0),
                               "K_delta": (0, 10), "K_psi": (-20, 0)},
        "haptics-off": {"K_phidot": (-30, 0), "K_deltadot": (0, 5), "K_phi": (-80, 0),
                        "K_delta": (0, 25), "K_psi": (-15, 0), "K_Tdelta": (0, 5)},
    },
}
"""Start boxes per model and condition where the model's default box has too few stable
starts: those of ``problems/variable_delay_lateral.py`` (with 200 ms visual delays only moderate
gains stabilise the loop; tests/test_selection.py checks that the two agree)."""


def lateral_rider(kind: str, condition: str):
    """A lateral rider model as a model condition has it, with a start box of stable starts.

    Parameters
    ----------
    kind : str
        One of :data:`LATERAL_MODELS`.
    condition : str
        One of :data:`bikeopt.thesis.published.MODEL_CONDITIONS`.

    Returns
    -------
    RiderModel
    """
    if kind not in LATERAL_MODELS:
        raise BikeoptInputError("model", kind, f"one of {LATERAL_MODELS}")
    if condition not in MODEL_CONDITIONS:
        raise BikeoptInputError("condition", condition, f"one of {list(MODEL_CONDITIONS)} (the "
                                "problem's model condition)")
    rider = condition_rider(rider_model(kind), condition)
    box = START_BOXES.get(kind, {}).get(condition)
    if box:
        rider = rider.with_start_box(**{g: b for g, b in box.items() if g in rider.free_gains})
    return rider


def with_model(problem: IdentificationProblem, kind: str) -> IdentificationProblem:
    """``problem`` with its rider replaced by the lateral model ``kind``.

    Parameters
    ----------
    problem : IdentificationProblem
        A lateral problem (a rider on the six lateral channels) with a model condition.
    kind : str
        One of :data:`LATERAL_MODELS`.

    Returns
    -------
    IdentificationProblem
        Named like the problem with its model part replaced (``vdrop/haptics-on/2.8`` ->
        ``dop/haptics-on/2.8``), or with ``/kind`` appended.
    """
    if tuple(problem.rider.channels) != tuple(LATERAL_CHANNELS):
        raise BikeoptInputError("--models", kind, f"a lateral problem (this one's rider "
                                f"{problem.rider.kind} senses {list(problem.rider.channels)})",
                                problem.name)
    condition = problem.condition or "haptics-on"
    rider = lateral_rider(kind, condition)
    old = problem.rider.kind
    name = (kind + problem.name[len(old):] if problem.name.startswith(old + "/")
            else f"{problem.name}/{kind}")
    description = f"{kind} fitted to the data of {problem.name}"
    return problem.with_changes(rider=rider, name=name, description=description, published=())
