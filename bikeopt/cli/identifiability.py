"""``bikeopt identifiability PROBLEM.py``: what the experiment can determine, before fitting.

For one grid point of a problem file, at the problem's published values (or ``--at``), the
effective information of the problem's estimator (docs/identifiability.md): its eigen-analysis,
the gains' correlations, which gains and which combinations are determined, optional
combinations given on the command line, and with ``--plot`` the eigen-direction loadings and
the profiles of the expected cost.
"""

from __future__ import annotations

import json
import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from bikeopt.cli.common import names, non_negative_int
from bikeopt.cli.outputs import add_force, plot_output, policy
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.assess import (
    assess,
    expected_cost,
    matched_remnant,
    problem_point,
    profile_curves,
    remnant_noise,
)
from bikeopt.estimation.combinations import clean, combination
from bikeopt.estimation.problem import ESTIMATORS
from bikeopt.estimation.problemfile import load_problem_file

GRID_OPTIONS = (("speed", float), ("condition", str), ("rider", str), ("model", str))
"""Grid keywords with an option of their own (``--speed`` ...); the first grid value of any
other keyword is used."""

_TERM = re.compile(r"([+-]?)(\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)?\*?"
                   r"([A-Za-z_][A-Za-z_0-9]*)")


def register(sub) -> None:
    """Add the ``identifiability`` subcommand to ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bikeopt`` parser's subcommands.
    """
    p = sub.add_parser("identifiability", help="what an experiment can determine, before "
                       "fitting (Fisher information, correlations, profiles)",
                       description="Effective information of a problem's estimator at its "
                       "published values (or --at): eigen-directions in relative units, rank, "
                       "condition, correlations, determined gains and combinations "
                       "(docs/identifiability.md).")
    p.add_argument("problem", metavar="PROBLEM.py")
    for key, kind in GRID_OPTIONS:
        p.add_argument(f"--{key}", type=kind, help=f"the grid's {key} (default its first)")
    p.add_argument("--estimator", choices=tuple(ESTIMATORS), help="analyse this estimator of "
                   "the problem's data instead of its own")
    p.add_argument("--at", metavar="G1=V1,G2=V2", help="gains to analyse at (default the "
                   "problem's published values)")
    p.add_argument("--noise", choices=("hac", "white"), help="noise model: hac (default; "
                   "long-run covariance of the scores of a closed-loop noise realization) or "
                   "white (default with --noise-std)")
    p.add_argument("--noise-std", metavar="C1=S1,C2=S2|S", help="white noise std per fitted "
                   "channel [rad or N m] (default: the residuals' RMS at the point)")
    p.add_argument("--remnant-std", type=float, metavar="N_M", help="hac: the std [N m] of "
                   "the white remnant whose loop response is the noise (default: the level "
                   "whose output RMS matches the residuals at the point)")
    p.add_argument("--residuals", action="store_true", help="hac: take the data's residuals "
                   "at the point as the noise (meaningful at an estimate on measured signals)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of --remnant-std")
    p.add_argument("--threshold", type=float, default=0.1, help="largest relative std of a "
                   "determined gain (default 0.1)")
    p.add_argument("--level", type=float, default=0.95, help="coverage of the intervals")
    p.add_argument("--combination", action="append", default=[], metavar="EXPR",
                   help="also evaluate a linear combination, e.g. K_delta+K_int_delta or "
                   "K_deltadot+K_int_deltadot-0.129*K_delta (repeatable)")
    p.add_argument("--profile", type=names, metavar="G1,G2", help="profile these gains "
                   "(default with --plot: every gain with a finite std)")
    p.add_argument("--plot", metavar="FILE.png", help="draw the eigen-directions and profiles "
                   "(any format matplotlib writes: .png, .pdf, .svg, ...)")
    add_force(p, "the --plot file")
    p.add_argument("--fir", metavar="DIR", help="FIR results written by 'bikeopt fir'")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def parse_values(text: str, field: str) -> dict:
    """``G1=V1,G2=V2`` as a dict of floats.

    Parameters
    ----------
    text : str
    field : str
        Option name for the error message.

    Returns
    -------
    dict of str -> float
    """
    out = {}
    for part in (p.strip() for p in text.split(",")):
        name, sep, value = part.partition("=")
        try:
            if not sep or not name.strip():
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise BikeoptInputError(field, text, "NAME=VALUE pairs separated by commas") from None
    return out


def parse_combination(text: str) -> dict:
    """A linear combination such as ``K_delta+K_int_delta`` or ``a-0.13*b``.

    Parameters
    ----------
    text : str

    Returns
    -------
    dict of str -> float
        Coefficient per gain.
    """
    expr = text.replace(" ", "")
    out, pos = {}, 0
    while pos < len(expr):
        m = _TERM.match(expr, pos)
        if m is None or (pos > 0 and not m.group(1)) or m.end() == pos:
            raise BikeoptInputError("--combination", text, "terms like K_delta, 2*K_phi or "
                                    "-0.13*K_delta joined by + or -")
        coef = float(m.group(2)) if m.group(2) else 1.0
        out[m.group(3)] = out.get(m.group(3), 0.0) + (-coef if m.group(1) == "-" else coef)
        pos = m.end()
    if not out:
        raise BikeoptInputError("--combination", text, "a non-empty linear combination")
    return out


