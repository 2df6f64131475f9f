"""Output error prewhitened per channel (issue 23): filters, exact derivatives, covariance, fits.

Against ground truth and independent methods: the Yule-Walker filter against the AR process
that made a sequence; the prewhitened cost's gradient and Hessian against finite differences
(gains only and with delays and the filter free); its noise-model score covariance against a
Monte Carlo of the cost's own adjoint gradient over simulated remnants; prewhitened fits of
riders with a low-passed remnant against the gains that generated them.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from test_remnant_colour import CORNER, REMNANT, _case, _lowpassed
from test_structure_fit import COST, SPEED, _data

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation import FitRun, FitSettings, GivenRuns, fit
from bikeopt.estimation.noise import NoiseModel
from bikeopt.estimation.parametric import score_covariance
from bikeopt.estimation.prewhiten import ar_whitening_filter, prewhitened, whitening_filters
from bikeopt.model import riders
from bikeopt.thesis.conditions import lateral_problem


def _ar2(rng, n, a1, a2, sigma):
    e = sigma * rng.standard_normal(n + 200)
    x = np.zeros(n + 200)
    for k in range(2, n + 200):
        x[k] = -a1 * x[k - 1] - a2 * x[k - 2] + e[k]
    return x[200:]


def test_the_filter_of_an_ar2_process_is_its_inverse():
    rng = np.random.default_rng(11)
    a1, a2, sigma = -1.6, 0.7, 0.3
    x = _ar2(rng, 20000, a1, a2, sigma)
    A = ar_whitening_filter(x, 2)
    np.testing.assert_allclose(A * sigma, [1.0, a1, a2], atol=0.02)
    # A higher order finds no more structure, and its output is white at unit variance.
    A8 = ar_whitening_filter(x, 8)
    np.testing.assert_allclose(A8[3:] * sigma, 0.0, atol=0.03)
    white = signal.lfilter(A8, [1.0], x)[50:]
    assert np.var(white) == pytest.approx(1.0, rel=0.03)
    rho = [np.corrcoef(white[:-k], white[k:])[0, 1] for k in range(1, 21)]
    assert np.max(np.abs(rho)) < 4.0 / np.sqrt(white.size)
    # The raw sequence is far from white: the check can fail.
    assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) > 0.5


def test_a_filter_is_refused_for_a_bad_order_and_none_for_a_silent_channel():
    x = np.random.default_rng(0).standard_normal(100)
    for order in (0, 50):
        with pytest.raises(BikeoptInputError, match="prewhitening order"):
            ar_whitening_filter(x, order)
    assert ar_whitening_filter(np.zeros(100), 4) is None
    for bad in (-1, 2.5, True, 201):
        with pytest.raises(BikeoptInputError, match="prewhiten"):
            FitSettings(prewhiten=bad)
    # Records of fits without it are as they were.
    assert "prewhiten" not in FitSettings().to_dict()
    assert FitSettings.from_dict(FitSettings(prewhiten=8).to_dict()).prewhiten == 8


def _finite_differences(cost, theta):
    h = 1e-6 * np.maximum(np.abs(theta), 1e-2)
    eye = np.eye(theta.size)
    g = np.array([(cost.value(theta + h[j] * eye[j]) - cost.value(theta - h[j] * eye[j]))
                  / (2 * h[j]) for j in range(theta.size)])
    H = np.column_stack([(cost.gradient(theta + h[j] * eye[j])
                          - cost.gradient(theta - h[j] * eye[j])) / (2 * h[j])
                         for j in range(theta.size)])
    return g, H


def _noisy_structural_cost():
    problem, truth = _data(seconds=20.0)
    cost, _ = problem.build()
    rng = np.random.default_rng(5)
    (run,) = cost.runs
    noise = {"phi": 2e-3, "delta": 2e-3, "psi": 2e-3, "T_delta": 0.1}
    targets = {c: y + noise[c] * np.convolve(rng.standard_normal(y.size), np.ones(20) / 20,
                                             "same")
               for c, y in run.targets.items()}
    cost = cost.with_runs([FitRun(run.run_id, run.w, targets)])
    theta = np.array([truth[n] for n in cost.free]) * 1.03
    return cost, theta


@pytest.mark.parametrize("which", ["gains", "structure"])
def test_prewhitened_derivatives_match_finite_differences(which):
    if which == "gains":
        cost, theta = _case(20.0, seed=7)
        theta = theta * 1.05
    else:
        cost, theta = _noisy_structural_cost()
    whitened = prewhitened(cost, theta, 6)
    assert type(whitened) is type(cost)
    g, H = whitened.gradient(theta), whitened.hessian(theta)
    fd_g, fd_H = _finite_differences(whitened, theta)
    np.testing.assert_allclose(g, fd_g, rtol=1e-5, atol=1e-7 * np.max(np.abs(g)))
    np.testing.assert_allclose(H, fd_H, rtol=1e-4, atol=1e-6 * np.max(np.abs(H)))
    # The stacked residuals are those of the value; the plain cost's derivatives differ.
    r, _ = whitened.jacobian(theta)
    assert r @ r / whitened.n_samples == pytest.approx(whitened.value(theta), rel=1e-12)
    assert np.max(np.abs(cost.gradient(theta) / cost.value(theta) - g / whitened.value(theta))
                  ) > 1e-3 * np.max(np.abs(g / whitened.value(theta)))
    # Filters follow the cost to its derived forms (held-out runs, held values).
    assert whitened.with_runs(whitened.runs).filters.keys() == whitened.filters.keys()


def test_prewhitened_score_covariance_against_monte_carlo_of_the_adjoint_gradient():
    # The filters are fixed from one realization; every further one is scored by the cost's
    # own adjoint gradient at the truth (data = model + the loop's response to a low-passed
    # remnant), independent of the A'A J form of the formula.
    cost, theta = _case(20.0, seed=1)
    whitened = prewhitened(cost, theta * 1.02, 8)
    loop = cost.loop_at(theta)
    K = cost.full_gains(theta)
    names = loop.output_names
    (run,) = cost.runs
    n = run.w.size
    clean = loop.run(loop.inputs(run.w), K)
    rate = 1.0 / loop.dt
    rng = np.random.default_rng(2)
    scores = []
    for _ in range(300):
        y = loop.run(loop.inputs(np.zeros(n), _lowpassed(rng, n, CORNER, REMNANT, rate)), K)
        targets = {c: clean[:, names.index(c)] - y[:, names.index(c)] for c in run.targets}
        draw = whitened.with_runs([FitRun(run.run_id, run.w, targets)])
        scores.append(draw.gradient(theta) * draw.n_samples)
    observed = np.var(np.array(scores), axis=0, ddof=1)
    quiet = {t.channel: 0.0 for t in cost.terms}
    coloured = NoiseModel(REMNANT, quiet, rate, 0.0, remnant_corner=CORNER)
    predicted = np.diag(score_covariance(whitened, theta, coloured))
    # 300 draws: a variance's relative standard error is sqrt(2/299) = 8 %.
    np.testing.assert_allclose(observed / predicted, 1.0, atol=0.3)
    # The formula with the raw sensitivities in place of A'A J predicts other variances.
    without = whitened.with_runs(whitened.runs)
    without.score_sensitivities = without.sensitivities
    raw = np.diag(score_covariance(without, theta, coloured))
    assert np.max(np.abs(observed / raw - 1.0)) > 0.5


@pytest.mark.slow
def test_prewhitened_fits_hold_the_generating_gains_and_are_narrower():
    # Riders that are the model, with a 1 Hz low-passed remnant: both estimators are
    # consistent; the prewhitened one weights the frequencies where the residuals are small.
    z, ratio = [], []
    for seed in (3, 4, 5):
        cost, theta = _case(60.0, seed=seed)
        # Bounds widened: Table 3.4's K_phi of -248.74 sits at the thesis's -250.
        base = lateral_problem(riders.vdrop().with_bounds(K_phi=(-1000, 1000),
                                                          K_psi=(-1000, 1000)),
                               "haptics-on", SPEED, cost=COST)
        problem = base.with_changes(data=GivenRuns(cost.runs, "low-passed remnant", "measured"))
        settings = FitSettings(starts=4, seed=0, remnant="lowpass", profile=False)
        oe = fit(problem, settings)
        pw = fit(problem, settings.with_changes(prewhiten=8))
        record = pw.diagnostics["prewhitening"]
        assert record["applied"] and record["order"] == 8
        assert record["output_error"]["cost"] == pytest.approx(oe.cost, rel=1e-8)
        for g, true in zip(cost.free, theta, strict=True):
            lo, hi = pw.interval_95[g]
            z.append((pw.estimates[g] - true) / ((hi - lo) / 3.92))
            olo, ohi = oe.interval_95[g]
            ratio.append((hi - lo) / (ohi - olo))
    assert np.max(np.abs(z)) < 3.5
    assert np.median(ratio) < 0.9


def test_prewhitening_is_refused_where_it_does_not_apply():
    cost, theta = _case(10.0, seed=0)
    with pytest.raises(BikeoptInputError, match="one entry per cost term"):
        cost.with_filters({cost.runs[0].run_id: (None,)})
    whitened = cost.with_filters(whitening_filters(cost, theta * 1.02, 4))
    with pytest.raises(BikeoptInputError, match="without filters"):
        whitening_filters(whitened, theta, 4)
