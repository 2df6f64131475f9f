"""Roll and heading estimation (thesis B.1-B.12) and the IMU kinematics behind the synthetic logs.

The acceptance checks (roll within 0.3 deg RMS, Kalman bias within 10 %) run the estimators on
synthetic raw logs of seeded perturbed rides against their ground truth.
"""

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid
from sensor_rides import raw_rides

from bikeopt.errors import BikeoptInputError
from bikeopt.sensors import fusion, orientation, pseudoroll, states
from bikeopt.sensors.kinematics import body_rates, rotation_xyz, specific_force

G = 9.81


def test_euler_rates_invert_body_rates():
    # Eq. B.3-B.4 are the exact inverse of eq. B.2.
    rng = np.random.default_rng(0)
    phi, theta = rng.uniform(-0.6, 0.6, (2, 50))
    rates = rng.normal(size=(3, 50))
    w = body_rates(phi, theta, *rates)
    phidot, psidot = orientation.euler_rates(w, phi, theta)
    # B.3-B.4 do not involve theta', so they are exact only for the rates they return: check
    # with theta' = 0 and against the full inverse of the B.2 matrix otherwise.
    w0 = body_rates(phi, theta, rates[0], 0.0 * rates[1], rates[2])
    p0, s0 = orientation.euler_rates(w0, phi, theta)
    np.testing.assert_allclose(p0, rates[0], atol=1e-12)
    np.testing.assert_allclose(s0, rates[2], atol=1e-12)
    E = np.array([[[1, 0, -math.sin(t)], [0, math.cos(f), math.cos(t) * math.sin(f)],
                   [0, -math.sin(f), math.cos(f) * math.cos(t)]] for f, t in zip(phi, theta,
                                                                                 strict=True)])
    full = np.linalg.solve(E, w[..., None])[..., 0]
    np.testing.assert_allclose(phidot, full[:, 0], atol=1e-12)
    np.testing.assert_allclose(psidot, full[:, 2], atol=1e-12)


def test_specific_force_against_finite_differences_of_the_imu_position():
    # Independent method: integrate the rear contact point's path, place the IMU with eq. A.1,
    # differentiate its world position twice numerically and subtract gravity.
    dt = 1e-4
    t = np.arange(0, 6, dt)
    w1, w2, w3 = 2 * np.pi * 0.7, 2 * np.pi * 0.3, 2 * np.pi * 0.2
    phi, phid = 0.1 * np.sin(w1 * t), 0.1 * w1 * np.cos(w1 * t)
    phidd = -0.1 * w1**2 * np.sin(w1 * t)
    psi = 0.3 * np.sin(w2 * t) + 0.05 * t
    psid, psidd = 0.3 * w2 * np.cos(w2 * t) + 0.05, -0.3 * w2**2 * np.sin(w2 * t)
    v, vd = 4 + 0.5 * np.sin(w3 * t), 0.5 * w3 * np.cos(w3 * t)
    P = np.stack([cumulative_trapezoid(v * np.cos(psi), dx=dt, initial=0),
                  cumulative_trapezoid(v * np.sin(psi), dx=dt, initial=0), 0 * t], axis=-1)
    r_b = np.array([0.35, 0.05, -0.95])
    R = rotation_xyz(phi, 0 * t, psi)
    r_w = P + np.einsum("nji,j->ni", R, r_b)
    a_w = (r_w[2:] - 2 * r_w[1:-1] + r_w[:-2]) / dt**2
    f_fd = np.einsum("nij,nj->ni", R[1:-1], a_w - np.array([0, 0, G]))
    f = specific_force(v, vd, phi, phid, phidd, psid, psidd, r_b)[1:-1]
    np.testing.assert_allclose(f[10:-10], f_fd[10:-10], atol=2e-3)


def test_balanced_steady_turn_has_no_lateral_specific_force():
    # tan(phi) = v psi' / g: the accelerometer feels no sideways force, so the naive roll of
    # eq. A.3 reads zero (why Fig. B.1a's accelerometer source fails), while eq. B.6 is exact.
    v, psid = 5.0, 0.3
    phi = math.atan(v * psid / G)
    f = specific_force(v, 0, phi, 0, 0, psid, 0, (0, 0, 0))
    assert abs(f[1]) < 1e-12
    assert pseudoroll.accelerometer_roll(f[None, :])[0] == pytest.approx(0, abs=1e-12)
    w = body_rates(phi, 0, 0, 0, psid)
    assert pseudoroll.rate_roll(w[1], w[2]) == pytest.approx(phi, abs=1e-12)
    assert pseudoroll.speed_roll(psid, v) == pytest.approx(phi, abs=1e-12)


