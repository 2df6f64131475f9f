"""``bikeopt run PROBLEM.py``: fit every problem of a file and write results, tables, figures."""

from __future__ import annotations

import sys
from pathlib import Path

from bikeopt.cli.common import float_list


def register(sub) -> None:
    p = sub.add_parser("run", help="fit the problems of a problems/*.py file",
                       description="Gray-box fits by IPOPT multistart with exact derivatives; "
                       "writes one JSON result per fit, tables like Tables 3.2-3.4 / 4.1 "
                       "(CSV and Markdown) and figures.")
    p.add_argument("problem", metavar="PROBLEM.py")
    p.add_argument("--speeds", type=float_list, metavar="V1,V2,...",
                   help="only these speeds [m/s]")
    p.add_argument("--conditions", metavar="C1,C2", help="only these conditions")
    p.add_argument("--starts", type=int, help="IPOPT starts per fit (default: the problem's)")
    p.add_argument("--seed", type=int, help="seed of the starts (default: the problem's)")
    p.add_argument("--out", help="output folder (default results/runs/<problem name>)")
    p.add_argument("--resume", action="store_true", help="skip fits whose result exists")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.set_defaults(func=run)


def _safe(name: str) -> str:
    return name.replace("/", "_")


def run(args) -> int:
    from tqdm import tqdm

    from bikeopt.errors import BikeoptInputError
    from bikeopt.estimation.fit import fit
    from bikeopt.estimation.problem import load_problem_file
    from bikeopt.estimation.result import FitResult
    from bikeopt.estimation.tables import write_tables

    pfile = load_problem_file(args.problem)
    overrides = {}
    if args.speeds:
        overrides["speed"] = args.speeds
    if args.conditions:
        overrides["condition"] = args.conditions.split(",")
    problems = pfile.problems(**overrides)
    changes = {k: v for k, v in (("starts", args.starts), ("seed", args.seed)) if v is not None}
    if changes.get("starts", 1) < 1:
        raise BikeoptInputError("--starts", args.starts, "at least 1")
    problems = [p.with_changes(**changes) for p in problems]
    out = Path(args.out or Path("results") / "runs" / pfile.path.stem)
    (out / "fits").mkdir(parents=True, exist_ok=True)
    provenance = {"problem_file": str(pfile.path), "problem_sha256": pfile.sha256,
                  "command": " ".join(sys.argv)}
    results, done_before = [], 0
    total = sum(p.starts for p in problems)
    with tqdm(total=total, unit="start", desc="fits", file=sys.stderr) as bar:
        for p in problems:
            path = out / "fits" / f"{_safe(p.name)}.json"
            if args.resume and path.is_file():
                try:
                    results.append(FitResult.load(path))
                    done_before += 1
                    bar.update(p.starts)
                    continue
                except (ValueError, KeyError, TypeError) as exc:
                    print(f"bikeopt run: {path} is unreadable ({exc}); refitting",
                          file=sys.stderr)
            bar.set_postfix_str(p.name)
            cost, info = p.build()
            result = fit(p, cost=cost, provenance=provenance, progress=lambda r: bar.update(1))
            result.diagnostics["data"] = info
            result.save(path)
            results.append(result)
            if not args.no_figures and result.succeeded:
                _fit_figure(p, cost, result, out)
    paths = []
    for model in sorted({r.problem["model"] for r in results}):
        group = [r for r in results if r.problem["model"] == model]
        paths += write_tables(group, out / f"table_{model.replace('-', '_')}")
        if not args.no_figures:
            from bikeopt.plots import save
            from bikeopt.plots.estimation import gains_vs_speed, vaf_boxplot

            paths.append(save(gains_vs_speed(group, f"{model}: gains against speed"),
                              out / "figures" / f"gains_vs_speed_{model}.png"))
            if model == "cocontraction":
                paths.append(save(vaf_boxplot(group), out / "figures" / "vaf_boxplot.png"))
    failed = [r for r in results if not r.succeeded]
    print(f"{len(results)} fits ({done_before} resumed, {len(failed)} without a converged "
          f"start) in {out}")
    for r in results:
        est = ", ".join(f"{k}={v:.4g}" for k, v in r.estimates.items())
        print(f"  {r.problem['name']}: V_N={r.cost:.4g}, {r.n_at_best}/{len(r.starts)} starts "
              f"at best; {est}")
    for p in paths:
        print(f"wrote {p}")
    return 0 if not failed else 1


def _fit_figure(problem, cost, result, out):
    import numpy as np

    from bikeopt.plots import save
    from bikeopt.plots.estimation import fit_signals

    theta = np.array([result.estimates[g] for g in cost.free])
    outputs = cost.outputs(theta)
    save(fit_signals(cost.runs[0], outputs[0], cost.loop.output_names, problem.dt,
                     title=f"{problem.name}: parametric vs non-parametric"),
         out / "figures" / f"fit_{_safe(problem.name)}.png")
