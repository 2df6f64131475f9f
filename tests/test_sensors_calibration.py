"""IMU misalignment calibration (thesis appendix A, eq. A.1-A.6)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bikeopt.errors import BikeoptInputError
from bikeopt.sensors import calibration, synthetic
from bikeopt.sensors.kinematics import rotation_xyz

# Thesis eq. A.6, as printed.
A6 = np.array([[0.9939, -0.006106, -0.1105],
               [0.006069, 1.0, -0.000675],
               [0.1105, 0.0, 0.9939]])


def test_rotation_matrix_is_the_intrinsic_zyx_sequence():
    # Independent formulation: scipy's intrinsic yaw-pitch-roll rotation (body -> world); eq. A.1
    # is its transpose (world -> body).
    rng = np.random.default_rng(0)
    for phi, theta, psi in rng.uniform(-1.5, 1.5, size=(20, 3)):
        body_to_world = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
        np.testing.assert_allclose(rotation_xyz(phi, theta, psi), body_to_world.T, atol=1e-14)


def test_thesis_misalignment_reproduces_eq_a6():
    # The angles of synthetic.THESIS_MISALIGNMENT rebuild the printed R_IMU to its 4 digits.
    R = calibration.Misalignment(*synthetic.THESIS_MISALIGNMENT).matrix
    np.testing.assert_allclose(R, A6, atol=6e-5)


def test_calibration_inverts_eq_a2_on_the_printed_a6():
    # Feed the static readings that the printed R_IMU implies (gravity = R_xyz g_i, with
    # R_xyz = A6^T) and recover a rotation equal to A6 within its printing precision.
    R_xyz = A6.T
    g1 = R_xyz @ np.array([0.0, 0.0, 1.0])
    g2 = R_xyz @ np.array([-1.0, 0.0, 0.0])
    mis = calibration.misalignment(g1, g2)
    np.testing.assert_allclose(mis.matrix, A6, atol=2e-4)
    assert mis.phi == pytest.approx(0.0, abs=2e-4)
    assert mis.theta == pytest.approx(-0.1107, abs=2e-4)
    assert mis.psi == pytest.approx(0.006106, abs=2e-4)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_injected_misalignment_recovered_to_1e_6_on_noise_free_static_data(seed):
    angles = tuple(np.random.default_rng(seed).uniform(-0.2, 0.2, 3))
    model = synthetic.SensorModel(misalignment=angles, noise_free=True)
    upright, vertical = synthetic.static_logs(model)
    mis = calibration.from_static_logs(upright, vertical)
    np.testing.assert_allclose((mis.phi, mis.theta, mis.psi), angles, atol=1e-6)
    assert mis.inconsistency < 1e-9


def test_calibrated_vectors_are_in_the_bicycle_frame():
    model = synthetic.SensorModel(misalignment=(0.05, -0.11, 0.02), noise_free=True)
    mis = calibration.from_static_logs(*synthetic.static_logs(model))
    v = np.random.default_rng(5).normal(size=(10, 3))
    np.testing.assert_allclose(mis.to_bicycle(v @ model.mounting.T), v, atol=1e-12)


def test_noisy_static_data_within_noise_level():
    # 2 s at 1 kHz with 0.06 m/s^2 accelerometer noise: the mean gravity direction is known to
    # about 0.06 / 9.81 / sqrt(2000) = 1.4e-4 rad; 5 sigma.
    model = synthetic.SensorModel()
    mis = calibration.from_static_logs(*synthetic.static_logs(model,
                                                              rng=np.random.default_rng(7)))
    np.testing.assert_allclose((mis.phi, mis.theta, mis.psi), model.misalignment, atol=7e-4)


def test_moving_bicycle_is_rejected():
    up, vertical = synthetic.static_logs(synthetic.SensorModel(noise_free=True))
    up = dict(up, accelerometer_z_ms2=up["accelerometer_z_ms2"] * 1.3)
    with pytest.raises(BikeoptInputError, match="mean acceleration"):
        calibration.from_static_logs(up, vertical)


def test_configurations_must_be_about_90_degrees_apart():
    with pytest.raises(BikeoptInputError, match="90 deg apart"):
        calibration.misalignment([0, 0, 1], [0, 0.3, 1])


def test_zero_gravity_vector():
    with pytest.raises(BikeoptInputError, match="non-zero"):
        calibration.misalignment([0, 0, 0], [1, 0, 0])
