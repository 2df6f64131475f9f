"""``bikeopt reproduce``: the thesis's tables on the built-in data, with a comparison report."""

from __future__ import annotations

import sys

from bikeopt.batch import recheck
from bikeopt.batch.executors import ExecutorSpec
from bikeopt.batch.mark import claimed_by
from bikeopt.cli.common import non_negative_int, positive_int
from bikeopt.cli.outputs import folder_output
from bikeopt.portable import command_line
from bikeopt.runtime import available_cores
from bikeopt.thesis import reproduction as report
from bikeopt.thesis.folders import check_folders


def register(sub) -> None:
    """Add the ``reproduce`` subcommand to ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``add_subparsers()`` object of the ``bikeopt`` parser.
    """
    p = sub.add_parser("reproduce", help="reproduce the thesis's tables into results/",
                       description="Fit the thesis's problem files (Tables 3.2, 3.3, 3.4, D.1, "
                       "4.1) as one resumable batch, with every estimator, evaluate Table 3.1 on "
                       "the validation subset, and write a Markdown report: the thesis's numbers "
                       "beside ours, with intervals, and each estimator's recovery of the "
                       "generating gains.")
    p.add_argument("--problems", help="folder of the thesis's problem files (default: the "
                   "ones installed with bikeopt, bikeopt.problems)")
    p.add_argument("--out", default="results/reproduction",
                   help="output folder (default results/reproduction): new, empty, or one "
                   "bikeopt made (its fits are resumed into and its tables and report "
                   "rewritten; a folder of an earlier bikeopt: 'bikeopt adopt DIR' first); "
                   "outside the current folder its parent must exist")
    p.add_argument("--only", metavar="LIST",
                   help="comma-separated tables (3.4,D.1) or problem file stems to include")
    p.add_argument("--workers", type=positive_int, metavar="N",
                   help="local worker processes (default: every core)")
    p.add_argument("--scheduler", metavar="ADDRESS|local",
                   help="a dask.distributed scheduler address, or 'local' for a LocalCluster")
    p.add_argument("--no-resume", action="store_true",
                   help="fit everything again (default: keep valid stored fits)")
    p.add_argument("--status", action="store_true",
                   help="only print what is stored and current, what is left and an estimate "
                   "of the time")
    p.add_argument("--check", action="store_true",
                   help="refit a sample of the stored current fits in a temporary folder and "
                   "print how far the refits are from them (cost, estimates, estimates in "
                   "standard deviations); nothing stored is changed; exit status 1 if a refit "
                   "disagrees")
    p.add_argument("--sample", type=positive_int, default=12, metavar="N",
                   help="fits to refit with --check (default 12, chosen with --seed)")
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="seed of the --check sample (default 0)")
    p.add_argument("--report-only", action="store_true",
                   help="no fitting: rebuild Table 3.1 and the report from the stored fits")
    p.add_argument("--starts", type=positive_int,
                   help="starts per fit (default: each problem file's)")
    p.add_argument("--no-recovery", action="store_true",
                   help="fit only the problem files' own (thesis) estimator; by default every "
                   "grid point is also fitted with the output-error estimators for the "
                   "report's recovery section (three times the fits)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run, resume_hint="rerun without --no-resume to continue")


def run(args) -> int:
    """Run (or resume) the reproduction and write its report.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line (the options :func:`register` adds).

    Returns
    -------
    int
        Exit status: 1 if a task of this run failed, else 0.
    """
    if not (args.status or args.check):  # these only read
        folder_output(args.out, False)
    spec = ExecutorSpec(workers=args.workers, scheduler=args.scheduler)
    only = [s.strip() for s in args.only.split(",")] if args.only else None
    changes = {"starts": args.starts} if args.starts is not None else None
    plan = report.plan(args.problems, args.out, only=only, changes=changes,
                       figure=not args.no_figures, provenance={"command": command_line(sys.argv)},
                       recovery=not args.no_recovery)
    if args.status or args.check:
        checked = report.checks(plan)
        for line in report.status(checked):
            print(line)
    if args.check:
        stored = [row for rows in report.collect(plan, checked).values() for row in rows]
        if not stored:
            print("no current fit to check")
            return 1
        sample = recheck.choose(stored, args.sample, args.seed)
        print(f"refitting {len(sample)} of the {len(stored)} current fits (seed {args.seed})")
        comparisons = recheck.recheck(sample, spec, progress=not args.no_progress)
        for line in recheck.report_lines(comparisons):
            print(line)
        return 0 if all(c.agrees for c in comparisons) else 1
    if args.status:
        for line in report.estimate(plan, report.collect(plan, checked),
                                    args.workers or available_cores()):
            print(line)
        return 0
    check_folders(plan, "--out")  # before any data are prepared
    summary = None
    with claimed_by("bikeopt reproduce"):
        if not args.report_only:
            summary = report.run(plan, spec, resume=not args.no_resume,
                                 progress=not args.no_progress, figures=not args.no_figures)
            for line in summary.lines():
                print(line)
        found = report.collect(plan)
        rows = report.table_3_1(plan, found)
        path = report.write_report(plan, found, rows, summary)
    for line in report.estimate(plan, found, args.workers or available_cores()):
        print(line)
    print(f"wrote {path}")
    return 1 if summary is not None and summary.failed else 0
