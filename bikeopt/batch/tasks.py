"""Tasks of a batch: one whole gray-box fit per grid point of a problem file.

A problem file's ``GRID`` (riders, speeds, conditions, models, ...) is expanded into one
:class:`Task` per combination. A task is a *whole fit* (every start of one problem), not one
start: the starts of a fit share the expensive parts (loading the data and its non-parametric
outputs, building the cost, loading the compiled step maps, drawing the stable starts), a fit
lasts seconds to minutes so the scheduling overhead per task is negligible, and many tiny tasks
were measured slower under Dask than in one process (NOTES-casadi.md). Whole fits also keep the
numbers independent of the executor: a task carries its problem, its settings (seed included)
and its prepared data, and nothing it computes depends on where, when or next to what it runs.

:func:`execute` is what a worker process runs; it never raises (a failure comes back as a
``failed`` :class:`Outcome` with its message and traceback).
"""

from __future__ import annotations

import hashlib
import os
import re
import socket
import threading
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.experiment import DataProducts, Experiment
from bikeopt.estimation.fit import fit
from bikeopt.estimation.problem import IdentificationProblem
from bikeopt.estimation.problemfile import ProblemFile
from bikeopt.estimation.settings import FitSettings
from bikeopt.plots import render
from bikeopt.plots.estimation import fit_signals
from bikeopt.portable import portable_path

_FIT_LOCK = threading.Lock()
"""IPOPT/MUMPS is not thread-safe (casadi#3456): a Dask worker given several threads runs its
fits one after the other instead of crashing."""

MAX_TASK_ID = 150
"""Longest task id (a file name, with ``.failed.json`` appended) [characters]."""

_SAFE = re.compile(r"[^A-Za-z0-9_.+=-]")


def safe_name(name: str) -> str:
    """A problem name as a file name: ``vdrop/haptics-on/2.8`` -> ``vdrop_haptics-on_2.8``.

    Parameters
    ----------
    name : str

    Returns
    -------
    str
    """
    return _SAFE.sub("_", name.replace("/", "_"))


@dataclass(frozen=True)
class Task:
    """One fit of a batch.

    Attributes
    ----------
    task_id : str
        Stable identifier and file name: the problem name with ``/`` replaced by ``_`` (plus a
        hash of the grid point when two grid points give the same name).
    index : int
        Position in the batch (tables and summaries keep this order).
    problem : IdentificationProblem
        The fit.
    settings : FitSettings
        How it is solved (seed included).
    point : tuple of (str, object)
        The grid point (keyword, value) that produced the problem.
    source : str
        Problem file it came from.
    sha256 : str
        Hash of that file's text.
    figure : bool
        Render the parametric-vs-non-parametric figure in the worker.
    products : DataProducts or None
        The problem's prepared data (None: the worker prepares it).
    provenance : dict
        Extra provenance stored with the result (command line, ...).
    """

    task_id: str
    index: int
    problem: IdentificationProblem
    settings: FitSettings = field(default_factory=FitSettings)
    point: tuple = ()
    source: str = ""
    sha256: str = ""
    figure: bool = True
    products: DataProducts | None = field(default=None, compare=False)
    provenance: dict = field(default_factory=dict, compare=False)

    @property
    def seed(self) -> int:
        """Seed of the space-filling starts of this task."""
        return self.settings.seed

    def full_provenance(self) -> dict:
        """What the result records about where the task came from (paths portable)."""
        return {"problem_file": portable_path(self.source), "problem_sha256": self.sha256,
                **self.provenance,
                "task_id": self.task_id, "grid_point": dict(self.point)}


def expand(pfile: ProblemFile, overrides: dict | None = None, changes: dict | None = None,
           figure: bool = True, provenance: dict | None = None,
           estimators=None) -> list[Task]:
    """The tasks of a problem file.

    Parameters
    ----------
    pfile : ProblemFile
        From :func:`bikeopt.estimation.problemfile.load_problem_file`.
    overrides : dict, optional
        Grid keyword -> value or values replacing the file's (``--speeds``, ``--conditions``).
    changes : dict, optional
        Fields of the file's :class:`FitSettings` to change (``starts``, ``seed``).
    figure : bool
        Render the per-fit figure in the worker.
    provenance : dict, optional
        Stored in every result (e.g. the command line).
    estimators : sequence of str, optional
        Fit every grid point with each of these estimators (default: the problem's own).

    Returns
    -------
    list of Task
        In grid order (estimators innermost), with unique, valid ids.
    """
    settings = pfile.settings.with_changes(**(changes or {}))
    rows = []
    for point in pfile.points(**(overrides or {})):
        problem = pfile.make(point)
        for name in estimators or (None,):
            rows.append((point, problem if name is None else problem.with_estimator(name)))
    names = [safe_name(p.name) for _, p in rows]
    ids = []
    for name, (point, problem) in zip(names, rows, strict=True):
        if names.count(name) > 1:
            key = repr((sorted(point.items()), problem.estimator)).encode()
            name = f"{name}__{hashlib.sha1(key).hexdigest()[:8]}"
        if len(name) > MAX_TASK_ID:
            raise BikeoptInputError("problem name", problem.name, f"a name of at most "
                                    f"{MAX_TASK_ID} characters (it names the result file)",
                                    str(pfile.path))
        ids.append(name)
    if len(set(ids)) != len(ids):
        raise BikeoptInputError("GRID", pfile.grid, "grid points that give different problems",
                                str(pfile.path))
    return [Task(task_id=i, index=k, problem=p, settings=settings, point=tuple(pt.items()),
                 source=str(pfile.path), sha256=pfile.sha256, figure=figure,
                 provenance=dict(provenance or {}))
            for k, (i, (pt, p)) in enumerate(zip(ids, rows, strict=True))]


