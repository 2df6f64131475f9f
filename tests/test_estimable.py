"""What the data determine, and ranges of what a fit holds carried exactly (issue 23).

Ground truth from simulation: a VDROP rider with torque feedback whose filter differs from
Schwab et al.'s. Feedback of the perfectly predicted torque around the filter makes the filter,
``K_Tdelta`` and the gains an exact one-parameter family (docs/structure.md): along it the
outputs do not change, so a fit can only report what it leaves unchanged, and a fit that holds
``omega_c`` within a range must carry that range into the gains exactly, because they move as
``1 / omega_c^2``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from test_structure_fit import COST, SPEED, TRUE_NM

from bikeopt.data.pulses import LATERAL_PULSES, draw_pulses, pulse_train
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation import FitRun, FitSettings, GivenRuns, fit
from bikeopt.estimation import estimable as est
from bikeopt.estimation.multistart import bounds, run_start
from bikeopt.estimation.parametric import covariance
from bikeopt.model import riders
from bikeopt.model.delays import DelaySet
from bikeopt.thesis.conditions import lateral_problem
from bikeopt.thesis.published import lateral_gains

DELAYS = {"phidot": 0.060, "deltadot": 0.030, "delta": 0.030, "T_delta": 0.030,
          "phi": 0.225, "psi": 0.225}
NOISE = {"phi": 2e-4, "delta": 2e-4, "psi": 2e-4, "T_delta": 1e-2}
"""Small white sensor noise [rad, N m]: the noise model needs residuals to have a level."""
OMEGA_RANGE = (2 * math.pi * 1.7, 2 * math.pi * 2.7)


def _problem(seconds=12.0, seed=5):
    base = lateral_problem(riders.vdrop().with_bounds(K_phi=(-2000, 2000), K_psi=(-2000, 2000)),
                           "haptics-on", SPEED, cost=COST)
    base = base.with_changes(rider=base.rider.with_delays(DelaySet.from_dict(DELAYS)))
    gains = lateral_gains("3.4", "haptics-on", SPEED)
    rng = np.random.default_rng(seed)
    n = int(round(seconds / base.dt))
    w = pulse_train(draw_pulses(rng, LATERAL_PULSES, seconds), LATERAL_PULSES, n, base.dt)
    sim = base.with_changes(neuromuscular=TRUE_NM).loop().simulate(
        w, {g: gains.get(g, 0.0) for g in base.rider.gain_names})
    run = FitRun("pulls", w, {c: sim[c] + s * rng.standard_normal(n) for c, s in NOISE.items()})
    truth = {**{g: gains[g] for g in base.rider.free_gains}, "omega_c": TRUE_NM.omega_c,
             "zeta": TRUE_NM.zeta}
    return base.with_changes(data=GivenRuns((run,), "pulls", "measured")), truth


def _family(truth, omega):
    """The member of the torque-feedback family with cut-off ``omega``."""
    k = 1.0 + truth["K_Tdelta"]
    W, D = truth["omega_c"] ** 2 * k, truth["zeta"] * truth["omega_c"]
    k_new = W / omega**2
    out = {g: v / k * k_new for g, v in truth.items() if g.startswith("K_") and g != "K_Tdelta"}
    return {**out, "K_Tdelta": k_new - 1.0, "omega_c": omega, "zeta": D / omega}


@pytest.mark.slow
def test_normalized_gains_are_what_the_data_determine_and_their_variance_is_unique():
    # Gains and filter free: the Hessian is singular along the family. A raw gain moves along
    # it (not estimable); K_i/(1+K_Tdelta) and omega_c^2 (1 + K_Tdelta) do not, and their noise
    # variance does not depend on which generalized inverse forms it: holding K_Tdelta fixed at
    # its value (a regular problem, numpy's inverse in the noise-model covariance) is another.
    problem, truth = _problem()
    free = problem.with_changes(rider=problem.rider.with_free_neuromuscular())
    cost, _ = free.build()
    result = fit(free, FitSettings(starts=4, seed=0, structure_starts=2))
    theta = np.array([result.estimates[n] for n in cost.free])
    H = cost.hessian(theta)
    bound = np.zeros(theta.size, bool)
    _, _, _, S = covariance(cost, theta, H, bound)
    point = est.fit_point(cost, theta, H, S)
    found = est.fit_quantities(point, cost.units(), extra=(("K_phi raw", "K_phi", "N m/rad"),))
    assert math.isinf(found["K_phi raw"].std)
    assert not found["K_phi raw"].determined

    # The fit's own record holds the same numbers.
    assert result.quantities["K_phi/(1+K_Tdelta)"]["std"] == pytest.approx(
        found["K_phi/(1+K_Tdelta)"].std, rel=1e-9)
    estimate = dict(zip(cost.free, theta, strict=True))
    fixed = problem.with_changes(rider=problem.rider.with_free_neuromuscular()
                                 .fix(K_Tdelta=estimate["K_Tdelta"]))
    cost_f, _ = fixed.build()
    theta_f = np.array([estimate[n] for n in cost_f.free])
    cov_f = covariance(cost_f, theta_f, cost_f.hessian(theta_f),
                       np.zeros(theta_f.size, bool))[0]
    k = 1.0 + estimate["K_Tdelta"]
    for g in ("K_phidot", "K_phi", "K_delta", "K_psi"):
        i = list(cost_f.free).index(g)
        q = found[f"{g}/(1+K_Tdelta)"]
        assert q.value == pytest.approx(estimate[g] / k, rel=1e-12)
        assert q.std == pytest.approx(math.sqrt(cov_f[i, i]) / k, rel=1e-3)
        # ... and it is the truth's, within the interval.
        assert q.lower <= truth[g] / (1 + truth["K_Tdelta"]) <= q.upper
    # omega_c^2 (1 + K_Tdelta) with K_Tdelta fixed is a function of omega_c alone.
    i = list(cost_f.free).index("omega_c")
    q = found["omega_c^2(1+K_Tdelta)"]
    assert q.std == pytest.approx(2 * estimate["omega_c"] * k * math.sqrt(cov_f[i, i]),
                                  rel=1e-3)


def test_a_held_filter_range_moves_the_gains_along_the_family_and_the_interval_is_exact():
    # omega_c held at the middle of 1.7-2.7 Hz while the rider's is 2.41 Hz; K_Tdelta and zeta
    # free. Along the held range the best fit is the family's member at each omega_c: the
    # gains move as 1/omega_c^2, far from linear. The re-optimised curves must follow it, and
    # with little noise the 95 % interval of a gain must be that of K(U), U uniform on the
    # range, whose quantiles are the family's gains at the range's 97.5 and 2.5 % points.
    problem, truth = _problem()
    held = problem.with_changes(rider=problem.rider.with_free_neuromuscular(names=("zeta",))
                                .with_held_neuromuscular({"omega_c": OMEGA_RANGE}))
    result = fit(held, FitSettings(starts=4, seed=0, structure_starts=2))
    assert result.succeeded
    record = next(u["details"]["held"]["omega_c"] for u in result.uncertainty.values()
                  if "held" in u.get("details", {}))
    assert record["reoptimized"]
    for omega, estimates in zip(record["nodes"], record["estimates_at_nodes"], strict=True):
        member = _family(truth, omega)
        for g in ("K_phidot", "K_phi", "K_psi", "K_Tdelta"):
            assert estimates[g] == pytest.approx(member[g], rel=3e-3), (g, omega)
        # The 5 ms ZOH bends the family's damping by up to 1.5 % over the range.
        assert estimates["zeta"] == pytest.approx(member["zeta"], rel=0.025)
    lo, hi = OMEGA_RANGE
    for g in ("K_phi", "K_psi", "K_phidot"):
        ends = sorted(_family(truth, lo + q * (hi - lo))[g] for q in (0.025, 0.975))
        np.testing.assert_allclose(result.interval_95[g], ends, rtol=0.01)
        assert result.interval_95[g][0] <= truth[g] <= result.interval_95[g][1]
    # What the data determine does not move along the range: tight, around the truth.
    for g in ("K_phi", "K_psi", "K_phidot"):
        q = result.quantities[f"{g}/(1+K_Tdelta)"]
        assert q["determined"]
        assert q["interval"][0] <= truth[g] / (1 + truth["K_Tdelta"]) <= q["interval"][1]
        assert q["interval"][1] - q["interval"][0] < 0.02 * abs(q["value"])
    # The curve between its nodes against a refit there.
    cost, _ = held.build()
    omega = 2 * math.pi * 2.0
    x0 = np.array([result.estimates[n] for n in cost.free])
    refit = run_start(cost.with_held_at({"omega_c": omega}), 0, x0, *bounds(cost))
    assert refit.status == "converged"
    member = _family(truth, omega)
    for g, v in zip(cost.free, refit.x, strict=True):
        if g.startswith("K_"):
            assert v == pytest.approx(member[g], rel=3e-3), g


def test_linear_sensitivity_alone_misses_the_family_curvature():
    # The reason for re-optimising: over 1.7-2.7 Hz the linear sensitivity at 2.2 Hz puts the
    # interval's ends of K_phi off the family's by more than the 1 % the exact interval holds.
    lo, hi = OMEGA_RANGE
    _, truth = _problem(seconds=2.0)
    mid = 0.5 * (lo + hi)
    slope = -2.0 * _family(truth, mid)["K_phi"] / mid  # d(c/w^2)/dw at the middle
    linear = sorted(_family(truth, mid)["K_phi"] + slope * (q - 0.5) * (hi - lo)
                    for q in (0.025, 0.975))
    exact = sorted(_family(truth, lo + q * (hi - lo))["K_phi"] for q in (0.025, 0.975))
    assert max(abs(a - b) / abs(b) for a, b in zip(linear, exact, strict=True)) > 0.05


@pytest.mark.parametrize("text, message", [
    ("K_phi / (1 + K_nope)", "K_nope"),
    ("K_phi; import os", "arithmetic expression"),
    ("__import__('os')", "arithmetic expression"),
    ("K_phi.real", "arithmetic expression"),
])
def test_bad_quantity_expressions_are_named(text, message):
    problem, _ = _problem(seconds=2.0)
    with pytest.raises(BikeoptInputError, match=message):
        problem.with_changes(quantities=(("mine", text, "-"),))


def test_problem_quantities_round_trip_and_keep_old_records_identical():
    problem, _ = _problem(seconds=2.0)
    assert "quantities" not in problem.to_dict()  # records made before them keep their form
    mine = problem.with_changes(quantities=(("K_phi/K_delta", "K_phi / K_delta", "-"),))
    back = type(mine).from_dict(mine.to_dict())
    assert back.quantities == mine.quantities
    with pytest.raises(BikeoptInputError, match="distinct names"):
        problem.with_changes(quantities=(("a", "K_phi", "-"), ("a", "K_psi", "-")))


def test_held_filter_parameters_are_validated():
    model = riders.vdrop()
    with pytest.raises(BikeoptInputError, match="omega_c"):
        model.with_held_neuromuscular({"omega_x": (1.0, 2.0)})
    with pytest.raises(BikeoptInputError, match="lower < upper"):
        model.with_held_neuromuscular({"omega_c": (12.0, 10.0)})
    held = model.with_held_neuromuscular({"zeta": (0.5, 0.9)})
    assert held.held[0].value == pytest.approx(0.7)
    # Freeing it again removes the held entry.
    assert not replace(held).with_free_neuromuscular().held
