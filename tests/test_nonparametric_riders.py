"""Mean rider, median rider and non-parametric outputs (thesis 3.2 steps 3-4)."""

import numpy as np
import pytest
from scipy import signal

from bikeopt.errors import BikeoptInputError
from bikeopt.nonparametric.riders import mean_rider, median_rider, nonparametric_output

KEYS = [(speed, out) for speed in (2.8, 3.6, 4.7) for out in ("delta", "phi", "psi")]


def group_with_mean_rider(chosen="r3", n=6, seed=0):
    """Riders base + d_i with sum_i d_i = 0 and d_chosen = 0: the chosen rider is the mean."""
    rng = np.random.default_rng(seed)
    names = [f"r{i}" for i in range(1, n + 1)]
    irfs = {name: {} for name in names}
    t = np.linspace(0, 3, 300)
    for key in KEYS:
        base = np.sin(2 * np.pi * rng.uniform(0.5, 1.5) * t) * np.exp(-t)
        others = [nm for nm in names if nm != chosen]
        d = rng.normal(0, 0.3, (len(others), t.size))
        d -= d.mean(axis=0)
        for name, dev in zip(others, d, strict=True):
            irfs[name][key] = base + dev
        irfs[chosen][key] = base
    return irfs


def test_median_rider_is_the_rider_equal_to_the_mean():
    for chosen in ("r1", "r3", "r6"):
        irfs = group_with_mean_rider(chosen)
        med = median_rider(irfs)
        assert med.rider == chosen
        assert med.score == pytest.approx(100.0, abs=1e-9)
        assert all(med.scores[r] < 100.0 for r in irfs if r != chosen)


def test_mean_rider_by_hand():
    irfs = {"a": {"k": [1.0, 2.0]}, "b": {"k": [3.0, 6.0]}, "c": {"j": [1.0]}}
    mean = mean_rider(irfs)
    np.testing.assert_allclose(mean.mean["k"], [2.0, 4.0])
    np.testing.assert_allclose(mean.std["k"], [np.sqrt(2.0), np.sqrt(8.0)])
    assert mean.count == {"k": 2, "j": 1}
    np.testing.assert_allclose(mean.std["j"], [0.0])


def test_median_rider_needs_full_coverage():
    irfs = group_with_mean_rider("r2")
    # r2 loses one speed: it cannot win on fewer keys even though it matches the mean elsewhere.
    for key in [k for k in KEYS if k[0] == 4.7]:
        del irfs["r2"][key]
    med = median_rider(irfs)
    assert "r2" not in med.eligible
    assert med.rider != "r2"
    assert med.rider == max(med.eligible, key=lambda r: med.scores[r])


def test_median_rider_score_is_the_mean_of_energy_vafs():
    irfs = group_with_mean_rider("r1")
    med = median_rider(irfs)
    mean = mean_rider(irfs)
    h, m = irfs["r4"][KEYS[2]], mean.mean[KEYS[2]]
    assert med.vafs["r4"][KEYS[2]] == pytest.approx(100 * (1 - np.sum((m - h) ** 2) /
                                                            np.sum(m**2)), rel=1e-12)
    assert med.scores["r4"] == pytest.approx(np.mean(list(med.vafs["r4"].values())), rel=1e-12)


def test_rejects_irfs_of_different_lengths():
    with pytest.raises(BikeoptInputError, match="length"):
        mean_rider({"a": {"k": np.ones(5)}, "b": {"k": np.ones(6)}})


def test_rejects_empty_group():
    with pytest.raises(BikeoptInputError, match="non-empty"):
        median_rider({})


def test_nonparametric_output_reproduces_the_system_it_came_from():
    """Convolving a known system's IRF (Markov parameters / dt) with w gives its output."""
    fs = 200.0
    b, a = signal.cheby1(3, 1, 4.0, fs=fs)
    impulse = np.zeros(2000)  # long enough for the Chebyshev response to die out (1e-12)
    impulse[0] = 1.0
    h = signal.lfilter(b, a, impulse) * fs
    w = np.random.default_rng(7).standard_normal(4000)
    out = nonparametric_output({"delta": h}, w, fs)
    np.testing.assert_allclose(out["delta"], signal.lfilter(b, a, w), atol=1e-9)


def test_nonparametric_output_rejects_bad_rate():
    with pytest.raises(BikeoptInputError, match="sample_rate"):
        nonparametric_output({"delta": np.ones(3)}, np.ones(10), 0.0)
