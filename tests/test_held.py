"""Intervals that carry a held delay's range (issue 15; :mod:`bikeopt.estimation.held`).

Against independent methods: the estimate's sensitivity to a held delay, from the exact
cross-Hessian, against refits with the delay held one grid step either side (central
difference of the argmin); the quantiles of a uniform plus a Gaussian against their closed
form; the whole interval against a seeded Monte Carlo of the linearized estimate.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.stats import norm
from test_structure_fit import TRUE_NM, _data

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation import FitResult, FitSettings, fit, intervals
from bikeopt.estimation.held import quantiles, sensitivity, with_held
from bikeopt.estimation.multistart import bounds, run_start, solve_starts
from bikeopt.estimation.tables import gain_table
from bikeopt.model import riders
from bikeopt.model.delays import DelaySet
from bikeopt.model.ridermodel import RiderModel

RANGE = (0.02, 0.04)


def _problem(tp, seconds=20.0):
    """Gains and the vestibular and visual delays free, the proprioceptive delay held at tp."""
    problem, truth = _data(seconds=seconds)
    rider = problem.rider.with_free_delays(only=("vestibular", "visual"))
    rider = replace(rider, structure=tuple(p for p in rider.structure if p.kind == "delay"))
    delays = {**rider.delays.as_dict(), "deltadot": tp, "delta": tp}
    rider = rider.with_delays(DelaySet.from_dict(delays, rider.channels))
    rider = rider.with_held_delays({"proprioceptive": RANGE}, at="model")
    return problem.with_changes(rider=rider, neuromuscular=TRUE_NM), truth


def _argmin(tp, start=None):
    problem, truth = _problem(tp)
    cost, _ = problem.build()
    x0 = np.array([truth[n] for n in cost.free]) if start is None else start
    (record,) = solve_starts(cost, np.array([x0]), {"ipopt.tol": 1e-12})
    assert record.status == "converged"
    return cost, np.array(record.x)


def test_sensitivity_to_a_held_delay_equals_the_refits_central_difference():
    cost, x = _argmin(0.030)
    A = sensitivity(cost, x, np.zeros(x.size, bool))[:, 0]
    step = 0.005  # whole grid steps: a held delay is not interpolated
    (_, lo), (_, hi) = _argmin(0.030 - step, x), _argmin(0.030 + step, x)
    fd = (hi - lo) / (2 * step)
    # The delays and the gains move measurably (tau_visual by about 1 ms per 10 ms).
    assert abs(fd[cost.free.index("tau_visual")]) > 0.01
    np.testing.assert_allclose(A, fd, rtol=0.03)


def _closed_form_cdf(x, a, b, s):
    """CDF of U[a, b] + N(0, s^2): ``s / (b - a) [G((x - a) / s) - G((x - b) / s)]``."""
    def g(z):
        return z * norm.cdf(z) + norm.pdf(z)
    return s / (b - a) * (g((x - a) / s) - g((x - b) / s))


@pytest.mark.parametrize("a, b, s", [(-1.0, 1.0, 0.3), (-0.5, 1.5, 1.0), (-2.0, 0.0, 0.05)])
def test_quantiles_of_a_uniform_plus_a_gaussian_match_the_closed_form(a, b, s):
    lo, hi = quantiles([1.0], [a], [b], s, 0.95)
    exact = [brentq(lambda x, q=q: _closed_form_cdf(x, a, b, s) - q, a - 10 * s, b + 10 * s)
             for q in (0.025, 0.975)]
    np.testing.assert_allclose([lo, hi], exact, atol=2e-4 * (b - a + s))


def test_quantiles_of_two_uniforms_and_a_gaussian_match_monte_carlo():
    rng = np.random.default_rng(7)
    a, lower, upper, s = np.array([0.4, -1.3]), np.array([-1.0, 0.0]), np.array([1.0, 2.0]), 0.5
    x = (rng.uniform(lower, upper, size=(400_000, 2)) @ a + s * rng.standard_normal(400_000))
    np.testing.assert_allclose(quantiles(a, lower, upper, s, 0.95),
                               np.quantile(x, [0.025, 0.975]), atol=0.01)
    # A Wald interval of the combined standard uncertainty would be wider than this one when
    # the uniform terms dominate: here it is not the same interval.
    wald = 1.96 * math.sqrt(s**2 + np.sum(a**2 * (upper - lower) ** 2 / 12))
    lo, hi = quantiles(a, lower, upper, s, 0.95)
    assert abs((hi - lo) / 2 - wald) > 0.02


def test_a_fit_reports_the_held_range_and_widens_only_through_the_sensitivity():
    problem, truth = _problem(0.030, seconds=12.0)
    assert "  held within a range (its intervals carry it): tau_proprioceptive in [20, 40] ms" \
        in problem.describe()
    result = fit(problem, FitSettings(starts=2, seed=0, structure_starts=1))
    held = result.uncertainty["parametric-held"]["details"]["held"]["tau_proprioceptive"]
    assert held["value"] == 0.030 and held["range"] == list(RANGE)
    noise = result.uncertainty["parametric-held"]["details"]["std_noise"]
    # With the linear sensitivity alone the interval is the closed form's quantiles.
    cost, _ = problem.build()
    theta = np.array([result.estimates[n] for n in cost.free])
    lower, upper = bounds(cost)
    bound = np.zeros(theta.size, bool)
    base = intervals.model_based(cost, theta, cost.hessian(theta), lower, upper, bound,
                                 profile=False)
    linear = with_held(base, cost, theta, lower, upper, bound, reoptimize=False)
    for name in ("tau_vestibular", "tau_visual"):
        a, s = held["sensitivity"][name], noise[name]
        expected = quantiles([a], [-0.01], [0.01], s, 0.95)
        est = result.estimates[name]
        np.testing.assert_allclose([linear.lower[name] - est, linear.upper[name] - est],
                                   expected, rtol=1e-6)
        lo, hi = result.interval_95[name]
        assert hi - lo > 2 * 1.959 * s  # wider than the noise alone
    # Re-optimised over the range: the curve's ends are refits with the delay held there.
    if held["reoptimized"]:
        for h, at_node in ((held["nodes"][0], held["estimates_at_nodes"][0]),
                           (held["nodes"][-1], held["estimates_at_nodes"][-1])):
            refit = run_start(cost.with_held_at({"tau_proprioceptive": h}), 0, theta, lower,
                              upper)
            assert refit.status == "converged"
            for name, v in zip(cost.free, refit.x, strict=True):
                if name.startswith("tau_"):
                    assert v == pytest.approx(at_node[name], abs=2e-4), (h, name)
    # The run tables show delays in ms (a delay in s with two decimals hides it).
    _, rows = gain_table([result])
    row = next(r for r in rows if r[1] == "tau_vestibular [ms]")
    assert row[2:5] == [f"{1e3 * v:.1f}" for v in (result.estimates["tau_vestibular"],
                                                    *result.interval_95["tau_vestibular"])]


def test_held_parameters_round_trip_and_refuse_bad_input(tmp_path):
    model = riders.vdrop().with_free_delays(only="vestibular").with_held_delays(
        {"proprioceptive": RANGE})
    assert model.delays.as_dict()["delta"] == pytest.approx(0.03)
    assert RiderModel.from_dict(model.to_dict()) == model
    problem, _ = _problem(0.030, seconds=4.0)
    result = fit(problem, FitSettings(starts=1, seed=0, structure_starts=1))
    path = result.save(tmp_path / "fit.json")
    assert FitResult.load(path).problem.rider.held == problem.rider.held
    assert "tau_proprioceptive" not in model.parameter_names
    with pytest.raises(BikeoptInputError, match="range of held tau_proprioceptive"):
        riders.vdrop().with_held_delays({"proprioceptive": (0.04, 0.02)})
    with pytest.raises(BikeoptInputError, match="held delay groups"):
        riders.vdrop().with_held_delays({"sight": RANGE})
    with pytest.raises(BikeoptInputError, match="delays of held tau_proprioceptive"):
        riders.vdrop().with_held_delays({"proprioceptive": (0.03, 0.04)}, at="model")
    # Freeing a held delay takes it out of the held ones.
    assert riders.vdrop().with_held_delays({"visual": (0.15, 0.25)}).with_free_delays().held == ()


def test_an_exactly_singular_hessian_gives_infinite_variance_on_its_null_space_only():
    # Two parameters that trade off exactly (H = v v' on them) and an independent third: inv
    # raises on it; the covariance must be infinite for the pair and 1/2 for the third.
    from bikeopt.estimation.uncertainty import inverse

    H = np.zeros((3, 3))
    H[:2, :2] = np.outer([1.0, 2.0], [1.0, 2.0])
    H[2, 2] = 2.0
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.inv(H)
    out = inverse(H)
    assert np.all(np.isinf(out[:2])) and out[2, 2] == pytest.approx(0.5, rel=1e-12)
    # A regular matrix is inverted as numpy does, bit for bit (gains-only fits unchanged).
    A = np.array([[4.0, 1.0], [1.0, 3.0]])
    assert np.array_equal(inverse(A), np.linalg.inv(A))
