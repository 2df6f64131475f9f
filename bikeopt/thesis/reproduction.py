"""Reproduction of the thesis's tables on the built-in data: run, collect, validate, report.

The thesis's problem files (``problems/``) are run as one batch (so the workers stay busy
across files) into ``OUT/<problem file stem>/`` (the layout of ``bikeopt run``: ``fits/``,
tables, ``figures/``), then Table 3.1 is evaluated without fitting (:func:`validation_vafs`)
and ``OUT/report.md`` sets every number beside the thesis's (:mod:`bikeopt.thesis.published`).
Everything is resumable: finished fits are kept, so the command can be stopped and rerun, and
``report_only`` rebuilds the report from the stored fits. ``OUT`` and each part's folder are
bikeopt's own (:mod:`bikeopt.thesis.folders`), checked before any work.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np

from bikeopt.batch.executors import ExecutorSpec
from bikeopt.batch.outputs import write_outputs
from bikeopt.batch.runner import prepare_data, run_batch
from bikeopt.batch.store import TaskStore
from bikeopt.batch.tasks import expand
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.fit import vaf_energy
from bikeopt.estimation.problem import ESTIMATORS
from bikeopt.estimation.problemfile import load_problem_file
from bikeopt.thesis.folders import check_folders, root_folder
from bikeopt.thesis.identifiability_section import identifiability_section
from bikeopt.thesis.recovery import generator_settings, truth_of
from bikeopt.thesis.report import render


@dataclass(frozen=True)
class Part:
    """One thesis table and the problem file that reproduces it.

    Attributes
    ----------
    table : str
        The thesis's table number, e.g. ``"3.4"`` or ``"D.1"``.
    stem : str
        Stem of the problem file in ``problems/``; also the part's output folder.
    title : str
        Heading of the table in the report.
    """

    table: str
    stem: str
    title: str


PARTS = (
    Part("3.2", "zero_delay_lateral", "Zero delay model"),
    Part("3.3", "variable_delay_lateral", "Variable delay model"),
    Part("3.4", "vdrop_lateral", "VDROP model"),
    Part("D.1", "vdrop_no_steer_rate", "VDROP without steer-rate feedback"),
    Part("4.1", "cocontraction_steering", "Cocontraction model, 14 riders"),
)
"""Table 3.1 comes from the fits of Table 3.4 (haptics on with torque feedback)."""


@dataclass(frozen=True)
class Plan:
    """The tasks of a reproduction and where each part's files go.

    Attributes
    ----------
    parts : tuple of Part
    tasks : tuple of Task
    outs : dict
        Problem file path -> output folder.
    out : Path
        Root folder of the reproduction (``report.md`` goes there).
    tables : frozenset of str
        Ids of the tasks fitted with their problem file's own estimator: those the thesis's
        tables are compared with; the others are the recovery section's other estimators.
    """

    parts: tuple
    tasks: tuple
    outs: dict
    out: Path
    tables: frozenset = frozenset()

    def tasks_of(self, part: Part) -> list:
        """The tasks of one part (those expanded from its problem file).

        Parameters
        ----------
        part : Part
            One of :attr:`parts`.

        Returns
        -------
        list of Task
            In plan order.
        """
        return [t for t in self.tasks if Path(t.source).stem == part.stem]

    def folder(self, part: Part) -> Path:
        """Output folder of one part: ``OUT/<stem>``.

        Parameters
        ----------
        part : Part
            One of :attr:`parts`.

        Returns
        -------
        Path
        """
        return self.out / part.stem

    def of_tables(self, found: dict) -> dict:
        """``found`` restricted to the fits the thesis's tables are compared with.

        Parameters
        ----------
        found : dict
            Stored fits by problem file stem (:func:`collect`).

        Returns
        -------
        dict
            The same mapping with only the tasks of :attr:`tables`.
        """
        return {stem: [(t, r) for t, r in rows if t.task_id in self.tables]
                for stem, rows in found.items()}


def problems_folder() -> Path:
    """The folder of the thesis's problem files installed with bikeopt (``bikeopt.problems``)."""
    return Path(resources.files("bikeopt.problems"))


