"""IPOPT from a seeded space-filling set of stable starts, each start recorded.

Starts are drawn by Latin hypercube sampling (``scipy.stats.qmc``, seeded) in the start box of
every free gain (clipped to its bounds). A random gain vector usually destabilises the loop, and
IPOPT cannot start from a diverging simulation, so candidates whose closed loop is unstable are
set aside and further hypercubes are drawn until the requested number of stable starts is found
(the number rejected is reported). Every start ends as ``converged``, ``failed`` (IPOPT's status)
or ``unstable`` (it converged to gains whose loop is unstable); a failing start never stops the
fit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from bikeopt.estimation.cost import GrayBoxCost
from bikeopt.estimation.ipopt import Objective, solve


@dataclass(frozen=True)
class StartRecord:
    """What one start did.

    Attributes
    ----------
    index : int
    x0 : tuple of float
        Starting free gains.
    x : tuple of float
        Where IPOPT stopped.
    cost : float
        ``V_N`` there (NaN if it diverged).
    status : {"converged", "failed", "unstable"}
    reason : str
        IPOPT's return status or the reason of the failure.
    iterations : int
    seconds : float
    """

    index: int
    x0: tuple
    x: tuple
    cost: float
    status: str
    reason: str
    iterations: int
    seconds: float


def start_box(cost: GrayBoxCost) -> tuple[np.ndarray, np.ndarray]:
    """Each free gain's start box clipped to its bounds: where starts (and GA genes) live.

    Parameters
    ----------
    cost : GrayBoxCost
        The cost; its ``free`` gains are the decision variables.

    Returns
    -------
    lower, upper : ndarray, shape (p,)
        Finite; per free gain, in its unit (:data:`bikeopt.model.ridermodel.GAIN_UNITS`).
    """
    lo, hi = [], []
    for g in cost.free:
        blo, bhi = cost.bounds_of(g)
        slo, shi = cost.start_box_of(g)
        lo.append(max(blo, slo))
        hi.append(min(bhi, shi))
    return np.array(lo), np.array(hi)


LARGE_LOOP = 64
"""Loops with more states than this (delay lines) are screened by simulation first."""


def _stable(cost: GrayBoxCost, x) -> bool:
    """Whether the closed loop at free gains ``x`` is stable.

    Large loops (434 states for haptics-off VDROP) need an iterative eigenvalue solve of about
    70 ms, against about 2 ms for simulating the fit's data; nearly every unstable candidate
    already diverges in that simulation (57 of 58 at 2.8 m/s), so it is rejected without the
    eigenvalues. A finite cost does not prove stability: the spectral radius still decides.
    """
    if cost.loop.layout.n_state > LARGE_LOOP and not np.isfinite(cost.value(x)):
        return False
    return cost.is_stable(x)


def draw_starts(cost: GrayBoxCost, n_starts: int, seed: int, max_rounds: int = 200):
    """Stable space-filling starts for the free gains.

    Each round draws a Latin hypercube of ``n_starts`` points in :func:`start_box` and keeps
    those whose closed loop is stable, until ``n_starts`` are kept or the rounds run out.

    Parameters
    ----------
    cost : GrayBoxCost
        The cost; its ``free`` gains are the decision variables.
    n_starts : int
        Stable starts wanted.
    seed : int
        Seed of the hypercubes.
    max_rounds : int
        Hypercubes drawn at most.

    Returns
    -------
    starts : ndarray, shape (n_found, n_free)
        ``n_found <= n_starts`` (fewer only when the rounds run out), in the order drawn.
    rejected : int
        Candidates set aside because their closed loop was unstable.
    """
    lo, hi = start_box(cost)
    sampler = qmc.LatinHypercube(d=len(cost.free), seed=np.random.default_rng(seed))
    starts, rejected = [], 0
    for _ in range(max_rounds):
        for x in qmc.scale(sampler.random(n_starts), lo, hi):
            if len(starts) == n_starts:
                break
            if _stable(cost, x):
                starts.append(x)
            else:
                rejected += 1
        if len(starts) == n_starts:
            break
    return np.array(starts).reshape(-1, len(cost.free)), rejected


def run_start(cost: GrayBoxCost, index: int, x0, lower, upper, ipopt_options=None
              ) -> StartRecord:
    """One IPOPT solve from ``x0``, never raising: failures are recorded.

    Parameters
    ----------
    cost : GrayBoxCost
        The cost; its ``free`` gains are the decision variables.
    index : int
        Number of the start, stored in the record.
    x0 : array_like, shape (p,)
        Starting free gains.
    lower, upper : array_like, shape (p,)
        Bounds of the free gains (:func:`bounds`); the end point is clipped to them.
    ipopt_options : dict, optional
        Options overriding :func:`bikeopt.estimation.ipopt.solve`'s defaults.

    Returns
    -------
    StartRecord
        ``failed`` if IPOPT raised or did not succeed, ``unstable`` if it ended at gains with a
        diverging or unstable loop, else ``converged``.
    """
    scale = getattr(cost, "variable_scale", None)
    ipopt_options = {**getattr(cost, "ipopt_defaults", {}), **(ipopt_options or {})}
    if scale is None:
        objective = Objective(len(x0), cost.value, cost.gradient, cost.hessian)
    else:
        # IPOPT regularises with a multiple of the identity: with delays [s] next to gains
        # [N m/rad] it must see variables of comparable size (docs/structure.md).
        scale = np.asarray(scale, dtype=float)
        objective = Objective(len(x0), lambda u: cost.value(u * scale),
                              lambda u: cost.gradient(u * scale) * scale,
                              lambda u: cost.hessian(u * scale) * np.outer(scale, scale))
    t0 = time.perf_counter()
    try:
        if scale is None:
            x, stats = solve(objective, x0, lower, upper, ipopt_options)
        else:
            u, stats = solve(objective, np.asarray(x0) / scale, np.asarray(lower) / scale,
                             np.asarray(upper) / scale, ipopt_options)
            x = u * scale
    except Exception as exc:  # a start that crashes is a failed start, not a failed fit
        return StartRecord(index, tuple(map(float, x0)), tuple(map(float, x0)), float("nan"),
                           "failed", f"{type(exc).__name__}: {exc}", -1,
                           time.perf_counter() - t0)
    # IPOPT relaxes every bound by 1e-8 (relative); a gain such as K_delta >= 0 may end at
    # -1e-9, which the tables would print as -0.00.
    x = np.clip(x, lower, upper)
    value = cost.value(x)
    if not stats["success"]:
        status, reason = "failed", stats["return_status"]
    elif not np.isfinite(value) or not cost.is_stable(x):
        status, reason = "unstable", "converged to gains with an unstable closed loop"
    else:
        status, reason = "converged", stats["return_status"]
    return StartRecord(index, tuple(map(float, x0)), tuple(map(float, x)), float(value), status,
                       reason, stats["iter_count"], time.perf_counter() - t0)


def bounds(cost: GrayBoxCost):
    """Lower and upper bounds of the free gains (may be infinite).

    Parameters
    ----------
    cost : GrayBoxCost
        The cost; its ``free`` gains are the decision variables.

    Returns
    -------
    lower, upper : ndarray, shape (p,)
        Per free gain, in its unit (:data:`bikeopt.model.ridermodel.GAIN_UNITS`).
    """
    pairs = [cost.bounds_of(g) for g in cost.free]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def multistart(cost: GrayBoxCost, n_starts: int, seed: int, ipopt_options=None, progress=None,
               max_rounds: int = 200):
    """Solve from ``n_starts`` stable starts; returns the records and the rejected count.

    The starts are solved in order of their initial cost, so the most promising ones come
    first (what a time-to-best-cost comparison measures); the set itself does not change.

    Parameters
    ----------
    cost : GrayBoxCost
        The cost; its ``free`` gains are the decision variables.
    n_starts : int
        Starts to solve; a start that cannot be drawn is recorded as ``failed``.
    seed : int
        Seed of the starts (:func:`draw_starts`).
    ipopt_options : dict, optional
        Options overriding :func:`bikeopt.estimation.ipopt.solve`'s defaults.
    progress : callable, optional
        Called with each :class:`StartRecord` as it finishes.
    max_rounds : int
        Latin-hypercube rounds tried when drawing stable starts.

    Returns
    -------
    records : list of StartRecord
    rejected : int
    """
    starts, rejected = draw_starts(cost, n_starts, seed, max_rounds)
    records = solve_starts(cost, starts, ipopt_options, progress)
    for i in range(len(starts), n_starts):
        nan = tuple(float("nan") for _ in cost.free)
        records.append(StartRecord(i, nan, nan, float("nan"), "failed",
                                   f"no stable start found among {rejected} candidates in the "
                                   "start box", 0, 0.0))
        if progress is not None:
            progress(records[-1])
    return records, rejected


def solve_starts(cost, starts, ipopt_options=None, progress=None) -> list:
    """Solve from given starts, in order of their initial cost.

    Parameters
    ----------
    cost : GrayBoxCost
    starts : ndarray, shape (n, p)
    ipopt_options : dict, optional
    progress : callable, optional
        Called with each :class:`StartRecord` as it finishes.

    Returns
    -------
    list of StartRecord
    """
    if len(starts):
        initial = np.array([cost.value(x) for x in starts])
        starts = starts[np.argsort(np.where(np.isfinite(initial), initial, np.inf),
                                   kind="stable")]
    lower, upper = bounds(cost)
    records = []
    for i, x0 in enumerate(starts):
        records.append(run_start(cost, i, x0, lower, upper, ipopt_options))
        if progress is not None:
            progress(records[-1])
    return records
