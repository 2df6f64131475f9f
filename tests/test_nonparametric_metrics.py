"""Chapter-2 metrics: VAF forms (eq. 2.8, 3.13), power spectral centroid (eq. 2.7), delay."""

import numpy as np
import pytest

from bikeopt.errors import BikeoptInputError
from bikeopt.nonparametric.metrics import power_spectral_centroid, relative_delay, vaf


def test_vaf_forms_by_hand():
    y, yhat = [1.0, 2.0, 3.0], [1.0, 2.0, 2.0]
    # energy (eq. 3.13): 1 - 1/14; variance (eq. 2.8): var([0, 0, 1]) / var(y) = (2/9) / (2/3).
    assert vaf(y, yhat, "energy") == pytest.approx(100 * (1 - 1 / 14), abs=1e-12)
    assert vaf(y, yhat, "variance") == pytest.approx(100 * (1 - 1 / 3), abs=1e-12)


def test_variance_form_ignores_offsets_energy_form_does_not():
    y = np.sin(np.linspace(0, 6, 200))
    assert vaf(y, y + 1.0, "variance") == pytest.approx(100.0, abs=1e-9)
    assert vaf(y, y + 1.0, "energy") < 0.0


def test_vaf_rejects_unknown_form():
    with pytest.raises(BikeoptInputError, match="form"):
        vaf([1.0, 2.0], [1.0, 2.0], "percent")


def test_vaf_rejects_mismatched_lengths():
    with pytest.raises(BikeoptInputError, match="yhat"):
        vaf([1.0, 2.0, 3.0], [1.0, 2.0])


@pytest.mark.parametrize("f0", [0.8, 1.3, 2.7])
def test_psc_of_a_pure_sinusoid_is_its_frequency(f0):
    fs = 1000.0
    t = np.arange(60000) / fs
    psc = power_spectral_centroid(np.sin(2 * np.pi * f0 * t + 0.3), fs)
    # On the 0.1 Hz grid of 10 s segments the Hann window spreads the tone symmetrically.
    assert psc.x == pytest.approx(f0, abs=1e-9)
    # Hann leakage puts 1/6, 2/3, 1/6 of the power A^2/2 into three bins of width 0.1 Hz:
    # sum S^2 / sum S = (A^2 / 2 / 0.1) (1/36 + 4/9 + 1/36) = 2.5 for A = 1.
    assert psc.y == pytest.approx(2.5, rel=1e-9)


def test_psc_of_an_off_grid_sinusoid_is_close_to_its_frequency():
    fs = 200.0
    t = np.arange(12000) / fs
    psc = power_spectral_centroid(np.sin(2 * np.pi * 1.2345 * t), fs)
    assert psc.x == pytest.approx(1.2345, abs=0.005)


def test_psc_of_two_tones_is_their_power_weighted_frequency():
    fs = 500.0
    t = np.arange(30000) / fs
    x = 1.0 * np.sin(2 * np.pi * 1.0 * t) + 2.0 * np.sin(2 * np.pi * 3.0 * t)
    # Powers 1/2 and 2: centroid (1 * 0.5 + 3 * 2) / 2.5 = 2.6 Hz.
    assert power_spectral_centroid(x, fs).x == pytest.approx(2.6, abs=1e-9)


def test_psc_ignores_power_above_5_hz():
    fs = 500.0
    t = np.arange(30000) / fs
    low = np.sin(2 * np.pi * 2.0 * t)
    assert power_spectral_centroid(low + 3 * np.sin(2 * np.pi * 8.0 * t), fs).x == \
        pytest.approx(2.0, abs=1e-6)


def test_psc_rejects_band_above_nyquist():
    with pytest.raises(BikeoptInputError, match="band"):
        power_spectral_centroid(np.ones(100), 8.0, band=5.0)


def test_psc_rejects_non_finite_signal():
    x = np.ones(100)
    x[3] = np.inf
    with pytest.raises(BikeoptInputError, match="finite"):
        power_spectral_centroid(x, 100.0)


def test_psc_rejects_signal_without_low_frequency_power():
    with pytest.raises(BikeoptInputError, match="power below"):
        power_spectral_centroid(np.zeros(2000), 100.0)


def test_relative_delay_sign_follows_fig_2_5():
    fs = 1000.0
    t = np.arange(3080) / fs

    def pulse(t0):
        return np.exp(-(((t - t0) / 0.05) ** 2)) - 0.5 * np.exp(-(((t - t0 - 0.2) / 0.08) ** 2))

    # "Negative value means that the feedback on signal is delayed" (Fig. 2.5 caption).
    assert relative_delay(pulse(0.518), pulse(0.5), fs) == pytest.approx(-0.018, abs=1e-12)
    assert relative_delay(pulse(0.5), pulse(0.507), fs) == pytest.approx(0.007, abs=1e-12)
    assert relative_delay(pulse(0.5), pulse(0.5), fs) == 0.0


def test_relative_delay_rejects_different_lengths():
    with pytest.raises(BikeoptInputError):
        relative_delay(np.ones(10), np.ones(11), 100.0)
