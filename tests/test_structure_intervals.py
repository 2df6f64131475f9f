"""The noise-model covariance of fits that estimate delays and the filter (issue 15).

Against second formulations: the sensitivities behind the covariance against the adjoint
gradient (itself checked against finite differences in test_structure_derivatives.py), and the
remnant's share of the score covariance, one backward pass of the loop at the fitted delays and
filter per parameter, against the forward impulse response of that loop convolved explicitly.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_structure_fit import _data

from bikeopt.estimation.noise import NoiseModel
from bikeopt.estimation.parametric import impulse_responses, score_covariance


@pytest.fixture(scope="module")
def cost_and_truth():
    problem, truth = _data(seconds=8.0)
    cost, _ = problem.build()
    return cost, np.array([truth[n] for n in cost.free])


def test_sensitivities_give_the_adjoint_gradient(cost_and_truth):
    cost, theta = cost_and_truth
    # Off the truth, so the residuals are not zero; delays off the grid.
    x = theta * np.where(np.arange(theta.size) < cost.n_gains, 0.93, 1.04)
    r, J = cost.jacobian(x)
    np.testing.assert_allclose(2.0 * J.T @ r / cost.n_samples, cost.gradient(x), rtol=1e-7,
                               atol=1e-12 * np.abs(cost.gradient(x)).max())


def test_remnant_score_covariance_equals_the_convolved_impulse_response(cost_and_truth):
    cost, theta = cost_and_truth
    sigma = 0.7
    noise = NoiseModel(remnant_std=sigma, sample_rate=200.0, input_std=0.0,
                       sensor_std={t.channel: 0.0 for t in cost.terms})
    S = score_covariance(cost, theta, noise)
    loop = cost.loop_at(theta)
    (out,), (sens,) = cost.outputs(theta), cost.sensitivities(theta)
    n = out.shape[0]
    h = impulse_responses(loop, cost.full_gains(theta), n)[0]
    exact = _convolved(cost, sens, h, sigma)
    np.testing.assert_allclose(S, exact, rtol=1e-8, atol=1e-10 * np.abs(exact).max())
    # The loop at the fitted structure matters: that of the thesis's delays and filter gives
    # another covariance.
    nominal = np.concatenate([theta[:cost.n_gains], cost.nominal_structure()])
    h0 = impulse_responses(cost.loop_at(nominal), cost.full_gains(theta), n)[0]
    other = _convolved(cost, sens, h0, sigma)
    assert np.abs(other - exact).max() > 0.05 * np.abs(exact).max()


def _convolved(cost, sens, h, sigma):
    """``sigma^2 A A'`` with ``A[j, k] = sum_c coef_c sum_t J_c[t, j] h_c[t - k]``."""
    n, _, p = sens.shape
    names = cost.loop.output_names
    A = np.zeros((p, n))
    for k, t in enumerate(cost.terms):
        c = names.index(t.channel)
        coef = 2.0 * t.weight / t.scale**2
        for j in range(p):
            A[j] += coef * np.correlate(sens[:, k, j], h[:, c], mode="full")[n - 1:]
    return sigma**2 * A @ A.T
