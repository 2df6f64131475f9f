"""Intervals that cover: the default method against the white-noise formula (issue 13).

Thirty seeded realizations of a zero-delay rider (thesis Table 3.2's gains at 2.8 m/s, every gain
far from its bound) on the
haptics-on bicycle, driven by seeded lateral pulls, with a white remnant on the neural command
and white sensor noise, fitted by output error to the measured steer and heading. Ground truth
is the simulation's own gains. The closed loop colours the residuals over seconds, so the
white formula's intervals are several times too narrow; the default (the covariance under the
noise model, with noise levels estimated from the residuals) covers near its nominal 95 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from bikeopt.data.pulses import LATERAL_PULSES, draw_pulses, pulse_train
from bikeopt.estimation import FitRun, FitSettings, GivenRuns, fit, without_effort
from bikeopt.model.riders import zero_delay
from bikeopt.thesis.conditions import LATERAL_COST, lateral_problem
from bikeopt.thesis.published import lateral_gains

SPEED, SECONDS, REALIZATIONS = 2.8, 60.0, 30
REMNANT, SENSOR = 0.5, {"delta": 0.002, "psi": 0.004}


def realization(problem, truth, seed):
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    n = int(round(SECONDS / problem.dt))
    w = pulse_train(draw_pulses(rng, LATERAL_PULSES, SECONDS), LATERAL_PULSES, n, problem.dt)
    sim = problem.loop().simulate(w, truth, remnant=REMNANT * rng.standard_normal(n))
    targets = {c: sim[c] + s * rng.standard_normal(n) for c, s in SENSOR.items()}
    return problem.with_changes(data=GivenRuns((FitRun(f"r{seed}", w, targets),),
                                               f"realization {seed}", "measured"))


@pytest.mark.slow
def test_the_default_intervals_cover_and_the_white_ones_do_not():
    truth = lateral_gains("3.2", "haptics-on", SPEED)
    base = lateral_problem(zero_delay(), "haptics-on", SPEED, cost=without_effort(LATERAL_COST))
    covered = {m: {g: 0 for g in truth} for m in ("parametric", "sandwich", "white")}
    for seed in range(REALIZATIONS):
        result = fit(realization(base, truth, seed), FitSettings(starts=2, seed=seed))
        assert result.interval_method == "parametric" and result.succeeded
        for method in covered:
            for g, (lo, hi) in result.uncertainty[method]["interval"].items():
                covered[method][g] += lo <= truth[g] <= hi
    default = np.array(list(covered["parametric"].values())) / REALIZATIONS
    white = np.array(list(covered["white"].values())) / REALIZATIONS
    # A true 95 % interval covers 25 or more of 30 with probability 0.98 per gain.
    assert default.min() >= 25 / 30 and default.mean() >= 0.9, covered
    assert white.mean() < 0.6, covered
