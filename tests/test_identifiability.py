"""Identifiability: Fisher information against closed forms, a Monte Carlo and the cocontraction
trade-off measured on steering pulses (docs/identifiability.md)."""

import numpy as np
import pytest

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.assess import assess, expected_cost, profile_curves
from bikeopt.estimation.combinations import combination
from bikeopt.estimation.cost import FitRun, GrayBoxCost, fit_term
from bikeopt.estimation.identifiability import analyze, best_combination
from bikeopt.estimation.information import (
    Sensitivities,
    hac_information,
    remnant_noise,
    white_information,
)
from bikeopt.estimation.multistart import bounds, run_start
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders
from bikeopt.thesis.published import table_4_1

NAMES = ("a", "b", "c")


def linear(X, sigma, theta=(1.0, -2.0, 0.5), noise=None):
    """``y = X theta + e`` as a one-channel :class:`Sensitivities` (weight 1, scale 1)."""
    e = np.zeros((1, X.shape[0])) if noise is None else noise[None, :]
    return Sensitivities(names=NAMES, channels=("y",), q=np.array([1.0]), residuals=(e,),
                         jacobians=(X[None, :, :],), theta=np.asarray(theta, dtype=float))


def test_linear_fisher_information_is_xtx_over_sigma2():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(500, 3)) * [1.0, 10.0, 0.1]
    sigma = 0.3
    info, fisher = white_information(linear(X, sigma), sigma)
    np.testing.assert_allclose(fisher, X.T @ X / sigma**2, rtol=1e-12)
    # The estimator's weight (1) does not match 1 / sigma^2, yet with one channel the
    # sandwich's inverse is the Fisher information.
    np.testing.assert_allclose(info, X.T @ X / sigma**2, rtol=1e-9)
    res = analyze(NAMES, [1.0, -2.0, 0.5], info)
    assert res.rank == 3 and np.isfinite(res.condition)
    cov = np.linalg.inv(X.T @ X) * sigma**2
    np.testing.assert_allclose([res.std[g] for g in NAMES], np.sqrt(np.diag(cov)), rtol=1e-9)
    d = np.sqrt(np.diag(cov))
    np.testing.assert_allclose(res.correlation, cov / np.outer(d, d), atol=1e-9)


def test_hac_of_white_noise_is_the_white_information():
    # A different path (scores of one realization, lag 0) to the same expectation.
    rng = np.random.default_rng(1)
    X = rng.normal(size=(20000, 3))
    sigma = 0.5
    e = sigma * rng.normal(size=20000)
    hac = hac_information(linear(X, sigma, noise=e), bandwidth=0.0)
    white, _ = white_information(linear(X, sigma), sigma)
    np.testing.assert_allclose(hac.information, white, rtol=0.05, atol=0.05 * white.max())
    assert hac.n_effective == pytest.approx(20000, rel=1e-9)


@pytest.mark.parametrize("factor", [2.5, -0.4])
def test_rank_drops_exactly_for_collinear_columns_and_names_the_combination(factor):
    rng = np.random.default_rng(2)
    x1, x3 = rng.normal(size=400), rng.normal(size=400)
    theta = np.array([1.0, -2.0, 0.5])
    sigma = 0.2
    for eps, rank in ((1e-3, 3), (0.0, 2)):
        X = np.column_stack([x1, factor * x1 + eps * rng.normal(size=400), x3])
        info, _ = white_information(linear(X, sigma, theta), sigma)
        res = analyze(NAMES, theta, info)
        assert res.rank == rank, (eps, res.eigenvalues)
        # Nearly or exactly collinear, the determined combination is a + factor b.
        (comb,) = res.combinations
        coef = dict(comb.coefficients)
        assert coef["b"] / coef["a"] == pytest.approx(factor, rel=1e-3 if eps else 1e-8)
    # Exactly collinear: a and b alone are not identifiable, a + factor b is, with the standard
    # deviation of the regression on [x1, x3] (theta_a + factor theta_b its first coefficient).
    assert np.isinf(res.std["a"]) and np.isinf(res.std["b"]) and np.isfinite(res.std["c"])
    assert res.weak_group == ("a", "b")
    (comb,) = res.combinations
    coef = dict(comb.coefficients)
    assert coef["b"] / coef["a"] == pytest.approx(factor, rel=1e-8)
    assert coef["c"] == 0.0
    Z = np.column_stack([x1, x3])
    sd = sigma * np.sqrt(np.linalg.inv(Z.T @ Z)[0, 0]) * abs(coef["a"])
    assert comb.std == pytest.approx(sd, rel=1e-6)
    assert comb.value == pytest.approx(coef["a"] * (theta[0] + factor * theta[1]), rel=1e-12)
    other = combination(NAMES, theta, info, {"a": 1.0, "b": 1.0})
    assert np.isinf(other.std)


