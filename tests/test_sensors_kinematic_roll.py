"""The kinematic roll pseudo measurement (gravity from the accelerometer, no force balance).

Checks: the exact inverse of the IMU kinematics on an analytic motion; an independent check
against finite differences of the IMU's world position; on synthetic rides with lateral pulls,
no slow error (unlike the steady-turn roll of eq. B.5) and a fused roll within a few
hundredths of a degree of the truth; the validation rules of its inputs.
"""

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid
from sensor_rides import raw_rides

from bikeopt.errors import BikeoptInputError
from bikeopt.sensors import calibration, pseudoroll, rawlog, states, synthetic
from bikeopt.sensors.kinematics import body_rates, kinematic_roll, rotation_xyz, specific_force
from bikeopt.sensors.truth import demo_truth

G = 9.81
R_IMU = np.array([0.35, 0.05, -0.95])


def _motion(dt):
    """A roll, heading and speed history with no force balance: roll and heading rate are
    unrelated (tan(phi) != v psi' / g)."""
    t = np.arange(0, 6, dt)
    w1, w2, w3 = 2 * np.pi * 0.9, 2 * np.pi * 0.3, 2 * np.pi * 0.2
    phi, phid = 0.12 * np.sin(w1 * t), 0.12 * w1 * np.cos(w1 * t)
    phidd = -0.12 * w1**2 * np.sin(w1 * t)
    psi = 0.3 * np.sin(w2 * t) + 0.05 * t
    psid, psidd = 0.3 * w2 * np.cos(w2 * t) + 0.05, -0.3 * w2**2 * np.sin(w2 * t)
    v, vd = 4 + 0.5 * np.sin(w3 * t), 0.5 * w3 * np.cos(w3 * t)
    return t, phi, phid, phidd, psi, psid, psidd, v, vd


def _gyro_and_rate(phi, phid, phidd, psid, psidd):
    """Body rates (eq. B.2, zero pitch) and their exact time derivative."""
    sf, cf = np.sin(phi), np.cos(phi)
    w = body_rates(phi, 0.0, phid, 0.0, psid)
    wd = np.stack([phidd, psidd * sf + psid * phid * cf, psidd * cf - psid * phid * sf], -1)
    return w, wd


def test_kinematic_roll_inverts_the_imu_kinematics_exactly():
    _, phi, phid, phidd, _, psid, psidd, v, vd = _motion(1e-3)
    w, wd = _gyro_and_rate(phi, phid, phidd, psid, psidd)
    f = specific_force(v, vd, phi, phid, phidd, psid, psidd, R_IMU)
    np.testing.assert_allclose(kinematic_roll(w, wd, f, v, R_IMU), phi, atol=1e-12)
    # The steady-turn roll of eq. B.5 assumes the force balance this motion does not have.
    assert np.max(np.abs(pseudoroll.speed_roll(w[:, 2], v) - phi)) > 0.1


def test_kinematic_roll_against_finite_differences_of_the_imu_position():
    # Independent of specific_force: the IMU's world path (rear contact integrated, the IMU
    # placed with eq. A.1), differentiated twice numerically, gravity subtracted.
    dt = 1e-4
    t, phi, phid, phidd, psi, psid, psidd, v, _ = _motion(dt)
    P = np.stack([cumulative_trapezoid(v * np.cos(psi), dx=dt, initial=0),
                  cumulative_trapezoid(v * np.sin(psi), dx=dt, initial=0), 0 * t], axis=-1)
    R = rotation_xyz(phi, 0 * t, psi)
    r_w = P + np.einsum("nji,j->ni", R, R_IMU)
    a_w = (r_w[2:] - 2 * r_w[1:-1] + r_w[:-2]) / dt**2
    f = np.einsum("nij,nj->ni", R[1:-1], a_w - np.array([0, 0, G]))
    w, wd = _gyro_and_rate(phi, phid, phidd, psid, psidd)
    est = kinematic_roll(w[1:-1], wd[1:-1], f, v[1:-1], R_IMU)
    np.testing.assert_allclose(est[10:-10], phi[1:-1][10:-10], atol=1e-5)


