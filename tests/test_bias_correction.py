"""The bias correction inverts the estimator's noise-free map, bounds included (issue 13).

Ground truth: synthetic riders (VDROP, Table 3.4's gains with 10 % inter-subject spread) on
remnant-free, sensor-noise-free data through the whole pipeline (1 kHz record, FIR step,
non-parametric outputs). On such data every error of an estimate is the estimator's bias: the
torque-effort term of eq. 3.12 (5-20 %, and roll or steer-rate gains pushed to their bounds)
and the FIR step (1-5 %). The corrected estimate must land on the generating gains, including
the gains the estimator put at a bound, whose corrected value comes from the data's pull beyond
the bound (the cost's gradient there).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from bikeopt.data import load_dataset, synthetic
from bikeopt.data.synthetic import SENSOR_STD
from bikeopt.estimation import FitSettings, NonparametricOutputs, correction, fit
from bikeopt.model.riders import vdrop
from bikeopt.thesis.conditions import lateral_problem


def noise_free_rider(folder, speed, seed):
    settings = synthetic.default_settings(
        "lateral", riders=1, speeds=(speed,), conditions=("haptics-on",), spread=0.1, seed=seed,
        remnant_std=0.0, sensor_std={k: 0.0 for k in SENSOR_STD["lateral"]}, duration=60.0)
    path = synthetic.synthesize(settings, folder, workers=1)
    dataset = load_dataset(path)
    return path, dataset.truth["runs"][dataset.runs[0].run_id]["gains"]


@pytest.mark.parametrize(("speed", "seed", "estimator", "bound"), [
    (2.8, 2, "thesis", {"K_phi"}),                   # roll gain pushed to -250 (truth -230.6)
    (4.7, 1, "thesis", {"K_phi", "K_deltadot"}),     # two gains at bounds at once
    (2.8, 1, "oe-nonparametric", set()),             # the FIR step's distortion alone
])
@pytest.mark.slow
def test_corrected_estimate_lands_on_the_generating_gains(tmp_path, speed, seed, estimator,
                                                          bound):
    folder, truth = noise_free_rider(tmp_path / "data", speed, seed)
    problem = lateral_problem(vdrop(), "haptics-on", speed,
                              data=NonparametricOutputs(dataset=str(folder), rider="rider01"))
    problem = problem.with_estimator(estimator)
    result = fit(problem, FitSettings(starts=8, seed=0))
    assert set(result.at_bound) == bound
    assert result.interval_method == "parametric, bias-corrected"
    errors = {g: abs(v - truth[g]) / abs(truth[g]) for g, v in result.estimates.items()}
    assert max(errors.values()) > 0.01, "the uncorrected estimate is already unbiased"
    correction = result.diagnostics["bias_correction"]
    assert correction["converged"] and not correction["failures"]
    for gain, value in result.estimate_corrected.items():
        assert value == pytest.approx(truth[gain], rel=1e-3), gain
    # The interval is centred on the corrected estimate and holds the truth, also where the
    # estimate itself sat at a bound.
    for gain, (lo, hi) in result.interval_95.items():
        assert lo <= result.estimate_corrected[gain] <= hi, gain
        assert lo <= truth[gain] <= hi, gain
    # The quantities the data determine are at the corrected estimate too: the normalized
    # gains land on the generating ones, which their intervals hold.
    for gain in ("K_phidot", "K_phi", "K_delta", "K_psi"):
        q = result.quantities[f"{gain}/(1+K_Tdelta)"]
        normalized = truth[gain] / (1.0 + truth["K_Tdelta"])
        assert q["value"] == pytest.approx(normalized, rel=2e-3), gain
        assert q["interval"][0] <= normalized <= q["interval"][1], gain


@pytest.mark.slow
def test_a_correction_that_finds_no_gains_is_not_applied(tmp_path):
    """A structure that cannot reproduce its own estimate: VDROP without steer-rate feedback
    (Table D.1) on a rider who has it. The iteration finds no gains whose replay maps onto the
    estimate, so the fit keeps its uncorrected estimate and intervals and says so."""
    folder, _ = noise_free_rider(tmp_path / "data", 2.8, 2)
    problem = lateral_problem(vdrop().fix(K_deltadot=0.0), "haptics-on", 2.8,
                              data=NonparametricOutputs(dataset=str(folder), rider="rider01"))
    result = fit(problem, FitSettings(starts=8, seed=0))
    record = result.diagnostics["bias_correction"]
    assert not record["converged"] and not record["applied"]
    assert result.estimate_corrected is None
    assert result.interval_method == "parametric"
    assert result.interval_95 == result.uncertainty["parametric"]["interval"]


class _LinearReplay:
    """A replay whose estimator is the affine map ``g(theta) = A theta + b`` (no pipeline)."""

    A = np.array([[1.0, 0.5], [0.3, 1.0]])
    b = np.array([0.2, -0.1])
    problem = SimpleNamespace(rider=SimpleNamespace(free_gains=("K_a", "K_b")))

    def records(self, theta):
        return [{"theta": np.asarray(theta, dtype=float)}]

    def newton(self, records, x0, fixed, bounded=False):
        return self.A @ records[0]["theta"] + self.b, SimpleNamespace(gradient=np.zeros_like)


def test_a_gain_pushed_beyond_its_bound_is_held_and_the_others_solve_their_equations(
        monkeypatch):
    # Independent answer: with K_a held at its bound, K_b solves its own row of
    # A theta + b = theta_hat exactly; the unbounded solution of the 2x2 system puts K_a beyond
    # the bound. Clipping without dropping K_a's equation stopped at a wrong K_b.
    replay = _LinearReplay()
    monkeypatch.setattr(correction, "_jacobian", lambda cost, image, theta, bound=None: replay.A)
    theta_hat = np.array([1.0, 1.0])
    unbounded = np.linalg.solve(replay.A, theta_hat - replay.b)
    upper = np.array([unbounded[0] - 0.2, 10.0])
    k_b = (theta_hat[1] - replay.b[1] - replay.A[1, 0] * upper[0]) / replay.A[1, 1]
    # K_a's statistic ends 0.17 from the data's: within the noise of a unit covariance (the
    # data are consistent with K_a at its bound), 17 standard deviations outside a 0.01 one.
    for sd, consistent in ((1.0, True), (0.01, False)):
        fix = correction.correct(replay, theta_hat, [-10.0, -10.0], upper, iterations=12,
                                 hessian=np.eye(2), cov_free=sd**2 * np.eye(2))
        assert fix.pinned == ("K_a",)
        assert fix.estimate[0] == upper[0]
        assert fix.estimate[1] == pytest.approx(k_b, rel=1e-10)
        assert fix.converged is consistent
        assert consistent or "K_a held at its bound" in fix.failures[-1]
