"""Rider torque (eq. C.1), spline derivatives, handlebar fit (eq. C.2-C.4) and the double PD
steer-by-wire controller (eq. 2.1-2.2)."""

import math

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from bikeopt.errors import BikeoptInputError
from bikeopt.sensors import synthetic, torque
from bikeopt.sensors.steerbywire import (
    DoublePDGains,
    Handlebar,
    controller_torques,
    simulate_handlebar,
)
from bikeopt.sensors.truth import demo_truth

RATE = 1000.0


def test_lsq_spline_derivatives_of_a_smooth_signal():
    t = np.arange(0, 5, 1 / RATE)
    w = 2 * np.pi * 1.5
    d = torque.spline_derivatives(t, 0.1 * np.sin(w * t))
    inner = slice(100, -100)
    # Cubic-spline approximation bounds with knots h = 20 ms: h^4 |f4| / 384 for the value,
    # about h^3 |f4| / 24 and h^2 |f4| / 12 for the derivatives (f4 = 0.1 w^4, the fourth
    # derivative's amplitude).
    h, f4 = 0.02, 0.1 * w**4
    np.testing.assert_allclose(d.angle[inner], 0.1 * np.sin(w * t)[inner], atol=h**4 * f4 / 384)
    np.testing.assert_allclose(d.rate[inner], 0.1 * w * np.cos(w * t)[inner],
                               atol=h**3 * f4 / 24)
    np.testing.assert_allclose(d.acceleration[inner], -0.1 * w**2 * np.sin(w * t)[inner],
                               atol=h**2 * f4 / 12)


def test_quantized_encoder_needs_the_least_squares_spline():
    # 13-bit encoder: the interpolating spline's acceleration is dominated by quantization
    # steps (thesis C.1: "completely corrupted"); least-squares splines average them out, the
    # more so the wider their knots.
    t = np.arange(0, 5, 1 / RATE)
    w = 2 * np.pi * 1.5
    true_acc = -0.1 * w**2 * np.sin(w * t)
    angle = synthetic.SensorModel().quantize_angle(0.1 * np.sin(w * t))
    inner = slice(100, -100)

    def rel_error(knots):
        acc = torque.spline_derivatives(t, angle, knots).acceleration
        return np.sqrt(np.mean((acc - true_acc)[inner] ** 2)) / np.std(true_acc)

    assert rel_error(None) > 10.0
    assert rel_error(0.02) < 0.15
    assert rel_error(0.05) < 0.02


def test_rider_torque_of_an_analytic_handlebar_motion():
    # C.1 with theta = A sin(w t): T_H = -I A w^2 sin + b A w cos + T_PDH.
    t = np.arange(0, 4, 1 / RATE)
    A, w = 0.05, 2 * np.pi * 1.2
    h = Handlebar(0.096, 0.2663)
    t_pdh = 0.4 * np.cos(2 * np.pi * 0.5 * t)
    T = torque.rider_torque(t, A * np.sin(w * t), t_pdh, h)
    exact = -h.inertia * A * w**2 * np.sin(w * t) + h.damping * A * w * np.cos(w * t) + t_pdh
    # The spline acceleration bound h^2 |theta4| / 12 (h = 20 ms), times I_H.
    bound = h.inertia * 0.02**2 * A * w**4 / 12
    np.testing.assert_allclose(T[100:-100], exact[100:-100], atol=bound)


def test_rider_torque_recovered_from_a_synthetic_ride():
    # The handlebar is simulated under the truth's rider torque and the PD controller with
    # quantized encoders; C.1 must give that torque back (10 Hz low-pass on both: the 1 kHz
    # controller output carries the derivative of quantization steps).
    sos = butter(4, 10.0, fs=RATE, output="sos")
    for condition in ("haptics-on", "haptics-off"):
        truth = demo_truth(7, 30.0, 4.5, condition)
        cols = synthetic.ride_log(truth, synthetic.SensorModel(), rng=np.random.default_rng(7))
        T = torque.rider_torque(cols["time_s"], cols["handlebar_angle_rad"],
                                cols["torque_handlebar_Nm"])
        err = sosfiltfilt(sos, T) - sosfiltfilt(sos, truth.T_delta)
        assert np.sqrt(np.mean(err**2)) < 0.03 * np.std(truth.T_delta)


