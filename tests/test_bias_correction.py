"""The bias correction inverts the estimator's noise-free map, bounds included (issue 13).

Ground truth: synthetic riders (VDROP, Table 3.4's gains with 10 % inter-subject spread) on
remnant-free, sensor-noise-free data through the whole pipeline (1 kHz record, FIR step,
non-parametric outputs). On such data every error of an estimate is the estimator's bias: the
torque-effort term of eq. 3.12 (5-20 %, and roll or steer-rate gains pushed to their bounds)
and the FIR step (1-5 %). The corrected estimate must land on the generating gains, including
the gains the estimator put at a bound, whose corrected value comes from the data's pull beyond
the bound (the cost's gradient there).
"""

from __future__ import annotations

import pytest

from bikeopt.data import load_dataset, synthetic
from bikeopt.data.synthetic import SENSOR_STD
from bikeopt.estimation import FitSettings, NonparametricOutputs, fit
from bikeopt.model.riders import vdrop
from bikeopt.thesis.conditions import lateral_problem


def noise_free_rider(folder, speed, seed):
    settings = synthetic.default_settings(
        "lateral", riders=1, speeds=(speed,), conditions=("haptics-on",), spread=0.1, seed=seed,
        remnant_std=0.0, sensor_std={k: 0.0 for k in SENSOR_STD["lateral"]}, duration=60.0)
    path = synthetic.synthesize(settings, folder, workers=1)
    dataset = load_dataset(path)
    return path, dataset.truth["runs"][dataset.runs[0].run_id]["gains"]


@pytest.mark.parametrize(("speed", "seed", "estimator", "bound"), [
    (2.8, 2, "thesis", {"K_phi"}),                   # roll gain pushed to -250 (truth -230.6)
    (4.7, 1, "thesis", {"K_phi", "K_deltadot"}),     # two gains at bounds at once
    (2.8, 1, "oe-nonparametric", set()),             # the FIR step's distortion alone
])
def test_corrected_estimate_lands_on_the_generating_gains(tmp_path, speed, seed, estimator,
                                                          bound):
    folder, truth = noise_free_rider(tmp_path / "data", speed, seed)
    problem = lateral_problem(vdrop(), "haptics-on", speed,
                              data=NonparametricOutputs(dataset=str(folder), rider="rider01"))
    problem = problem.with_estimator(estimator)
    result = fit(problem, FitSettings(starts=8, seed=0))
    assert set(result.at_bound) == bound
    assert result.interval_method == "parametric, bias-corrected"
    errors = {g: abs(v - truth[g]) / abs(truth[g]) for g, v in result.estimates.items()}
    assert max(errors.values()) > 0.01, "the uncorrected estimate is already unbiased"
    correction = result.diagnostics["bias_correction"]
    assert correction["converged"] and not correction["failures"]
    for gain, value in result.estimate_corrected.items():
        assert value == pytest.approx(truth[gain], rel=1e-3), gain
    # The interval is centred on the corrected estimate and holds the truth, also where the
    # estimate itself sat at a bound.
    for gain, (lo, hi) in result.interval_95.items():
        assert lo <= result.estimate_corrected[gain] <= hi, gain
        assert lo <= truth[gain] <= hi, gain


def test_a_correction_that_finds_no_gains_is_not_applied(tmp_path):
    """A structure that cannot reproduce its own estimate: VDROP without steer-rate feedback
    (Table D.1) on a rider who has it. The iteration finds no gains whose replay maps onto the
    estimate, so the fit keeps its uncorrected estimate and intervals and says so."""
    folder, _ = noise_free_rider(tmp_path / "data", 2.8, 2)
    problem = lateral_problem(vdrop().fix(K_deltadot=0.0), "haptics-on", 2.8,
                              data=NonparametricOutputs(dataset=str(folder), rider="rider01"))
    result = fit(problem, FitSettings(starts=8, seed=0))
    record = result.diagnostics["bias_correction"]
    assert not record["converged"] and not record["applied"]
    assert result.estimate_corrected is None
    assert result.interval_method == "parametric"
    assert result.interval_95 == result.uncertainty["parametric"]["interval"]
