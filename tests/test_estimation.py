"""Gray-box estimation: recovery of known gains, exact derivatives, covariances, results."""

import numpy as np
import pytest

from bikeopt.estimation import FitSettings, GivenRuns, fit
from bikeopt.estimation.cost import CostTerm, FitRun, GrayBoxCost, without_effort
from bikeopt.estimation.result import FitResult
from bikeopt.estimation.uncertainty import covariances, monte_carlo
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders
from bikeopt.thesis.conditions import LATERAL_COST, STEERING_COST, lateral_problem

# Thesis Table 3.4, haptics on with T_delta feedback.
TABLE_3_4 = {2.8: [-111.62, 1.80, -248.74, 45.60, -94.18, 4.66],
             3.6: [-94.83, 3.33, -249.80, 58.12, -125.36, 4.24],
             4.7: [-120.38, 0.24, -249.40, 29.49, -222.31, 5.75],
             5.7: [-83.24, 0.65, -169.81, 8.29, -185.36, 4.49]}
ON = bicycle.steer_by_wire("on")


def pulls(seconds, dt=0.005, every=4.0, amplitude=100.0, duration=0.2):
    n = int(round(seconds / dt))
    t = dt * np.arange(n)
    return np.where(((t - 0.5) % every) < duration, amplitude, 0.0) * (t >= 0.5)


def synthetic_cost(loop, truth, seconds=30.0, terms=None, noise=None):
    """A cost whose data are the loop's own noise-free (or noisy) outputs at ``truth``."""
    w = pulls(seconds)
    sim = loop.simulate(w, truth)
    targets = {c: sim[c].copy() for c in ("delta", "psi", "phi")}
    for c, f in (noise or {}).items():
        targets[c] = targets[c] + f(targets[c].shape)
    terms = terms or without_effort(LATERAL_COST)
    return GrayBoxCost(loop, [FitRun("synthetic", w, targets)], terms, loop.rider.free_gains)


@pytest.mark.slow
@pytest.mark.parametrize("speed", sorted(TABLE_3_4))
def test_vdrop_gains_recovered_from_noise_free_data(speed):
    # Acceptance of the gray-box issue: effort weight 0, gains to 1e-4 relative, >= 80 % of 16
    # starts at that optimum. Ground truth: Table 3.4's gains.
    problem = lateral_problem(riders.vdrop(), "haptics-on", speed,
                              cost=without_effort(LATERAL_COST))
    truth = np.array(TABLE_3_4[speed])
    cost = synthetic_cost(problem.loop(), truth)
    problem = problem.with_changes(data=GivenRuns(cost.runs, "noise-free simulation"))
    result = fit(problem, FitSettings(starts=16, seed=1))
    est = np.array([result.estimates[g] for g in cost.free])
    np.testing.assert_allclose(est, truth, rtol=1e-4)
    good = [s for s in result.starts if s["status"] == "converged"
            and np.allclose(s["x"], truth, rtol=1e-4)]
    assert len(good) >= 0.8 * 16, [s["status"] for s in result.starts]


def test_hessian_and_gradient_match_finite_differences():
    loop = ClosedLoop(bicycle.steer_by_wire("off"), 3.6,
                      riders.vdrop(internal_model=ON))
    truth = np.array([-97.15, 9.68, -249.84, 50.23, -119.20, 7.57])
    cost = synthetic_cost(loop, truth, seconds=8.0, terms=LATERAL_COST)
    x = truth * np.array([1.05, 0.9, 0.97, 1.1, 1.03, 0.95])
    g, H = cost.gradient(x), cost.hessian(x)
    fd_g = np.empty(6)
    fd_H = np.empty((6, 6))
    for i in range(6):
        h = 1e-5 * abs(x[i])
        e = np.zeros(6)
        e[i] = h
        fd_g[i] = (cost.value(x + e) - cost.value(x - e)) / (2 * h)
        fd_H[:, i] = (cost.gradient(x + e) - cost.gradient(x - e)) / (2 * h)
    np.testing.assert_allclose(g, fd_g, rtol=1e-5, atol=1e-8 * np.abs(fd_g).max())
    np.testing.assert_allclose(H, fd_H, rtol=1e-6, atol=1e-6 * np.abs(fd_H).max())


def test_covariance_of_a_linear_problem_is_the_closed_form():
    # y = X theta + e: V_N = |y - X theta|^2 / N, H = (2/N) X'X exactly; the asymptotic
    # covariance must be sigma^2 (X'X)^-1 with sigma^2 = r'r / (N - p).
    rng = np.random.default_rng(11)
    N, p = 400, 3
    X = rng.normal(size=(N, p))
    y = X @ np.array([1.0, -2.0, 0.5]) + rng.normal(scale=0.3, size=N)
    theta, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ theta
    unc = covariances(("a", "b", "c"), theta, r @ r / N, 2.0 / N * X.T @ X, N)
    closed = (r @ r) / (N - p) * np.linalg.inv(X.T @ X)
    np.testing.assert_allclose(unc.asymptotic_cov, closed, rtol=1e-10)
    np.testing.assert_allclose(unc.thesis_cov, (r @ r / N) * np.linalg.inv(2.0 / N * X.T @ X),
                               rtol=1e-10)


