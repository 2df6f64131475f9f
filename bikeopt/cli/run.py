"""``bikeopt run PROBLEM.py``: fit every grid point of a problem file as a batch.

Tasks (one whole fit each) run on local worker processes (``--workers``, default every core)
or on a dask.distributed cluster (``--scheduler ADDRESS|local``); each finished fit is stored
atomically in ``OUT/fits/`` with its figure, so ``--resume`` continues a killed run. Tables and
summary figures are written at the end from every finished fit.
"""

from __future__ import annotations

import sys
from pathlib import Path

from bikeopt.cli.common import float_list


def register(sub) -> None:
    p = sub.add_parser("run", help="fit the problems of a problems/*.py file (as a batch)",
                       description="Gray-box fits by IPOPT multistart with exact derivatives, "
                       "one task per fit on local processes or a Dask cluster; writes one JSON "
                       "result per fit, tables like Tables 3.2-3.4 / 4.1 (CSV and Markdown) "
                       "and figures.")
    p.add_argument("problem", metavar="PROBLEM.py")
    p.add_argument("--speeds", type=float_list, metavar="V1,V2,...",
                   help="only these speeds [m/s]")
    p.add_argument("--conditions", metavar="C1,C2", help="only these conditions")
    p.add_argument("--riders", metavar="R1,R2", help="only these riders (grids with riders)")
    p.add_argument("--models", metavar="M1,M2", help="only these rider models (grids with "
                   "models)")
    p.add_argument("--starts", type=int, help="IPOPT starts per fit (default: the problem's)")
    p.add_argument("--seed", type=int, help="seed of the starts (default: the problem's)")
    p.add_argument("--out", help="output folder (default results/runs/<problem name>)")
    p.add_argument("--resume", action="store_true",
                   help="keep fits whose stored result is valid and of the same settings; "
                   "redo missing, failed, corrupt or outdated ones")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: every core); with "
                   "--scheduler local, the LocalCluster's workers")
    p.add_argument("--scheduler", metavar="ADDRESS|local",
                   help="run the tasks on the dask.distributed scheduler at ADDRESS "
                   "(tcp://host:8786), or on a LocalCluster started for the run ('local')")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def tasks_of(args):
    """The tasks of ``args.problem`` after ``--speeds``, ``--conditions``, ``--riders``,
    ``--models``, ``--starts``, ``--seed``."""
    from bikeopt.batch.tasks import expand
    from bikeopt.errors import BikeoptInputError
    from bikeopt.estimation.problem import load_problem_file

    pfile = load_problem_file(args.problem)
    overrides = {}
    if args.speeds:
        overrides["speed"] = args.speeds
    for key, text in (("condition", args.conditions), ("rider", args.riders),
                      ("model", args.models)):
        if text:
            overrides[key] = text.split(",")
    if args.starts is not None and args.starts < 1:
        raise BikeoptInputError("--starts", args.starts, "at least 1")
    changes = {k: v for k, v in (("starts", args.starts), ("seed", args.seed)) if v is not None}
    tasks = expand(pfile, overrides, changes, figure=not args.no_figures,
                   provenance={"command": " ".join(sys.argv)})
    return pfile, tasks


def run(args) -> int:
    from bikeopt.batch.executors import ExecutorSpec
    from bikeopt.batch.outputs import fit_lines, write_outputs
    from bikeopt.batch.runner import run_batch

    spec = ExecutorSpec(workers=args.workers, scheduler=args.scheduler)
    pfile, tasks = tasks_of(args)
    out = Path(args.out or Path("results") / "runs" / pfile.path.stem)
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