def test_accelerometer_roll_at_rest():
    for phi in (-0.3, 0.0, 0.2):
        f = specific_force(0, 0, phi, 0, 0, 0, 0, (0.3, 0, -0.9))
        assert pseudoroll.accelerometer_roll(f[None, :])[0] == pytest.approx(phi, abs=1e-12)


def test_linear_detrend_removes_a_constant_gyro_bias():
    # With a constant bias the integral is phi + b t + const, so linear detrending returns the
    # true angle minus its own least-squares line, whatever the bias.
    dt = 1e-3
    t = np.arange(0, 30, dt)
    phi = 0.05 * np.sin(2 * np.pi * 0.8 * t)
    rate = 0.05 * 2 * np.pi * 0.8 * np.cos(2 * np.pi * 0.8 * t)
    expected = phi - np.polyval(np.polyfit(t, phi, 1), t)
    for bias in (0.0, 0.02, -0.1):
        est = orientation.integrate(rate + bias, dt, "linear")
        assert np.max(np.abs(est - expected)) < 1e-6


def test_highpass_attenuates_only_below_cutoff():
    dt = 1e-3
    t = np.arange(0, 200, dt)
    phi = 0.05 * np.sin(2 * np.pi * 1.0 * t)
    rate = np.gradient(phi, dt) + 0.01
    est = orientation.integrate(rate, dt, "highpass", cutoff=0.05)
    inner = slice(20000, -20000)
    assert np.sqrt(np.mean((est - phi)[inner] ** 2)) < 1e-3 * 0.05


def test_complementary_filter_converges_geometrically():
    # Zero rate, constant pseudo measurement: phi_k = phi_m + (phi_0 - phi_m)(1 - alpha)^k.
    n, alpha, phi_m, phi0 = 3000, 0.0022, 0.1, -0.05
    pseudo = pseudoroll.PseudoRoll(np.full(n, phi_m), np.full(n, phi_m))
    est = fusion.complementary_roll(np.zeros((n, 3)), pseudo, 1e-3, alpha, phi0)
    k = np.arange(1, n + 1)
    np.testing.assert_allclose(est, phi_m + (phi0 - phi_m) * (1 - alpha) ** k, atol=1e-14)


def test_complementary_filter_bias_offset():
    # A constant gyro bias b leaves the steady offset (1 - alpha) b dt / alpha: why the online
    # filters need the bias (B.10) or a quiet-window estimate of it.
    n, alpha, b, dt = 20000, 0.0022, 0.02, 1e-3
    gyro = np.zeros((n, 3))
    gyro[:, 0] = b
    est = fusion.complementary_roll(gyro, pseudoroll.PseudoRoll(np.zeros(n), np.zeros(n)),
                                    dt, alpha)
    assert est[-1] == pytest.approx((1 - alpha) * b * dt / alpha, rel=1e-9)


def test_kalman_filter_matches_a_matrix_implementation():
    # Independent formulation of eq. B.10-B.12 with 2x2 matrices.
    rng = np.random.default_rng(3)
    n, dt = 400, 1e-3
    gyro = np.zeros((n, 3))
    gyro[:, 0] = rng.normal(0.02, 0.05, n)
    pseudo = pseudoroll.PseudoRoll(rng.normal(0, 0.2, n), rng.normal(0, 0.5, n), 0.05)
    q, r, p0 = (9e-4, 3e-4), 0.5, np.array([[1e-3, 2e-5], [2e-5, 1e-4]])
    out = fusion.kalman_roll(gyro, pseudo, dt, *q, r, phi0=0.03, bias0=0.01, p0=p0)
    F = np.array([[1, -dt], [0, 1]])
    H = np.array([[1.0, 0.0]])
    Q = np.diag(q) * dt
    x, P = np.array([0.03, 0.01]), p0.copy()
    for k in range(n):
        W = math.exp(-x[0] ** 2 / 0.05)
        z = W * pseudo.primary[k] + (1 - W) * pseudo.secondary[k]
        if k:
            x = F @ x + np.array([dt, 0]) * gyro[k - 1, 0]
            P = F @ P @ F.T + Q
        K = P @ H.T / (H @ P @ H.T + r)
        x = x + (K * (z - x[0])).ravel()
        P = (np.eye(2) - K @ H) @ P
        assert out.phi[k] == pytest.approx(x[0], abs=1e-13)
        assert out.bias[k] == pytest.approx(x[1], abs=1e-13)
        assert out.phi_variance[k] == pytest.approx(P[0, 0], rel=1e-9)