@dataclass(frozen=True)
class Outcome:
    """What a worker sends back for one task.

    Attributes
    ----------
    task_id : str
    status : {"done", "failed"}
    result : dict or None
        ``FitResult.to_dict()`` of a done task.
    error : str
        ``Type: message`` of a failed task.
    traceback : str
    figure : bytes or None
        PNG of the parametric-vs-non-parametric signals.
    figure_error : str
        Why the figure is missing (the fit itself is kept).
    seconds : float
        Wall time in the worker [s].
    worker : str
        ``host:pid`` of the process that ran it.
    """

    task_id: str
    status: str
    result: dict | None = None
    error: str = ""
    traceback: str = ""
    figure: bytes | None = None
    figure_error: str = ""
    seconds: float = 0.0
    worker: str = ""


def warm_up() -> None:
    """Nothing; submitted first, it makes a new worker import bikeopt's fit and plot stack.

    So the import overlaps the parent's data preparation instead of delaying the first task.
    """


def execute(task: Task) -> Outcome:
    """Run one task in this process: build the cost, fit, render the figure. Never raises.

    Parameters
    ----------
    task : Task

    Returns
    -------
    Outcome
    """
    t0 = time.perf_counter()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    with _FIT_LOCK:
        try:
            products = task.products
            if products is None and isinstance(task.problem.data, Experiment):
                products = task.problem.data.prepare()
            cost, info = task.problem.build(products)
            result = fit(task.problem, task.settings, cost=cost,
                         provenance=task.full_provenance())
            result.diagnostics["data"] = info
            result.provenance["data"] = data_identity(products)
        except Exception as exc:  # any failure of one fit is recorded; the batch goes on
            return Outcome(task.task_id, "failed", error=f"{type(exc).__name__}: {exc}",
                           traceback=traceback.format_exc(), seconds=time.perf_counter() - t0,
                           worker=worker)
        png, figure_error = None, ""
        if task.figure and result.succeeded:
            try:
                png = fit_figure_png(task, cost, result, products)
            except Exception as exc:  # a broken figure must not cost the fit
                figure_error = f"{type(exc).__name__}: {exc}"
    return Outcome(task.task_id, "done", result=result.to_dict(), figure=png,
                   figure_error=figure_error, seconds=time.perf_counter() - t0, worker=worker)


def data_identity(products: DataProducts | None) -> dict:
    """Which data a fit saw (:meth:`DataProducts.record`): identities and fingerprints.

    Parameters
    ----------
    products : DataProducts or None

    Returns
    -------
    dict
        Empty for in-memory data.
    """
    return products.record() if products is not None else {}


def fit_figure_png(task: Task, cost, result, products) -> bytes:
    """The parametric-vs-non-parametric figure of the fit's first run, as PNG bytes.

    Rendered in the worker, which holds the cost (data and compiled loop), so the parent never
    rebuilds it and remote Dask workers need no shared file system for figures. The measured
    signals are read here, only for the figure.

    Parameters
    ----------
    task : Task
    cost : GrayBoxCost
    result : FitResult
    products : DataProducts or None

    Returns
    -------
    bytes
    """
    theta = np.array([result.estimates[g] for g in cost.free])
    outputs = cost.outputs(theta)
    run = cost.runs[0]
    measured = {}
    if products is not None and isinstance(task.problem.data, Experiment):
        measured = task.problem.data.measured(run.run_id, ("phi", "delta", "psi", "T_delta"),
                                              products, 1.0 / task.problem.dt)
    fig = fit_signals(run, outputs[0], cost.loop.output_names, task.problem.dt,
                      title=f"{task.problem.name}: parametric vs non-parametric",
                      measured=measured)
    return render(fig)
