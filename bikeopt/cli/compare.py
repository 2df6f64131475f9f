"""``bikeopt compare PROBLEM.py``: IPOPT multistart against the thesis's GA-gradient route.

Both routes fit the same problem on the same data (one cost object, built once); the table
shows the final cost, the estimates, the CVs of eq. 3.16 (IPOPT: exact Hessian; GA-gradient: the
descent's inverse-Hessian estimate), wall time and cost evaluations side by side.
"""

from __future__ import annotations

import json
import math


def register(sub) -> None:
    p = sub.add_parser("compare", help="IPOPT multistart vs the thesis's GA-gradient route",
                       description="Fit one problem by IPOPT multistart (exact derivatives) and "
                       "by the GA-gradient baseline of thesis 3.2.3, and print final cost, "
                       "estimates, CVs (eq. 3.16), wall time and cost evaluations side by side.")
    p.add_argument("problem", metavar="PROBLEM.py")
    p.add_argument("--speed", type=float, help="speed [m/s] (default: the problem's first)")
    p.add_argument("--condition", help="model condition (default: the problem's first)")
    p.add_argument("--seed", type=int, help="seed of both routes (default: the problem's)")
    p.add_argument("--starts", type=int, help="IPOPT starts (default: the problem's)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    p.set_defaults(func=run)


def _problem(args):
    from bikeopt.errors import BikeoptInputError
    from bikeopt.estimation.problem import load_problem

    overrides = {k: v for k, v in (("speed", args.speed), ("condition", args.condition))
                 if v is not None}
    try:
        problem = load_problem(args.problem, **overrides)
    except TypeError as exc:  # the file's factory lacks that keyword
        raise BikeoptInputError("PROBLEM", args.problem,
                                f"a problem(**kw) accepting {sorted(overrides)} ({exc})"
                                ) from None
    if args.starts is not None and args.starts < 1:
        raise BikeoptInputError("--starts", args.starts, "at least 1")
    changes = {k: v for k, v in (("starts", args.starts), ("seed", args.seed)) if v is not None}
    return problem.with_changes(**changes)


def compare(problem):
    """Run both routes on ``problem``; returns ``(ipopt FitResult, BaselineResult, evals)``.

    ``evals`` holds the IPOPT route's own value, gradient and Hessian evaluations.
    """
    from bikeopt.estimation.baseline import fit_baseline
    from bikeopt.estimation.fit import fit

    cost, info = problem.build()
    before = dict(cost.evaluations)
    ipopt = fit(problem, cost=cost)
    evals = {k: cost.evaluations[k] - before[k] for k in before}
    baseline = fit_baseline(cost, seed=problem.seed)
    return ipopt, baseline, evals


def _num(v, fmt="{:.6g}"):
    return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def table(problem, ipopt, baseline, evals) -> str:
    """The side-by-side table as text."""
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
    lines = [f"{problem.name}: seed {problem.seed}, {problem.starts} IPOPT starts",
             f"{'':<{w0}}  {'IPOPT multistart':<{w1}}  GA-gradient (thesis)"]
    lines += [f"{a:<{w0}}  {b:<{w1}}  {c}" for a, b, c in rows]
    if math.isfinite(ipopt.cost) and math.isfinite(baseline.cost):
        rel = (ipopt.cost - baseline.cost) / abs(baseline.cost)
        lines.append(f"IPOPT cost relative to GA-gradient: {rel:+.2e}")
    return "\n".join(lines)


def run(args) -> int:
    problem = _problem(args)
    ipopt, baseline, evals = compare(problem)
    if args.json:
        print(json.dumps({"problem": problem.name, "seed": problem.seed,
                          "ipopt": {"cost": ipopt.cost, "estimates": ipopt.estimates,
                                    "cv_thesis": ipopt.cv_thesis, "at_bound": ipopt.at_bound,
                                    "wall_seconds": ipopt.diagnostics.get("wall_seconds"),
                                    "evaluations": evals, "n_at_best": ipopt.n_at_best},
                          "baseline": baseline.to_dict()}, default=_json_default))
    else:
        print(table(problem, ipopt, baseline, evals))
    return 0


def _json_default(obj):
    return None if isinstance(obj, float) and not math.isfinite(obj) else str(obj)
