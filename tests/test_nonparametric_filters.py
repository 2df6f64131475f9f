"""Zero-phase Butterworth filters of the IRFs (3.2 step 2) and outputs (2.3.4)."""

import numpy as np
import pytest
from scipy import signal

from bikeopt.errors import BikeoptInputError
from bikeopt.nonparametric.filters import filter_irf, smooth


def test_eighth_order_butterworth_halves_the_amplitude_at_the_cutoff():
    fs = 1000.0
    t = np.arange(40000) / fs
    for f, expected in ((10.0, 0.5), (12.0, 1 / (1 + 1.2**16)), (2.0, 1 / (1 + 0.2**16))):
        # |H(f)|^2 of an order-8 Butterworth, squared magnitude since applied forward-backward.
        out = smooth(np.sin(2 * np.pi * f * t), fs)
        assert np.max(np.abs(out[15000:25000])) == pytest.approx(expected, rel=3e-3)


def test_filters_do_not_shift_in_time():
    fs = 1000.0
    t = np.arange(3080) / fs
    h = np.exp(-(((t - 0.6) / 0.08) ** 2)) * np.sin(2 * np.pi * 2 * t)
    noisy = h + 0.05 * np.random.default_rng(0).standard_normal(t.size)
    out = filter_irf(noisy, fs)
    c = signal.correlate(out, h)
    assert signal.correlation_lags(t.size, t.size)[np.argmax(c)] == 0
    # Band-limited content (2 Hz) passes; the white noise above 10 Hz is mostly removed.
    assert np.max(np.abs(out - h)) < 0.03


def test_irf_filter_treats_the_response_as_zero_outside_its_lags():
    fs = 200.0
    rng = np.random.default_rng(4)
    h = np.concatenate(([0.0], rng.standard_normal(100) * np.exp(-np.arange(100) / 20.0)))
    # Reference: the same IRF embedded in a long run of zeros, filtered with scipy directly.
    sos = signal.butter(8, 10.0, output="sos", fs=fs)
    embedded = np.concatenate((np.zeros(400), h, np.zeros(400)))
    ref = signal.sosfiltfilt(sos, embedded, padtype=None)[400:400 + h.size]
    np.testing.assert_allclose(filter_irf(h, fs), ref, atol=1e-12)


def test_irf_filter_works_column_wise():
    fs = 200.0
    h = np.random.default_rng(1).standard_normal((300, 3))
    both = filter_irf(h, fs)
    for j in range(3):
        np.testing.assert_allclose(both[:, j], filter_irf(h[:, j], fs), atol=1e-12)


def test_rejects_cutoff_above_nyquist():
    with pytest.raises(BikeoptInputError, match="cutoff"):
        filter_irf(np.ones(100), 15.0, cutoff=10.0)


def test_rejects_bad_order():
    with pytest.raises(BikeoptInputError, match="order"):
        smooth(np.ones(100), 200.0, order=0)


def test_rejects_non_finite_input():
    with pytest.raises(BikeoptInputError, match="finite"):
        smooth(np.array([1.0, np.nan, 2.0]), 200.0)
