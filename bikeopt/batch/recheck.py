"""Refit a sample of stored fits and measure how far the new results are from the stored ones.

A stored fit counts as current on any machine whose data and code identities match its own
(:meth:`bikeopt.batch.store.TaskStore.check`); identities say what a fit *should* give, not
that this machine *gives* it. :func:`recheck` closes that gap the only way it can be closed:
it fits a seeded sample of the stored tasks again, here, into a temporary folder, and reports
per fit

- the relative difference of the cost ``|V_new - V_stored| / |V_stored|``,
- the largest relative difference of the estimates,
- each estimate's difference in units of its standard deviation: the half-width of its stored
  95 % interval divided by the normal quantile 1.96 (the default intervals are Wald-type with
  that quantile), or its asymptotic standard deviation when the interval is unbounded,

with a verdict against :data:`COST_RTOL` and :data:`SD_TOLERANCE`. The stored fits are only read.
"""

from __future__ import annotations

import math
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from bikeopt.batch.executors import ExecutorSpec
from bikeopt.batch.runner import run_batch
from bikeopt.errors import BikeoptInputError

COST_RTOL = 1e-8
"""Largest relative cost difference of a refit that agrees with its stored fit."""

SD_TOLERANCE = 1e-3
"""Largest estimate difference of a refit that agrees, in standard deviations of the estimate."""

Z_95 = 1.959963984540054
"""The 97.5 % quantile of the standard normal distribution (half-width of a 95 % interval)."""


@dataclass(frozen=True)
class Comparison:
    """One stored fit and its refit.

    Attributes
    ----------
    task_id : str
    cost_rel : float
        Relative cost difference.
    estimate_rel : dict
        Gain -> relative difference of the estimate.
    estimate_sd : dict
        Gain -> difference in standard deviations (NaN where the fit reports none).
    error : str
        Why the refit failed ("" when it did not).
    """

    task_id: str
    cost_rel: float
    estimate_rel: dict
    estimate_sd: dict
    error: str = ""

    @property
    def agrees(self) -> bool:
        """Within :data:`COST_RTOL` and :data:`SD_TOLERANCE`.

        An estimate without a standard deviation must agree within :data:`COST_RTOL`
        relative instead.
        """
        if self.error or not self.cost_rel <= COST_RTOL:
            return False
        for g, sd in self.estimate_sd.items():
            if math.isnan(sd):
                if not self.estimate_rel[g] <= COST_RTOL:
                    return False
            elif not sd <= SD_TOLERANCE:
                return False
        return True


def standard_deviation(result, gain: str) -> float:
    """The standard deviation a stored fit reports for ``gain`` (module docstring).

    Parameters
    ----------
    result : FitResult
    gain : str

    Returns
    -------
    float
        NaN when the fit reports none (an undetermined gain with unbounded interval).
    """
    lo, hi = result.interval_95.get(gain, (np.nan, np.nan))
    if lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi) and hi > lo:
        return (hi - lo) / (2.0 * Z_95)
    sd = (result.std_asymptotic or {}).get(gain)
    return float(sd) if sd is not None and math.isfinite(sd) and sd > 0 else float("nan")


def compare(stored, refit) -> Comparison:
    """A stored fit against its refit.

    Parameters
    ----------
    stored, refit : FitResult
        Of the same task.

    Returns
    -------
    Comparison
    """
    cost_rel = abs(refit.cost - stored.cost) / max(abs(stored.cost), np.finfo(float).tiny)
    rel, sds = {}, {}
    for g, v in stored.estimates.items():
        w = refit.estimates.get(g, np.nan)
        rel[g] = abs(w - v) / max(abs(v), np.finfo(float).tiny)
        sd = standard_deviation(stored, g)
        sds[g] = abs(w - v) / sd if math.isfinite(sd) else float("nan")
    return Comparison(stored.problem.name, float(cost_rel), rel, sds)


def choose(stored, n: int, seed: int = 0) -> list:
    """A seeded sample of ``n`` stored fits, spread over the whole set.

    Parameters
    ----------
    stored : sequence of (Task, FitResult)
    n : int
        At least 1; all of them when ``n`` is larger.
    seed : int

    Returns
    -------
    list of (Task, FitResult)
        In the order of ``stored``.
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise BikeoptInputError("--sample", n, "a whole number >= 1")
    stored = list(stored)
    if n >= len(stored):
        return stored
    picked = np.random.default_rng(seed).choice(len(stored), size=n, replace=False)
    return [stored[i] for i in sorted(picked)]


def recheck(stored, spec: ExecutorSpec | None = None, progress: bool = True,
            log=sys.stderr) -> list[Comparison]:
    """Fit the tasks of ``stored`` again (in a temporary folder) and compare.

    Parameters
    ----------
    stored : sequence of (Task, FitResult)
        Stored fits and the tasks that made them (:func:`choose` a sample first).
    spec : ExecutorSpec, optional
        Where the refits run (default: local processes on every core).
    progress : bool
        Progress bar on ``log``.
    log : file

    Returns
    -------
    list of Comparison
        In the order of ``stored``.
    """
    stored = list(stored)
    tasks = [replace(t, figure=False) for t, _ in stored]
    with tempfile.TemporaryDirectory(prefix="bikeopt-recheck-") as tmp:
        outs = {t.source: Path(tmp) / Path(t.source).stem for t in tasks}
        summary = run_batch(tasks, outs, spec, resume=False, progress=progress, log=log)
    # The batch labels its tasks "<folder>/<task id>" when they go to several folders.
    refits = dict(zip(summary.task_ids, summary.results, strict=True))
    failed = dict(summary.failed)
    out = []
    for task, result in stored:
        labels = (f"{Path(task.source).stem}/{task.task_id}", task.task_id)
        refit = next((refits[k] for k in labels if k in refits), None)
        if refit is None:
            error = next((failed[k] for k in labels if k in failed), "the refit failed")
            out.append(Comparison(task.task_id, float("nan"), {}, {}, error=str(error)))
        else:
            out.append(replace(compare(result, refit), task_id=task.task_id))
    return out


def report_lines(comparisons) -> list[str]:
    """The comparisons as printed by ``bikeopt reproduce --check``.

    Parameters
    ----------
    comparisons : sequence of Comparison

    Returns
    -------
    list of str
        A line per fit, then the largest differences and the verdict.
    """
    def worst(values):
        finite = [v for v in values if not math.isnan(v)]
        return max(finite) if finite else float("nan")

    lines = [f"  {'fit':<48} {'cost rel':>10} {'estimates rel':>14} {'in sd':>10}"]
    for c in comparisons:
        if c.error:
            lines.append(f"  {c.task_id:<48} refit failed: {c.error}")
            continue
        lines.append(f"  {c.task_id:<48} {c.cost_rel:>10.2e} "
                     f"{worst(c.estimate_rel.values()):>14.2e} "
                     f"{worst(c.estimate_sd.values()):>10.2e}")
    ok = [c for c in comparisons if not c.error]
    cost = worst(c.cost_rel for c in ok)
    rel = worst(v for c in ok for v in c.estimate_rel.values())
    sd = worst(v for c in ok for v in c.estimate_sd.values())
    agree = sum(c.agrees for c in comparisons)
    lines.append(f"largest differences over {len(comparisons)} refits: cost {cost:.2e} "
                 f"relative, estimates {rel:.2e} relative, {sd:.2e} standard deviations")
    lines.append(f"{agree} of {len(comparisons)} refits agree with the stored fits (cost within "
                 f"{COST_RTOL:g} relative, every estimate within {SD_TOLERANCE:g} of its "
                 "standard deviation)")
    return lines
