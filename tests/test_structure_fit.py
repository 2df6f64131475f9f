"""Fits that estimate delays and the neuromuscular filter with the gains (issue 15).

Ground truth from simulation: a VDROP rider whose delays are off the 5 ms grid and whose
filter differs from Schwab et al.'s, pulled laterally; a noise-free record must give back
every parameter the analysis calls determined. At the thesis's structure the new cost must
equal the gains-only cost, derivative for derivative.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bikeopt.data.pulses import LATERAL_PULSES, draw_pulses, pulse_train
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation import (
    FitResult,
    FitRun,
    FitSettings,
    GivenRuns,
    IdentificationProblem,
    fit,
    fit_term,
)
from bikeopt.estimation.assess import assess, profile_curves
from bikeopt.estimation.cost import GrayBoxCost
from bikeopt.estimation.structural import StructuralCost
from bikeopt.model import riders
from bikeopt.model.delays import THESIS_DELAYS, DelaySet
from bikeopt.model.neuromuscular import NeuromuscularParameters
from bikeopt.model.structure import FreeParameter
from bikeopt.thesis.conditions import lateral_problem
from bikeopt.thesis.published import lateral_gains

SPEED = 2.8
COST = (fit_term("phi", 1.0, 0.4), fit_term("delta", 1.0, 0.4), fit_term("psi", 1.0, 0.4),
        fit_term("T_delta", 1.0, 10.0))
TRUE_DELAYS = {"phidot": 0.0617, "deltadot": 0.0312, "delta": 0.0312, "T_delta": 0.0288,
               "phi": 0.2286, "psi": 0.2286}
TRUE_NM = NeuromuscularParameters(2 * math.pi * 2.41, 0.652)


def _data(seconds=40.0, seed=3, condition="haptics-on"):
    base = lateral_problem(riders.vdrop().with_bounds(K_phi=(-1000, 1000), K_psi=(-1000, 1000)),
                           condition, SPEED, cost=COST)
    gains = lateral_gains("3.4", condition, SPEED)
    generating = base.with_changes(rider=base.rider.with_delays(DelaySet.from_dict(TRUE_DELAYS)),
                                   neuromuscular=TRUE_NM)
    rng = np.random.default_rng(seed)
    n = int(round(seconds / base.dt))
    w = pulse_train(draw_pulses(rng, LATERAL_PULSES, seconds), LATERAL_PULSES, n, base.dt)
    sim = generating.loop().simulate(w, {g: gains.get(g, 0.0) for g in base.rider.gain_names})
    run = FitRun("noise-free", w, {c: sim[c] for c in ("phi", "delta", "psi", "T_delta")})
    problem = base.with_changes(data=GivenRuns((run,), "noise-free pulls", "measured"),
                                rider=base.rider.with_free_delays().with_free_neuromuscular())
    truth = {**{g: gains[g] for g in base.rider.free_gains}, "tau_vestibular": 0.0617,
             "tau_proprioceptive": 0.0312, "tau_golgi": 0.0288, "tau_visual": 0.2286,
             "omega_c": TRUE_NM.omega_c, "zeta": TRUE_NM.zeta}
    return problem, truth


def test_at_the_thesis_structure_the_cost_equals_the_gains_only_cost():
    problem, _ = _data(seconds=20.0)
    structural, _ = problem.build()
    assert isinstance(structural, StructuralCost)
    plain = GrayBoxCost(problem.loop(), structural.runs, structural.terms,
                        problem.rider.free_gains)
    K = np.array(list(lateral_gains("3.4", "haptics-on", SPEED).values())) * 0.9
    theta = np.concatenate([K, structural.nominal_structure()])
    n = K.size
    assert structural.value(theta) == pytest.approx(plain.value(K), rel=1e-12)
    np.testing.assert_allclose(structural.gradient(theta)[:n], plain.gradient(K), rtol=1e-9,
                               atol=1e-16)
    np.testing.assert_allclose(structural.hessian(theta)[:n, :n], plain.hessian(K), rtol=1e-8,
                               atol=1e-14)


SIGMA = {"phi": 1e-3, "delta": 1e-3, "psi": 1e-3, "T_delta": 0.05}
"""White noise of the analyses [rad, N m]."""


def test_torque_feedback_hides_the_filter_and_the_golgi_delay():
    # With a perfect internal model the torque channel's prediction error is zero whatever
    # its delay, so the pulls cannot determine tau_golgi; and feedback of the (perfectly
    # predicted) torque around the filter is another second-order filter: only the loop's
    # omega_c^2 (1 + K_Tdelta), zeta omega_c and omega_c^2 K are seen (docs/structure.md).
    problem, truth = _data(seconds=20.0)
    cost, _ = problem.build()
    theta = np.array([truth[n] for n in cost.free])
    analysis = assess(cost, theta, noise="white", sigma=SIGMA, scale=cost.scales(theta))
    # The whole family is undetermined, zeta and every gain with it (an earlier null-space test
    # let tau_golgi, which has no information at all, hide zeta's loading).
    family = {"omega_c", "zeta", *problem.rider.free_gains}
    assert {"tau_golgi"} | family <= set(analysis.undetermined)
    assert all(np.isinf(analysis.std[n]) for n in family)
    assert {"tau_visual", "tau_vestibular"} <= set(analysis.determined)
    # The null direction: every gain and the filter's damping up, the cut-off down.
    weakest = dict(zip(analysis.names, analysis.eigenvectors[:, 1], strict=True))
    sign = np.sign(weakest["K_deltadot"])
    assert sign * weakest["omega_c"] < 0 < sign * weakest["zeta"]
    assert abs(weakest["tau_visual"]) < 1e-3


@pytest.mark.slow
def test_a_determined_delay_has_its_profile_despite_the_filter_torque_family():
    # The family makes the Hessian singular; the profile's calibration needs [H^-1]_ii of the
    # delay, which does not load on the null space (a generalized inverse gives it).
    problem, truth = _data(seconds=8.0)
    cost, _ = problem.build()
    theta = np.array([truth[n] for n in cost.free])
    analysis = assess(cost, theta, noise="white", sigma=SIGMA, scale=cost.scales(theta))
    assert np.isinf(analysis.std["omega_c"])  # the family is there
    (curve,) = profile_curves(cost, theta, analysis, ["tau_vestibular"])
    # Noise-free pulls: the cost is the expected cost, locally quadratic, so the calibrated
    # profile interval is the Wald interval of the analysis.
    np.testing.assert_allclose([curve.lower, curve.upper], curve.wald,
                               atol=0.1 * (curve.wald[1] - curve.wald[0]))


@pytest.mark.slow
def test_noise_free_pulls_give_back_every_determined_parameter(tmp_path):
    problem, truth = _data(condition="no-torque-feedback")
    cost, _ = problem.build()
    theta = np.array([truth[n] for n in cost.free])
    analysis = assess(cost, theta, noise="white", sigma=SIGMA, scale=cost.scales(theta))
    assert "tau_golgi" in analysis.undetermined
    assert {"tau_visual", "tau_vestibular", "omega_c", "zeta"} <= set(analysis.determined)
    result = fit(problem, FitSettings(starts=4, seed=0, structure_starts=2))
    assert result.succeeded and result.cost < 1e-12
    for name in analysis.determined:
        assert result.estimates[name] == pytest.approx(truth[name], rel=1e-4), name
    assert result.units["tau_visual"] == "s" and result.units["omega_c"] == "rad/s"
    record = result.diagnostics["identifiability"]
    assert "tau_golgi" in record["undetermined"]
    # Undetermined: its bounds are its interval, and no profile was spent on it.
    assert result.interval_95["tau_golgi"] == [0.0, 0.3]
    assert result.interval_method == "parametric"
    assert "tau_golgi" not in result.uncertainty["parametric"]["profiled"]
    path = result.save(tmp_path / "fit.json")
    again = FitResult.load(path)
    assert again.problem.rider.structure == problem.rider.structure
    assert again.estimates == result.estimates
    assert json.loads(path.read_text())["problem"]["rider"]["structure"][0]["name"] == \
        "tau_vestibular"


def test_only_takes_one_group_by_name():
    one = riders.vdrop().with_free_delays(only="visual")
    assert one.structure == riders.vdrop().with_free_delays(only=("visual",)).structure
    assert [p.name for p in one.structure] == ["tau_visual"]


def test_structure_round_trips_through_the_problem_dict():
    problem, _ = _data(seconds=10.0)
    back = IdentificationProblem.from_dict(problem.to_dict())
    assert back.rider.structure == problem.rider.structure
    assert back.rider.parameter_names == problem.rider.parameter_names[:6] + (
        "tau_vestibular", "tau_proprioceptive", "tau_golgi", "tau_visual", "omega_c", "zeta")
    # A model without a structure writes no "structure" key (results stay byte-identical).
    assert "structure" not in riders.vdrop().to_dict()


@pytest.mark.parametrize("build, message", [
    (lambda: riders.zero_delay().with_free_delays(), "model = 'zero-delay'"),
    (lambda: riders.vdrop().with_free_delays(grouping="sense"), "grouping = 'sense'"),
    (lambda: riders.vdrop().with_free_delays(bounds=(-0.01, 0.3)),
     "a lower bound >= 0 s"),
    (lambda: riders.vdrop().with_free_delays(only=["smell"]), "delay groups"),
    (lambda: riders.vdrop().with_free_neuromuscular(names=("tau",)),
     "neuromuscular parameter = 'tau'"),
    (lambda: riders.vdrop(DelaySet.from_dict({**THESIS_DELAYS, "psi": 0.15}))
     .with_free_delays(), "one common delay"),
    (lambda: FreeParameter("tau_x", "delay", ("phi",), 0.0, 0.3, 0.5, 0.6), "start box"),
])
def test_bad_structures_are_named(build, message):
    with pytest.raises(BikeoptInputError, match=message):
        build()