def test_a_parameter_without_information_does_not_mask_a_trade_off():
    """The neuromuscular filter against a Golgi delay (problems/vdrop_structure_lateral.py).

    ``b`` and ``c`` trade off exactly, ``d`` carries 1e-24 of the others' information and a
    1e-6 share of the null vector (a computed null vector's error). In the gains' own units
    ``d`` dominated the normalised null vector and hid ``c``'s loading (1e-10): ``c`` came out
    determined. The truth is the pseudo-inverse built from the construction.
    """
    rng = np.random.default_rng(7)
    names = ("a", "b", "c", "d")
    u = np.array([0.0, 0.6, -0.8, 1e-6])
    u /= np.linalg.norm(u)
    # An orthonormal basis whose first vector is the null direction u.
    Q, _ = np.linalg.qr(np.column_stack([u, rng.normal(size=(4, 3))]))
    Q[:, 0] = u
    lam = np.array([0.0, 0.5, 1.0, 2.0])
    unit = (Q * lam) @ Q.T
    d = np.array([300.0, 1.0, 1e3, 1e-12])
    info = d[:, None] * unit * d[None, :]
    theta = np.array([1.0, 2.0, 0.5, 0.03])
    res = analyze(names, theta, info)
    assert np.isinf(res.std["b"]) and np.isinf(res.std["c"])
    pinv = (Q[:, 1:] / lam[1:]) @ Q[:, 1:].T
    assert res.std["a"] == pytest.approx(np.sqrt(pinv[0, 0]) / d[0], rel=1e-8)
    assert res.std["d"] == pytest.approx(np.sqrt(pinv[3, 3]) / d[3], rel=1e-6)
    assert "c" not in res.determined and "a" in res.determined


def pulses(n, dt=0.005, every=2.0, width=0.1, amplitude=150.0):
    t = dt * np.arange(n)
    return np.where(((t - 0.5) % every) < width, amplitude, 0.0) * (t >= 0.5)


@pytest.mark.slow
def test_white_information_predicts_a_monte_carlo_of_refits():
    # Closed loop (zero-delay rider, Table 3.2 gains at 2.8 m/s, haptics on), white noise on
    # the fitted steer and heading whose variances do NOT match the cost's weights (0.8 and
    # 0.16 at scale 0.4), so the weighted estimator's sandwich is checked, not only F^-1.
    loop = ClosedLoop(bicycle.steer_by_wire("on"), 2.8, riders.zero_delay())
    truth = np.array([-77.17, 2.26, -164.88, 32.75, -63.22, 3.51])
    w = pulses(2400)
    sim = loop.simulate(w, truth)
    terms = (fit_term("delta", 0.8, 0.4), fit_term("psi", 0.16, 0.4))
    sigma = {"delta": 2e-3, "psi": 6e-3}
    clean = {c: sim[c].copy() for c in sigma}
    base = GrayBoxCost(loop, [FitRun("r", w, clean)], terms, loop.rider.free_gains)
    pred = assess(base, truth, "white", sigma=sigma)
    rng = np.random.default_rng(11)
    est = []
    for k in range(100):
        noisy = {c: clean[c] + s * rng.normal(size=w.size) for c, s in sigma.items()}
        cost = GrayBoxCost(loop, [FitRun(f"r{k}", w, noisy)], terms, loop.rider.free_gains)
        lower, upper = bounds(cost)
        rec = run_start(cost, 0, truth, lower, upper)
        assert rec.status == "converged"
        est.append(rec.x)
    observed = np.std(est, axis=0, ddof=1)
    predicted = np.array([pred.std[g] for g in base.free])
    ratio = observed / predicted
    crb = np.sqrt(np.diag(np.linalg.inv(pred.fisher)))
    print("observed / predicted sd:", np.round(ratio, 3), "; predicted / Cramer-Rao:",
          np.round(predicted / crb, 4))  # docs/identifiability.md quotes these (pytest -s)
    assert np.all((ratio > 0.75) & (ratio < 1.25)), dict(zip(base.free, ratio, strict=True))


