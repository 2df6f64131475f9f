"""A remnant that is not white: the noise model's first-order low-pass (issue 23).

Against ground truth and an independent method: the score covariance of a low-passed remnant
(adjoint passes and two first-order recursions) against a Monte Carlo of the score sum through
the simulated loop; the fitted corner and level against those of the remnant that made the
data; a white remnant's record unchanged by the option.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_structure_fit import COST, SPEED

from bikeopt.data.pulses import LATERAL_PULSES, draw_pulses, pulse_train
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation import FitRun, FitSettings, GivenRuns
from bikeopt.estimation.noise import NoiseModel
from bikeopt.estimation.parametric import ar1_product, estimate, pole, score_covariance
from bikeopt.model import riders
from bikeopt.thesis.conditions import lateral_problem
from bikeopt.thesis.published import lateral_gains

CORNER = 1.0
"""The remnant's corner [Hz] (the realistic difficulty's)."""

REMNANT = 0.5
"""Its stationary standard deviation [N m]."""

SENSOR = {"phi": 1e-3, "delta": 1e-3, "psi": 1e-3, "T_delta": 0.02}
"""White sensor noise [rad, N m]."""


def _lowpassed(rng, n, corner, std, rate):
    """The stationary first-order process of the noise model, ``r_0`` at its own variance."""
    a = pole(corner, rate)
    e = rng.standard_normal(n)
    r = np.empty(n)
    r[0] = e[0]
    for k in range(1, n):
        r[k] = a * r[k - 1] + math.sqrt(1.0 - a * a) * e[k]
    return std * r


def _case(seconds, seed, corner=CORNER):
    """A gains-only VDROP cost on one run with a low-passed remnant and white sensor noise."""
    base = lateral_problem(riders.vdrop(), "haptics-on", SPEED, cost=COST)
    gains = lateral_gains("3.4", "haptics-on", SPEED)
    loop = base.loop()
    K = np.array([gains.get(g, 0.0) for g in base.rider.gain_names])
    rng = np.random.default_rng(seed)
    n = int(round(seconds / base.dt))
    w = pulse_train(draw_pulses(rng, LATERAL_PULSES, seconds), LATERAL_PULSES, n, base.dt)
    rate = 1.0 / base.dt
    remnant = (_lowpassed(rng, n, corner, REMNANT, rate) if corner
               else REMNANT * rng.standard_normal(n))
    out = loop.run(loop.inputs(w, remnant), K)
    names = loop.output_names
    targets = {c: out[:, names.index(c)] + s * rng.standard_normal(n) for c, s in SENSOR.items()}
    problem = base.with_changes(data=GivenRuns((FitRun("coloured", w, targets),),
                                               "low-passed remnant", "measured"))
    cost, _ = problem.build()
    return cost, np.array([gains[g] for g in cost.free])


def test_ar1_product_is_the_toeplitz_product():
    rng = np.random.default_rng(0)
    M = rng.standard_normal((300, 3))
    a = 0.93
    T = a ** np.abs(np.subtract.outer(np.arange(300), np.arange(300)))
    np.testing.assert_allclose(ar1_product(M, a), T @ M, rtol=1e-12, atol=1e-12)


def test_lowpassed_score_covariance_against_monte_carlo():
    # Remnant only: the score sum at the truth is linear in it, so its covariance over
    # simulated remnants through the loop is the formula's, to Monte Carlo error.
    cost, theta = _case(20.0, seed=1)
    loop = cost.loop_at(theta)
    K = cost.full_gains(theta)
    names = loop.output_names
    (sens,) = cost.sensitivities(theta)
    fit_terms = [k for k, t in enumerate(cost.terms) if t.kind == "fit"]
    n = sens.shape[0]
    rate = 1.0 / loop.dt
    rng = np.random.default_rng(2)
    scores = []
    for _ in range(400):
        y = loop.run(loop.inputs(np.zeros(n), _lowpassed(rng, n, CORNER, REMNANT, rate)), K)
        g = np.zeros(theta.size)
        for j, k in enumerate(fit_terms):
            t = cost.terms[k]
            g += 2.0 * t.weight / t.scale**2 * sens[:, j, :].T @ y[:, names.index(t.channel)]
        scores.append(g)
    observed = np.var(np.array(scores), axis=0, ddof=1)
    quiet = {t.channel: 0.0 for t in cost.terms}
    coloured = NoiseModel(REMNANT, quiet, rate, 0.0, remnant_corner=CORNER)
    predicted = np.diag(score_covariance(cost, theta, coloured))
    # 400 draws: a variance's relative standard error is sqrt(2/399) = 7 %.
    np.testing.assert_allclose(observed / predicted, 1.0, atol=0.25)
    # A white remnant of the same variance predicts other variances: the test can fail.
    white = np.diag(score_covariance(cost, theta, NoiseModel(REMNANT, quiet, rate, 0.0)))
    assert np.max(np.abs(observed / white - 1.0)) > 0.5


def test_the_corner_and_level_of_a_lowpassed_remnant_are_recovered():
    recovered = []
    for seed in (3, 4, 5):
        cost, theta = _case(60.0, seed=seed)
        noise = estimate(cost, theta, remnant="lowpass")
        recovered.append((noise.remnant_corner, noise.remnant_std))
    corners, levels = np.array(recovered).T
    np.testing.assert_allclose(corners, CORNER, rtol=0.3)
    np.testing.assert_allclose(levels, REMNANT, rtol=0.15)
    # The white model explains the same low-frequency power with a larger white remnant.
    white = estimate(cost, theta)
    assert white.remnant_corner == 0.0 and white.remnant_std > 1.5 * REMNANT


def test_a_white_remnant_gets_a_corner_above_the_loop():
    cost, theta = _case(60.0, seed=6, corner=0.0)
    lowpass = estimate(cost, theta, remnant="lowpass")
    white = estimate(cost, theta)
    assert lowpass.remnant_corner > 5.0
    # The two models' score covariances then agree closely.
    a = np.diag(score_covariance(cost, theta, lowpass))
    b = np.diag(score_covariance(cost, theta, white))
    np.testing.assert_allclose(a / b, 1.0, atol=0.15)
    # A white remnant's record is as it was before the corner existed.
    assert "remnant_corner" not in white.to_dict()


def test_an_unknown_remnant_model_is_refused():
    with pytest.raises(BikeoptInputError, match="remnant"):
        FitSettings(remnant="pink")
