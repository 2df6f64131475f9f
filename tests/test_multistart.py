"""Start drawing and IPOPT settings of the multistart, against independent references."""

import numpy as np
import pytest

from bikeopt.estimation import multistart
from bikeopt.estimation.cost import FitRun, GrayBoxCost, without_effort
from bikeopt.estimation.ipopt import Objective, solve
from bikeopt.model.riders import vdrop
from bikeopt.thesis.conditions import LATERAL_COST, lateral_problem

# Thesis Table 3.4, haptics on with T_delta feedback, 2.8 m/s.
VDROP_2_8 = np.array([-111.62, 1.80, -248.74, 45.60, -94.18, 4.66])


def pulls(seconds, dt=0.005, every=4.0, amplitude=100.0, duration=0.2):
    t = dt * np.arange(int(round(seconds / dt)))
    return np.where(((t - 0.5) % every) < duration, amplitude, 0.0) * (t >= 0.5)


def own_output_cost(condition, seconds=20.0):
    """VDROP cost at 2.8 m/s whose data are the loop's own outputs at Table 3.4's gains."""
    loop = lateral_problem(vdrop(), condition, 2.8).loop()
    w = pulls(seconds)
    sim = loop.simulate(w, VDROP_2_8)
    targets = {c: sim[c].copy() for c in ("delta", "psi")}
    return GrayBoxCost(loop, [FitRun("own", w, targets)], without_effort(LATERAL_COST),
                       loop.rider.free_gains)


def test_injection_sensitivities_equal_forward_sensitivities():
    # Two formulations of d out / dK: one loop run per gain with an injected signal (used by
    # the Hessian) against the augmented forward-sensitivity map.
    cost = own_output_cost("haptics-on")
    loop, K = cost.loop, cost.full_gains(VDROP_2_8 * 0.9)
    w = cost.runs[0].w
    out, jac = loop.derivatives(w, K, order=1)
    J = loop.gain_sensitivities(out, K)
    scale = np.abs(jac).max()
    np.testing.assert_allclose(J, jac, rtol=0, atol=1e-9 * scale)
    cols = [3, 5, 8]
    np.testing.assert_allclose(loop.gain_sensitivities(out, K, cols), jac[:, cols, :],
                               rtol=0, atol=1e-9 * scale)


@pytest.mark.slow
def test_screening_by_simulation_keeps_the_eigenvalue_decision(monkeypatch):
    # Large (haptics-off, delay-line) loops are screened by simulating the data before the
    # eigenvalue solve; the stable starts drawn must be exactly those of the eigenvalues alone.
    cost = own_output_cost("haptics-off", seconds=10.0)
    assert cost.loop.layout.n_state > multistart.LARGE_LOOP
    screened, rejected = multistart.draw_starts(cost, 2, seed=0)
    monkeypatch.setattr(multistart, "LARGE_LOOP", 10**9)
    plain, rejected_plain = multistart.draw_starts(cost, 2, seed=0)
    assert rejected == rejected_plain > 0
    np.testing.assert_array_equal(screened, plain)
    assert all(cost.loop.spectral_radius(cost.full_gains(x)) < 1 for x in screened)


def test_smaller_barrier_reaches_the_optimum_of_ipopts_defaults():
    # bikeopt's barrier default (mu_init 1e-3) must not change where IPOPT ends:
    # same start, IPOPT's own default (mu_init 0.1) as the reference,
    # and both at the generating gains (noise-free data, effort weight 0).
    cost = own_output_cost("haptics-on")
    x0 = VDROP_2_8 * np.array([1.2, 0.7, 0.95, 1.3, 0.8, 1.25])
    lower, upper = multistart.bounds(cost)
    objective = Objective(len(x0), cost.value, cost.gradient, cost.hessian)
    x_ref, stats_ref = solve(objective, x0, lower, upper, {"ipopt.mu_init": 0.1})
    x, stats = solve(objective, x0, lower, upper)
    assert stats["success"] and stats_ref["success"]
    np.testing.assert_allclose(x, VDROP_2_8, rtol=1e-6)
    np.testing.assert_allclose(x_ref, VDROP_2_8, rtol=1e-4)
    assert cost.value(x) <= cost.value(x_ref) * (1 + 1e-9) + 1e-16