def steering_cost(speed=3.68, seconds=60.0):
    """Noise-free steering pulses on the cocontraction loop at Table 4.1's mean gains."""
    loop = ClosedLoop(bicycle.plant("steering"), speed, riders.cocontraction())
    mean = table_4_1(speed, "mean")
    truth = np.array([mean[g] for g in loop.rider.free_gains])
    n = int(round(seconds / 0.005))
    t = 0.005 * np.arange(n)
    onsets = np.arange(2.0, seconds - 3.0, 4.3)
    w = np.zeros(n)
    for k, t0 in enumerate(onsets):
        w[(t >= t0) & (t < t0 + 0.2)] = 5.0 if k % 2 == 0 else -5.0
    sim = loop.simulate(w, truth)
    terms = (fit_term("delta", 0.16, 0.4, "4.1"), fit_term("phi", 0.8, 0.4, "4.1"))
    runs = [FitRun("steering", w, {c: sim[c].copy() for c in ("delta", "phi")})]
    return GrayBoxCost(loop, runs, terms, loop.rider.free_gains), truth


def test_bad_input_is_named():
    X = np.eye(3)
    sens = linear(X, 1.0)
    with pytest.raises(BikeoptInputError, match="noise std"):
        white_information(sens, {"z": 1.0})
    with pytest.raises(BikeoptInputError, match="noise std"):
        white_information(sens, -1.0)
    with pytest.raises(BikeoptInputError, match="information"):
        analyze(NAMES, [1.0, 2.0], np.eye(3))
    with pytest.raises(BikeoptInputError, match="threshold"):
        analyze(NAMES, [1.0, 2.0, 3.0], np.eye(3), threshold=0.0)
    with pytest.raises(BikeoptInputError, match="combination"):
        combination(NAMES, [1.0, 2.0, 3.0], np.eye(3), {"d": 1.0})
    with pytest.raises(BikeoptInputError, match="non-zero coefficient"):  # "a-a" on the CLI
        combination(NAMES, [1.0, 2.0, 3.0], np.eye(3), {"a": 0.0})
    with pytest.raises(BikeoptInputError, match="noise"):
        hac_information(sens, noise=[np.zeros((2, 3))])
    cost, truth = steering_cost(seconds=10.0)
    with pytest.raises(BikeoptInputError, match="noise"):
        assess(cost, truth, "pink", sigma=1.0)
    with pytest.raises(BikeoptInputError, match="gains"):
        assess(cost, {"K_delta": 1.0}, sigma=1.0)
    with pytest.raises(BikeoptInputError, match="give the noise std"):
        assess(cost, truth)  # noise-free data: no residuals to estimate the noise from
    with pytest.raises(BikeoptInputError, match="bounded"):
        assess(cost, truth * np.array([1, 1, 1, 1, 1, 1, -30.0]), sigma=1.0)  # unstable
    with pytest.raises(BikeoptInputError, match="remnant_std"):
        remnant_noise(cost, truth, -1.0)


def test_expected_cost_profile_equals_wald_near_the_point():
    cost, truth = steering_cost(seconds=20.0)
    exp = expected_cost(cost, truth)
    assert exp.value(truth) < 1e-25
    res = assess(exp, truth, "white", sigma={"delta": 3e-3, "phi": 2e-3})
    (curve,) = profile_curves(exp, truth, res, gains=["K_int_deltadot"])
    # K_int_deltadot is well determined: its profile interval is its Wald interval to within
    # the cost's departure from a quadratic over +-2 sd.
    assert not curve.failures
    assert curve.lower == pytest.approx(curve.wald[0], abs=0.05 * (curve.wald[1] - curve.wald[0]))
    assert curve.upper == pytest.approx(curve.wald[1], abs=0.05 * (curve.wald[1] - curve.wald[0]))