def test_angular_acceleration_of_a_noisy_gyroscope():
    # The least-squares spline (knots every 20 ms) differentiates a 1.5 Hz rate under the
    # gyroscope's 0.005 rad/s white noise; the differentiated noise in its 25 Hz band is about
    # 0.005 sqrt(25 / 500) 2 pi 25 / sqrt(3) = 0.1 rad/s^2 RMS.
    rng = np.random.default_rng(12)
    t = np.arange(0, 10, 1e-3)
    w = 2 * np.pi * 1.5
    gyro = np.stack([0.2 * np.sin(w * t), 0.1 * np.cos(w * t), 0 * t], -1)
    exact = np.stack([0.2 * w * np.cos(w * t), -0.1 * w * np.sin(w * t), 0 * t], -1)
    est = pseudoroll.angular_acceleration(t, gyro + rng.normal(0, 0.005, gyro.shape))
    inner = slice(100, -100)
    for axis in (0, 1):
        assert np.sqrt(np.mean((est - exact)[inner, axis] ** 2)) < 0.15


# --- synthetic rides with lateral pulls -----------------------------------------------------

RIDES = [(600, 2.6, "haptics-on"), (601, 4.5, "haptics-off"), (602, 5.6, "haptics-on")]


@pytest.fixture(scope="module")
def rides():
    """Three 40 s demo rides (80-160 N pulls, 2 s quiet lead-in) as raw logs, with truth."""
    return [(truth, log, cal) for truth, log, cal, _ in raw_rides(RIDES, seed=2025)]


def _rms_deg(x):
    return math.degrees(math.sqrt(np.mean(np.square(x))))


