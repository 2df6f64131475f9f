"""Tasks of a batch: one whole gray-box fit per grid point of a problem file.

A problem file's ``GRID`` (riders, speeds, conditions, models, ...) is expanded into one
:class:`Task` per combination. A task is a *whole fit* (every start of one problem), not one
start: the starts of a fit share the expensive parts (loading the data and its non-parametric
outputs, building the cost, loading the compiled step maps, drawing the stable starts), a fit
lasts seconds to minutes so the scheduling overhead per task is negligible, and many tiny tasks
were measured slower under Dask than in one process (NOTES-casadi.md). Whole fits also keep the
numbers independent of the executor: a task carries its problem and its seed, and nothing it
computes depends on where, when or next to what it runs.

:func:`execute` is what a worker process runs; it never raises (a failure comes back as a
``failed`` :class:`Outcome` with its message and traceback).
"""

from __future__ import annotations

import hashlib
import itertools
import os
import socket
import threading
import time
import traceback
from dataclasses import dataclass, field

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.problem import IdentificationProblem, ProblemFile

_FIT_LOCK = threading.Lock()
"""IPOPT/MUMPS is not thread-safe (casadi#3456): a Dask worker given several threads runs its
fits one after the other instead of crashing."""


def safe_name(name: str) -> str:
    """A problem name as a file name: ``vdrop/haptics-on/2.8`` -> ``vdrop_haptics-on_2.8``."""
    return name.replace("/", "_").replace(os.sep, "_")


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
        The fit, seed included: :attr:`seed` is ``problem.seed``.
    point : tuple of (str, object)
        The grid point (keyword, value) that produced the problem.
    source : str
        Problem file it came from.
    sha256 : str
        Hash of that file's text.
    figure : bool
        Render the parametric-vs-non-parametric figure in the worker.
    provenance : dict
        Extra provenance stored with the result (command line, ...).
    """

    task_id: str
    index: int
    problem: IdentificationProblem
    point: tuple = ()
    source: str = ""
    sha256: str = ""
    figure: bool = True
    provenance: dict = field(default_factory=dict, compare=False)

    @property
    def seed(self) -> int:
        """Seed of the space-filling starts of this task (the problem's own)."""
        return self.problem.seed

    def full_provenance(self) -> dict:
        """What the result records about where the task came from."""
        return {"problem_file": self.source, "problem_sha256": self.sha256, **self.provenance,
                "task_id": self.task_id, "grid_point": dict(self.point)}


def grid_points(pfile: ProblemFile, overrides: dict | None = None) -> list[dict]:
    """The grid points of a problem file, in the order of ``ProblemFile.problems``."""
    grid = dict(pfile.grid)
    for key, value in (overrides or {}).items():
        grid[key] = list(value) if isinstance(value, (list, tuple)) else [value]
    keys = list(grid)
    return [dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*(grid[k] for k in keys))]


def expand(pfile: ProblemFile, overrides: dict | None = None, changes: dict | None = None,
           figure: bool = True, provenance: dict | None = None) -> list[Task]:
    """The tasks of a problem file.

    Parameters
    ----------
    pfile : ProblemFile
        From :func:`bikeopt.estimation.problem.load_problem_file`.
    overrides : dict, optional
        Grid keyword -> value or values replacing the file's (``--speeds``, ``--conditions``).
    changes : dict, optional
        Fields of every problem to change (``starts``, ``seed``).
    figure : bool
        Render the per-fit figure in the worker.
    provenance : dict, optional
        Stored in every result (e.g. the command line).

    Returns
    -------
    list of Task
        In grid order, with unique ids.
    """
    points = grid_points(pfile, overrides)
    problems = []
    for point in points:
        try:
            problem = pfile.factory(**point)
        except TypeError as exc:  # a keyword the file's problem() does not take
            raise BikeoptInputError("grid keywords", sorted(point), "keywords of problem() "
                                    f"({exc})", str(pfile.path)) from None
        if not isinstance(problem, IdentificationProblem):
            raise BikeoptInputError("problem()", type(problem).__name__,
                                    "an IdentificationProblem", str(pfile.path))
        problems.append(problem.with_changes(**(changes or {})))
    names = [safe_name(p.name) for p in problems]
    ids = []
    for name, point in zip(names, points, strict=True):
        if names.count(name) > 1:
            key = repr(sorted(point.items())).encode()
            name = f"{name}__{hashlib.sha1(key).hexdigest()[:8]}"
        ids.append(name)
    if len(set(ids)) != len(ids):
        raise BikeoptInputError("GRID", pfile.grid, "grid points that give different problems",
                                str(pfile.path))
    return [Task(task_id=i, index=k, problem=p, point=tuple(pt.items()), source=str(pfile.path),
                 sha256=pfile.sha256, figure=figure, provenance=dict(provenance or {}))
            for k, (i, p, pt) in enumerate(zip(ids, problems, points, strict=True))]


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


def execute(task: Task) -> Outcome:
    """Run one task in this process: build the cost, fit, render the figure. Never raises."""
    t0 = time.perf_counter()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    with _FIT_LOCK:
        try:
            from bikeopt.estimation.fit import fit

            cost, info = task.problem.build()
            result = fit(task.problem, cost=cost, provenance=task.full_provenance())
            result.diagnostics["data"] = info
            result.provenance["data"] = data_identity(task.problem.data)
        except Exception as exc:  # any failure of one fit is recorded; the batch goes on
            return Outcome(task.task_id, "failed", error=f"{type(exc).__name__}: {exc}",
                           traceback=traceback.format_exc(), seconds=time.perf_counter() - t0,
                           worker=worker)
        png, figure_error = None, ""
        if task.figure and result.succeeded:
            try:
                png = fit_figure_png(task, cost, result)
            except Exception as exc:  # a broken figure must not cost the fit
                figure_error = f"{type(exc).__name__}: {exc}"
    return Outcome(task.task_id, "done", result=result.to_dict(), figure=png,
                   figure_error=figure_error, seconds=time.perf_counter() - t0, worker=worker)


def data_identity(spec) -> dict:
    """Which data a fit saw: the folder of its FIR results and the hash of their summary.

    ``fir.json`` records the dataset's manifest hash and the FIR settings, so a regenerated
    dataset or a changed FIR step changes this hash and a resumed batch fits again.
    """
    from bikeopt.estimation.experiment import fir_folder

    folder = fir_folder(spec.dataset, spec.fir)
    return {"fir_folder": str(folder),
            "fir_sha256": hashlib.sha256((folder / "fir.json").read_bytes()).hexdigest()}


def fit_figure_png(task: Task, cost, result) -> bytes:
    """The parametric-vs-non-parametric figure of the fit's first run, as PNG bytes.

    Rendered in the worker, which holds the cost (data and compiled loop), so the parent never
    rebuilds it and remote Dask workers need no shared file system for figures.
    """
    import tempfile
    from pathlib import Path

    import numpy as np

    from bikeopt.plots import save
    from bikeopt.plots.estimation import fit_signals

    theta = np.array([result.estimates[g] for g in cost.free])
    outputs = cost.outputs(theta)
    fig = fit_signals(cost.runs[0], outputs[0], cost.loop.output_names, task.problem.dt,
                      title=f"{task.problem.name}: parametric vs non-parametric")
    with tempfile.TemporaryDirectory() as tmp:
        return save(fig, Path(tmp) / "fit.png").read_bytes()