def test_steering_pulses_trade_reflexive_against_intrinsic_stiffness():
    # Measured (docs/identifiability.md): on noise-free steering pulses at Table 4.1's mean
    # gains the weakest direction of the information is K_delta up, K_int_delta down by about
    # as much (-1.07 to -1.15 N m/rad per N m/rad at the four speeds), K_deltadot up by about
    # 0.11 of it: the reflexive stiffness acts on the same steer angle as the intrinsic one,
    # 25 ms later and through the 2.17 Hz neuromuscular filter, whose lag (tau + 2 zeta /
    # omega_c = 0.129 s) the extra reflexive damping compensates. 3.68 m/s: share of the three
    # 0.996, ratios -1.08 and 0.108, correlation -0.987, relative std K_delta 0.086, sum 0.0037.
    cost, truth = steering_cost(3.68)
    res = assess(cost, truth, "white", sigma={"delta": 3e-3, "phi": 2e-3})
    names = cost.free
    i = {g: names.index(g) for g in names}
    v = res.eigenvectors[:, 0]
    trio = [i["K_delta"], i["K_int_delta"], i["K_deltadot"]]
    assert np.sum(v[trio] ** 2) > 0.95
    d = v * truth  # the direction in the gains' own units
    assert -1.3 < d[i["K_int_delta"]] / d[i["K_delta"]] < -0.9
    assert 0.05 < d[i["K_deltadot"]] / d[i["K_delta"]] < 0.2
    assert res.correlation[i["K_delta"], i["K_int_delta"]] < -0.95
    total = combination(names, truth, res.information, {"K_delta": 1.0, "K_int_delta": 1.0})
    assert total.relative_std < 0.1 * res.relative_std["K_delta"]
    best = best_combination(res, ["K_delta", "K_int_delta"])
    coef = dict(best.coefficients)
    assert 0.8 < coef["K_int_delta"] / coef["K_delta"] < 1.2  # close to the plain sum
    # Not a structural non-identifiability: from 20 N m/rad along the weak direction a
    # noise-free refit returns to the truth.
    lower, upper = bounds(cost)
    rec = run_start(cost, 0, truth + 20.0 * d / d[i["K_delta"]], lower, upper)
    assert rec.status == "converged"
    np.testing.assert_allclose(rec.x, truth, rtol=1e-4)


PROBLEM_FILE = '''
import numpy as np
from bikeopt.estimation import FitRun, GivenRuns, IdentificationProblem, fit_term
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders

GRID = {"speed": [2.8, 3.6]}
TRUTH = (-77.17, 2.26, -164.88, 32.75, -63.22, 3.51)


def problem(speed=2.8):
    rider = riders.zero_delay()
    loop = ClosedLoop(bicycle.steer_by_wire("on"), speed, rider)
    t = 0.005 * np.arange(2400)
    w = np.where(((t - 0.5) % 2.0) < 0.1, 150.0, 0.0) * (t >= 0.5)
    sim = loop.simulate(w, TRUTH)
    rng = np.random.default_rng(3)
    targets = {c: sim[c] + 1e-3 * rng.normal(size=w.size) for c in ("delta", "psi")}
    return IdentificationProblem(
        name=f"zero-delay/{speed:g}", plant=bicycle.steer_by_wire("on"), speed=speed,
        rider=rider, cost=(fit_term("delta", 0.8, 0.4), fit_term("psi", 0.16, 0.4)),
        data=GivenRuns((FitRun("r", w, targets),), "simulated pulls"),
        published=tuple(zip(rider.gain_names, TRUTH)))
'''


