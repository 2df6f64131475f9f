"""The GA-gradient baseline of thesis 3.2.3 (bikeopt.estimation.baseline) and `bikeopt compare`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.baseline import (
    GASettings,
    PenalizedCost,
    _children,
    fit_baseline,
    thesis_uncertainty,
)
from bikeopt.estimation.cost import CostTerm, FitRun, GrayBoxCost
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders

# Thesis Table 3.4, VDROP with torque feedback at 3.6 m/s: the synthetic ground truth.
TRUTH = np.array([-94.83, 3.33, -249.80, 58.12, -125.36, 4.24])
# Eq. 3.12 with the torque-effort weight set to 0, so that the noise-free optimum is the truth.
TERMS = (CostTerm("delta", 0.8, 0.4), CostTerm("psi", 0.16, 0.4),
         CostTerm("T_delta", 0.0, 10.0, "effort"))


@pytest.fixture(scope="module")
def synthetic():
    """15 s at 200 Hz of a VDROP loop with the true gains, two lateral pulses."""
    loop = ClosedLoop(bicycle.steer_by_wire("on"), 3.6, riders.vdrop())
    w = np.zeros(3000)
    w[200:240] = 100.0
    w[1600:1640] = -80.0
    sim = loop.simulate(w, TRUTH)
    run = FitRun("r1", w, {"delta": sim["delta"].copy(), "psi": sim["psi"].copy()})
    return GrayBoxCost(loop, [run], TERMS, loop.rider.free_gains)


class LinearCost:
    """``V_N = |y - X theta|^2 / N``, whose Hessian is exactly ``2 X'X / N``.

    Duck-types the parts of GrayBoxCost the baseline uses (free, value, terms, n_samples,
    bounds_of and start_box_of).
    """

    def __init__(self, seed=3, n=400):
        rng = np.random.default_rng(seed)
        self.X = rng.normal(size=(n, 3)) * [1.0, 2.0, 0.5]
        self.theta_true = np.array([2.0, -1.5, 4.0])
        self.y = self.X @ self.theta_true + 0.3 * rng.normal(size=n)
        self.free = ("a", "b", "c")
        self.n_samples = n
        self.terms = (CostTerm("delta", 1.0, 1.0),)
        self.box = {"a": (0.0, 5.0), "b": (-5.0, 0.0), "c": (0.0, 8.0)}

    def bounds_of(self, name):
        return (-math.inf, math.inf)

    def start_box_of(self, name):
        return self.box[name]

    def value(self, theta):
        e = self.y - self.X @ np.asarray(theta)
        return float(np.sum(e * e)) / self.n_samples


def test_recovers_known_gains_noise_free(synthetic):
    """Thesis settings (fitness limit 0.03) then L-BFGS-B: the generating gains come back."""
    res = fit_baseline(synthetic, seed=0)
    est = np.array([res.estimates[g] for g in synthetic.free])
    np.testing.assert_allclose(est, TRUTH, rtol=1e-4)
    assert res.cost < 1e-12
    # The GA stage stopped on the fitness limit (cost of eq. 3.12 <= 0.03) and its best was
    # still far from the truth: the descent did the work.
    assert res.ga_stop == "fitness limit" and res.ga_cost <= 0.03
    assert np.max(np.abs(np.array(list(res.ga_best.values())) / TRUTH - 1)) > 1e-2


def test_recovers_known_gains_after_ga_generations(synthetic):
    """With the fitness limit out of reach the GA runs its budget and the descent still lands."""
    settings = GASettings(fitness_limit=0.0, max_generations=8)
    res = fit_baseline(synthetic, seed=1, settings=settings)
    assert res.ga_stop == "generation budget" and res.generations == 8
    est = np.array([res.estimates[g] for g in synthetic.free])
    np.testing.assert_allclose(est, TRUTH, rtol=1e-3)
    # The GA's best improves on the best individual of its first population.
    first = res.history[: 10 * len(synthetic.free), 1]
    assert res.ga_cost < first.min()


def test_cvs_follow_eq_3_14_to_3_16_on_a_known_hessian():
    """On a linear least-squares cost the Hessian is 2 X'X / N exactly: the baseline's CVs
    (from L-BFGS-B's inverse-Hessian estimate) match sqrt(V_N [H^-1]_ii) / |theta_i|."""
    lc = LinearCost()
    res = fit_baseline(lc, seed=0, settings=GASettings(max_generations=3))
    theta_ls, *_ = np.linalg.lstsq(lc.X, lc.y, rcond=None)
    theta = np.array([res.estimates[g] for g in lc.free])
    np.testing.assert_allclose(theta, theta_ls, rtol=1e-6)
    H = 2.0 * lc.X.T @ lc.X / lc.n_samples
    V = lc.value(theta_ls)
    expected = np.sqrt(V * np.diag(np.linalg.inv(H))) / np.abs(theta_ls)
    got = np.array([res.cv_thesis[g] for g in lc.free])
    # A quasi-Newton estimate of the Hessian, not the Hessian: agreement to a few percent.
    np.testing.assert_allclose(got, expected, rtol=0.05)
    # The same formula with the exact inverse Hessian reproduces the closed form to rounding;
    # the asymptotic form is 2 V_N / (m - p) H^-1.
    unc = thesis_uncertainty(lc.free, theta_ls, V, np.linalg.inv(H), lc.n_samples,
                             np.full(3, -np.inf), np.full(3, np.inf))
    np.testing.assert_allclose([unc.cv_thesis[g] for g in lc.free], expected, rtol=1e-12)
    sigma2 = np.sum((lc.y - lc.X @ theta_ls) ** 2) / (lc.n_samples - 3)
    ls_std = np.sqrt(sigma2 * np.diag(np.linalg.inv(lc.X.T @ lc.X)))
    np.testing.assert_allclose([unc.std_asymptotic[g] for g in lc.free], ls_std, rtol=1e-10)


def test_gain_at_a_bound_gets_no_cv():
    """A gain pinned at its bound by the descent is reported and gets a NaN CV."""
    lc = LinearCost()
    lc.bounds_of = lambda g: (-math.inf, 3.0) if g == "c" else (-math.inf, math.inf)
    lc.box["c"] = (0.0, 3.0)
    res = fit_baseline(lc, seed=0, settings=GASettings(max_generations=3))
    assert res.estimates["c"] == pytest.approx(3.0, abs=1e-9)
    assert res.at_bound == ("c",)
    assert math.isnan(res.cv_thesis["c"]) and math.isfinite(res.cv_thesis["a"])


def test_penalized_cost_maps_nan_inf_and_huge_values_and_counts():
    values = iter([float("nan"), float("inf"), 1e40, 0.25])
    fn = PenalizedCost(lambda x: next(values), penalty=1e3)
    assert [fn(np.zeros(2)) for _ in range(4)] == [1e3, 1e3, 1e3, 0.25]
    assert fn.calls == 4
    np.testing.assert_array_equal(fn.history()[:, 1], [1e3, 1e3, 1e3, 0.25])
    assert np.all(np.diff(fn.history()[:, 0]) >= 0)


def test_unstable_gains_are_penalized_not_fatal(synthetic):
    """Destabilising gains give NaN from the cost; the baseline sees the penalty and goes on."""
    diverging = -TRUTH  # positive feedback on every channel: outputs blow up
    assert not synthetic.loop.is_stable(synthetic.full_gains(diverging))
    assert math.isnan(synthetic.value(diverging))
    assert PenalizedCost(synthetic.value, 1e3)(diverging) == 1e3
    # Without roll-angle feedback the bicycle falls slowly: a finite cost above the penalty,
    # capped to it.
    slow = TRUTH * np.array([1, 1, 0, 1, 1, 1])
    assert not synthetic.loop.is_stable(synthetic.full_gains(slow))
    assert 1e3 < synthetic.value(slow) < math.inf
    assert PenalizedCost(synthetic.value, 1e3)(slow) == 1e3
    res = fit_baseline(synthetic, seed=2, settings=GASettings(fitness_limit=0.0,
                                                              max_generations=2))
    penalized = np.sum(res.history[:, 1] == res.settings.penalty)
    assert penalized > 0  # random start-box gains destabilise the loop often
    assert math.isfinite(res.cost) and res.cost < 1e-8


def test_seeded_runs_are_reproducible(synthetic):
    settings = GASettings(fitness_limit=0.0, max_generations=3)
    a = fit_baseline(synthetic, seed=5, settings=settings)
    b = fit_baseline(synthetic, seed=5, settings=settings)
    c = fit_baseline(synthetic, seed=6, settings=settings)
    assert a.ga_best == b.ga_best and a.estimates == b.estimates
    assert a.evaluations == b.evaluations
    np.testing.assert_array_equal(a.history[:, 1], b.history[:, 1])
    assert a.ga_best != c.ga_best


def test_children_split_like_matlab_crossover_fraction():
    """85 % of the non-elite children by scattered crossover of two parents, the rest a parent
    with exactly one gene redrawn inside its box."""
    import pygad

    lo, hi = np.zeros(6), np.full(6, 10.0)
    ga = pygad.GA(num_generations=1, num_parents_mating=4, sol_per_pop=8, num_genes=6,
                  fitness_func=lambda g, s, i: 0.0, random_seed=0, suppress_warnings=True)
    rng = np.random.default_rng(0)
    parents = rng.uniform(0, 10, size=(57, 6))
    make = _children(0.85, lo, hi)
    kids = make(parents, (57, 6), ga)
    n_x = round(0.85 * 57)
    assert kids.shape == (57, 6) and n_x == 48
    for k in range(n_x):
        p1, p2 = parents[(2 * k) % 57], parents[(2 * k + 1) % 57]
        assert np.all((kids[k] == p1) | (kids[k] == p2))
    for i, kid in enumerate(kids[n_x:]):
        parent = parents[(2 * n_x + i) % 57]
        assert np.sum(kid != parent) == 1
        assert np.all((kid >= lo) & (kid <= hi))


def test_fitness_limit_stops_the_ga():
    lc = LinearCost()
    res = fit_baseline(lc, seed=0, settings=GASettings(fitness_limit=1e6))
    assert res.ga_stop == "fitness limit" and res.generations <= 1
    res = fit_baseline(lc, seed=0, settings=GASettings(fitness_limit=-1.0, max_generations=4))
    assert res.ga_stop == "generation budget" and res.generations == 4


@pytest.mark.parametrize("field, value", [
    ("population_factor", 0), ("crossover_fraction", 1.5), ("elite_fraction", 1.0),
    ("max_generations", 0), ("stall_generations", 0), ("penalty", float("nan")),
    ("method", "Nelder-Mead"), ("fitness_limit", float("inf")), ("fitness_limit", float("nan")),
])
def test_bad_settings_are_named(field, value):
    with pytest.raises(BikeoptInputError, match=field):
        GASettings(**{field: value})


PROBLEM_FILE = '''
from bikeopt.model.riders import vdrop
from bikeopt.thesis.conditions import lateral_problem

def problem(speed=2.8):
    return lateral_problem(vdrop(), "haptics-on", speed)
'''

NO_SPEED_FILE = '''
from bikeopt.model.riders import vdrop
from bikeopt.thesis.conditions import lateral_problem

def problem():
    return lateral_problem(vdrop(), "haptics-on", 2.8)
'''


def test_compare_rejects_zero_starts(tmp_path, capsys):
    from bikeopt.cli.main import main

    path = tmp_path / "p.py"
    path.write_text(PROBLEM_FILE)
    with pytest.raises(SystemExit) as exit_:
        main(["compare", str(path), "--starts", "0"])
    assert exit_.value.code == 2
    assert "--starts = '0'; expected a whole number >= 1" in capsys.readouterr().err


def test_compare_rejects_a_keyword_the_problem_lacks(tmp_path, capsys):
    from bikeopt.cli.main import main

    path = tmp_path / "p.py"
    path.write_text(NO_SPEED_FILE)
    assert main(["compare", str(path), "--speed", "3.6"]) == 2
    assert "--speed = 3.6; expected an option of this problem file" in capsys.readouterr().err


@pytest.mark.slow
def test_compare_ipopt_no_worse_than_baseline_on_vdrop_2_8():
    """Issue 6 acceptance: on the VDROP lateral problem at 2.8 m/s IPOPT multistart ends at a
    cost no higher than the GA-gradient baseline's (1e-6 relative)."""
    from pathlib import Path

    from bikeopt.cli.compare import compare
    from bikeopt.estimation import FitSettings, load_problem

    path = Path(__file__).resolve().parents[1] / "problems" / "vdrop_lateral.py"
    problem = load_problem(path, speed=2.8)
    ipopt, baseline, evals = compare(problem, FitSettings(starts=4))
    assert ipopt.cost <= baseline.cost * (1 + 1e-6)
    assert evals["hessian"] > 0 and baseline.evaluations["total"] > 0
