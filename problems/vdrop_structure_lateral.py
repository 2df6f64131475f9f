"""Sensory delays and neuromuscular dynamics of a VDROP rider under lateral pulls (issue 15).

The thesis fixed what this problem estimates: the sensory delays (3.3.2: vestibular 50 ms,
muscle spindles and Golgi tendon organs 25 ms, vision 200 ms) and the neuromuscular filter
(eq. 3.10-3.11: ``omega_c = 2 pi 2.17`` rad/s, ``zeta = 1/sqrt(2)``), and named an analysis of
the rider's sensory dynamics including delays as open work (chapter 1). The method:

Plant (3.2.1)
    The steer-by-wire bicycle of Table 3.6 with heading and the lateral force at the seat post
    (eq. 3.1-3.9), haptics on.
Conditions
    Haptics on with torque feedback, and without it (``K_Tdelta = 0``). With torque feedback
    the filter is not determined: feedback of the (perfectly predicted) torque around it is
    another second-order filter, so only ``omega_c^2 (1 + K_Tdelta)``, ``zeta omega_c`` and
    ``omega_c^2 K`` reach the outputs (docs/structure.md).
Rider (3.2.2, 3.3.3)
    ``a = -K s`` on ``s = [phi', delta', phi, delta, psi, T_delta]`` through the VDROP with a
    perfect internal model. Estimated with the six gains: one delay per sensory modality,
    ``tau_vestibular`` (``phi'``), ``tau_proprioceptive`` (``delta'``, ``delta``),
    ``tau_golgi`` (``T_delta``), ``tau_visual`` (``phi``, ``psi``), each in [0, 300] ms and
    interpolated between the 5 ms grid steps (docs/structure.md); and ``omega_c`` in
    [0.5, 10] Hz, ``zeta`` in [0.1, 3], entering through the exact ZOH of the combined plant.
Data
    The measured signals of one rider's haptics-on runs at the speed (no FIR step): the
    estimator ``oe-measured`` (docs/estimators.md).
Objective
    Output error on every measured lateral signal, ``V_N = 1/N sum_k [(phi_hat - phi)^2 +
    (delta_hat - delta)^2 + (psi_hat - psi)^2] / 0.4^2 + (T_delta_hat - T_delta)^2 / 10^2``
    (the scales of eq. 3.12): the torque carries the neuromuscular filter's signature.
Bounds
    The thesis's (3.2.3) with ``K_phi`` and ``K_psi`` widened to +-1000.
Identifiability
    ``bikeopt identifiability problems/vdrop_structure_lateral.py`` says, before fitting, which
    of the twelve parameters the pulls determine. With a perfect internal model the torque
    channel's prediction error is zero whatever its delay, so ``tau_golgi`` is not
    determined at all; with torque feedback the filter, ``K_Tdelta`` and the gains trade off
    exactly (above), so none of them is either. ``tau_vestibular`` is, and ``tau_visual``
    in part of the riders; ``tau_proprioceptive`` is known to about 10 ms only. The fit a user
    makes next frees what is determinable, ``problem(delays="determinable")``, and holds the
    rest within a stated range (:data:`HELD_RANGES`) that its intervals carry: a held delay
    off the truth moves the free estimates by its cross-Hessian sensitivity
    (:mod:`bikeopt.estimation.held`).
Solve
    IPOPT with exact derivatives: the gains-only multistart at the thesis's structure, then
    four starts of all twelve parameters from its best point (``FitSettings.structure_starts``).
Comparison
    ``python problems/vdrop_structure_lateral.py`` fits the built-in data, whose riders have the
    thesis's structure, and prints the estimates beside it; ``benchmarks/bench_structure.py``
    checks recovery on riders with drawn delays and filters.
"""

from bikeopt.estimation import FitSettings, MeasuredSignals, fit_term
from bikeopt.model.riders import vdrop
from bikeopt.model.structure import MODALITIES
from bikeopt.thesis.conditions import lateral_problem

GRID = {"condition": ["haptics-on", "no-torque-feedback"], "speed": [2.8, 5.7]}
SETTINGS = FitSettings(starts=16, seed=0, structure_starts=4)
STRUCTURE_COST = (fit_term("phi", 1.0, 0.4), fit_term("delta", 1.0, 0.4),
                  fit_term("psi", 1.0, 0.4), fit_term("T_delta", 1.0, 10.0))
WIDE = {"K_phi": (-1000.0, 1000.0), "K_psi": (-1000.0, 1000.0)}
"""Bounds widened from the thesis's +-250 (3.2.3): the table's K_phi at 2.8 m/s is -248.74, and a
bound that close would hide a bias (docs/estimators.md)."""


DETERMINABLE = ("vestibular", "visual")
"""The modalities whose delays lateral pulls determine, by the analysis at the truth of the
recovery benchmark's riders (``results/structure/table.txt``); the proprioceptive delay (sd
about 10 ms) and the Golgi delay (no information with a perfect internal model) are not."""

HELD_RANGES = {"proprioceptive": (0.020, 0.040), "golgi": (0.020, 0.040)}
"""Ranges [s] the true delays of the modalities a ``"determinable"`` fit holds are assumed to
lie in: spindle and tendon-organ reflexes of 20-40 ms, around the thesis's 25 ms (3.3.2) and
the range of the synthetic riders (:data:`bikeopt.data.riderstructure.RANGES`). The intervals
carry the range (:mod:`bikeopt.estimation.held`); with real riders, state your own."""


def problem(condition="haptics-on", speed=2.8, dataset="default:lateral", rider="rider01",
            delays="all", held_at="middle"):
    """Gains, sensory delays and the neuromuscular filter of one rider at one speed.

    ``delays``: ``"all"`` (one per modality in 0-300 ms; without torque feedback all but the
    Golgi delay), ``"determinable"`` (:data:`DETERMINABLE`; the others held, each within its
    :data:`HELD_RANGES`, at the range's middle or, ``held_at="model"``, at the thesis's 25 ms)
    or a sequence of modalities (the others fixed at the thesis's values).
    """
    only = None if delays == "all" else DETERMINABLE if delays == "determinable" else delays
    if condition == "no-torque-feedback" and only is None:
        # K_Tdelta = 0: the Golgi delay delays nothing.
        only = tuple(m for m in MODALITIES if m != "golgi")
    model = vdrop().with_bounds(**WIDE).with_free_delays(only=only).with_free_neuromuscular()
    if delays == "determinable":
        ranges = {m: r for m, r in HELD_RANGES.items()
                  if m != "golgi" or condition != "no-torque-feedback"}
        model = model.with_held_delays(ranges, at=held_at)
    data = MeasuredSignals(dataset=dataset, subset="train", condition="haptics-on", rider=rider)
    return lateral_problem(model, condition, speed, table="3.4", data=data, cost=STRUCTURE_COST,
                           name=f"vdrop-structure/{condition}/{rider}/{speed:g}"
                                + ("" if delays == "all" else f"/delays-{delays}")
                                + ("" if held_at == "middle" else f"/held-at-{held_at}"),
                           description="VDROP gains, sensory delays and neuromuscular filter")


if __name__ == "__main__":
    from bikeopt.estimation import fit

    result = fit(problem(), SETTINGS)
    for name, value in result.estimates.items():
        lo, hi = result.interval_95[name]
        print(f"{name:20s} {value:10.4g}  [{lo:.4g}, {hi:.4g}] {result.units[name]}")
