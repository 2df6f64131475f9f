"""The estimation route a user would write by hand with SciPy alone (benchmark baseline).

The cost of eq. 3.12 is computed with :func:`scipy.signal.dlsim` on the dense closed-loop
state-space matrices of the loop (``ClosedLoop.matrices``, rebuilt for every trial gain vector,
as a hand-written cost would), then minimized by :func:`scipy.optimize.differential_evolution`
in the start box and polished by L-BFGS-B with finite-difference gradients within the bounds of
3.2.3. Not a library feature: it exists to measure what bikeopt's compiled cost and IPOPT with
exact derivatives buy.

Run ``python benchmarks/scipy_route.py`` for a self-check: the dlsim cost equals bikeopt's
compiled cost on a short noise-free problem.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds, differential_evolution, minimize
from scipy.signal import dlsim

from bikeopt.estimation.baseline import PenalizedCost, gene_box
from bikeopt.estimation.cost import DIVERGED
from bikeopt.estimation.multistart import bounds


class DlsimCost:
    """``V_N`` of a :class:`~bikeopt.estimation.cost.GrayBoxCost`'s problem, by ``dlsim``.

    Parameters
    ----------
    cost : GrayBoxCost
        Supplies the loop, runs, terms and free gains (its compiled maps are not used).
    """

    def __init__(self, cost):
        self.loop, self.runs, self.terms, self.free = cost.loop, cost.runs, cost.terms, cost.free
        names = self.loop.output_names
        self.cols = [names.index(t.channel) for t in self.terms]
        self.inputs = [self.loop.inputs(r.w) for r in self.runs]
        self.n_samples = sum(r.w.size for r in self.runs)
        self.idx = [self.loop.rider.gain_names.index(g) for g in self.free]

    def full_gains(self, theta) -> np.ndarray:
        K = self.loop.rider.gain_vector({g: 0.0 for g in self.loop.rider.free_gains})
        K[self.idx] = theta
        return K

    def __call__(self, theta) -> float:
        A, B, C, D = self.loop.matrices(self.full_gains(theta))
        total = 0.0
        for run, U in zip(self.runs, self.inputs, strict=True):
            with np.errstate(all="ignore"):
                _, y, _ = dlsim((A, B, C, D, self.loop.dt), U)
            if not np.all(np.isfinite(y)) or np.abs(y[:, :7]).max() > DIVERGED:
                return float("nan")
            for t, col in zip(self.terms, self.cols, strict=True):
                target = run.targets[t.channel] if t.kind == "fit" else 0.0
                e = (y[:, col] - target) / t.scale
                total += t.weight * float(e @ e)
        return total / self.n_samples


class _OutOfTime(Exception):
    pass


class _Budgeted(PenalizedCost):
    """A penalized, counted cost that remembers its best point and stops past a deadline."""

    def __init__(self, fn, penalty, budget):
        super().__init__(fn, penalty)
        self.deadline = self.t0 + budget
        self.best_x, self.best = None, math.inf

    def __call__(self, theta):
        if self.clock() > self.deadline:
            raise _OutOfTime
        v = super().__call__(theta)
        if v < self.best:
            self.best, self.best_x = v, np.array(theta, dtype=float)
        return v


@dataclass(frozen=True, eq=False)
class ScipyRouteResult:
    """Outcome of the SciPy-only route.

    Attributes
    ----------
    x : ndarray, shape (p,)
        Best free gains found.
    cost : float
        Its (penalized) ``V_N``.
    evaluations : int
    seconds : float
    out_of_time : bool
        The budget stopped the route before both stages finished.
    history : ndarray, shape (n_evaluations, 2)
        Seconds since the start and cost of every evaluation.
    """

    x: np.ndarray
    cost: float
    evaluations: int
    seconds: float
    out_of_time: bool
    history: np.ndarray


def scipy_route(cost, seed: int, budget: float = 120.0, penalty: float = 1e3
                ) -> ScipyRouteResult:
    """``differential_evolution`` then L-BFGS-B (finite differences) on the dlsim cost.

    Parameters
    ----------
    cost : GrayBoxCost
        The problem (only its definition is used).
    seed : int
        Seed of differential evolution.
    budget : float
        Wall-time budget of the whole route [s].
    penalty : float
        Cost of diverging gains.
    """
    fn = _Budgeted(DlsimCost(cost), penalty, budget)
    lo, hi = gene_box(cost)
    lower, upper = bounds(cost)
    out_of_time = False
    try:
        de = differential_evolution(fn, list(zip(lo, hi, strict=True)), seed=seed,
                                    polish=False, init="latinhypercube")
        minimize(fn, de.x, jac=None, method="L-BFGS-B", bounds=Bounds(lower, upper),
                 options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 2000})
    except _OutOfTime:
        out_of_time = True
    return ScipyRouteResult(x=fn.best_x, cost=fn.best, evaluations=fn.calls,
                            seconds=fn.clock() - fn.t0, out_of_time=out_of_time,
                            history=fn.history())


def _self_check():
    from bikeopt.estimation.cost import FitRun, GrayBoxCost
    from bikeopt.loop.closedloop import ClosedLoop
    from bikeopt.model import bicycle, riders
    from bikeopt.thesis.conditions import LATERAL_COST

    loop = ClosedLoop(bicycle.steer_by_wire("on"), 3.6, riders.vdrop())
    truth = np.array([-94.83, 3.33, -249.80, 58.12, -125.36, 4.24])
    w = np.zeros(2000)
    w[200:240] = 100.0
    sim = loop.simulate(w, truth)
    run = FitRun("r1", w, {"delta": sim["delta"], "psi": sim["psi"]})
    cost = GrayBoxCost(loop, [run], LATERAL_COST, loop.rider.free_gains)
    ref = DlsimCost(cost)
    x = truth * 1.05
    t0 = time.perf_counter()
    a = ref(x)
    t1 = time.perf_counter()
    b = cost.value(x)
    t2 = time.perf_counter()
    print(f"dlsim cost {a:.15g} ({t1 - t0:.4f} s), compiled cost {b:.15g} ({t2 - t1:.4f} s), "
          f"relative difference {abs(a - b) / abs(b):.2e}")


if __name__ == "__main__":
    _self_check()
