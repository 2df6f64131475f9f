"""Resampling 1000 -> 200 Hz: band-limited signals kept to 1e-3, aliases removed, times kept."""

from __future__ import annotations

import numpy as np
import pytest

from bikeopt.data import resample
from bikeopt.data.resample import antialias_filter, rational_ratio, resample_run, resample_time
from bikeopt.errors import BikeoptInputError


def _multisine(t, f_max, seed):
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.05, f_max, 40)
    phase = rng.uniform(0, 2 * np.pi, 40)
    amp = rng.normal(size=40)
    return (amp[:, None] * np.sin(2 * np.pi * f[:, None] * t + phase[:, None])).sum(axis=0)


@pytest.mark.parametrize("f_max", [10.0, 40.0, 79.0])
def test_band_limited_signal_is_kept_to_1e3_relative(f_max):
    # The analytic signal sampled directly at 200 Hz is the reference. Inside the pass band
    # (80 Hz) it is kept to 1e-3 away from the ends (the filter's half length, 126 ms); signals
    # in the band the fits use (below 10 Hz) are kept to 1e-3 up to the first and last sample.
    t = np.arange(30_000) / 1000.0
    x = _multisine(t, f_max, seed=int(f_max))
    y = resample(x, 1000.0, 200.0)
    exact = _multisine(np.arange(6000) / 200.0, f_max, seed=int(f_max))
    assert y.shape == exact.shape
    rel = np.abs(y - exact) / np.max(np.abs(exact))
    half = (antialias_filter(1, 5).size // 2) // 5 + 1
    assert np.max(rel[half:-half]) < 1e-3
    if f_max <= 10.0:
        assert np.max(rel) < 1e-3


def test_frequencies_above_the_new_nyquist_are_removed():
    # Without the anti-alias filter, 130, 310 and 480 Hz would fold onto 70, 90 and 20 Hz.
    t = np.arange(20_000) / 1000.0
    alias = sum(np.sin(2 * np.pi * f * t) for f in (130.0, 310.0, 480.0))
    y = resample(alias, 1000.0, 200.0)
    assert np.max(np.abs(y[100:-100])) < 3e-4  # 80 dB stop band, three tones


def test_filter_has_unit_gain_and_linear_phase():
    h = antialias_filter(1, 5)
    assert h.size % 2 == 1 and np.allclose(h, h[::-1], atol=0)  # symmetric: zero phase
    assert abs(h.sum() - 1.0) < 1e-4


def test_time_keeps_its_start_and_the_input_sample_times():
    t = 3.217 + np.arange(1003) / 1000.0
    out = resample_time(t, 1000.0, 200.0)
    assert out[0] == t[0] and out.size == 201 and np.array_equal(out, t[::5])


def test_resampled_run_and_dataset(tmp_path):
    from bikeopt.data import load_dataset, write_dataset
    from bikeopt.data.synthetic import default_settings, synthesize

    d = load_dataset(synthesize(default_settings("lateral", riders=1, duration=10.0,
                                                 speeds=(3.6,), conditions=("haptics-on",)),
                                tmp_path / "src"))
    run = d.runs[0]
    low = resample_run(run, 200.0)
    assert low.sample_rate == 200.0 and low.n_samples == 2000 and low.time[0] == run.time[0]
    assert np.array_equal(low.time, run.time[::5])
    # The truth on the 5 ms grid is the noise-free signal: resampling the noisy record lands on
    # it to within the sensor noise left in the pass band (sigma * sqrt(0.9 * 200 / 1000)).
    truth = np.load(d.path / d.truth["signals"][run.run_id]["file"])
    err = low.signals["phi"] - truth["phi"]
    assert np.std(err) < 0.002 * np.sqrt(0.18) * 1.1
    back = load_dataset(write_dataset(tmp_path / "low", d.resampled(200.0)))
    assert back.sample_rate == 200.0 and np.array_equal(back.runs[0].time, low.time)


def test_bad_rates_are_clear_errors():
    assert rational_ratio(1000.0, 200.0) == (1, 5)
    with pytest.raises(BikeoptInputError, match="rate_out"):
        rational_ratio(1000.0, 333.3333)
    with pytest.raises(BikeoptInputError, match="rate_in"):
        resample(np.zeros(10), 0.0, 200.0)
