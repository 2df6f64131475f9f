"""Per-rider sensory delays and neuromuscular filters for synthetic riders with known truth.

With ``SynthSettings.structure = "drawn"`` every rider draws, from its own seed stream (so its
gains, pulses and noise are the same as with the thesis's structure), one delay per sensory
modality (:data:`bikeopt.model.structure.MODALITIES`) and the neuromuscular ``omega_c`` and
``zeta``, each uniformly in :data:`RANGES`. The delays need not be whole steps: the loop
interpolates them (docs/structure.md). The truth file records them per rider.
"""

from __future__ import annotations

import math

import numpy as np

from bikeopt.model.delays import DelaySet
from bikeopt.model.neuromuscular import NeuromuscularParameters
from bikeopt.model.ridermodel import RiderModel
from bikeopt.model.structure import delay_groups

RANGES = {"tau_vestibular": (0.04, 0.08), "tau_proprioceptive": (0.02, 0.04),
          "tau_golgi": (0.02, 0.04), "tau_visual": (0.15, 0.25),
          "omega_c": (2 * math.pi * 1.7, 2 * math.pi * 2.7), "zeta": (0.55, 0.85)}
"""Uniform ranges of the drawn structure: delays [s] around the thesis's (50, 25, 25, 200 ms,
thesis 3.3.2), ``omega_c`` [rad/s] around 2.17 Hz and ``zeta`` [-] around 0.707 (Schwab et al.
2013)."""


def draw(rng: np.random.Generator, rider: RiderModel):
    """A rider model with drawn delays, and its drawn neuromuscular filter.

    Parameters
    ----------
    rng : numpy.random.Generator
        The rider's structure stream.
    rider : RiderModel
        The generating model (a zero-delay model keeps its zero delays).

    Returns
    -------
    rider : RiderModel
    neuromuscular : NeuromuscularParameters
    values : dict of str -> float
        Every drawn value by parameter name (:data:`RANGES`), for the truth.
    """
    u = rng.uniform(size=len(RANGES))
    values = {name: float(lo + (hi - lo) * x) for (name, (lo, hi)), x in
              zip(RANGES.items(), u, strict=True)}
    nm = NeuromuscularParameters(values["omega_c"], values["zeta"], source="drawn")
    if rider.kind == "zero-delay":
        return rider, nm, {k: v for k, v in values.items() if not k.startswith("tau_")}
    delays = rider.delays.as_dict()
    kept = {}
    for group, channels in delay_groups(rider.channels).items():
        kept[f"tau_{group}"] = values[f"tau_{group}"]
        delays.update({c: values[f"tau_{group}"] for c in channels})
    kept.update(omega_c=values["omega_c"], zeta=values["zeta"])
    return rider.with_delays(DelaySet.from_dict(delays, rider.channels)), nm, kept
