"""``bikeopt run PROBLEM.py``: fit every grid point of a problem file as a batch.

Tasks (one whole fit each) run on local worker processes (``--workers``, default every core)
or on a dask.distributed cluster (``--scheduler ADDRESS|local``); each finished fit is stored
atomically in ``OUT/fits/`` with its figure, so ``--resume`` continues a killed run. Tables and
summary figures are written at the end from every finished fit.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from bikeopt.batch.executors import ExecutorSpec
from bikeopt.batch.mark import claimed_by
from bikeopt.batch.outputs import PATTERNS, fit_lines, write_outputs
from bikeopt.batch.runner import check_folders, run_batch
from bikeopt.batch.store import TaskStore
from bikeopt.batch.tasks import expand
from bikeopt.cli.common import (
    check_data_speeds,
    distinct_float_list,
    distinct_names,
    expected,
    names,
    non_negative_int,
    positive_int,
)
from bikeopt.cli.outputs import folder_output
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.experiment import Experiment
from bikeopt.estimation.problem import ESTIMATORS
from bikeopt.estimation.problemfile import load_problem_file
from bikeopt.portable import command_line


def estimator_list(text: str) -> tuple[str, ...]:
    """Comma-separated estimator names of :data:`bikeopt.estimation.problem.ESTIMATORS`.

    Parameters
    ----------
    text : str
        The option's value, e.g. ``thesis,oe-measured``.

    Returns
    -------
    tuple of str
        The names, in the order given.

    Raises
    ------
    argparse.ArgumentTypeError
        For a name that is not an estimator (argparse reports it as a usage error).
    """
    parts = names(text)
    bad = [p for p in parts if p not in ESTIMATORS]
    if bad:
        raise expected(text, f"estimators among {', '.join(ESTIMATORS)} ({bad[0]!r} is not one)")
    return parts


def register(sub) -> None:
    """Add the ``run`` subcommand to ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``add_subparsers()`` object of the ``bikeopt`` parser.
    """
    p = sub.add_parser("run", help="fit the problems of a problems/*.py file (as a batch)",
                       description="Gray-box fits by IPOPT multistart with exact derivatives, "
                       "one task per fit on local processes or a Dask cluster; writes one JSON "
                       "result per fit, tables like Tables 3.2-3.4 / 4.1 (CSV and Markdown) "
                       "and figures.")
    p.add_argument("problem", metavar="PROBLEM.py")
    p.add_argument("--speeds", type=distinct_float_list, metavar="V1,V2,...",
                   help="only these speeds [m/s] (speeds the problems' data have)")
    p.add_argument("--conditions", type=distinct_names, metavar="C1,C2",
                   help="only these conditions")
    p.add_argument("--riders", type=distinct_names, metavar="R1,R2",
                   help="only these riders (grids with riders)")
    p.add_argument("--models", type=distinct_names, metavar="M1,M2",
                   help="only these rider models (grids with models)")
    p.add_argument("--estimator", type=estimator_list, metavar="E1,E2",
                   help="fit with these estimators instead of the problem's own: "
                   + "; ".join(f"{k}: {v}" for k, v in ESTIMATORS.items()))
    p.add_argument("--starts", type=positive_int, help="IPOPT starts per fit (default: the "
                   "problem file's SETTINGS)")
    p.add_argument("--seed", type=non_negative_int, help="seed of the starts (default: the "
                   "problem file's SETTINGS)")
    p.add_argument("--fir", metavar="DIR", help="use the FIR results in DIR (written by "
                   "'bikeopt fir' for the problems' dataset) instead of computing them")
    p.add_argument("--out", help="output folder (default results/runs/<problem file name>): "
                   "new, empty, or one bikeopt made (its fits are resumed into and its tables "
                   "rewritten; a folder of an earlier bikeopt: 'bikeopt adopt DIR' first); "
                   "outside the current folder its parent must exist")
    p.add_argument("--resume", action="store_true",
                   help="keep fits whose stored result is valid and of the same problem, "
                   "settings and data; redo missing, failed, corrupt or outdated ones")
    p.add_argument("--workers", type=positive_int, metavar="N",
                   help="local worker processes (default: every core); with "
                   "--scheduler local, the LocalCluster's workers")
    p.add_argument("--scheduler", metavar="ADDRESS|local",
                   help="run the tasks on the dask.distributed scheduler at ADDRESS "
                   "(tcp://host:8786), or on a LocalCluster started for the run ('local')")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run, resume_hint="rerun with --resume to continue")


def tasks_of(args):
    """The problem file and the tasks of ``args.problem`` after the narrowing options.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    pfile : ProblemFile
    tasks : list of Task
    """
    pfile = load_problem_file(args.problem)
    overrides = {}
    for key, values in (("speed", args.speeds), ("condition", args.conditions),
                        ("rider", args.riders), ("model", args.models)):
        if values:
            if key not in pfile.keywords:
                raise BikeoptInputError(f"--{key}s", ",".join(map(str, values)),
                                        f"an option of this problem file's grid (problem() "
                                        f"takes {list(pfile.keywords)})", str(pfile.path))
            overrides[key] = list(values)
    changes = {k: v for k, v in (("starts", args.starts), ("seed", args.seed)) if v is not None}
    tasks = expand(pfile, overrides, changes, figure=not args.no_figures,
                   provenance={"command": command_line(sys.argv)}, estimators=args.estimator)
    if args.fir:
        # Absolute: the fits record it, and bootstrap or resume may run from another folder.
        fir = str(Path(args.fir).resolve())
        tasks = [replace(t, problem=t.problem.with_changes(data=replace(t.problem.data,
                                                                        fir=fir)))
                 if isinstance(t.problem.data, Experiment) else t for t in tasks]
    return pfile, tasks


def run(args) -> int:
    """Run the batch and print its summary, the fits and the files written.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line (the options :func:`register` adds).

    Returns
    -------
    int
        Exit status: 1 if a task failed or a fit has no converged start, else 0.
    """
    spec = ExecutorSpec(workers=args.workers, scheduler=args.scheduler)
    pfile, tasks = tasks_of(args)
    out = folder_output(str(args.out or Path("results") / "runs" / pfile.path.stem), False)
    # Before any data are prepared: a folder that is not bikeopt's, a link for fits/ or figures/.
    check_folders(tasks, [TaskStore(out)] * len(tasks), "--out", PATTERNS)
    check_data_speeds(tasks, args.speeds)
    with claimed_by("bikeopt run"):
        summary = run_batch(tasks, out, spec, resume=args.resume, progress=not args.no_progress)
        paths = write_outputs(summary.results, out, figures=not args.no_figures)
    unconverged = [r for r in summary.results if not r.succeeded]
    for line in summary.lines():
        print(line)
    print(f"{len(summary.results)} fits ({summary.resumed} resumed, {len(unconverged)} without "
          f"a converged start) in {out}")
    for line in fit_lines(summary.results):
        print(line)
    for p in paths:
        print(f"wrote {p}")
    return 0 if not unconverged and not summary.failed else 1
