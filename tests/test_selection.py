"""Model selection (issue 15, item 4): effective samples, scaled likelihood, ranking, CLI.

Ground truth: the synthetic generator's riders (spread 0: exactly their model's thesis gains,
``bikeopt.data.population.MODEL_TABLES``), short runs at the default noise; the effective
number of samples against the analytic AR(1) value; the information inflation against its
white-noise value 1.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from bikeopt.data import synthetic
from bikeopt.data.resample import resample_run
from bikeopt.data.truth import truth_gains
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation import FitRun, FitSettings, GivenRuns, fit, without_effort
from bikeopt.estimation.crossval import run_folds
from bikeopt.estimation.evidence import effective_samples, evidence_of, inflation
from bikeopt.estimation.result import FitResult
from bikeopt.estimation.selection import SelectionSettings, select
from bikeopt.thesis.candidates import START_BOXES, lateral_rider, with_model
from bikeopt.thesis.conditions import LATERAL_COST, lateral_problem

ROOT = Path(__file__).resolve().parents[1]
SPEED = 2.8
FAST = FitSettings(starts=2, seed=0, interval="white", profile=False)


def generated_runs(model: str, seed: int, runs: int = 3, seconds: float = 20.0):
    """``runs`` runs of one rider of ``model`` (its thesis gains), resampled to 200 Hz."""
    out, truth = [], None
    for j in range(runs):
        data = synthetic.realize(synthetic.single_run_settings(model, SPEED, seed=seed + j,
                                                               duration=seconds))
        truth = truth_gains(data, data.runs[0].run_id)
        run = resample_run(data.runs[0], 200.0)
        out.append(FitRun(f"run{j}", np.asarray(run["w"]),
                          {c: np.asarray(run[c]) for c in ("delta", "psi")}))
    return GivenRuns(tuple(out), f"{model} rider {seed}", "measured"), truth


def problem_of(model: str, data, **changes):
    changes.setdefault("cost", without_effort(LATERAL_COST))
    return lateral_problem(lateral_rider(model, "haptics-on"), "haptics-on", SPEED, data=data,
                           **changes)


def ar1(phi: float, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    e = rng.standard_normal(n)
    x = np.empty(n)
    x[0] = e[0] / np.sqrt(1.0 - phi**2)
    for t in range(1, n):
        x[t] = phi * x[t - 1] + e[t]
    return x


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.8])
def test_effective_samples_of_an_ar1_match_the_analytic_value(phi):
    # Bartlett: for an AR(1) the variance of the mean is that of N (1 - phi) / (1 + phi)
    # independent samples. A kernel estimate is biased at strong correlation, so the tolerance
    # grows with phi (measured with the plateau bandwidth: within 1.2 % here).
    n = 40_000
    analytic = n * (1.0 - phi) / (1.0 + phi)
    estimates = [effective_samples(ar1(phi, n, seed)) for seed in range(4)]
    assert np.mean(estimates) == pytest.approx(analytic, rel=0.08 if phi else 0.03)


def test_negatively_correlated_residuals_count_as_at_most_their_number():
    assert effective_samples(ar1(-0.5, 5000, 1)) == 5000


def test_effective_samples_of_an_ar2_against_analytic_and_monte_carlo_values():
    # An oscillating AR(2) (complex roots, like a lightly damped loop mode). Analytic:
    # n_eff = N gamma_0 (1 - a1 - a2)^2 / sigma^2; a Monte Carlo of the spread of the mean
    # confirms it independently. The plateau bandwidth errs low (measured -9 %): the
    # conservative side, fewer effective samples.
    n, reps, a1, a2 = 4000, 400, 1.2, -0.5
    gamma0 = (1 - a2) / ((1 + a2) * ((1 - a2) ** 2 - a1**2))
    analytic = n * gamma0 * (1 - a1 - a2) ** 2
    rng = np.random.default_rng(np.random.SeedSequence(7))
    e = rng.standard_normal((reps, n + 200))
    x = np.zeros_like(e)
    for t in range(2, e.shape[1]):
        x[:, t] = a1 * x[:, t - 1] + a2 * x[:, t - 2] + e[:, t]
    x = x[:, 200:]
    assert x.var() / x.mean(axis=1).var() == pytest.approx(analytic, rel=0.15)
    est = np.mean([effective_samples(row) for row in x[:20]])
    assert 0.85 * analytic < est <= 1.02 * analytic


def test_white_residuals_have_no_information_inflation():
    # Noise-free loop outputs plus white sensor noise, fitted by the true model: the scores are
    # white, so H^-1 Omega is the identity up to estimation error. A factor lost in H or Omega
    # (2, N, a scale) would move c far from 1.
    data, truth = generated_runs("zero-delay", 11)
    problem = problem_of("zero-delay", data)
    loop = problem.loop()
    rng = np.random.default_rng(np.random.SeedSequence(3))
    theta = np.array([truth[g] for g in loop.rider.free_gains])
    runs = []
    for r in data.runs:
        sim = loop.simulate(r.w, theta)
        runs.append(FitRun(r.run_id, r.w, {c: sim[c] + 1e-3 * rng.standard_normal(r.w.size)
                                           for c in ("delta", "psi")}))
    white = problem.with_changes(data=GivenRuns(tuple(runs), "white noise", "measured"))
    cost = white.build()[0]
    ev = evidence_of(cost, theta)
    c, lam = inflation(cost, theta, ev)
    assert 1.0 <= c < 1.15 and lam.max() < 1.3, lam
    # The same riders' real residuals (remnant through the loop) are strongly coloured.
    colored = problem.build()[0]
    c_loop, _ = inflation(colored, theta, evidence_of(colored, theta))
    assert c_loop > 5.0


@pytest.mark.slow
@pytest.mark.parametrize("generator,other", [("zero-delay", "vdrop"), ("vdrop", "zero-delay"),
                                             ("dop", "vdrop"), ("variable-delay", "vdrop")])
def test_the_generating_model_is_ranked_first_or_tied(generator, other):
    data, _ = generated_runs(generator, 100)
    result = select([problem_of(m, data) for m in (other, generator)], fit_settings=FAST)
    assert generator in result.tie, result.lines()
    assert result.best == generator, result.lines()
    # The held-out error agrees (one standard error of the paired difference).
    rows = {m["label"]: m for m in result.models}
    assert rows[generator]["cv"]["mean"] < rows[other]["cv"]["mean"]


@pytest.mark.slow
def test_a_needless_parameter_ties_or_loses_and_the_white_likelihood_would_take_it():
    # Nested ground truth: the zero-delay rider's K_Tdelta fixed at its true value is the true
    # model with one parameter fewer. BIC with the effective samples keeps it (first or tied);
    # the white count of samples inflates the likelihood ratio (about 20x here), the reason
    # for n_eff.
    data, truth = generated_runs("zero-delay", 200)
    full = problem_of("zero-delay", data, name="zero-delay/full")
    rider = full.rider.fix(K_Tdelta=truth["K_Tdelta"])
    small = full.with_changes(rider=rider, name="zero-delay/K_Tdelta-fixed")
    result = select([full, small], fit_settings=FAST)
    assert "zero-delay/K_Tdelta-fixed" in result.tie, result.lines()
    rows = {m["label"]: m for m in result.models}
    lr_white = 2 * (rows["zero-delay/full"]["loglik_white"]
                    - rows["zero-delay/K_Tdelta-fixed"]["loglik_white"])
    lr = 2 * (rows["zero-delay/full"]["loglik"] - rows["zero-delay/K_Tdelta-fixed"]["loglik"])
    assert lr_white > 5 * lr and rows["zero-delay/full"]["p"] == 6
    assert rows["zero-delay/K_Tdelta-fixed"]["p"] == 5


def test_identical_models_tie():
    data, _ = generated_runs("vdrop", 300, runs=2, seconds=15.0)
    a = problem_of("vdrop", data, name="vdrop/a")
    result = select([a, a.with_changes(name="vdrop/b")], fit_settings=FAST)
    assert set(result.tie) == {"vdrop/a", "vdrop/b"}
    assert any("indistinguishable" in s for s in result.statements)


def test_runs_folds_hold_every_run_out_once_and_are_seeded():
    assert run_folds(3) == ((0,), (1,), (2,))
    five = run_folds(7, 3, seed=4)
    assert sorted(i for f in five for i in f) == list(range(7)) and len(five) == 3
    assert five == run_folds(7, 3, seed=4) and five != run_folds(7, 3, seed=5)


def test_models_fitted_to_other_runs_are_refused():
    one, _ = generated_runs("vdrop", 400, runs=2, seconds=15.0)
    two, _ = generated_runs("vdrop", 500, runs=2, seconds=15.0)
    a = fit(problem_of("vdrop", one), FAST)
    b = fit(problem_of("zero-delay", two), FAST)
    with pytest.raises(BikeoptInputError, match="data = 'zero-delay'.*the same runs and "
                                                "signals as vdrop"):
        select([a, b])
    other_cost = problem_of("zero-delay", one, cost=without_effort(LATERAL_COST)[:1])
    with pytest.raises(BikeoptInputError, match="the same cost terms"):
        select([a, other_cost], fit_settings=FAST)
    with pytest.raises(BikeoptInputError, match="at least two models"):
        select([a])
    with pytest.raises(BikeoptInputError, match="a FitResult or an IdentificationProblem"):
        select([a, "vdrop"])
    back = FitResult.from_dict(json.loads(json.dumps(a.to_dict())))
    with pytest.raises(BikeoptInputError, match="runs in memory"):
        select([back, a])


def test_cli_refuses_fit_results_whose_runs_are_gone(tmp_path, capsys):
    from bikeopt.cli.main import main

    data, _ = generated_runs("vdrop", 400, runs=2, seconds=15.0)
    a = fit(problem_of("vdrop", data), FAST)
    a.save(tmp_path / "a.json")
    a.save(tmp_path / "b.json")
    assert main(["select", str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 2
    err = capsys.readouterr().err
    assert "bikeopt select: error: data = 'vdrop/haptics-on/2.8'" in err and "runs in memory" in err
    assert main(["select", str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--speed",
                 "2.8"]) == 2
    assert "--speed = 2.8; expected problem files only" in capsys.readouterr().err


@pytest.mark.parametrize("changes,match", [
    ({"criterion": "dic"}, "criterion = 'dic'"), ({"tie_rule": "any"}, "tie rule = 'any'"),
    ({"folds": 1}, "folds = 1"), ({"tie_threshold": -1.0}, "tie threshold = -1"),
    ({"neff": "white"}, "neff = 'white'"), ({"bandwidth": "auto"}, "bandwidth = 'auto'"),
    ({"tie_rule": "cv", "folds": 0}, "cross-valid")])
def test_bad_selection_settings_are_named(changes, match):
    with pytest.raises(BikeoptInputError, match=match):
        SelectionSettings(**changes)


def test_the_start_boxes_are_those_of_the_problem_file():
    path = ROOT / "problems" / "variable_delay_lateral.py"
    spec = importlib.util.spec_from_file_location("vd_problem_file", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert START_BOXES["variable-delay"] == module.START_BOXES


def test_with_model_keeps_the_data_and_refuses_a_steering_problem():
    data, _ = generated_runs("vdrop", 600, runs=1, seconds=15.0)
    base = problem_of("vdrop", data)
    dop = with_model(base, "dop")
    assert dop.name == "dop/haptics-on/2.8" and dop.data is base.data
    assert dop.rider.internal_model == base.rider.internal_model
    from bikeopt.model.riders import cocontraction
    from bikeopt.thesis.conditions import steering_problem
    steering = steering_problem(cocontraction(), "rider01", 3.68).with_changes(
        data=GivenRuns((), "none"))
    with pytest.raises(BikeoptInputError, match="a lateral problem"):
        with_model(steering, "vdrop")


PROBLEM_FILE = '''
import numpy as np
from bikeopt.data import synthetic
from bikeopt.data.resample import resample_run
from bikeopt.estimation import FitRun, FitSettings, GivenRuns, without_effort
from bikeopt.thesis.candidates import lateral_rider
from bikeopt.thesis.conditions import LATERAL_COST, lateral_problem

SETTINGS = FitSettings(starts=2, seed=0, interval="white", profile=False)
GRID = {"speed": [2.8]}


def problem(speed=2.8):
    runs = []
    for j in range(3):
        data = synthetic.realize(synthetic.single_run_settings("zero-delay", speed, seed=70 + j,
                                                               duration=15.0))
        run = resample_run(data.runs[0], 200.0)
        runs.append(FitRun(f"run{j}", np.asarray(run["w"]),
                           {c: np.asarray(run[c]) for c in ("delta", "psi")}))
    return lateral_problem(lateral_rider("zero-delay", "haptics-on"), "haptics-on", speed,
                           cost=without_effort(LATERAL_COST),
                           data=GivenRuns(tuple(runs), "zero-delay rider", "measured"))
'''


def test_cli_ranks_the_generating_model_first_and_writes_json(tmp_path, capsys):
    from bikeopt.cli.main import main

    path = tmp_path / "zd.py"
    path.write_text(PROBLEM_FILE)
    out = tmp_path / "selection.json"
    code = main(["select", str(path), "--models", "vdrop,zero-delay", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    table = [line.split() for line in text.splitlines() if line.strip().startswith("1 ")]
    assert table and table[0][1] == "zero-delay", text
    saved = json.loads(out.read_text())
    assert saved["ranking"][0] == "zero-delay" and saved["settings"]["tie_rule"] == "either"
    assert saved["provenance"]["versions"]["bikeopt_code"]
    assert [m["label"] for m in saved["models"]] == saved["ranking"]
