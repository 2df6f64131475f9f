"""Cross-validation over runs: fit on some runs, score the output error of the others.

Runs are independent experiments (each simulated from rest with its own perturbation), so they
are the natural unit to hold out: samples of one run are correlated over seconds and holding
out samples inside a run would score the model on data it has effectively seen.

A fold's fit starts IPOPT from the estimate on all runs (one solve; the training runs' optimum
lies in that estimate's basin when the model is identifiable) and, with ``starts > 0``, also from
that many seeded space-filling starts (:func:`bikeopt.estimation.multistart.multistart`); the
lowest converged cost wins. The score is the fit's own cost ``V_N`` (weights and scales of its
terms, per sample) on the held-out runs, simulated at the training estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.cost import GrayBoxCost
from bikeopt.estimation.multistart import bounds, multistart, run_start


def run_folds(n_runs: int, k: int | None = None, seed: int = 0) -> tuple:
    """Held-out run indices per fold: leave-one-run-out, or ``k`` seeded folds.

    Parameters
    ----------
    n_runs : int
        Runs in the data (at least 2).
    k : int, optional
        Folds, ``2 <= k <= n_runs``; None or ``n_runs``: leave one run out.
    seed : int
        Seed of the assignment of runs to folds (unused for leave-one-run-out).

    Returns
    -------
    tuple of tuple of int
        Sorted held-out indices of each fold; every run is held out exactly once.
    """
    if n_runs < 2:
        raise BikeoptInputError("runs", n_runs, "at least 2 runs to cross-validate over (one "
                                "to fit, one to score)")
    if k is None or k == n_runs:
        return tuple((i,) for i in range(n_runs))
    if isinstance(k, bool) or not isinstance(k, int) or not 2 <= k <= n_runs:
        raise BikeoptInputError("folds", k, f"a whole number in [2, {n_runs}] (the runs)")
    order = np.random.default_rng(np.random.SeedSequence(seed)).permutation(n_runs)
    return tuple(tuple(sorted(int(i) for i in part)) for part in np.array_split(order, k))


@dataclass(frozen=True)
class CrossValidation:
    """Held-out scores of one model.

    Attributes
    ----------
    folds : tuple of tuple of int
        Held-out run indices per fold.
    scores : tuple of float
        ``V_N`` of the held-out runs at the fold's estimate (NaN: the fold's fit failed).
    estimates : tuple of tuple of float
        The fold's estimate (free parameters in the cost's order).
    """

    folds: tuple
    scores: tuple
    estimates: tuple

    @property
    def mean(self) -> float:
        """Mean held-out score (NaN if a fold failed)."""
        return float(np.mean(self.scores))

    @property
    def se(self) -> float:
        """Standard error of :attr:`mean`: the folds' standard deviation over sqrt(K)."""
        s = np.asarray(self.scores, dtype=float)
        return float(np.std(s, ddof=1) / math.sqrt(s.size)) if s.size > 1 else float("nan")

    def to_dict(self) -> dict:
        """Folds, scores, estimates, mean and standard error, JSON-ready."""
        return {"folds": [list(f) for f in self.folds], "scores": list(self.scores),
                "estimates": [list(e) for e in self.estimates], "mean": self.mean,
                "se": self.se}


def paired(a: CrossValidation, b: CrossValidation) -> tuple[float, float]:
    """Mean and standard error of the fold-wise difference ``a - b`` (same folds).

    Parameters
    ----------
    a, b : CrossValidation

    Returns
    -------
    mean, se : float
    """
    if a.folds != b.folds:
        raise BikeoptInputError("folds", [a.folds, b.folds], "the same folds for both models")
    d = np.asarray(a.scores, dtype=float) - np.asarray(b.scores, dtype=float)
    se = float(np.std(d, ddof=1) / math.sqrt(d.size)) if d.size > 1 else float("nan")
    return float(np.mean(d)), se


def cross_validate(cost: GrayBoxCost, theta, folds, starts: int = 0, seed: int = 0,
                   ipopt_options: dict | None = None) -> CrossValidation:
    """Refit on each fold's training runs and score its held-out runs.

    Parameters
    ----------
    cost : GrayBoxCost
        The cost on all runs (its loop, terms and free parameters are reused).
    theta : array_like, shape (p,)
        The estimate on all runs: the first start of every fold.
    folds : sequence of sequence of int
        Held-out run indices (:func:`run_folds`).
    starts : int
        Extra seeded starts per fold (0: only the warm start).
    seed : int
        Seed of the extra starts.
    ipopt_options : dict, optional

    Returns
    -------
    CrossValidation
    """
    runs = cost.runs
    lower, upper = bounds(cost)
    scores, estimates = [], []
    for held in folds:
        train = [r for i, r in enumerate(runs) if i not in held]
        test = [runs[i] for i in held]
        if not train or not test:
            raise BikeoptInputError("folds", [list(f) for f in folds], "folds that each hold "
                                    "out some runs and keep others")
        fold_cost = GrayBoxCost(cost.loop, train, cost.terms, cost.free)
        records = [run_start(fold_cost, 0, np.asarray(theta, dtype=float), lower, upper,
                             ipopt_options)]
        if starts:
            records += multistart(fold_cost, starts, seed, ipopt_options)[0]
        ok = [r for r in records if r.status == "converged"]
        if not ok:
            scores.append(float("nan"))
            estimates.append(tuple(float("nan") for _ in cost.free))
            continue
        best = np.array(min(ok, key=lambda r: r.cost).x)
        held_cost = GrayBoxCost(cost.loop, test, cost.terms, cost.free)
        scores.append(float(held_cost.value(best)))
        estimates.append(tuple(map(float, best)))
    return CrossValidation(tuple(tuple(f) for f in folds), tuple(scores), tuple(estimates))
