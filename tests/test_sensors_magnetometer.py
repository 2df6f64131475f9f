"""Hard-iron sphere fit (eq. B.15) and tilt-compensated heading (eq. B.17-B.20)."""

import math

import numpy as np
import pytest

from bikeopt.errors import BikeoptInputError
from bikeopt.sensors import calibration, magnetometer, rawlog, states, synthetic
from bikeopt.sensors.kinematics import rotation_xyz
from bikeopt.sensors.truth import demo_truth

THESIS_V = (-22.03, -26.14, -1.651)  # eq. B.16 [uT]


def _calibration_readings(seed, model=None):
    cols = synthetic.magnetometer_calibration_log(model, rng=np.random.default_rng(seed))
    return np.stack([cols[c] for c in rawlog.MAGNETOMETER], axis=-1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_hard_iron_within_1_percent_of_injected_offset(seed):
    # Injected: the thesis's offset (B.16) and field (49.0913 uT), 0.3 uT noise per axis.
    fit = magnetometer.fit_hard_iron(_calibration_readings(seed))
    np.testing.assert_allclose(fit.offset, THESIS_V, rtol=0.01)
    assert fit.radius == pytest.approx(49.0913, rel=1e-3)
    assert fit.rms_residual == pytest.approx(0.3, rel=0.1)  # the noise level, nothing more


def test_hard_iron_exact_on_noise_free_readings():
    model = synthetic.SensorModel(noise_free=True, hard_iron=(40.0, -5.0, 12.5))
    fit = magnetometer.fit_hard_iron(_calibration_readings(0, model))
    np.testing.assert_allclose(fit.offset, (40.0, -5.0, 12.5), atol=1e-8)
    assert fit.rms_residual < 1e-8


def test_planar_readings_are_rejected():
    # Riding only yaws the IMU: the readings lie on a circle, which does not fix the sphere.
    psi = np.linspace(0, 2 * np.pi, 500)
    m = np.stack([20 * np.cos(psi), 20 * np.sin(psi), np.full_like(psi, 45.0)], axis=-1)
    with pytest.raises(BikeoptInputError, match="orientation spread"):
        magnetometer.fit_hard_iron(m + np.asarray(THESIS_V))


def test_fit_input_validation():
    with pytest.raises(BikeoptInputError, match="N >= 10"):
        magnetometer.fit_hard_iron(np.zeros((5, 3)))
    bad = _calibration_readings(0)
    bad[3, 1] = np.nan
    with pytest.raises(BikeoptInputError, match="finite"):
        magnetometer.fit_hard_iron(bad)


def test_tilt_compensated_heading_is_exact_at_zero_pitch():
    # B.17-B.20 invert B.14 exactly when theta = 0, over the whole circle (unwrapped).
    model = synthetic.SensorModel(noise_free=True)
    psi = np.linspace(-4.0, 4.0, 801)
    phi = 0.3 * np.sin(3 * psi)
    field = rotation_xyz(phi, 0 * psi, psi) @ model.reference_field()
    est = magnetometer.tilt_compensated_heading(field, phi)
    np.testing.assert_allclose(est - est[0], psi - psi[0], atol=1e-12)


def test_relative_heading_subtracts_the_start():
    h = np.r_[np.full(100, 1.2), np.linspace(1.2, 2.0, 50)]
    np.testing.assert_allclose(magnetometer.relative_heading(h)[:100], 0.0, atol=1e-15)


@pytest.fixture(scope="module")
def heading_ride():
    """A 40 s perturbed ride (2 s quiet lead-in) with magnetometer, its calibration and truth."""
    model = synthetic.SensorModel()
    rng = np.random.default_rng(31)
    mis = calibration.from_static_logs(*synthetic.static_logs(model, rng=rng))
    hard_iron = magnetometer.fit_hard_iron(_calibration_readings(31, model))
    cal = states.SensorCalibration(mis, hard_iron, imu_position=model.imu_position)
    truth = demo_truth(42, 40.0, 4.5).shifted(2.0)
    log = rawlog.RawLog("synthetic", "ride", 1000.0, synthetic.ride_log(truth, model, rng=rng))
    return truth, log, cal


def _heading_errors(heading_ride, **settings):
    """RMS error and mean offset of the converted heading against the truth [deg]."""
    truth, log, cal = heading_ride
    psi = states.estimate_states(log, cal, states.Settings(**settings),
                                 quiet=2.0).signals["psi"]
    err = psi - truth.psi
    return math.degrees(math.sqrt(np.mean(err**2))), math.degrees(abs(err.mean()))


def test_heading_from_synthetic_ride_within_half_a_degree(heading_ride):
    # Complementary fusion of eq. B.4 and B.20 against the true heading of a perturbed ride.
    rms, _ = _heading_errors(heading_ride, heading="complementary")
    assert rms < 0.5
    # Without the magnetometer the offline estimate has no absolute reference and is worse.
    assert _heading_errors(heading_ride, heading="linear")[0] > rms


def test_heading_smoother_within_a_few_hundredths_of_a_degree(heading_ride):
    # The default: the angle-bias Kalman smoother of psi' (B.4) and B.20, relative to its own
    # estimate over the quiet window. The magnetometer heading's noise is 0.3 uT / 19.2 uT =
    # 0.9 deg per sample, the gyroscope's random walk 0.009 deg after 1 s; the constant offset
    # (what a fit cannot tell from a response to one-sided pulls) is set by both, a few
    # hundredths of a degree. The forward pass alone lags the magnetometer at the start.
    rms, offset = _heading_errors(heading_ride)
    assert rms < 0.05 and offset < 0.04
    forward_rms, _ = _heading_errors(heading_ride, heading="kalman")
    assert rms < forward_rms < 0.2
