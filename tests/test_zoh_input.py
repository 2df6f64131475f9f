"""The perturbation the model sees is the step mean of the record (issue 13, item 1).

A ZOH-discretised model holds its input over each 5 ms step; the 1 kHz record's zero-phase
low-pass lags that input by about 2 ms and biased every gain by 4-6 %. Ground truth: the
synthetic generator's own gains (thesis Table 3.4, spread 0) on remnant-free, noise-free data.
"""

from __future__ import annotations

import numpy as np
import pytest

from bikeopt.data import load_dataset, synthetic
from bikeopt.data.resample import resample, step_mean
from bikeopt.data.synthetic import SENSOR_STD
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation import FitSettings, MeasuredSignals, fit, without_effort
from bikeopt.model.riders import vdrop
from bikeopt.thesis.conditions import LATERAL_COST, lateral_problem
from bikeopt.thesis.published import lateral_gains


def test_step_mean_of_a_held_record_is_the_held_value():
    rng = np.random.default_rng(4)
    held = rng.normal(size=40)
    record = np.repeat(held, 5)  # 5 ms steps recorded at 1 kHz
    np.testing.assert_allclose(step_mean(record, 1000.0, 200.0), held, rtol=1e-15, atol=1e-15)
    # The zero-phase filter does not give the held value (it lags the hold by 2 of 5 ms).
    assert np.max(np.abs(resample(record, 1000.0, 200.0) - held)) > 0.1


@pytest.mark.parametrize("speed", [2.8, 5.7])
@pytest.mark.slow
def test_noise_free_record_fitted_without_effort_lands_on_the_generating_gains(tmp_path, speed):
    settings = synthetic.default_settings(
        "lateral", riders=1, speeds=(speed,), conditions=("haptics-on",), spread=0.0,
        remnant_std=0.0, sensor_std={k: 0.0 for k in SENSOR_STD["lateral"]}, duration=60.0)
    folder = synthetic.synthesize(settings, tmp_path / "data", workers=1)
    truth = lateral_gains("3.4", "haptics-on", speed)
    assert load_dataset(folder).truth["runs"][f"rider01_v{speed:g}_haptics-on"]["gains"] == truth
    # A dataset folder may be given as a path or as its string.
    dataset = folder if speed == 2.8 else str(folder)
    problem = lateral_problem(vdrop(), "haptics-on", speed, cost=without_effort(LATERAL_COST),
                              data=MeasuredSignals(dataset=dataset, rider="rider01"))
    result = fit(problem, FitSettings(starts=8))
    assert result.estimator == "oe-measured"
    for gain, value in truth.items():
        assert result.estimates[gain] == pytest.approx(value, rel=1e-3), gain


def test_a_dataset_that_is_not_a_folder_name_is_refused():
    with pytest.raises(BikeoptInputError, match="dataset"):
        MeasuredSignals(dataset=3)
