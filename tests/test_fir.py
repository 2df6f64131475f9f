"""FIR least squares (thesis eq. 2.3-2.6): exactness against dense solves and known systems."""

import numpy as np
import pytest
import scipy.linalg
from scipy import signal

from bikeopt.errors import BikeoptInputError
from bikeopt.nonparametric.fir import fir_lstsq, fir_predict, n_taps


def pulse_train(rng, n, fs, width=0.25, gap=(3.5, 5.5), quiet_end=3.0):
    """Unilateral half-sine pulls like the lateral experiments (a coloured, non-zero-mean input),
    none starting in the last ``quiet_end`` seconds."""
    w = np.zeros(n)
    m = int(width * fs)
    k = int(rng.integers(0, int(fs)))
    while k + quiet_end * fs <= n:
        w[k:k + m] = rng.uniform(60, 140) * np.sin(np.pi * np.arange(m) / m)
        k += int(rng.uniform(*gap) * fs)
    return w


def dense_lstsq(w, y, taps, dt):
    """The textbook solve of eq. 2.6 with the N x T matrix W of eq. 2.5 formed explicitly."""
    W = scipy.linalg.toeplitz(w, np.zeros(taps)) * dt
    return np.linalg.lstsq(W, y, rcond=None)[0]


@pytest.mark.parametrize("method", ["pcg", "cholesky"])
@pytest.mark.parametrize("kind", ["white", "pulses"])
def test_structured_solvers_match_dense_lstsq(method, kind):
    rng = np.random.default_rng(11)
    n, taps, fs = 600, 45, 50.0
    w = rng.standard_normal(n) if kind == "white" else pulse_train(rng, n, fs, 0.2, (0.5, 1.0), 0.3)
    b, a = signal.butter(2, 0.2)
    y = np.column_stack([signal.lfilter(b, a, w) + 0.3 * rng.standard_normal(n),
                         rng.standard_normal(n)])  # an output unrelated to w, too
    ref = dense_lstsq(w, y, taps, 1 / fs)
    sol = fir_lstsq(w, y, taps, 1 / fs, method=method)
    assert sol.method == method
    np.testing.assert_allclose(sol.irf, ref, rtol=0, atol=1e-8 * np.abs(ref).max())
    # One output at a time gives the same taps as solving both together.
    single = fir_lstsq(w, y[:, 0], taps, 1 / fs, method=method).irf
    np.testing.assert_allclose(single, ref[:, 0], rtol=0, atol=1e-8 * np.abs(ref).max())


def test_pcg_falls_back_to_cholesky_when_not_converged():
    rng = np.random.default_rng(5)
    w = rng.standard_normal(300)
    y = rng.standard_normal(300)
    sol = fir_lstsq(w, y, 30, method="pcg", maxiter=0)
    assert sol.method == "cholesky" and sol.iterations == 0
    ref = dense_lstsq(w, y, 30, 1.0)
    np.testing.assert_allclose(sol.irf, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_noise_free_stable_system_recovers_its_impulse_response():
    """A known stable discrete system: the FIR taps are its Markov parameters divided by dt."""
    rng = np.random.default_rng(2)
    fs = 200.0
    dt = 1 / fs
    taps = n_taps(3.08, fs)
    # A 1.5 Hz resonance with a one-sample delay that has died out (1e-8) by 3.08 s.
    pole = np.exp((-6.0 + 2j * np.pi * 1.5) * dt)
    a = np.poly([pole, np.conj(pole)]).real
    b = np.array([0.0, 0.02, -0.01])
    w = pulse_train(rng, int(60 * fs), fs)
    y = signal.lfilter(b, a, w)
    impulse = np.zeros(taps)
    impulse[0] = 1.0
    truth = signal.lfilter(b, a, impulse) / dt
    sol = fir_lstsq(w, y, taps, dt)
    # The last taps carry the (1e-8) truncated tail, amplified by the low-pass input.
    assert np.max(np.abs(sol.irf - truth)) < 1e-4 * np.max(np.abs(truth))
    vaf = 100 * (1 - np.sum((truth - sol.irf) ** 2) / np.sum(truth**2))
    assert vaf > 99.9
    # The model output with these taps reproduces the measurement (eq. 2.3 with its dt).
    np.testing.assert_allclose(fir_predict(sol.irf, w, dt), y, rtol=0, atol=1e-6 * np.abs(y).max())


def test_predict_is_the_scaled_causal_convolution():
    rng = np.random.default_rng(3)
    h = rng.standard_normal((20, 2))
    w = rng.standard_normal(100)
    out = fir_predict(h, w, 0.01)
    for j in range(2):
        np.testing.assert_allclose(out[:, j], 0.01 * np.convolve(w, h[:, j])[:100], atol=1e-12)


def test_taps_of_the_thesis_length():
    assert n_taps(3.08, 1000.0) == 3080  # issue 5: 3,080 taps at 1 kHz
    assert n_taps(3.08, 200.0) == 616


@pytest.mark.parametrize("length, rate", [(0.0, 1000.0), (3.08, -1.0), (1e-6, 100.0)])
def test_n_taps_rejects_bad_lengths(length, rate):
    with pytest.raises(BikeoptInputError):
        n_taps(length, rate)


def test_rejects_output_of_other_length():
    with pytest.raises(BikeoptInputError, match="y = "):
        fir_lstsq(np.ones(10), np.ones(9), 3)


def test_rejects_non_finite_samples():
    w = np.ones(10)
    w[4] = np.nan
    with pytest.raises(BikeoptInputError, match="finite"):
        fir_lstsq(w, np.ones(10), 3)


def test_rejects_more_taps_than_samples():
    with pytest.raises(BikeoptInputError, match="taps"):
        fir_lstsq(np.ones(10), np.ones(10), 11)


def test_rejects_zero_perturbation():
    with pytest.raises(BikeoptInputError, match="not identically zero"):
        fir_lstsq(np.zeros(10), np.ones(10), 3)


def test_rejects_perturbation_that_misses_lags():
    # Only the last sample is non-zero: lags >= 1 are never excited, W^T W is singular.
    w = np.zeros(20)
    w[-1] = 1.0
    with pytest.raises(BikeoptInputError, match="excites all T"):
        fir_lstsq(w, np.ones(20), 5)


def test_rejects_unknown_method():
    with pytest.raises(BikeoptInputError, match="method"):
        fir_lstsq(np.ones(10), np.ones(10), 3, method="levinson")


def test_rejects_bad_sample_interval():
    with pytest.raises(BikeoptInputError, match="dt"):
        fir_lstsq(np.ones(10), np.ones(10), 3, dt=0.0)
