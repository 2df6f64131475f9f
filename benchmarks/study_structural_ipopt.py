"""How IPOPT's options end the starts of a structural fit: status, iterations, cost, delays.

One realization of ``bench_structure.py`` (same case, seed, data and truth), fitted as that
benchmark fits it (4 gains-only starts; the full fit with 2 structural starts, the
determinable one with 4), with ``StructuralCost.ipopt_defaults`` overridden by ``--option``.
Printed per structural start: status, IPOPT iterations, cost, seconds and the fitted delays and
filter, then the truth. This is how the defaults were chosen (docs/structure.md, "Solving").

Run: python benchmarks/study_structural_ipopt.py --case vdrop-2.8 --seed 6 --fit determinable
     [--option ipopt.mu_init=1e-3 --option ipopt.acceptable_tol=1e-7 --option ipopt.max_iter=200]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time

from bikeopt.runtime import single_blas_thread

single_blas_thread()

import bench_structure as bench  # noqa: E402

from bikeopt.estimation import FitSettings, fit  # noqa: E402
from bikeopt.estimation.problemfile import load_problem_file  # noqa: E402


def _value(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(bench.CASES), default="vdrop-2.8")
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--fit", choices=("full", "determinable"), default="determinable")
    ap.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                    help="an IPOPT option over the structural defaults (repeatable)")
    args = ap.parse_args()
    options = []
    for item in args.option:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--option {item!r}: expected KEY=VALUE, e.g. ipopt.max_iter=200")
        options.append((key, _value(value)))
    condition, speed = bench.CASES[args.case]
    with tempfile.TemporaryDirectory() as tmp:
        problem, truth = bench._generated(condition, speed, args.seed, tmp)
        products = problem.data.prepare() if hasattr(problem.data, "dataset") else None
        if args.fit == "determinable":
            problem = problem.with_changes(rider=load_problem_file(bench.PROBLEM).factory(
                condition=condition, speed=speed, delays="determinable").rider)
        t0 = time.perf_counter()
        result = fit(problem, FitSettings(starts=4, seed=args.seed, ipopt=tuple(options),
                                          structure_starts=4 if args.fit == "determinable"
                                          else 2), products=products)
        seconds = time.perf_counter() - t0
    shown = [n for n in result.estimates if n.startswith("tau_") or n in ("omega_c", "zeta")]
    print(f"{args.case} seed {args.seed}, {args.fit} fit, options {dict(options) or 'default'}:"
          f" {result.n_converged} of {len(result.starts)} converged, {seconds:.1f} s")
    for s in result.starts:
        values = dict(zip(result.estimates, s["x"], strict=True))
        print(f"  {s['status']:<9} {s['iterations']:>4} it  cost {s['cost']:.7e}  "
              f"{s['seconds']:6.1f} s  " + "  ".join(f"{n} {values[n]:.4g}" for n in shown))
    print("  truth" + " " * 47 + "  ".join(f"{n} {truth[n]:.4g}" for n in shown))
    return 0


if __name__ == "__main__":
    sys.exit(main())
