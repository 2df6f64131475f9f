"""The parametric bootstrap of a fit, through its whole pipeline (issue 13, item 3).

Each replicate simulates the fitted model at the estimate with the noise levels estimated from
the data (:mod:`bikeopt.estimation.noise`): a fresh white remnant on the neural command and
fresh white sensor noise on every recorded channel, driven by each run's recorded
perturbation; then it resamples, runs the FIR step for non-parametric targets, and refits the
same cost from the estimate (one IPOPT solve: the replicate's optimum lies near the
estimate). The spread of the replicate estimates is the estimator's sampling distribution
under the fitted model, whatever the estimator (the thesis's effort-regularised one included):

- bias estimate ``mean(theta*_b) - theta_hat``;
- bias-corrected estimate ``2 theta_hat - mean(theta*_b)`` (one bootstrap correction; the
  indirect inference of :mod:`bikeopt.estimation.correction` iterates it);
- percentile intervals: the ``2.5`` and ``97.5`` % quantiles of ``theta*_b``, and the basic
  (reflected) interval ``[2 theta_hat - q_97.5, 2 theta_hat - q_2.5]`` around the corrected
  estimate.

Replicate ``b`` draws its noise from ``SeedSequence(seed, spawn_key=(b,))``: a bootstrap is
reproducible from its seed and does not depend on how its replicates are split over workers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.noise import NoiseModel
from bikeopt.estimation.replay import Replay


@dataclass(frozen=True)
class BootstrapSpec:
    """Everything a worker needs to compute replicates (picklable).

    Attributes
    ----------
    problem : IdentificationProblem
    products : DataProducts
    theta : tuple of float
        The estimate (free gains in order).
    noise : NoiseModel
    seed : int
    ipopt : tuple of (str, object)
        IPOPT options of the refits.
    """

    problem: object
    products: object
    theta: tuple
    noise: NoiseModel
    seed: int
    ipopt: tuple = ()


def replicates(spec: BootstrapSpec, indices) -> list[dict]:
    """Compute replicates ``indices`` of ``spec`` (one worker's chunk).

    Parameters
    ----------
    spec : BootstrapSpec
    indices : sequence of int

    Returns
    -------
    list of dict
        Per replicate: ``index``, ``x`` (free gains), ``cost``, ``status``, ``reason``.
    """
    cost, _ = spec.problem.build(spec.products)
    replay = Replay.of(spec.problem, cost, spec.products)
    theta = np.asarray(spec.theta, dtype=float)
    rows = []
    for b in indices:
        rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(int(b),)))
        records = replay.records(theta, spec.noise.remnant_std,
                                 {**spec.noise.sensor_std, "w": spec.noise.input_std}, rng)
        rec = replay.refit(records, theta, dict(spec.ipopt) or None)
        rows.append({"index": int(b), "x": list(rec.x), "cost": rec.cost,
                     "status": rec.status, "reason": rec.reason})
    return rows


@dataclass(frozen=True)
class BootstrapResult:
    """What the replicates say about an estimate.

    Attributes
    ----------
    names : tuple of str
    estimate : dict
        The fit's estimate.
    bias : dict
        ``mean(theta*_b) - theta_hat``.
    corrected : dict
        ``2 theta_hat - mean(theta*_b)``.
    std : dict
        Standard deviation of the replicates.
    percentile : dict
        Gain -> ``[q_(1-level)/2, q_(1+level)/2]`` of the replicates.
    basic : dict
        Gain -> ``[2 theta_hat - q_hi, 2 theta_hat - q_lo]`` (around the corrected estimate).
    level : float
    n_replicates : int
        Replicates that converged (the others are left out).
    n_failed : int
    """

    names: tuple
    estimate: dict
    bias: dict
    corrected: dict
    std: dict
    percentile: dict
    basic: dict
    level: float
    n_replicates: int
    n_failed: int

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "names"}


def summarize(names, theta, rows, level: float = 0.95) -> BootstrapResult:
    """The bootstrap's bias, corrected estimate and intervals from its replicates.

    Parameters
    ----------
    names : sequence of str
        Free gains.
    theta : array_like, shape (p,)
        The fit's estimate.
    rows : sequence of dict
        From :func:`replicates`.
    level : float
        Coverage of the intervals.

    Returns
    -------
    BootstrapResult
    """
    theta = np.asarray(theta, dtype=float)
    good = np.array([r["x"] for r in rows if r["status"] == "converged"], dtype=float)
    if good.shape[0] < 2:
        raise BikeoptInputError("replicates", f"{good.shape[0]} converged of {len(rows)}",
                                "at least 2 converged replicates")
    q = np.quantile(good, [(1 - level) / 2, (1 + level) / 2], axis=0)
    mean = good.mean(axis=0)

    def named(v):
        return dict(zip(names, map(float, v), strict=True))

    return BootstrapResult(
        names=tuple(names), estimate=named(theta), bias=named(mean - theta),
        corrected=named(2 * theta - mean), std=named(good.std(axis=0, ddof=1)),
        percentile={g: [float(q[0, i]), float(q[1, i])] for i, g in enumerate(names)},
        basic={g: [float(2 * theta[i] - q[1, i]), float(2 * theta[i] - q[0, i])]
               for i, g in enumerate(names)},
        level=level, n_replicates=int(good.shape[0]), n_failed=len(rows) - good.shape[0])