def _noise_std(text: str | None):
    if text is None:
        return None
    if "=" in text:
        return parse_values(text, "--noise-std")
    try:
        return float(text)
    except ValueError:
        raise BikeoptInputError("--noise-std", text, "a std or C1=S1,C2=S2") from None


def _problem(args):
    pfile = load_problem_file(args.problem)
    overrides = {}
    for key, _ in GRID_OPTIONS:
        value = getattr(args, key)
        if value is None:
            continue
        if key not in pfile.keywords:
            raise BikeoptInputError(f"--{key}", value, f"an option of this problem file's grid "
                                    f"(problem() takes {list(pfile.keywords)})", str(pfile.path))
        overrides[key] = value
    point = pfile.points(**overrides)[0]
    problem = pfile.make(point)
    if args.estimator:
        problem = problem.with_estimator(args.estimator)
    if args.fir:
        # Absolute, as bikeopt run stores it (the analysis may be reread from elsewhere).
        problem = problem.with_changes(data=replace(problem.data,
                                                    fir=str(Path(args.fir).resolve())))
    return problem, point


def run(args) -> int:
    """Build the problem of the grid point, analyse it and print the result.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0).
    """
    plot = plot_output(args.plot, args.force)  # before the work, which can take minutes
    if not 0 < args.threshold:
        raise BikeoptInputError("--threshold", args.threshold, "a relative std > 0")
    sigma = _noise_std(args.noise_std)
    form = args.noise or ("white" if sigma is not None else "hac")
    if form == "hac" and sigma is not None:
        raise BikeoptInputError("--noise-std", args.noise_std, "--noise white (a white noise "
                                "level; the hac form takes the residuals or --remnant-std)")
    if form != "hac" and (args.remnant_std is not None or args.residuals):
        raise BikeoptInputError("--remnant-std/--residuals", args.remnant_std, "--noise hac")
    if args.remnant_std is not None and (args.residuals or not args.remnant_std >= 0):
        raise BikeoptInputError("--remnant-std", args.remnant_std, "a std >= 0 [N m], without "
                                "--residuals")
    combos = [parse_combination(c) for c in args.combination]
    at = parse_values(args.at, "--at") if args.at else None
    problem, grid_point = _problem(args)
    point = problem_point(problem, at)
    cost, _ = problem.build()
    theta = np.array([point[g] for g in cost.free])
    realization, remnant = None, None
    if form == "hac" and not args.residuals:
        if args.remnant_std is None:
            remnant, realization = matched_remnant(cost, theta, args.seed)
        else:
            remnant = args.remnant_std
            realization = remnant_noise(cost, theta, remnant, args.seed)
    result = assess(cost, theta, form, sigma=sigma, realization=realization,
                    threshold=args.threshold, level=args.level)
    if remnant is not None:
        how = "given" if args.remnant_std is not None else "matched to the residual RMS"
        result = replace(result, noise={
            **result.noise, "realization": f"loop response to a white remnant of "
            f"{remnant:.4g} N m ({how})", "remnant_std": remnant, "seed": args.seed})
    extra = [combination(cost.free, theta, result.information, c, args.level) for c in combos]
    curves = ()
    if args.profile or args.plot:
        exp = expected_cost(cost, theta)
        curves = profile_curves(exp, theta, result, gains=args.profile)
    if args.plot:
        from bikeopt.plots import save
        from bikeopt.plots.identifiability import identifiability_figure
        with policy(args):
            save(identifiability_figure(result, curves, title=problem.name), plot)
    if args.json:
        out = {"problem": problem.name, "estimator": problem.estimator,
               "grid_point": grid_point, "point_source": "--at" if at else "published",
               "analysis": result.to_dict(), "requested": [c.to_dict() for c in extra],
               "profiles": [c.to_dict() for c in curves]}
        json.dump(clean(out), sys.stdout, indent=1, allow_nan=False)
        print()
        return 0
    print("\n".join(problem.describe()))
    src = "given by --at over the published values" if at else "the published values"
    print(f"point ({src}): " + ", ".join(f"{g} = {v:g}" for g, v in point.items()))
    print("\n".join(result.lines()))
    for c in extra:
        print(f"requested combination: {c.label} = {c.value:.4g} +- {c.std:.3g} (relative "
              f"{c.relative_std:.3g}), {100 * args.level:g} % [{c.lower:.4g}, {c.upper:.4g}]")
    for c in curves:
        print(f"profile of {c.gain}: [{c.lower:.4g}, {c.upper:.4g}] (Wald "
              f"[{c.wald[0]:.4g}, {c.wald[1]:.4g}])" + (f"; {len(c.failures)} failures"
                                                        if c.failures else ""))
    if args.plot:
        print(f"wrote {args.plot}")
    return 0