@pytest.mark.parametrize("noise_free, knots, tol", [(True, 0.02, 1e-4), (True, 0.05, 1e-3),
                                                    (False, 0.05, 0.01)])
def test_handlebar_inertia_and_damping_within_1_percent(noise_free, knots, tol):
    # Three spring-oscillation tests (K = 555 N/m, alpha = 0.1 m) of the thesis's handlebar
    # (I_H = 0.0960 kg m^2, b_m = 0.2663 N m s/rad); quantized by the 13-bit encoder unless
    # noise free.
    h = Handlebar(0.0960, 0.2663)
    model = synthetic.SensorModel(noise_free=noise_free)
    tests = []
    for amplitude in (0.3, -0.2, 0.25):
        cols = synthetic.oscillation_log(h, 555.0, 0.1, amplitude, model=model)
        tests.append((cols["time_s"], cols["handlebar_angle_rad"]))
    fit = torque.fit_handlebar(tests, 555.0, 0.1, knot_spacing=knots)
    assert fit.handlebar.inertia == pytest.approx(0.0960, rel=tol)
    assert fit.handlebar.damping == pytest.approx(0.2663, rel=tol)
    assert fit.inertia.shape == (3,)


def test_handlebar_fit_rejects_a_still_handlebar():
    t = np.arange(0, 2, 1 / RATE)
    with pytest.raises(BikeoptInputError, match="free oscillation"):
        torque.fit_handlebar([(t, np.zeros_like(t))], 555.0, 0.1)


def test_spline_rejects_a_knot_spacing_below_two_samples():
    t = np.arange(0, 1, 1 / RATE)
    with pytest.raises(BikeoptInputError, match="knot_spacing"):
        torque.spline_derivatives(t, np.sin(t), knot_spacing=0.0015)


def test_double_pd_controller_equations():
    # Eq. 2.1-2.2 with the backward-difference error rate.
    g = DoublePDGains(K_PH=50.0, K_DH=0.7, K_PF=110.0, K_DF=1.6)
    theta = np.array([0.0, 0.01, 0.03])
    delta = np.array([0.0, 0.0, 0.01])
    T_h, T_f = controller_torques(theta, delta, 1e-3, g)
    e = theta - delta
    rate = np.array([0.0, (e[1] - e[0]) / 1e-3, (e[2] - e[1]) / 1e-3])
    np.testing.assert_allclose(T_h, 50.0 * e + 0.7 * rate)
    np.testing.assert_allclose(T_f, 110.0 * e + 1.6 * rate)
    assert g.for_condition("haptics-off").K_PH == 0.0


def test_free_handlebar_under_constant_torque_matches_the_analytic_solution():
    # Haptics off (no handlebar motor): I theta'' + b theta' = T, from rest.
    h = Handlebar(0.096, 0.2663)
    n, dt, T = 2000, 1e-3, 0.5
    theta, t_pdh = simulate_handlebar(np.full(n, T), np.zeros(n), dt,
                                      DoublePDGains().for_condition("haptics-off"), h)
    t = np.arange(n) * dt
    tau = h.inertia / h.damping
    exact = T / h.damping * (t - tau * (1 - np.exp(-t / tau)))
    np.testing.assert_allclose(theta, exact, atol=1e-12)
    assert np.all(t_pdh == 0.0)


def test_handlebar_settles_at_torque_over_stiffness():
    # Haptics on, fork held at zero: the handlebar settles where K_PH theta = T_H.
    g = DoublePDGains()
    theta, t_pdh = simulate_handlebar(np.full(5000, 1.0), np.zeros(5000), 1e-3, g)
    assert theta[-1] == pytest.approx(1.0 / g.K_PH, rel=1e-6)
    assert t_pdh[-1] == pytest.approx(1.0, rel=1e-6)


def test_firmware_gains_in_si_units():
    g = DoublePDGains()
    assert g.K_PH == pytest.approx(0.9 * 180 / math.pi)
    assert g.K_DF == pytest.approx(0.029 * 180 / math.pi)
    with pytest.raises(BikeoptInputError, match="K_DH"):
        DoublePDGains(K_DH=-1.0)