def plan(problems=None, out="results/reproduction", only=None, changes=None,
         figure: bool = True, provenance: dict | None = None, recovery: bool = True) -> Plan:
    """The tasks of the reproduction.

    Parameters
    ----------
    problems : str or Path, optional
        Folder of the thesis's problem files (default :func:`problems_folder`).
    out : str or Path
        Root output folder.
    only : sequence of str, optional
        Problem file stems or table numbers (``3.4``, ``D.1``) to include; default all.
    changes : dict, optional
        Fit settings to change in every task (``starts``, ``seed``).
    figure : bool
        Render each fit's figure.
    provenance : dict, optional
        Stored in every result.
    recovery : bool
        Also fit every grid point with the other estimators of
        :data:`bikeopt.estimation.ESTIMATORS`, for the report's recovery section.

    Returns
    -------
    Plan
    """
    parts = PARTS
    if only:
        known = {p.stem for p in PARTS} | {p.table for p in PARTS}
        bad = [o for o in only if o not in known]
        if bad:
            raise BikeoptInputError("--only", bad[0], f"problem file stems or tables of "
                                    f"{', '.join(p.table + ' (' + p.stem + ')' for p in PARTS)}")
        parts = tuple(p for p in PARTS if p.stem in only or p.table in only)
    out = Path(out)
    folder = Path(problems) if problems is not None else problems_folder()
    tasks, outs, own = [], {}, set()
    for part in parts:
        pfile = load_problem_file(folder / f"{part.stem}.py")
        mine = expand(pfile, changes=changes, figure=figure, provenance=provenance)
        own |= {t.task_id for t in mine}
        others = [e for e in ESTIMATORS if e != mine[0].problem.estimator] if recovery else []
        tasks += mine + (expand(pfile, changes=changes, figure=figure, provenance=provenance,
                                estimators=others) if others else [])
        outs[str(pfile.path)] = out / part.stem
    tasks = [replace(t, index=k) for k, t in enumerate(tasks)]
    return Plan(parts=parts, tasks=tuple(tasks), outs=outs, out=out, tables=frozenset(own))



def checks(p: Plan) -> dict:
    """The state of every task's stored fit, against the data as they are now.

    Parameters
    ----------
    p : Plan
        The reproduction (:func:`plan`).

    Returns
    -------
    dict
        ``stem -> [(task, Check)]`` in task order (:meth:`TaskStore.check`).
    """
    tasks = prepare_data(p.tasks)
    out = {}
    for part in p.parts:
        store = TaskStore(p.folder(part))
        out[part.stem] = [(t, store.check(t, t.products)) for t in tasks
                          if Path(t.source).stem == part.stem]
    return out


def collect(p: Plan, checked: dict | None = None) -> dict:
    """Valid stored results of every part, fitted to the data as it is now.

    Parameters
    ----------
    p : Plan
        The reproduction (:func:`plan`).
    checked : dict, optional
        From :func:`checks` (computed now if not given).

    Returns
    -------
    dict
        ``stem -> [(task, FitResult)]`` in task order.
    """
    checked = checks(p) if checked is None else checked
    return {stem: [(t, c.result) for t, c in rows if c.state == "done"]
            for stem, rows in checked.items()}


def status(checked: dict) -> list[str]:
    """How many stored fits are current, and why the others are not.

    Parameters
    ----------
    checked : dict
        From :func:`checks`.

    Returns
    -------
    list of str
        The total, then one line per reason (with how many fits and an example).
    """
    rows = [(t, c) for part in checked.values() for t, c in part]
    current = sum(c.state == "done" for _, c in rows)
    lines = [f"{current} of {len(rows)} fits stored and current (fitted by this bikeopt code "
             "to these data, within floating-point tolerance)"]
    reasons = defaultdict(list)
    for t, c in rows:
        if c.state != "done":
            reasons[f"{c.state}: {c.reason}" if c.reason else c.state].append(t.task_id)
    for reason, ids in sorted(reasons.items(), key=lambda kv: -len(kv[1])):
        lines.append(f"  {len(ids)} {reason} (e.g. {ids[0]})")
    return lines


def run(p: Plan, spec: ExecutorSpec | None = None, resume: bool = True, progress: bool = True,
        figures: bool = True, log=sys.stderr):
    """Fit every task of ``p`` (one batch) and write each part's tables and figures.

    Parameters
    ----------
    p : Plan
        The reproduction (:func:`plan`).
    spec : ExecutorSpec, optional
        Where the tasks run (default: local processes on every core).
    resume : bool
        Keep valid stored fits and fit only the others.
    progress : bool
        Show a progress bar (on ``log``).
    figures : bool
        Draw each part's summary figures.
    log : file
        Where the batch reports stored files it fits again, and its progress bar.

    Returns
    -------
    BatchSummary
    """
    check_folders(p)  # the root too, before any fit
    summary = run_batch(list(p.tasks), p.outs, spec, resume=resume, progress=progress, log=log)
    for part, rows in collect(p).items():
        if rows:
            write_outputs([r for _, r in rows], p.out / part, figures=figures)
    return summary


