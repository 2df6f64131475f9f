"""``bikeopt select PROBLEM.py [PROBLEM.py ...]``: rank rider models fitted to the same runs.

Each problem file gives one candidate (its first grid point after ``--speed``, ``--condition``,
``--rider``); a fit result (``FIT.json`` written by ``bikeopt run``) is a candidate already
fitted. With one file and ``--models``, the candidates are those lateral models fitted to
that file's data (:func:`bikeopt.thesis.candidates.with_model`). Every candidate is fitted,
then ranked by an information criterion with the effective number of samples and by
cross-validation over runs (docs/model_selection.md); the table gives the evidence and says
which models tie.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

from bikeopt.cli.common import distinct_names, non_negative_int, positive_int
from bikeopt.cli.outputs import add_force, file_output, policy
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.experiment import Experiment
from bikeopt.estimation.problem import ESTIMATORS
from bikeopt.estimation.problemfile import load_problem_file
from bikeopt.estimation.result import FitResult
from bikeopt.estimation.selection import (
    CRITERIA,
    NEFF_METHODS,
    TIE_RULES,
    SelectionSettings,
    select,
)
from bikeopt.thesis.candidates import LATERAL_MODELS, with_model

GRID_OPTIONS = (("speed", float), ("condition", str), ("rider", str))
"""Grid keywords with an option (applied to every file whose ``problem()`` takes them)."""


def register(sub) -> None:
    """Add the ``select`` subcommand to ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bikeopt`` parser's subcommands.
    """
    p = sub.add_parser("select", help="rank rider models fitted to the same runs (information "
                       "criteria with effective samples, cross-validation over runs)",
                       description="Fit every candidate model to the same runs and rank them "
                       "by AIC/AICc/BIC with the effective number of samples and by held-out "
                       "output error over runs; models the evidence cannot tell apart are a tie "
                       "(docs/model_selection.md).")
    p.add_argument("problem", metavar="PROBLEM.py", nargs="+", help="problem files, or fit "
                   "results (FIT.json, as 'bikeopt run' writes them) of the same data")
    p.add_argument("--models", type=distinct_names, metavar="M1,M2",
                   help="with one problem file: fit these lateral models to its data (of "
                   + ", ".join(LATERAL_MODELS) + ")")
    for key, kind in GRID_OPTIONS:
        p.add_argument(f"--{key}", type=kind, help=f"the grid's {key} (default its first)")
    p.add_argument("--estimator", choices=tuple(ESTIMATORS), help="fit with this estimator of "
                   "the problems' data instead of their own")
    p.add_argument("--fir", metavar="DIR", help="FIR results written by 'bikeopt fir'")
    p.add_argument("--starts", type=positive_int, help="IPOPT starts per fit (default: the "
                   "first problem file's SETTINGS)")
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="seed of the fits' starts and of the folds (default 0)")
    p.add_argument("--folds", type=non_negative_int, metavar="K", help="K-fold "
                   "cross-validation over runs (default: leave one run out; 0: none)")
    p.add_argument("--cv-starts", type=non_negative_int, default=0, metavar="N",
                   help="seeded starts per fold besides the warm start from the full fit")
    p.add_argument("--criterion", choices=CRITERIA, default="bic", help="criterion that "
                   "ranks (default bic)")
    p.add_argument("--tie-rule", choices=TIE_RULES, default="either", help="when a model "
                   "ties with the best: criterion within --tie-threshold (ic), held-out error "
                   "within one standard error (cv), or either (default)")
    p.add_argument("--tie-threshold", type=float, default=2.0, help="largest criterion "
                   "difference of a tie (default 2)")
    p.add_argument("--neff", choices=NEFF_METHODS, default="scores", help="effective samples "
                   "from the scores' information inflation (default) or the residuals' "
                   "long-run variance")
    p.add_argument("--out", metavar="FILE.json", help="write the selection as JSON")
    add_force(p, "the --out file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def candidates(args) -> tuple[list, object]:
    """The candidate problems of the command line and the fit settings.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    problems : list of IdentificationProblem or FitResult
    settings : FitSettings
    """
    if args.models and len(args.problem) != 1:
        raise BikeoptInputError("--models", ",".join(args.models), "one problem file (whose "
                                f"data the models are fitted to), not {len(args.problem)}")
    if not args.models and len(args.problem) < 2:
        raise BikeoptInputError("PROBLEM", args.problem[0], "two or more problem files, or one "
                                "with --models M1,M2")
    bad = [m for m in args.models or () if m not in LATERAL_MODELS]
    if bad:
        raise BikeoptInputError("--models", bad[0], f"one of {LATERAL_MODELS}")
    if args.models and len(args.models) < 2:
        raise BikeoptInputError("--models", args.models[0], "two or more models to compare")
    fitted = {i: FitResult.load(p) for i, p in enumerate(args.problem)
              if Path(p).suffix.lower() == ".json"}
    files = {i: load_problem_file(p) for i, p in enumerate(args.problem) if i not in fitted}
    narrowing = {k: getattr(args, k) for k in ("speed", "condition", "rider", "estimator",
                                               "fir") if getattr(args, k) is not None}
    if fitted and narrowing:
        key = next(iter(narrowing))
        raise BikeoptInputError(f"--{key}", narrowing[key], "problem files only (a fit result "
                                "is compared as it was fitted)")
    for key, _ in GRID_OPTIONS:
        value = getattr(args, key)
        if value is not None and not any(key in f.keywords for f in files.values()):
            first = next(iter(files.values()))
            raise BikeoptInputError(f"--{key}", value, "an option of the problem files' grids "
                                    f"(problem() takes {list(first.keywords)})")
    items = []
    for i in range(len(args.problem)):
        if i in fitted:
            items.append(fitted[i])
            continue
        f = files[i]
        overrides = {k: getattr(args, k) for k, _ in GRID_OPTIONS
                     if getattr(args, k) is not None and k in f.keywords}
        problem = f.make(f.points(**overrides)[0])
        if args.estimator:
            problem = problem.with_estimator(args.estimator)
        if args.fir and isinstance(problem.data, Experiment):
            problem = problem.with_changes(data=replace(problem.data,
                                                        fir=str(Path(args.fir).resolve())))
        items.append(problem)
    if args.models:
        base = items[0].problem if isinstance(items[0], FitResult) else items[0]
        items = [with_model(base, m) for m in args.models]
    settings = (files[min(files)].settings if files else fitted[min(fitted)].settings)
    settings = settings.with_changes(seed=args.seed)
    if args.starts:
        settings = settings.with_changes(starts=args.starts)
    return items, settings


def run(args) -> int:
    """Fit the candidates, rank them and print the table.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        Exit status (0).
    """
    out = file_output(args.out, args.force, suffixes=(".json",)) if args.out else None
    settings = SelectionSettings(criterion=args.criterion, tie_rule=args.tie_rule,
                                 tie_threshold=args.tie_threshold, folds=args.folds,
                                 seed=args.seed, cv_starts=args.cv_starts, neff=args.neff)
    problems, fit_settings = candidates(args)
    result = select(problems, settings, fit_settings)
    if out is not None:
        with policy(args):
            result.save(out)
    if args.json:
        json.dump(result.to_dict(), sys.stdout, indent=1, allow_nan=False)
        print()
        return 0
    print(f"{len(problems)} models fitted to the same {len(result.data['runs'])} runs "
          f"({result.data['samples']} samples); ranked by {args.criterion.upper()}, tie rule "
          f"{args.tie_rule}")
    print("\n".join(result.lines()))
    if out is not None:
        print(f"wrote {out}")
    return 0
