"""Gains of your own riders under lateral pulls, with what you do not know stated as ranges.

Every thesis table fits gains at fixed delays and a fixed neuromuscular filter (3.3.2, eq.
3.10-3.11). A real rider's delays and filter are their own, and with torque feedback the data
cannot separate the filter from the gains (docs/structure.md): a fit that holds them at the
thesis's values reports gains that are confidently wrong (issue 23, 29-41 % median error on
riders with drawn delays and filters, 3-12 of 20-30 intervals holding the truth), and a fit
that frees them reports every gain's bounds. This problem states instead what a researcher
knows about them, as ranges their intervals carry, and reports what the data determine.

Plant (3.2.1)
    The steer-by-wire bicycle of Table 3.6 with heading and the lateral force at the seat post
    (eq. 3.1-3.9), haptics on, torque feedback on.
Rider (3.2.2, 3.3.3)
    ``a = -K s`` on ``s = [phi', delta', phi, delta, psi, T_delta]`` through the VDROP with a
    perfect internal model; the six gains of Table 3.4 free, ``K_phi`` and ``K_psi`` within
    +-1000 (a bound at the thesis's +-250 would hide a bias).
What is free, what is held (:data:`RANGES`)
    The vestibular and visual delays, which lateral pulls determine, are free (0-300 ms). The
    proprioceptive and Golgi delays are held at the middle of 20-40 ms: spindle and tendon-organ
    reflexes around the thesis's 25 ms (3.3.2). ``omega_c`` is held at the middle of
    1.7-2.7 Hz, around the 2.17 Hz of Schwab et al. (2013, the thesis's ref. [35]; the
    shoulder's activation dynamics, ref. [13]); ``zeta`` is free, because with ``omega_c``
    held the data determine it through ``zeta omega_c``. These ranges are an assumption:
    they are the spread around the literature's values that the synthetic riders of
    :data:`bikeopt.data.riderstructure.RANGES` are drawn from; with real riders, state yours.
    Every interval carries them: the estimate is re-optimised over each held range (its ends
    and halfway points, :mod:`bikeopt.estimation.held`), because the gains scale as
    ``1 / omega_c^2`` along the torque-feedback family.
Data
    The measured signals of one rider's haptics-on runs at the speed (estimator
    ``oe-measured``, docs/estimators.md); by default the built-in lateral dataset (whose riders
    have the thesis's structure), or ``dataset=`` yours, or a synthetic dataset of the
    ``realistic`` difficulty (``synthesize(default_settings("lateral",
    difficulty="realistic"), folder)``, :mod:`bikeopt.data.synthetic`).
Objective
    Output error on ``phi``, ``delta``, ``psi`` (scale 0.4) and ``T_delta`` (scale 10), the
    scales of eq. 3.12: the torque carries the neuromuscular filter's signature. Then each
    channel's residual is prewhitened (``FitSettings(prewhiten=8)``,
    :mod:`bikeopt.estimation.prewhiten`): an AR(8) filter fitted to the output-error residual
    of that channel divides out its colour and its level, and the fit is repeated from the
    output-error estimate with ``V_N = 1/N sum_c (A_c r_c)' (A_c r_c)``. A rider's residuals
    are the remnant low-passed by the loop; weighting them alike over frequency, as eq. 3.12
    does, lets their slow part decide the estimate. On the realistic riders it narrows the
    intervals of the normalized gains by a fifth to two fifths at the same coverage
    (docs/realistic.md).
Noise model
    The intervals' remnant is a first-order low-pass whose corner is fitted to the residuals'
    spectra (``FitSettings(remnant="lowpass")``, :mod:`bikeopt.estimation.parametric`): a
    human remnant is not white, and a white model of a low-passed one makes every interval
    too narrow (by a factor of about 1.5 on the realistic riders, docs/realistic.md).
What it reports
    Besides the gains with intervals that carry the ranges: the normalized gains
    ``K_i / (1 + K_Tdelta)`` and ``omega_c^2 (1 + K_Tdelta)``, ``zeta omega_c``, which the
    family leaves unchanged (:mod:`bikeopt.estimation.estimable`), and the model checks of
    every fit (residuals against the past perturbation).
Comparison
    ``python benchmarks/bench_realistic.py`` checks bias, coverage and width of everything it
    reports on riders of the ``realistic`` difficulty, beside the fixed-structure fit.
"""

import math

from bikeopt.problems.vdrop_structure_lateral import STRUCTURE_COST, WIDE

from bikeopt.estimation import FitSettings, MeasuredSignals
from bikeopt.model.riders import vdrop
from bikeopt.thesis.conditions import lateral_problem

GRID = {"speed": [2.8, 3.6, 4.7, 5.7]}
SETTINGS = FitSettings(starts=16, seed=0, structure_starts=4, remnant="lowpass", prewhiten=8)

RANGES = {"proprioceptive": (0.020, 0.040), "golgi": (0.020, 0.040),
          "omega_c": (2 * math.pi * 1.7, 2 * math.pi * 2.7)}
"""Stated ranges of the true values the fit holds: delays [s] per modality, ``omega_c``
[rad/s]."""

FREE_DELAYS = ("vestibular", "visual")
"""Modalities whose delays lateral pulls determine (docs/structure.md, recovery benchmark)."""


def problem(speed=2.8, dataset="default:lateral", rider="rider01", ranges=None):
    """One rider at one speed, haptics on, with the stated ranges of :data:`RANGES`.

    ``ranges`` replaces entries of :data:`RANGES` (modality or ``omega_c`` -> ``(lower,
    upper)``).
    """
    ranges = {**RANGES, **(ranges or {})}
    delays = {k: v for k, v in ranges.items() if k != "omega_c"}
    model = (vdrop().with_bounds(**WIDE).with_free_delays(only=FREE_DELAYS)
             .with_free_neuromuscular(names=("zeta",)).with_held_delays(delays)
             .with_held_neuromuscular({"omega_c": ranges["omega_c"]}))
    data = MeasuredSignals(dataset=dataset, subset="train", condition="haptics-on", rider=rider)
    return lateral_problem(model, "haptics-on", speed, table="3.4", data=data,
                           cost=STRUCTURE_COST, name=f"vdrop-own/{rider}/{speed:g}",
                           description="VDROP gains with stated ranges of the delays and "
                                       "filter it holds")


if __name__ == "__main__":
    from bikeopt.batch.outputs import fit_lines
    from bikeopt.estimation import fit

    for line in fit_lines([fit(problem(), SETTINGS)]):
        print(line)