def test_complementary_fuse_matches_the_recursion():
    rng = np.random.default_rng(4)
    rate, absolute = rng.normal(size=(2, 500))
    est = fusion.complementary_fuse(rate, absolute, 1e-3, 0.01, initial=0.3)
    x, ref = 0.3, []
    for r, a in zip(rate, absolute, strict=True):
        x = 0.99 * (x + r * 1e-3) + 0.01 * a
        ref.append(x)
    np.testing.assert_allclose(est, ref, atol=1e-13)


def test_filter_argument_validation():
    n = 10
    pseudo = pseudoroll.PseudoRoll(np.zeros(n), np.zeros(n))
    with pytest.raises(BikeoptInputError, match="alpha"):
        fusion.complementary_roll(np.zeros((n, 3)), pseudo, 1e-3, alpha=1.5)
    with pytest.raises(BikeoptInputError, match="gyro"):
        fusion.complementary_roll(np.zeros((n, 2)), pseudo, 1e-3)
    with pytest.raises(BikeoptInputError, match="p0"):
        fusion.kalman_roll(np.zeros((n, 3)), pseudo, 1e-3, p0=[[1, 0], [0, -1]])
    with pytest.raises(BikeoptInputError, match="pseudo"):
        fusion.kalman_roll(np.zeros((n + 1, 3)), pseudo, 1e-3)
    with pytest.raises(BikeoptInputError, match="detrend"):
        orientation.integrate(np.zeros(n), 1e-3, "quadratic")


# --- acceptance on synthetic raw logs -------------------------------------------------------

RIDES = [(500, 2.6, "haptics-on"), (501, 3.7, "haptics-off"), (502, 4.5, "haptics-on"),
         (503, 5.6, "haptics-off")]


@pytest.fixture(scope="module")
def synthetic_rides():
    """Four 40 s perturbed rides (2 s quiet lead-in) as validated raw logs, with truth."""
    return raw_rides(RIDES, seed=2024)


def _rms_deg(a, b):
    return math.degrees(math.sqrt(np.mean((np.asarray(a) - b) ** 2)))


@pytest.mark.parametrize("pseudo", ["kinematic", "sanjurjo"])
@pytest.mark.parametrize("roll", ["kalman", "complementary"])
def test_online_roll_within_0_3_deg_rms_of_truth(synthetic_rides, roll, pseudo):
    # Issue 8's criterion, with either pseudo measurement and its default tuning.
    settings = states.Settings(roll=roll, heading="linear", roll_pseudo=pseudo)
    errors = [_rms_deg(states.estimate_states(log, cal, settings, quiet=2.0).signals["phi"],
                       truth.phi) for truth, log, cal, _ in synthetic_rides]
    assert max(errors) < 0.3, errors


def test_thesis_tuning_is_worse_on_perturbed_rides(synthetic_rides):
    # With the thesis's online constants (alpha = 0.0022; B.11-B.12) the steady-turn pseudo
    # measurement's error during perturbations leaks into the roll (docs/sensors.md).
    truth, log, cal, _ = synthetic_rides[2]
    thesis = states.Settings(roll="complementary", heading="linear", roll_alpha=0.0022,
                             roll_pseudo="sanjurjo")
    err = _rms_deg(states.estimate_states(log, cal, thesis, quiet=2.0).signals["phi"],
                   truth.phi)
    assert err > 0.5


@pytest.mark.parametrize("pseudo", ["kinematic", "sanjurjo"])
def test_kalman_bias_within_10_percent_of_injected(synthetic_rides, pseudo):
    # No quiet window: the filter starts at zero bias with a prior of 0.05 rad/s (the
    # MPU-9250's zero-rate spec is +-5 deg/s) and must find the injected bias itself.
    for _, log, cal, model in synthetic_rides:
        settings = states.Settings(roll="kalman", heading="linear", roll_pseudo=pseudo)
        est = states.estimate_states(log, cal, settings, quiet=0.0)
        injected = (cal.misalignment.matrix @ np.asarray(model.gyro_bias))[0]
        assert est.roll_bias[-1] == pytest.approx(injected, rel=0.10)


def test_offline_linear_roll_on_synthetic_rides(synthetic_rides):
    # B.1's reference method: roll is zero-mean, so linear detrending is accurate too.
    settings = states.Settings(roll="linear", heading="linear")
    for truth, log, cal, _ in synthetic_rides:
        phi = states.estimate_states(log, cal, settings).signals["phi"]
        assert _rms_deg(phi, truth.phi) < 0.4
