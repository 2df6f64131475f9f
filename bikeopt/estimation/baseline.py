"""The thesis's estimation route as a baseline: genetic algorithm, then quasi-Newton descent.

Thesis 3.2.3: a genetic algorithm (population ten times the number of gains, crossover fraction
0.85, fitness limit 0.03) gives a starting point to a gradient descent, whose numerical Hessian
estimate gives the covariance ``cov = V_N H^-1`` (eq. 3.14) and the coefficients of variation
``CV_i = sqrt(cov_ii) / |theta_i|`` (eq. 3.16). Here:

- the GA is PyGAD's (optional extra ``ga``), configured like MATLAB's ``ga`` of the thesis as far
  as PyGAD allows (:class:`GASettings`; docs/baseline.md compares them setting by setting): rank
  scaling with stochastic universal selection, scattered crossover, one-gene uniform mutation;
- the descent is SciPy's L-BFGS-B (bounds of 3.2.3) or BFGS (no bounds) with finite-difference
  gradients (``jac=None``) from the GA's best individual;
- the covariance uses the descent's inverse-Hessian estimate (``res.hess_inv``) in place of the
  exact Hessian (:func:`thesis_uncertainty`; a gain at a bound is left out).

Both stages see a finite penalty for unstable gains (NaN cost) and for any cost above it. Every
cost evaluation is counted and timed, to compare with IPOPT multistart evaluation for evaluation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.multistart import bounds, start_box
from bikeopt.estimation.uncertainty import covariances


@dataclass(frozen=True)
class GASettings:
    """Settings of the GA-gradient route (defaults: thesis 3.2.3 and MATLAB's ``ga``).

    Attributes
    ----------
    population_factor : int
        Population = ``population_factor`` x number of free gains (thesis: 10).
    crossover_fraction : float
        Fraction of the non-elite children made by crossover (thesis: 0.85).
    elite_fraction : float
        Elite children = ``ceil(elite_fraction * population)`` (MATLAB's default 0.05).
    fitness_limit : float
        Stop as soon as the best cost is at or below this ``V_N`` [-] (thesis: 0.03).
    max_generations : int or None
        Generation budget; None: MATLAB's default ``100 x`` number of free gains.
    stall_generations : int
        Stop after this many generations without improvement of the best cost (MATLAB: 50).
    penalty : float
        Cost given to gains whose loop diverges (NaN cost) and cap of every cost [-].
    method : {"L-BFGS-B", "BFGS"}
        Quasi-Newton method of the descent; L-BFGS-B keeps the bounds of 3.2.3.
    descent_options : dict
        Extra ``options`` for :func:`scipy.optimize.minimize`.
    """

    population_factor: int = 10
    crossover_fraction: float = 0.85
    elite_fraction: float = 0.05
    fitness_limit: float = 0.03
    max_generations: int | None = None
    stall_generations: int = 50
    penalty: float = 1e3
    method: str = "L-BFGS-B"
    descent_options: dict = field(default_factory=dict)

    def __post_init__(self):
        if not (isinstance(self.population_factor, int) and self.population_factor >= 1):
            raise BikeoptInputError("population_factor", self.population_factor,
                                    "an integer >= 1")
        if not 0.0 <= self.crossover_fraction <= 1.0:
            raise BikeoptInputError("crossover_fraction", self.crossover_fraction,
                                    "a fraction in [0, 1]")
        if not 0.0 <= self.elite_fraction < 1.0:
            raise BikeoptInputError("elite_fraction", self.elite_fraction,
                                    "a fraction in [0, 1)")
        if not math.isfinite(self.fitness_limit):
            raise BikeoptInputError("fitness_limit", self.fitness_limit,
                                    "a finite cost (below 0: never reached)")
        if self.max_generations is not None and self.max_generations < 1:
            raise BikeoptInputError("max_generations", self.max_generations, "at least 1 or None")
        if self.stall_generations < 1:
            raise BikeoptInputError("stall_generations", self.stall_generations, "at least 1")
        if not (math.isfinite(self.penalty) and self.penalty > 0):
            raise BikeoptInputError("penalty", self.penalty, "a finite penalty > 0")
        if self.method not in ("L-BFGS-B", "BFGS"):
            raise BikeoptInputError("method", self.method, "'L-BFGS-B' or 'BFGS'")


@dataclass(frozen=True, eq=False)
class BaselineResult:
    """What the GA-gradient route found.

    Attributes
    ----------
    free : tuple of str
        Free gains, in the order of the arrays below.
    estimates : dict
        Free gains after the descent, by name.
    cost : float
        ``V_N`` there (the true cost; NaN if the loop diverges there).
    cv_thesis : dict
        Eq. 3.16 with eq. 3.14's covariance from the descent's Hessian estimate (NaN at a bound).
    cv_asymptotic : dict
        Asymptotic least-squares CVs from the same estimate (:mod:`bikeopt.estimation.uncertainty`).
    at_bound : tuple of str
    hessian_inverse : ndarray, shape (p, p)
        The descent's inverse-Hessian estimate of ``V_N``.
    ga_best : dict
        Best individual of the GA (the descent's start).
    ga_cost : float
        Its (penalized) cost.
    generations : int
        Generations the GA completed.
    ga_stop : {"fitness limit", "stall", "generation budget"}
    descent : dict
        ``success``, ``message``, ``iterations`` of SciPy's minimizer.
    evaluations : dict
        Cost evaluations made by ``ga``, ``descent`` and in ``total``.
    seconds : dict
        Wall time of ``ga``, ``descent``, ``uncertainty`` and ``total`` [s].
    history : ndarray, shape (n_evaluations, 2)
        Every evaluation in order: seconds since the start, cost the optimizers saw (penalized).
    seed : int
    settings : GASettings
    """

    free: tuple
    estimates: dict
    cost: float
    cv_thesis: dict
    cv_asymptotic: dict
    at_bound: tuple
    hessian_inverse: np.ndarray
    ga_best: dict
    ga_cost: float
    generations: int
    ga_stop: str
    descent: dict
    evaluations: dict
    seconds: dict
    history: np.ndarray
    seed: int
    settings: GASettings

    def to_dict(self) -> dict:
        """JSON-friendly summary (no history)."""
        return {"free": list(self.free), "estimates": self.estimates, "cost": self.cost,
                "cv_thesis": self.cv_thesis, "cv_asymptotic": self.cv_asymptotic,
                "at_bound": list(self.at_bound), "ga_best": self.ga_best,
                "ga_cost": self.ga_cost, "generations": self.generations,
                "ga_stop": self.ga_stop, "descent": self.descent,
                "evaluations": self.evaluations, "seconds": self.seconds, "seed": self.seed}


class PenalizedCost:
    """A scalar cost with NaN and huge values mapped to a finite penalty, counted and timed.

    Parameters
    ----------
    fn : callable
        ``fn(theta) -> float``, NaN when the loop diverges.
    penalty : float
        Value returned for non-finite costs; the cap of every cost.
    clock : callable
        Returns seconds (default :func:`time.perf_counter`).
    """

    def __init__(self, fn, penalty: float, clock=time.perf_counter):
        self.fn, self.penalty, self.clock = fn, float(penalty), clock
        self.t0 = clock()
        self.calls = 0
        self.times: list[float] = []
        self.values: list[float] = []

    def __call__(self, theta) -> float:
        v = float(self.fn(np.asarray(theta, dtype=float)))
        self.calls += 1
        v = self.penalty if not math.isfinite(v) else min(v, self.penalty)
        self.times.append(self.clock() - self.t0)
        self.values.append(v)
        return v

    def history(self) -> np.ndarray:
        """Every call so far as a row ``(seconds since creation, returned cost)``: (calls, 2)."""
        return np.column_stack([self.times, self.values]).reshape(-1, 2)


def gene_box(cost) -> tuple[np.ndarray, np.ndarray]:
    """Where the GA's genes live, ``(lower, upper)``: the same box as the IPOPT starts.

    Parameters
    ----------
    cost : GrayBoxCost
        Its free gains are the genes (box: :func:`~bikeopt.estimation.multistart.start_box`).
    """
    return start_box(cost)


def _rank_sus(fitness, num_parents, ga):
    """MATLAB's ``fitscalingrank`` (expectation ~ 1/sqrt(rank)) then PyGAD's SUS, shuffled."""
    order = np.argsort(-np.asarray(fitness, dtype=float), kind="stable")
    scaled = np.empty(len(order))
    scaled[order] = 1.0 / np.sqrt(np.arange(1, len(order) + 1))
    parents, idx = ga.stochastic_universal_selection(scaled, num_parents)
    # SUS returns parents in wheel order; MATLAB mates them in random order.
    perm = ga.numpy_random_generator.permutation(len(idx))
    return parents[perm], np.asarray(idx)[perm]


def _children(crossover_fraction, lo, hi):
    """PyGAD crossover callable producing MATLAB's split of crossover and mutation children.

    ``round(fraction * n)`` children by PyGAD's scattered crossover of consecutive parents; the
    others copy the following parents with one gene redrawn uniformly in its box (PyGAD's
    ``mutation_type`` None: as in MATLAB, mutants are not crossed nor crossed children mutated).
    """

    def make(parents, offspring_size, ga):
        n_off, n_genes = offspring_size
        n_x = int(round(crossover_fraction * n_off))
        pairs = np.empty((2 * n_x, n_genes))
        for k in range(n_x):
            pairs[2 * k] = parents[(2 * k) % len(parents)]
            pairs[2 * k + 1] = parents[(2 * k + 1) % len(parents)]
        # scattered_crossover mates rows (k, k+1); the even k are our distinct pairs.
        crossed = (ga.scattered_crossover(pairs, (2 * n_x, n_genes))[::2] if n_x else
                   np.empty((0, n_genes)))
        rng = ga.numpy_random_generator
        mutants = np.array([parents[(2 * n_x + i) % len(parents)] for i in range(n_off - n_x)],
                           dtype=float).reshape(-1, n_genes)
        for row in mutants:
            j = rng.randint(n_genes)
            row[j] = rng.uniform(lo[j], hi[j])
        return np.vstack([crossed, mutants])

    return make


def genetic(cost, seed: int, settings: GASettings, fn=None):
    """Run the GA stage.

    Parameters
    ----------
    cost : GrayBoxCost
    seed : int
    settings : GASettings
    fn : PenalizedCost, optional
        The counted cost (default: a new one around ``cost.value``).

    Returns
    -------
    best : ndarray, shape (p,)
    best_cost : float
    generations : int
    stop : str
    """
    try:
        import pygad
    except ImportError:  # pragma: no cover - the extra is part of the test environment
        raise BikeoptInputError("pygad", "not installed", "the 'ga' extra: pip install "
                                "'bikeopt[ga]'", "GA-gradient baseline") from None
    fn = fn or PenalizedCost(cost.value, settings.penalty)
    lo, hi = gene_box(cost)
    n = len(cost.free)
    pop = settings.population_factor * n
    elite = min(pop - 1, math.ceil(settings.elite_fraction * pop))
    budget = settings.max_generations or 100 * n

    def fitness(ga, solution, index):
        return -fn(solution)  # PyGAD maximizes

    # A GA instance has its own generators (random_seed); no global state is touched.
    ga = pygad.GA(
        num_generations=budget, num_parents_mating=pop, sol_per_pop=pop, num_genes=n,
        fitness_func=fitness, gene_space=[{"low": a, "high": b} for a, b in zip(lo, hi,
                                                                               strict=True)],
        gene_type=float, parent_selection_type=_rank_sus, keep_elitism=elite,
        crossover_type=_children(settings.crossover_fraction, lo, hi), mutation_type=None,
        stop_criteria=[f"reach_{-settings.fitness_limit!r}",
                       f"saturate_{settings.stall_generations}"],
        random_seed=int(seed), suppress_warnings=True, save_best_solutions=False)
    ga.run()
    solution, best_fitness, _ = ga.best_solution(ga.last_generation_fitness)
    best_cost = -float(best_fitness)
    generations = int(ga.generations_completed)
    if best_cost <= settings.fitness_limit:
        stop = "fitness limit"
    elif generations < budget:
        stop = "stall"
    else:
        stop = "generation budget"
    return np.asarray(solution, dtype=float), best_cost, generations, stop


def descend(fn, x0, lower, upper, method: str = "L-BFGS-B", options: dict | None = None):
    """Quasi-Newton descent with finite-difference gradients.

    Parameters
    ----------
    fn : callable
        ``fn(theta) -> float`` (finite everywhere: use :class:`PenalizedCost`).
    x0, lower, upper : array_like, shape (p,)
        Start and bounds (bounds may be infinite; BFGS ignores them).
    method : {"L-BFGS-B", "BFGS"}
    options : dict, optional
        Passed to :func:`scipy.optimize.minimize`.

    Returns
    -------
    res : scipy.optimize.OptimizeResult
    hess_inv : ndarray, shape (p, p)
        The method's inverse-Hessian estimate at the end.
    """
    from scipy.optimize import Bounds, minimize

    x0 = np.asarray(x0, dtype=float)
    if method == "L-BFGS-B":
        # The defaults stop on a decrease relative to max(|f|, 1); V_N is far below 1, so they
        # would stop early. Full memory (maxcor) makes the estimate a BFGS one for small p.
        opts = {"ftol": 1e-15, "gtol": 1e-12, "maxcor": max(10, 5 * x0.size),
                "maxiter": 2000, "maxfun": 100000}
        opts.update(options or {})
        res = minimize(fn, np.clip(x0, lower, upper), jac=None, method="L-BFGS-B",
                       bounds=Bounds(lower, upper), options=opts)
        hess_inv = res.hess_inv.todense()
    else:
        opts = {"gtol": 1e-12, "maxiter": 2000}
        opts.update(options or {})
        res = minimize(fn, x0, jac=None, method="BFGS", options=opts)
        hess_inv = np.asarray(res.hess_inv)
    return res, np.asarray(hess_inv, dtype=float)


def thesis_uncertainty(names, theta, value: float, hess_inv, n_residuals: int, lower, upper):
    """Eq. 3.14-3.16 from a descent's inverse-Hessian estimate, as an ``Uncertainty``.

    Parameters
    ----------
    names, theta, value, n_residuals, lower, upper
        As for :func:`bikeopt.estimation.uncertainty.covariances`, which forms ``V_N H^-1``
        (thesis) and ``2 V_N / (m - p) H^-1`` (asymptotic), leaving out gains at a bound.
    hess_inv : array_like, shape (p, p)
        Inverse-Hessian estimate of ``V_N``; symmetrized, then inverted to ``H``.
    """
    hess_inv = np.asarray(hess_inv, dtype=float)
    H = np.linalg.inv(0.5 * (hess_inv + hess_inv.T))
    return covariances(names, theta, value, H, n_residuals, lower, upper)


def fit_baseline(cost, seed: int = 0, settings: GASettings | None = None) -> BaselineResult:
    """The GA-gradient route of thesis 3.2.3 on a :class:`GrayBoxCost`.

    Parameters
    ----------
    cost : GrayBoxCost
    seed : int
        Seed of the GA (the descent is deterministic).
    settings : GASettings, optional

    Returns
    -------
    BaselineResult
    """
    settings = settings or GASettings()
    t0 = time.perf_counter()
    fn = PenalizedCost(cost.value, settings.penalty)
    x_ga, ga_cost, generations, stop = genetic(cost, seed, settings, fn)
    n_ga = fn.calls
    t_ga = time.perf_counter()
    lower, upper = bounds(cost)
    res, hess_inv = descend(fn, x_ga, lower, upper, settings.method, settings.descent_options)
    t_descent = time.perf_counter()
    theta = np.asarray(res.x, dtype=float)
    value = cost.value(theta)
    n_terms = sum(1 for t in cost.terms if t.weight > 0)
    nan = {g: float("nan") for g in cost.free}
    cv_thesis, cv_asym, at_bound = nan, nan, ()
    if math.isfinite(value) and np.all(np.isfinite(hess_inv)):
        unc = thesis_uncertainty(cost.free, theta, value, hess_inv, n_terms * cost.n_samples,
                                 lower, upper)
        cv_thesis, cv_asym, at_bound = unc.cv_thesis, unc.cv_asymptotic, unc.at_bound
    t_end = time.perf_counter()
    names = cost.free
    return BaselineResult(
        free=tuple(names), estimates=dict(zip(names, map(float, theta), strict=True)),
        cost=float(value), cv_thesis=cv_thesis, cv_asymptotic=cv_asym, at_bound=at_bound,
        hessian_inverse=hess_inv, ga_best=dict(zip(names, map(float, x_ga), strict=True)),
        ga_cost=float(ga_cost), generations=generations, ga_stop=stop,
        descent={"success": bool(res.success), "message": str(res.message),
                 "iterations": int(res.nit)},
        evaluations={"ga": n_ga, "descent": fn.calls - n_ga, "total": fn.calls + 1},
        seconds={"ga": t_ga - t0, "descent": t_descent - t_ga, "uncertainty": t_end - t_descent,
                 "total": t_end - t0},
        history=fn.history(), seed=int(seed), settings=settings)

