"""The angle-bias Kalman filter and its RTS smoother (roll B.10-B.12, heading).

The smoother is checked against an independent formulation: the maximum a posteriori estimate
of the whole trajectory of the same linear Gaussian model, a dense least-squares solve, whose
covariance is the inverse of the normal matrix.
"""

import numpy as np
import pytest

from bikeopt.errors import BikeoptInputError
from bikeopt.sensors import fusion, kalman, pseudoroll


def _batch(rate, z, dt, q, qb, r, m0, p0):
    """MAP trajectory and its marginal variances by one dense least-squares problem."""
    n = z.size
    F = np.array([[1.0, -dt], [0.0, 1.0]])
    Lq = np.linalg.cholesky(np.linalg.inv(np.diag([q, qb]) * dt)).T
    L0 = np.linalg.cholesky(np.linalg.inv(p0)).T
    A = np.zeros((2 + n + 2 * (n - 1), 2 * n))
    b = np.zeros(A.shape[0])
    A[:2, :2], b[:2] = L0, L0 @ m0
    rows = np.arange(2, 2 + n)
    A[rows, 2 * np.arange(n)] = 1 / np.sqrt(r)
    b[rows] = z / np.sqrt(r)
    for k in range(1, n):
        i = 2 + n + 2 * (k - 1)
        A[i:i + 2, 2 * k:2 * k + 2] = Lq
        A[i:i + 2, 2 * k - 2:2 * k] = -Lq @ F
        b[i:i + 2] = Lq @ np.array([dt * rate[k - 1], 0.0])
    x = np.linalg.lstsq(A, b, rcond=None)[0].reshape(n, 2)
    cov = np.diag(np.linalg.inv(A.T @ A)).reshape(n, 2)
    return x, cov


def test_smoother_is_the_map_estimate_of_the_whole_record():
    rng = np.random.default_rng(5)
    n, dt = 300, 1e-3
    rate = rng.normal(0.02, 0.05, n)
    z = rng.normal(0.0, 0.2, n)
    q, qb, r = 9e-2, 3e-2, 0.05
    m0, p0 = np.array([0.03, 0.01]), np.array([[1e-3, 2e-5], [2e-5, 1e-4]])
    x, var = _batch(rate, z, dt, q, qb, r, m0, p0)
    est = kalman.angle_bias_kalman(rate, z, z, dt, q, qb, r, *m0, p0, smooth=True)
    np.testing.assert_allclose(est.angle, x[:, 0], atol=1e-12)
    np.testing.assert_allclose(est.bias, x[:, 1], atol=1e-12)
    np.testing.assert_allclose(est.angle_variance, var[:, 0], rtol=1e-8)
    np.testing.assert_allclose(est.bias_variance, var[:, 1], rtol=1e-8)
    # The forward filter agrees only at the last sample, where both have seen everything.
    forward = kalman.angle_bias_kalman(rate, z, z, dt, q, qb, r, *m0, p0)
    assert forward.angle[-1] == pytest.approx(x[-1, 0], abs=1e-12)
    assert np.max(np.abs(forward.angle - x[:, 0])) > 1e-3
    assert np.all(est.angle_variance <= forward.angle_variance * (1 + 1e-12))


def test_kalman_roll_smooth_is_the_same_smoother():
    # kalman_roll with one pseudo source and smooth=True is the smoother above (W irrelevant).
    rng = np.random.default_rng(6)
    n, dt = 200, 1e-3
    gyro = np.zeros((n, 3))
    gyro[:, 0] = rng.normal(0.0, 0.05, n)
    z = rng.normal(0.0, 0.1, n)
    p0 = np.diag([1e-3, 1e-4])
    x, _ = _batch(gyro[:, 0], z, dt, 1e-2, 1e-3, 0.02, np.zeros(2), p0)
    out = fusion.kalman_roll(gyro, pseudoroll.PseudoRoll(z, z), dt, 1e-2, 1e-3, 0.02,
                             p0=p0, smooth=True)
    np.testing.assert_allclose(out.phi, x[:, 0], atol=1e-12)


def test_heading_filter_finds_a_rate_bias_and_tracks_the_heading():
    # Known truth: a heading history, its rate with a constant 0.01 rad/s bias and the
    # gyroscope's noise, and a magnetometer heading with 0.9 deg noise per sample.
    rng = np.random.default_rng(7)
    dt = 1e-3
    t = np.arange(0, 40, dt)
    psi = 0.05 * np.sin(2 * np.pi * 0.4 * t) + 0.02 * np.sin(2 * np.pi * 1.3 * t)
    psidot = np.gradient(psi, dt)
    rate = psidot + 0.01 + rng.normal(0, 0.005, t.size)
    psi_mag = psi + 0.7 + rng.normal(0, 0.0156, t.size)
    est = fusion.kalman_heading(rate, psi_mag, dt, 2.5e-8, 1e-10, 2.4e-4, 0.05)
    assert est.bias[-1] == pytest.approx(0.01, rel=0.01)
    err = est.angle - 0.7 - psi
    # Random walk of the gyroscope against the magnetometer's noise: the steady-state error
    # of the filter is (q r dt)^(1/4) = 2.8e-4 rad, less for the smoother.
    assert np.sqrt(np.mean(err[5000:] ** 2)) < 2.8e-4


def test_smoother_needs_process_noise():
    z = np.zeros(10)
    with pytest.raises(BikeoptInputError, match="q_bias"):
        kalman.angle_bias_kalman(z, z, z, 1e-3, 1e-3, 0.0, 0.1, smooth=True)
    with pytest.raises(BikeoptInputError, match="q_phi"):
        fusion.kalman_roll(np.zeros((10, 3)), pseudoroll.PseudoRoll(z, z), 1e-3,
                           q_phi=0.0, smooth=True)


def test_measurement_shape_must_match_the_rate():
    with pytest.raises(BikeoptInputError, match="measurement"):
        kalman.angle_bias_kalman(np.zeros(10), np.zeros(9), np.zeros(9), 1e-3, 1e-3, 1e-3, 0.1)


def test_heading_filter_validation():
    with pytest.raises(BikeoptInputError, match="psi_mag"):
        fusion.kalman_heading(np.zeros(0), np.zeros(0), 1e-3, 1e-8, 1e-10, 1e-3, 1e-4)
    with pytest.raises(BikeoptInputError, match="bias_std"):
        fusion.kalman_heading(np.zeros(5), np.zeros(5), 1e-3, 1e-8, 1e-10, 1e-3, -1.0)