def validation_vafs(problem, estimates: dict) -> dict:
    """Table 3.1 for one speed: VAFs of the training estimates on the validation subset.

    The cost of ``problem`` is built on the validation subset's median rider (its
    non-parametric outputs: the problem's experiment with ``subset="validation"``) and its
    outputs are simulated at the training estimates; no fitting.

    Parameters
    ----------
    problem : IdentificationProblem
        The training problem (VDROP, haptics on with torque feedback, in the thesis).
    estimates : dict
        Its estimated free gains.

    Returns
    -------
    dict
        ``vaf`` (energy form, eq. 3.13, [%], by ``phi``, ``delta``, ``psi``) and ``data``
        (rider, runs of the validation subset).
    """
    validation = problem.with_changes(data=replace(problem.data, subset="validation"))
    cost, info = validation.build()
    missing = [g for g in cost.free if g not in estimates]
    if missing:
        raise BikeoptInputError("estimates", sorted(estimates), f"a value for {missing[0]}",
                                problem.name)
    outputs = cost.outputs(np.array([estimates[g] for g in cost.free]))
    names = cost.loop.output_names
    return {"vaf": {c: vaf_energy(cost.runs, outputs, names, c) for c in ("phi", "delta", "psi")},
            "data": info}


def table_3_1(p: Plan, found: dict) -> list[dict]:
    """Rows of Table 3.1 from the stored VDROP fits (haptics on with torque feedback).

    The rows are also written to ``OUT/table_3_1.json``.

    Parameters
    ----------
    p : Plan
        The reproduction (:func:`plan`).
    found : dict
        Stored fits by problem file stem (:func:`collect`).

    Returns
    -------
    list of dict
        Per converged haptics-on fit of ``vdrop_lateral``: ``speed`` [m/s] and the entries of
        :func:`validation_vafs`.
    """
    rows = []
    for task, result in p.of_tables(found).get("vdrop_lateral", []):
        if task.problem.condition != "haptics-on" or not result.succeeded:
            continue
        row = validation_vafs(task.problem, result.estimates)
        rows.append({"speed": task.problem.speed, **row})
    if rows:
        text = json.dumps(rows, indent=2, default=float) + "\n"
        with root_folder(p).open() as root:
            root.write("table_3_1.json", text.encode())
    return rows



def estimate(p: Plan, found: dict, workers: int) -> list[str]:
    """Remaining work: tasks left per part and a time estimate from the fits already stored.

    Fits of the same model and condition are assumed to take as long as the stored ones
    (mean worker wall time); parts with no stored fit of that model are not estimated.

    Parameters
    ----------
    p : Plan
        The reproduction (:func:`plan`).
    found : dict
        Stored fits by problem file stem (:func:`collect`).
    workers : int
        Worker processes the remaining fits will share.

    Returns
    -------
    list of str
        One line per part, then the total estimate.
    """
    seconds = defaultdict(list)
    for rows in found.values():
        for _, r in rows:
            key = (r.problem.model, r.problem.condition)
            seconds[key].append(r.diagnostics.get("wall_seconds") or np.nan)
    by_model = defaultdict(list)
    for (model, _), s in seconds.items():
        by_model[model] += s
    lines, total, unknown = [], 0.0, 0
    for part in p.parts:
        done = {t.task_id for t, _ in found.get(part.stem, [])}
        left = [t for t in p.tasks_of(part) if t.task_id not in done]
        part_s = 0.0
        for t in left:
            s = seconds.get((t.problem.model, t.problem.condition)) or by_model.get(
                t.problem.model)
            if s:
                part_s += float(np.nanmean(s))
            else:
                unknown += 1
        total += part_s
        lines.append(f"  Table {part.table} ({part.stem}): {len(done)} of "
                     f"{len(p.tasks_of(part))} fits stored, {len(left)} to do"
                     + (f", about {part_s / 60:.0f} min of one core" if left and part_s else ""))
    if total == 0 and unknown:
        lines.append(f"no estimate yet: {unknown} fits of models with no stored fit to time")
    else:
        lines.append(f"estimated remaining wall time on {workers} worker(s): about "
                     f"{total / workers / 60:.0f} min"
                     + (f" (+ {unknown} fits of models not yet timed)" if unknown else ""))
    return lines


def write_report(p: Plan, found: dict, rows_3_1: list, summary=None) -> Path:
    """Write ``OUT/report.md`` (see :mod:`bikeopt.thesis.report`).

    Parameters
    ----------
    p : Plan
        The reproduction (:func:`plan`).
    found : dict
        Stored fits by problem file stem (:func:`collect`).
    rows_3_1 : list of dict
        From :func:`table_3_1`.
    summary : BatchSummary, optional
        The batch just run, if any.

    Returns
    -------
    Path
        The report.
    """
    truths = {part.stem: [truth_of(r) for _, r in found.get(part.stem, [])] for part in p.parts}
    steering = "cocontraction_steering"
    extra = (identifiability_section(found[steering], truths[steering])
             if found.get(steering) else [])
    text = render(p, found, truths, rows_3_1, generator_settings(found), summary, extra)
    with root_folder(p).open() as root:
        return root.write("report.md", text.encode())
