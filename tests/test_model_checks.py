"""Residual tests (bikeopt.estimation.modelchecks): calibration, power, the figure.

The perturbation is a seeded lateral pulse train (two runs, 60 s and 40 s at 200 Hz, held
fixed: the test conditions on ``w``); the residuals under H0 are independent of it: white noise,
white noise through a 1 Hz low-pass, and a slow oscillation (AR(2) at 0.5 Hz, damping 0.2, as
a closed loop leaves them), the coloured two with a white floor (sensor noise). Rates are
compared with binomial ranges, means with their Monte Carlo standard errors; nothing is a
recorded number.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.signal as ss
from scipy.linalg import matmul_toeplitz
from scipy.stats import binom, chi2

from bikeopt.data.pulses import LATERAL_PULSES, draw_pulses, pulse_train
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.modelchecks import (
    CrossCorrelationTest,
    ModelChecks,
    WhitenessTest,
    check_model,
    cross_correlation_test,
    whiteness_test,
)
from bikeopt.plots.modelchecks import plot_model_checks

DT = 0.005
FS = 1.0 / DT
LENGTHS = (12000, 8000)  # 60 s and 40 s: runs of different length are pooled
LEVEL = 0.05
H0_REPLICATIONS = 300
POWER_REPLICATIONS = 60
BURN = 6000  # 30 s: the oscillation's start-up (decay 0.63 /s) is gone
FLOOR = 0.2  # white sensor-noise floor, relative to the coloured part's standard deviation


def _ar2(frequency, damping):
    """A resonance as an AR(2) filter (b, a), poles of the continuous one mapped by exp."""
    wn = 2 * np.pi * frequency
    radius = math.exp(-damping * wn * DT)
    angle = wn * math.sqrt(1 - damping**2) * DT
    return np.array([1.0]), np.array([1.0, -2 * radius * math.cos(angle), radius**2])


LOWPASS = ss.butter(2, 1.0, fs=FS)
OSCILLATION = _ar2(0.5, 0.2)


def _impulse(ba, n=40000):
    x = np.zeros(n)
    x[0] = 1.0
    return ss.lfilter(*ba, x)


def _std(ba):
    return float(np.sqrt(np.sum(_impulse(ba) ** 2)))


STD = {"lowpass": _std(LOWPASS), "oscillating": _std(OSCILLATION)}
FILTERS = {"lowpass": LOWPASS, "oscillating": OSCILLATION}


def _noise(rng, kind, n):
    """Stationary noise of unit variance (coloured part) plus the white floor."""
    if kind == "white":
        return rng.standard_normal(n)
    y = ss.lfilter(*FILTERS[kind], rng.standard_normal(n + BURN))[BURN:] / STD[kind]
    return y + FLOOR * rng.standard_normal(n)


def _autocovariance(kind, n):
    """Exact autocovariance of :func:`_noise` at lags 0..n-1."""
    h = _impulse(FILTERS[kind], n + 40000)
    f = np.fft.rfft(h, 2 * h.size)
    r = np.fft.irfft(np.abs(f) ** 2)[:n] / STD[kind] ** 2
    r[0] += FLOOR**2
    return r


def _residuals(rng):
    return {kind: [_noise(rng, kind, n) for n in LENGTHS]
            for kind in ("white", "lowpass", "oscillating")}


@pytest.fixture(scope="module")
def w():
    rng = np.random.default_rng(20240623)
    return [pulse_train(draw_pulses(rng, LATERAL_PULSES, n * DT), LATERAL_PULSES, n, DT)
            for n in LENGTHS]


@pytest.fixture(scope="module")
def model_error(w):
    """The response a wrong model leaves: w through a 1.5 Hz low-pass, 0.2 s late."""
    delay = int(round(0.2 / DT))
    ba = ss.butter(2, 1.5, fs=FS)
    return [np.concatenate((np.zeros(delay), ss.lfilter(*ba, x)[:-delay])) for x in w]


def _binomial_range(n, p=LEVEL, confidence=0.99):
    lo, hi = binom.interval(confidence, n, p)
    return int(lo), int(hi)


@pytest.fixture(scope="module")
def null_runs(w):
    """check_model on H0 residuals, replicated: per channel rejections, S/dof, r_j^2/P_jj."""
    rng = np.random.default_rng(7)
    out = {"family": []}
    for _ in range(H0_REPLICATIONS):
        checks = check_model(_residuals(rng), w, DT, level=LEVEL)
        out["family"].append(checks.rejected)
        for channel, test in checks.cross_correlation.items():
            rec = out.setdefault(channel, {"rejected": [], "s": [], "z2": [], "p": []})
            rec["rejected"].append(test.rejected)
            rec["s"].append(test.statistic / test.dof)
            rec["p"].append(test.p_value)
            # rho_j / band_j * z = r_j / sqrt(P_jj): the estimated variance's accuracy.
            z = chi2.isf(test.level, 1) ** 0.5
            rec["z2"].append(np.mean((z * np.asarray(test.rho) / np.asarray(test.band)) ** 2))
    return out


@pytest.mark.parametrize("channel", ["white", "lowpass", "oscillating"])
@pytest.mark.slow
def test_rejection_rate_under_h0_is_nominal(null_runs, channel):
    rec = null_runs[channel]
    count = int(np.sum(rec["rejected"]))
    lo, hi = _binomial_range(H0_REPLICATIONS)
    assert lo <= count <= hi, (channel, count, (lo, hi))
    # The whole distribution, not only its 5 % tail: S/dof has mean 1 under H0 (standard
    # error from the replications), the p-values are uniform (mean 1/2, sd 1/sqrt(12 R)).
    s = np.asarray(rec["s"])
    assert abs(s.mean() - 1.0) < 3 * s.std(ddof=1) / math.sqrt(s.size), s.mean()
    p = np.asarray(rec["p"])
    assert abs(p.mean() - 0.5) < 3 / math.sqrt(12 * p.size), p.mean()


def test_bonferroni_verdict_rate_is_at_most_the_level(null_runs):
    count = int(np.sum(null_runs["family"]))
    assert count <= _binomial_range(H0_REPLICATIONS)[1], count


@pytest.mark.parametrize("channel", ["white", "lowpass", "oscillating"])
def test_estimated_variance_matches_monte_carlo(null_runs, channel):
    # mean over blocks and replications of r_j^2 / P_jj is 1 if P_jj (estimated from each
    # replication's residuals) is the variance of r_j; the standard error comes from the
    # spread over replications (the blocks of one replication are correlated).
    z2 = np.asarray(null_runs[channel]["z2"])
    se = z2.std(ddof=1) / math.sqrt(z2.size)
    assert abs(z2.mean() - 1.0) < 3 * se, (z2.mean(), se)
    assert se < 0.05  # the check resolves a few percent


def _regressors_by_hand(w, width=20, blocks=30):
    """phi_j(t) = sum of w - mean(w) over lags j b .. (j+1) b - 1, zero before the start,
    centred per run; built by convolution (independent of the module's cumulative sums)."""
    mean = np.concatenate(w).mean()
    out = []
    for x in w:
        box = np.convolve(x - mean, np.ones(width))[:x.size]  # sum over lags 0..b-1
        phi = np.zeros((x.size, blocks))
        for j in range(blocks):
            phi[j * width:, j] = box[:x.size - j * width]
        out.append(phi - phi.mean(axis=0))
    return out


def test_covariance_formula_against_monte_carlo(w):
    """Var(r_j) by Monte Carlo against P_jj = 1/N^2 sum_k R_e(k) R_phi(k) with the exact R_e,
    and the module's rho against the correlation computed here."""
    phis = _regressors_by_hand(w)
    n = sum(LENGTHS)
    kind = "oscillating"
    r_e = _autocovariance(kind, max(LENGTHS))
    p = sum(phi.T @ matmul_toeplitz(r_e[:phi.shape[0]], phi) for phi in phis) / n**2
    rng = np.random.default_rng(11)
    draws = 500
    r = np.empty((draws, p.shape[0]))
    for i in range(draws):
        e = [_noise(rng, kind, m) for m in LENGTHS]
        r[i] = sum(phi.T @ (x - x.mean()) for phi, x in zip(phis, e, strict=True)) / n
    ratio = r**2 / np.diag(p)
    per_draw = ratio.mean(axis=1)
    se = per_draw.std(ddof=1) / math.sqrt(draws)
    assert abs(per_draw.mean() - 1.0) < 3 * se, (per_draw.mean(), se)
    assert se < 0.05
    s = np.einsum("ij,jk,ik->i", r, np.linalg.inv(p), r)  # the exact quadratic form
    assert abs(s.mean() - p.shape[0]) < 3 * s.std(ddof=1) / math.sqrt(draws), s.mean()
    # The module builds the same regressors: its rho equals r_j / sqrt(var e var phi_j).
    test = cross_correlation_test(e, w, DT)
    ec = [x - x.mean() for x in e]
    var_e = sum(float(x @ x) for x in ec) / n
    var_phi = sum(np.einsum("tj,tj->j", phi, phi) for phi in phis) / n
    expected = r[-1] / np.sqrt(var_e * var_phi)
    assert np.allclose(test.rho, expected, rtol=1e-9, atol=1e-12)
    assert len(test.lags) == 30 and test.lags[0] == pytest.approx(9.5 * DT)


@pytest.mark.slow
def test_model_error_is_found_and_the_white_formula_fails(w, model_error):
    rng = np.random.default_rng(13)
    error_rms = math.sqrt(np.mean(np.concatenate(model_error) ** 2))
    # The error's RMS against the residuals' RMS: 15 %; 20 % for the low-passed residuals,
    # whose power lies in the error's own band (at 15 % they are found in about 70 % at
    # level 0.05).
    share = {"white": 0.15, "lowpass": 0.20, "oscillating": 0.15}
    found = {c: 0 for c in share}
    white_formula = {"lowpass": 0, "oscillating": 0}
    coloured_formula = dict.fromkeys(white_formula, 0)
    for _ in range(POWER_REPLICATIONS):
        noise = _residuals(rng)
        wrong = {}
        for c, e in noise.items():
            rms = math.sqrt(np.mean(np.concatenate(e) ** 2))
            wrong[c] = [x + share[c] * rms / error_rms * m
                        for x, m in zip(e, model_error, strict=True)]
        checks = check_model(wrong, w, DT)
        for c, test in checks.cross_correlation.items():
            found[c] += test.rejected
        for c in white_formula:
            white_formula[c] += cross_correlation_test(noise[c], w, DT,
                                                       max_residual_lag=0).rejected
            coloured_formula[c] += cross_correlation_test(noise[c], w, DT).rejected
    for c, count in found.items():
        assert count >= 0.9 * POWER_REPLICATIONS, (c, count)
    hi = _binomial_range(POWER_REPLICATIONS)[1]
    for c in white_formula:
        # Under H0 the white-residual formula rejects most of the time: coloured residuals
        # make r vary far more than var(e) R_phi(0) / N^2 says; the coloured formula, on the
        # same residuals, stays within the binomial range of the level.
        assert white_formula[c] > max(hi, 0.5 * POWER_REPLICATIONS), (c, white_formula[c])
        assert coloured_formula[c] <= hi, (c, coloured_formula[c])


def test_whiteness_test_nominal_for_white_and_rejects_ar1():
    rng = np.random.default_rng(17)
    replications = 400
    rejected = sum(whiteness_test([rng.standard_normal(n) for n in LENGTHS], DT).rejected
                   for _ in range(replications))
    lo, hi = _binomial_range(replications)
    assert lo <= rejected <= hi, rejected
    ar1 = [ss.lfilter([1.0], [1.0, -0.5], rng.standard_normal(n)) for n in LENGTHS]
    test = whiteness_test(ar1, DT)
    assert test.rejected and test.dof == 25
    # Its first autocorrelation is the AR coefficient, far outside the white band.
    assert test.rho[0] == pytest.approx(0.5, abs=4 * test.band[0])
    short = [rng.standard_normal(n) for n in LENGTHS]
    assert whiteness_test(short, DT, max_lag=0.05, n_parameters=2).dof == 8


def _fake_test(p_value, level=LEVEL):
    """A cross-correlation test with a given p-value (S the matching chi-square quantile)."""
    lags = tuple(float(x) for x in 0.1 * np.arange(3) + 0.0475)
    return CrossCorrelationTest(lags=lags, rho=(0.01, -0.02, 0.03), band=(0.05, 0.05, 0.05),
                                statistic=float(chi2.isf(p_value, 3)), dof=3,
                                p_value=p_value, level=level, residual_lags=2000, dt=DT,
                                n_samples=20000)


def test_bonferroni_verdict():
    # Four channels at level 0.05: each p-value is held to 0.0125.
    passed = ModelChecks({"phi": _fake_test(0.02), "delta": _fake_test(0.3),
                          "psi": _fake_test(0.5), "T_delta": _fake_test(0.9)})
    assert passed.threshold == pytest.approx(0.0125)
    assert passed.cross_correlation["phi"].rejected  # alone, at 0.05, it would be
    assert not passed.rejected and passed.rejected_channels == ()
    assert passed.verdict.startswith("passed") and "0.02" in passed.verdict
    one = ModelChecks({"phi": _fake_test(0.5), "delta": _fake_test(3e-6),
                       "psi": _fake_test(0.0124), "T_delta": _fake_test(0.0125)})
    assert one.rejected and one.rejected_channels == ("delta", "psi")
    assert one.verdict.startswith("rejected") and "delta, psi" in one.verdict
    assert "3e-06" in one.verdict and "0.0125" in one.verdict and "phi" not in one.verdict
    single = ModelChecks({"delta": _fake_test(0.03)}, level=0.05)
    assert single.rejected
    assert not ModelChecks({"delta": _fake_test(0.03)}, level=0.01).rejected
    with pytest.raises(BikeoptInputError):
        ModelChecks({})


def _plain(x):
    """Only JSON's own types, no numpy scalars."""
    if isinstance(x, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in x.items())
    if isinstance(x, list):
        return all(_plain(v) for v in x)
    return type(x) in (str, int, float, bool, type(None))


def test_to_dict_round_trip_and_lines(w):
    rng = np.random.default_rng(19)
    residuals = {"phi": [_noise(rng, "oscillating", n) for n in LENGTHS],
                 "delta": [_noise(rng, "lowpass", n) for n in LENGTHS]}
    checks = check_model(residuals, w, DT, whiteness=True,
                         held_out_vaf={"phi": 87.5, "delta": None})
    assert isinstance(checks.whiteness["phi"], WhitenessTest)
    data = checks.to_dict()
    assert _plain(data)
    text = json.dumps(data, allow_nan=False)
    back = ModelChecks.from_dict(json.loads(text))
    assert back == checks
    assert back.verdict == checks.verdict == data["verdict"]
    lines = checks.lines()
    assert len(lines) == 3 and lines[-1] == checks.verdict
    for channel, line in zip(("phi", "delta"), lines[:-1], strict=True):
        test = checks.cross_correlation[channel]
        assert line.startswith(channel) and f"dof {test.dof}" in line
        assert f"p = {test.p_value:.2g}" in line and "whiteness" in line
    assert "87.5 %" in lines[0] and "VAF" not in lines[1]
    # Without whiteness and VAF the JSON has nulls and the round trip still holds.
    bare = check_model({"phi": residuals["phi"]}, w, DT)
    assert bare.to_dict()["whiteness"] is None
    assert ModelChecks.from_dict(json.loads(json.dumps(bare.to_dict()))) == bare


def test_bad_input_is_refused(w):
    rng = np.random.default_rng(23)
    e = [rng.standard_normal(n) for n in LENGTHS]
    with pytest.raises(BikeoptInputError, match="residuals"):
        cross_correlation_test([e[0][:-1], e[1]], w, DT)
    with pytest.raises(BikeoptInputError, match="runs"):
        cross_correlation_test(e[:1], w, DT)
    with pytest.raises(BikeoptInputError, match="without variation"):
        cross_correlation_test(e, [np.ones(n) for n in LENGTHS], DT)
    with pytest.raises(BikeoptInputError, match="max_residual_lag"):
        cross_correlation_test(e, w, DT, max_residual_lag=-1)
    # Residuals that are exactly zero correlate with nothing.
    zero = cross_correlation_test([np.zeros(n) for n in LENGTHS], w, DT)
    assert zero.p_value == 1.0 and not zero.rejected and zero.dof == 0


def test_figure_has_a_panel_and_a_band_per_channel(w, model_error, tmp_path):
    rng = np.random.default_rng(29)
    residuals = _residuals(rng)
    residuals["oscillating"] = [x + 0.5 * m for x, m in
                                zip(residuals["oscillating"], model_error, strict=True)]
    checks = check_model(residuals, w, DT)
    path = tmp_path / "checks.png"
    fig = plot_model_checks(checks, path=path, title="synthetic residuals")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(fig.axes) == len(checks.cross_correlation)
    for ax, (channel, test) in zip(fig.axes, checks.cross_correlation.items(), strict=True):
        assert channel in ax.get_title() and f"p = {test.p_value:.2g}" in ax.get_title()
        assert ax.get_xlabel() in ("", "lag of the perturbation w [s]")
        bands = [c for c in ax.collections if len(c.get_paths())]
        assert bands, channel
        ys = np.concatenate([p.vertices[:, 1] for c in bands for p in c.get_paths()])
        assert ys.max() == pytest.approx(max(test.band)) and ys.min() == pytest.approx(
            -max(test.band))
        assert any(len(line.get_ydata()) == len(test.rho)
                   and np.allclose(line.get_ydata(), test.rho) for line in ax.get_lines())
        assert ax.get_legend() is not None
    assert fig.axes[-1].get_xlabel() == "lag of the perturbation w [s]"
    assert checks.verdict in fig.get_suptitle()
    assert checks.rejected and "oscillating" in checks.verdict


@pytest.mark.slow
def test_at_a_joint_estimate_the_sensitivities_are_projected_out(w):
    # Two channels fitted jointly with shared parameters: y1 quiet, y2 noisy. The estimate's
    # error, driven by y2's noise, leaves J1 dtheta in y1's residuals: a response to w that a
    # correct model has at its estimate. Projected off J1, the test keeps its level; without
    # the projection it rejects far more often (module docstring, "At an estimate").
    delays = (0, int(round(0.15 / DT)))
    J1 = [np.column_stack([ss.lfilter(*ss.butter(2, f, fs=FS), x) for f in (0.8, 2.5)])
          for x in w]
    J2 = [np.column_stack([np.concatenate((np.zeros(d), ss.lfilter(*ss.butter(1, 1.2, fs=FS),
                                                                   x)[:x.size - d]))
                           for d in delays]) for x in w]
    theta = np.array([1.0, -0.5])
    rng = np.random.default_rng(11)
    n = 200
    rejected = {"projected": 0, "plain": 0}
    for _ in range(n):
        e1 = [0.02 * rng.standard_normal(x.size) for x in w]
        e2 = [2.0 * _noise(rng, "lowpass", x.size) for x in w]
        y1 = [j @ theta + e for j, e in zip(J1, e1, strict=True)]
        y2 = [j @ theta + e for j, e in zip(J2, e2, strict=True)]
        A = np.vstack(J1 + J2)
        est = np.linalg.lstsq(A, np.concatenate(y1 + y2), rcond=None)[0]
        r1 = [y - j @ est for y, j in zip(y1, J1, strict=True)]
        rejected["projected"] += check_model({"y1": r1}, w, DT, level=LEVEL,
                                             sensitivities={"y1": J1}).rejected
        rejected["plain"] += check_model({"y1": r1}, w, DT, level=LEVEL).rejected
    lo, hi = _binomial_range(n)
    assert lo <= rejected["projected"] <= hi, rejected
    assert rejected["plain"] > 3 * hi, rejected
    test = check_model({"y1": r1}, w, DT, sensitivities={"y1": J1}).cross_correlation["y1"]
    assert test.parameters == 2
    assert CrossCorrelationTest.from_dict(test.to_dict()) == test


def test_sensitivities_that_do_not_match_the_runs_are_refused(w):
    r = [np.zeros(x.size) + 1e-3 * np.arange(x.size) % 7 for x in w]
    with pytest.raises(BikeoptInputError, match="sensitivities"):
        check_model({"y": r}, w, DT, sensitivities={"y": [np.ones((5, 2))] * len(w)})
    with pytest.raises(BikeoptInputError, match="sensitivities"):
        check_model({"y": r}, w, DT, sensitivities={"z": [np.ones((x.size, 2)) for x in w]})