def test_gain_at_a_bound_is_reported_and_left_out():
    H = np.array([[2.0, 0.3], [0.3, 1.0]])
    unc = covariances(("K_phi", "K_psi"), [-250.0, -90.0], 1e-3, H, 1000,
                      lower=[-250.0, -250.0], upper=[250.0, 250.0])
    assert unc.at_bound == ("K_phi",)
    assert np.isnan(unc.cv_thesis["K_phi"])
    assert unc.thesis_cov[1, 1] == pytest.approx(1e-3 / 1.0)  # reduced Hessian [[1.0]]


@pytest.mark.slow
def test_asymptotic_std_predicts_monte_carlo_spread():
    # 120 realizations of white measurement noise on steer and heading, weighted so every
    # weighted residual has the same variance (the formula's assumption).
    loop = ClosedLoop(ON, 2.8, riders.zero_delay())
    truth = np.array([-77.17, 2.26, -164.88, 32.75, -63.22, 3.51])  # Table 3.2, 2.8 m/s
    terms = (CostTerm("delta", 1.0, 1.0), CostTerm("psi", 1.0, 1.0))
    noise = {"delta": 2e-3, "psi": 2e-3}
    mc = monte_carlo(lambda draw: synthetic_cost(loop, truth, 20.0, terms, draw), truth,
                     noise, 120, seed=5)
    assert mc.failed == 0
    for name, ratio in mc.ratio("asymptotic").items():
        assert 0.75 < ratio < 1.25, (name, ratio, mc.observed_std[name])


def test_result_round_trips_through_json(tmp_path):
    problem = lateral_problem(riders.zero_delay(), "haptics-on", 3.6,
                              cost=without_effort(LATERAL_COST))
    truth = np.array([-109.94, 8.22, -248.47, 50.78, -132.13, 4.52])
    cost = synthetic_cost(problem.loop(), truth, seconds=10.0)
    problem = problem.with_changes(data=GivenRuns(cost.runs, "noise-free simulation"))
    result = fit(problem, FitSettings(starts=2), provenance={"problem_file": "inline"})
    path = result.save(tmp_path / "fit.json")
    again = FitResult.load(path)
    assert again.estimates == pytest.approx(result.estimates)
    # The typed problem comes back (its in-memory runs as a fingerprint).
    assert again.problem.name == "zero-delay/haptics-on/3.6"
    assert again.problem.rider == problem.rider and again.problem.plant == problem.plant
    assert again.problem.cost == problem.cost and again.settings == FitSettings(starts=2)
    assert again.problem.to_dict()["data"]["fingerprint"] == problem.data.fingerprint
    assert again.estimator == "oe-measured"
    assert again.provenance["versions"]["casadi"]
    assert again.provenance["seed"] == 0
    assert len(again.starts) == 2


@pytest.mark.parametrize("case", ["variable-delay", "cocontraction"])
def test_cost_hessian_equals_second_order_sensitivities(case):
    # Two formulations of the exact Hessian: injections + adjoint (used by the fits) against
    # second-order forward sensitivities of the outputs.
    if case == "cocontraction":
        loop = ClosedLoop(bicycle.steering_perturbation(), 3.68, riders.cocontraction())
        truth = np.array([-37.16, 3.81, -48.48, 8.82, -1.04, 9.54, 30.19])  # Table 4.1
        w = pulls(8.0, amplitude=5.0)
        terms = STEERING_COST
    else:
        loop = ClosedLoop(ON, 2.8, riders.variable_delay())
        truth = np.array([-68.53, 2.09, -146.29, 22.18, -40.34, 3.52])  # Table 3.3
        w = pulls(8.0)
        terms = LATERAL_COST
    sim = loop.simulate(w, truth * 1.03)
    cost = GrayBoxCost(loop, [FitRun("r", w, {c: sim[c].copy() for c in ("delta", "phi",
                                                                         "psi")
                                              if c in sim.signals})], terms, loop.rider.gain_names)
    out, jac, hess = loop.derivatives(w, truth, order=2)
    names = loop.output_names
    expected = np.zeros((truth.size, truth.size))
    for t in terms:
        col = names.index(t.channel)
        e = (out[:, col] - (cost.runs[0].targets[t.channel] if t.kind == "fit" else 0)) / t.scale
        J = jac[:, col, :] / t.scale
        c = 2 * t.weight / cost.n_samples
        expected += c * (J.T @ J + np.einsum("k,kij->ij", e, hess[:, col] / t.scale))
    np.testing.assert_allclose(cost.hessian(truth), expected, rtol=1e-8,
                               atol=1e-10 * np.abs(expected).max())
