"""``bikeopt compare PROBLEM.py``: IPOPT multistart against the thesis's GA-gradient route.

Both routes fit the same problem on the same data (one cost object, built once); the table
shows the final cost, the estimates, the CVs of eq. 3.16 (IPOPT: exact Hessian; GA-gradient: the
descent's inverse-Hessian estimate), wall time and cost evaluations side by side.
"""

from __future__ import annotations

import json
import math

from bikeopt.cli.common import non_negative_int, positive_int
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.baseline import fit_baseline
from bikeopt.estimation.fit import fit
from bikeopt.estimation.problemfile import load_problem_file


def register(sub) -> None:
    """Add the ``compare`` subcommand to ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``add_subparsers()`` object of the ``bikeopt`` parser.
    """
    p = sub.add_parser("compare", help="IPOPT multistart vs the thesis's GA-gradient route",
                       description="Fit one problem by IPOPT multistart (exact derivatives) and "
                       "by the GA-gradient baseline of thesis 3.2.3, and print final cost, "
                       "estimates, CVs (eq. 3.16), wall time and cost evaluations side by side.")
    p.add_argument("problem", metavar="PROBLEM.py")
    p.add_argument("--speed", type=float, help="speed [m/s] (default: the problem's first)")
    p.add_argument("--condition", help="model condition (default: the problem's first)")
    p.add_argument("--seed", type=non_negative_int,
                   help="seed of both routes (default: the file's SETTINGS)")
    p.add_argument("--starts", type=positive_int, help="IPOPT starts (default: the file's)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    p.set_defaults(func=run)


def _problem(args):
    """The problem and settings chosen on the command line."""
    pfile = load_problem_file(args.problem)
    overrides = {k: v for k, v in (("speed", args.speed), ("condition", args.condition))
                 if v is not None}
    for key in overrides:
        if key not in pfile.keywords:
            raise BikeoptInputError(f"--{key}", overrides[key], f"an option of this problem "
                                    f"file (problem() takes {list(pfile.keywords)})",
                                    str(pfile.path))
    problem = pfile.make(pfile.points(**overrides)[0])
    changes = {k: v for k, v in (("starts", args.starts), ("seed", args.seed)) if v is not None}
    return problem, pfile.settings.with_changes(**changes)


def compare(problem, settings):
    """Run both routes on ``problem``; returns ``(ipopt FitResult, BaselineResult, evals)``.

    ``evals`` holds the IPOPT route's own value, gradient and Hessian evaluations.

    Parameters
    ----------
    problem : IdentificationProblem
        The problem; its cost is built once and shared by both routes.
    settings : FitSettings
        IPOPT multistart settings; ``settings.seed`` also seeds the GA.

    Returns
    -------
    tuple
        ``(FitResult, BaselineResult, dict)``.
    """
    cost, info = problem.build()
    before = dict(cost.evaluations)
    ipopt = fit(problem, settings, cost=cost)
    evals = {k: cost.evaluations[k] - before[k] for k in before}
    baseline = fit_baseline(cost, seed=settings.seed)
    return ipopt, baseline, evals


def _num(v, fmt="{:.6g}"):
    return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def table(problem, settings, ipopt, baseline, evals) -> str:
    """The side-by-side table as text.

    Parameters
    ----------
    problem : IdentificationProblem
        The fitted problem (its name heads the table).
    settings : FitSettings
        The settings both routes used (seed and number of IPOPT starts).
    ipopt : FitResult
        The IPOPT multistart fit.
    baseline : BaselineResult
        The GA-gradient fit of the same cost.
    evals : dict
        The IPOPT route's ``value``, ``gradient`` and ``hessian`` evaluation counts.

    Returns
    -------
    str
        One line per row, without a final newline.
    """
    rows = [("final cost V_N", _num(ipopt.cost, "{:.10g}"), _num(baseline.cost, "{:.10g}"))]
    for g in baseline.free:
        rows.append((f"{g} [{ipopt.units.get(g, '')}]", _num(ipopt.estimates[g]),
                     _num(baseline.estimates[g])))
    for g in baseline.free:
        rows.append((f"CV {g} (eq. 3.16)", _num(ipopt.cv_thesis[g], "{:.3e}"),
                     _num(baseline.cv_thesis[g], "{:.3e}")))
    rows += [
        ("wall time [s]", _num(ipopt.diagnostics.get("wall_seconds"), "{:.2f}"),
         _num(baseline.seconds["total"], "{:.2f}")),
        ("cost evaluations", f"{evals['value']} values, {evals['gradient']} gradients, "
         f"{evals['hessian']} Hessians", f"{baseline.evaluations['total']} values"),
        ("route", f"{ipopt.n_at_best}/{len(ipopt.starts)} starts at best "
         f"({ipopt.rejected_starts} unstable candidates set aside)",
         f"GA {baseline.generations} generations (stopped by {baseline.ga_stop}), "
         f"{baseline.descent['iterations']} L-BFGS-B iterations"),
        ("gains at a bound", ", ".join(ipopt.at_bound) or "none",
         ", ".join(baseline.at_bound) or "none"),
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows + [("", "IPOPT multistart", "")])
    lines = [f"{problem.name}: seed {settings.seed}, {settings.starts} IPOPT starts",
             f"{'':<{w0}}  {'IPOPT multistart':<{w1}}  GA-gradient (thesis)"]
    lines += [f"{a:<{w0}}  {b:<{w1}}  {c}" for a, b, c in rows]
    if math.isfinite(ipopt.cost) and math.isfinite(baseline.cost):
        rel = (ipopt.cost - baseline.cost) / abs(baseline.cost)
        lines.append(f"IPOPT cost relative to GA-gradient: {rel:+.2e}")
    return "\n".join(lines)


def run(args) -> int:
    """Fit the chosen problem by both routes and print the table (or ``--json``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line (the options :func:`register` adds).

    Returns
    -------
    int
        Exit status: 1 if no IPOPT start converged (as ``bikeopt run`` for such a fit), else 0.
    """
    problem, settings = _problem(args)
    ipopt, baseline, evals = compare(problem, settings)
    if args.json:
        print(json.dumps({"problem": problem.name, "seed": settings.seed,
                          "ipopt": {"cost": ipopt.cost, "estimates": ipopt.estimates,
                                    "cv_thesis": ipopt.cv_thesis, "at_bound": ipopt.at_bound,
                                    "wall_seconds": ipopt.diagnostics.get("wall_seconds"),
                                    "evaluations": evals, "n_at_best": ipopt.n_at_best},
                          "baseline": baseline.to_dict()}, default=_json_default))
    else:
        print(table(problem, settings, ipopt, baseline, evals))
    return 0 if ipopt.succeeded else 1


def _json_default(obj):
    return None if isinstance(obj, float) and not math.isfinite(obj) else str(obj)