def _slow_error_deg(error, start=2000, block=2000):
    """RMS of the error's 2 s means after the lead-in [deg]: its content below about 0.3 Hz."""
    e = np.asarray(error)[start:]
    return _rms_deg(e[:e.size // block * block].reshape(-1, block).mean(axis=1))


@pytest.mark.slow
def test_kinematic_pseudo_roll_has_no_slow_error_during_pulls(rides):
    # What the slow filters (and the magnetometer's tilt compensation) use is the pseudo
    # measurement's slow content: the steady-turn roll (B.5-B.8) is wrong there by more than
    # half a degree during pulls, the kinematic roll only by its noise (0.35 deg per sample,
    # 0.008 deg over 2 s) and the calibrated mounting (about 0.01 deg).
    for truth, log, cal in rides:
        mis = cal.misalignment
        gyro = mis.to_bicycle(log.vectors(rawlog.GYROSCOPE))
        gyro = gyro - gyro[:2000].mean(axis=0)
        accel = mis.to_bicycle(log.vectors(rawlog.ACCELEROMETER))
        rate = pseudoroll.angular_acceleration(log.time, gyro)
        kin = pseudoroll.PseudoRoll.build(gyro, log["velocity_ms"], accel, "kinematic",
                                          gyro_rate=rate, position=cal.imu_position)
        thesis = pseudoroll.PseudoRoll.build(gyro, log["velocity_ms"])
        slow_kin = _slow_error_deg(kin.fused(truth.phi) - truth.phi)
        slow_thesis = _slow_error_deg(thesis.fused(truth.phi) - truth.phi)
        assert slow_kin < 0.03
        assert slow_kin < 0.05 * slow_thesis


@pytest.mark.slow
def test_default_roll_within_a_few_hundredths_of_a_degree(rides):
    # Default conversion (kinematic pseudo measurement, Kalman smoother) against the truth,
    # and against the thesis's pseudo measurement in the same smoother with its own tuning.
    for truth, log, cal in rides:
        phi = states.estimate_states(log, cal, states.Settings(heading="linear"),
                                     quiet=2.0).signals["phi"]
        thesis = states.estimate_states(
            log, cal, states.Settings(heading="linear", roll_pseudo="sanjurjo"),
            quiet=2.0).signals["phi"]
        err = _rms_deg((phi - truth.phi)[2000:])
        assert err < 0.05
        assert err < 0.5 * _rms_deg((thesis - truth.phi)[2000:])


def test_noise_free_kinematic_pseudo_roll_is_unbiased():
    # Noise-free sensors: what is left is the spline's smoothing of the roll acceleration at
    # the pulses' steps, zero on average.
    model = synthetic.SensorModel(magnetometer=False, noise_free=True)
    truth = demo_truth(603, 30.0, 3.7).shifted(2.0)
    log = rawlog.RawLog("synthetic", "ride", 1000.0, synthetic.ride_log(truth, model))
    mis = calibration.from_static_logs(*synthetic.static_logs(model))
    gyro = mis.to_bicycle(log.vectors(rawlog.GYROSCOPE) - np.asarray(model.gyro_bias))
    accel = mis.to_bicycle(log.vectors(rawlog.ACCELEROMETER))
    pseudo = pseudoroll.PseudoRoll.build(
        gyro, log["velocity_ms"], accel, "kinematic",
        gyro_rate=pseudoroll.angular_acceleration(log.time, gyro),
        position=model.imu_position)
    err = pseudo.primary - truth.phi
    assert abs(math.degrees(err.mean())) < 1e-3
    assert _slow_error_deg(err) < 2e-3


# --- validation, one test per rule ---------------------------------------------------------

def _inputs(n=20):
    return np.zeros((n, 3)), np.zeros((n, 3)), np.tile([0.0, 0.0, -G], (n, 1))


def test_kinematic_pseudo_needs_the_imu_position():
    gyro, rate, accel = _inputs()
    with pytest.raises(BikeoptInputError, match="position"):
        pseudoroll.PseudoRoll.build(gyro, 4.0, accel, "kinematic", gyro_rate=rate)
    with pytest.raises(BikeoptInputError, match="position"):
        pseudoroll.PseudoRoll.build(gyro, 4.0, accel, "kinematic", gyro_rate=rate,
                                    position=[0.3, -0.9])


def test_kinematic_pseudo_needs_the_accelerometer_and_gyro_rate():
    gyro, rate, accel = _inputs()
    with pytest.raises(BikeoptInputError, match="accel"):
        pseudoroll.PseudoRoll.build(gyro, 4.0, None, "kinematic", gyro_rate=rate,
                                    position=R_IMU)
    with pytest.raises(BikeoptInputError, match="gyro_rate"):
        pseudoroll.PseudoRoll.build(gyro, 4.0, accel, "kinematic", position=R_IMU)
    with pytest.raises(BikeoptInputError, match="accel"):
        pseudoroll.PseudoRoll.build(gyro, 4.0, accel[:-1], "kinematic", gyro_rate=rate,
                                    position=R_IMU)


def test_kinematic_pseudo_needs_the_speed():
    gyro, rate, accel = _inputs()
    with pytest.raises(BikeoptInputError, match="speed"):
        pseudoroll.PseudoRoll.build(gyro, None, accel, "kinematic", gyro_rate=rate,
                                    position=R_IMU)
    with pytest.raises(BikeoptInputError, match="speed"):
        pseudoroll.PseudoRoll.build(gyro, np.ones(7), accel, "kinematic", gyro_rate=rate,
                                    position=R_IMU)


def test_unknown_pseudo_source():
    gyro, _, _ = _inputs()
    with pytest.raises(BikeoptInputError, match="source"):
        pseudoroll.PseudoRoll.build(gyro, 4.0, source="gps")


def test_conversion_without_imu_position_names_the_manifest_field(rides):
    truth, log, cal = rides[0]
    bare = states.SensorCalibration(cal.misalignment)
    with pytest.raises(BikeoptInputError, match="calibration.imu_position"):
        states.estimate_states(log, bare, states.Settings(heading="linear"), quiet=2.0)
    # The thesis's pseudo measurement and the offline methods do not need it.
    for settings in (states.Settings(heading="linear", roll_pseudo="sanjurjo"),
                     states.Settings(heading="linear", roll="linear")):
        phi = states.estimate_states(log, bare, settings, quiet=2.0).signals["phi"]
        assert _rms_deg(phi - truth.phi) < 0.3


def test_settings_reject_an_unknown_pseudo_measurement():
    with pytest.raises(BikeoptInputError, match="roll_pseudo"):
        states.Settings(roll_pseudo="accelerometer")