def _cli(argv, capsys):
    from bikeopt.cli.main import main

    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_prints_the_analysis_of_the_library(tmp_path, capsys):
    import json

    path = tmp_path / "zd.py"
    path.write_text(PROBLEM_FILE)
    sigma = "delta=0.001,psi=0.002"
    code, out, err = _cli(["identifiability", str(path), "--speed", "2.8", "--noise-std", sigma,
                           "--at", "K_delta=30", "--combination", "K_delta+0.5*K_phi",
                           "--json"], capsys)
    assert code == 0, err
    data = json.loads(out)
    from bikeopt.estimation.problemfile import load_problem

    problem = load_problem(str(path), speed=2.8)
    cost, _ = problem.build()
    point = dict(problem.published, K_delta=30.0)
    theta = [point[g] for g in cost.free]
    ref = assess(cost, theta, "white", sigma={"delta": 1e-3, "psi": 2e-3})
    assert data["point_source"] == "--at" and data["analysis"]["point"]["K_delta"] == 30.0
    for g in cost.free:
        assert data["analysis"]["std"][g] == pytest.approx(ref.std[g], rel=1e-12)
    (req,) = data["requested"]
    mine = combination(cost.free, theta, ref.information, {"K_delta": 1.0, "K_phi": 0.5})
    assert req["std"] == pytest.approx(mine.std, rel=1e-12)
    assert req["value"] == pytest.approx(30.0 + 0.5 * point["K_phi"], rel=1e-12)
    # The default noise is the HAC form on a remnant realization matched to the residuals.
    code, out, err = _cli(["identifiability", str(path), "--plot", str(tmp_path / "f.png"),
                           "--profile", "K_delta"], capsys)
    assert code == 0, err
    assert "hac" in out and "profile of K_delta" in out
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("args, field", [
    (["--at", "K_delta"], "--at"),
    (["--at", "K_nope=1"], "--at"),
    (["--combination", "K_delta+*"], "--combination"),
    (["--combination", "K_nope"], "combination"),
    (["--noise-std", "delta=0.1"], "noise std"),
    (["--noise-std", "0.1", "--noise", "hac"], "--noise-std"),
    (["--rider", "rider01"], "--rider"),
    (["--remnant-std", "-1"], "--remnant-std"),
])
def test_cli_bad_input_is_named_with_status_2(tmp_path, capsys, args, field):
    path = tmp_path / "zd.py"
    path.write_text(PROBLEM_FILE)
    code, _, err = _cli(["identifiability", str(path), *args], capsys)
    assert code == 2, err
    assert err.startswith("bikeopt identifiability: error:") and field in err, err


def test_section_reports_the_planted_trade_off():
    from types import SimpleNamespace

    from bikeopt.model.riders import cocontraction
    from bikeopt.thesis.conditions import steering_problem
    from bikeopt.thesis.identifiability_section import STIFFNESS, identifiability_section, lag

    cost, truth = steering_cost(3.68, seconds=30.0)
    res = assess(cost, truth, "white", sigma={"delta": 3e-3, "phi": 2e-3})
    problem = steering_problem(cocontraction(), "rider01", 3.68)
    # T1 from the thesis's delay (25 ms) and Schwab et al.'s filter (2.17 Hz, 1/sqrt(2)).
    assert lag(problem) == pytest.approx(0.025 + 2 / np.sqrt(2) / (2 * np.pi * 2.17), rel=1e-12)
    names = cost.free
    true = dict(zip(names, truth, strict=True))
    fits = []
    for shift in (4.0, -6.0):  # K_delta off by shift, K_int_delta by -1.5 shift: ratio -1.5
        est = dict(true, K_delta=true["K_delta"] + shift,
                   K_int_delta=true["K_int_delta"] - 1.5 * shift)
        fits.append(SimpleNamespace(succeeded=True, problem=problem, estimates=est,
                                    at_bound=(), diagnostics={"data": {"runs": ["r"]}}))
    lines = identifiability_section(fits, [true, true], analyses=[res, res])
    text = "\n".join(lines)
    S = combination(names, truth, res.information, STIFFNESS)
    row = next(line for line in lines if line.startswith("| 3.68"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[4]) == pytest.approx(S.std, abs=0.005)
    assert float(cells[1]) == pytest.approx(res.std["K_delta"], abs=0.005)
    assert cells[7] == ("1 of 1" if "K_delta" in res.determined else "0 of 1")
    assert "median error ratio dK_int_delta / dK_delta -1.50" in text
    assert "median |error| K_delta 5.00" in text  # |4| and |-6|
