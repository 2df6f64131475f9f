"""Rider control models: named gains, free and fixed gains, bounds (thesis 3.2.2-3.2.3, 4.1.2).

Every model is a pure gain on sensed signals, ``a = -K s`` (negative feedback, docs/conventions.md),
followed by the neuromuscular filter. The models differ in what ``s`` is:

- ``zero-delay``: ``s_k = y_k``;
- ``variable-delay``: ``s_k = m_k`` (each channel delayed by its own delay);
- ``vdrop``: the variable delay reafferent optimal predictor (VDROP) with Smith correction;
- ``dop``: the adapted discrete optimal predictor alone (no Smith correction);
- ``cocontraction``: chapter 4, five reflexive gains on delayed signals plus two undelayed
  intrinsic gains on steer angle and rate that bypass the neuromuscular filter.

Removing a pathway (torque feedback, steer-rate feedback) fixes its gain at zero:
``vdrop().without("K_Tdelta")``.
"""

from __future__ import annotations

import math
from dataclasses import replace

from bikeopt.errors import BikeoptInputError
from bikeopt.model.bicycle import BicycleModel
from bikeopt.model.delays import LATERAL_CHANNELS, STEERING_CHANNELS, DelaySet
from bikeopt.model.ridermodel import KINDS, RiderModel

GAIN_BOUNDS = {
    "K_phidot": (-math.inf, math.inf),
    "K_deltadot": (0.0, math.inf),
    "K_phi": (-250.0, 250.0),
    "K_delta": (0.0, math.inf),
    "K_psi": (-250.0, 250.0),
    "K_Tdelta": (-math.inf, math.inf),
    "K_int_deltadot": (0.0, math.inf),
    "K_int_delta": (0.0, math.inf),
}
"""(lower, upper) bound of every gain: thesis 3.2.3 (muscle-spindle gains >= 0, ``K_phi`` and
``K_psi`` in [-250, 250]) and non-negative cocontraction stiffness and damping (antagonist
cocontraction cannot make the arm softer than passive). Gains the thesis leaves unbounded have
infinite bounds."""

START_BOXES = {
    "K_phidot": (-250.0, 0.0), "K_deltadot": (0.0, 30.0), "K_phi": (-250.0, 0.0),
    "K_delta": (0.0, 80.0), "K_psi": (-250.0, 0.0), "K_Tdelta": (-2.0, 16.0),
    "K_int_deltadot": (0.0, 20.0), "K_int_delta": (0.0, 100.0),
}
"""(low, high) box of every gain for space-filling starts: finite around the thesis's reported
values, also for the gains it leaves unbounded."""

_STEERING_START = {"K_phidot": (-100.0, 0.0), "K_deltadot": (0.0, 10.0), "K_phi": (-150.0, 0.0),
                   "K_delta": (0.0, 40.0), "K_Tdelta": (-1.5, 0.0)}


def _limits(names, steering=False):
    bounds = tuple((n, *GAIN_BOUNDS[n]) for n in names)
    box = tuple((n, *(_STEERING_START.get(n, START_BOXES[n]) if steering else START_BOXES[n]))
                for n in names)
    return bounds, box


def gain_name(channel: str) -> str:
    """Name of the reflexive gain on a sensed channel (``T_delta`` -> ``K_Tdelta``).

    Parameters
    ----------
    channel : str
        A sensed channel (:data:`~bikeopt.model.delays.LATERAL_CHANNELS`).

    Returns
    -------
    str
        ``"K_"`` followed by the channel name without underscores.
    """
    return "K_" + channel.replace("_", "")


def _lateral(kind: str, delays: DelaySet) -> RiderModel:
    names = tuple(gain_name(c) for c in LATERAL_CHANNELS)
    bounds, box = _limits(names)
    return RiderModel(kind=kind, gain_names=names, channels=LATERAL_CHANNELS, delays=delays,
                      bounds=bounds, start_box=box)


def zero_delay() -> RiderModel:
    """Six gains on undelayed signals (thesis 3.3.1, Table 3.2)."""
    return _lateral("zero-delay", DelaySet.zero())


def variable_delay(delays: DelaySet | None = None) -> RiderModel:
    """Six gains on signals delayed per channel (thesis 3.3.2, Table 3.3).

    Parameters
    ----------
    delays : DelaySet, optional
        Delays of the lateral channels (default the thesis's, :meth:`DelaySet.thesis`).

    Returns
    -------
    RiderModel
    """
    return _lateral("variable-delay", delays or DelaySet.thesis())


def vdrop(delays: DelaySet | None = None, internal_model: BicycleModel | None = None
          ) -> RiderModel:
    """Variable delay reafferent optimal predictor model (thesis 3.3.3, Table 3.4).

    Parameters
    ----------
    delays : DelaySet, optional
        Delays of the lateral channels (default the thesis's, :meth:`DelaySet.thesis`).
    internal_model : BicycleModel, optional
        Bicycle of the predictor's internal model; None means a perfect internal model.

    Returns
    -------
    RiderModel
    """
    return replace(_lateral("vdrop", delays or DelaySet.thesis()), internal_model=internal_model)


def dop(delays: DelaySet | None = None, internal_model: BicycleModel | None = None
        ) -> RiderModel:
    """The adapted discrete optimal predictor without Smith correction (thesis Fig. 3.17).

    Parameters
    ----------
    delays : DelaySet, optional
        Delays of the lateral channels (default the thesis's, :meth:`DelaySet.thesis`).
    internal_model : BicycleModel, optional
        Bicycle of the predictor's internal model; None means a perfect internal model.

    Returns
    -------
    RiderModel
    """
    return replace(_lateral("dop", delays or DelaySet.thesis()), internal_model=internal_model)


def cocontraction(delays: DelaySet | None = None) -> RiderModel:
    """Chapter 4: five delayed reflexive gains plus undelayed intrinsic stiffness and damping.

    Parameters
    ----------
    delays : DelaySet, optional
        Delays of the steering channels
        (:data:`~bikeopt.model.delays.STEERING_CHANNELS`; default the thesis's).

    Returns
    -------
    RiderModel
    """
    names = ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_Tdelta", "K_int_deltadot",
             "K_int_delta")
    bounds, box = _limits(names, steering=True)
    return RiderModel(kind="cocontraction", gain_names=names, channels=STEERING_CHANNELS,
                      delays=delays or DelaySet.thesis(STEERING_CHANNELS), bounds=bounds,
                      start_box=box)


FACTORIES = {"zero-delay": zero_delay, "variable-delay": variable_delay, "vdrop": vdrop,
             "dop": dop, "cocontraction": cocontraction}


def model(kind: str) -> RiderModel:
    """A rider model by name (see :data:`KINDS`).

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.

    Returns
    -------
    RiderModel
        The model with its default (thesis) delays and a perfect internal model.

    Raises
    ------
    BikeoptInputError
        For an unknown ``kind``.
    """
    if kind not in FACTORIES:
        raise BikeoptInputError("model", kind, f"one of {KINDS}")
    return FACTORIES[kind]()
