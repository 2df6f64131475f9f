"""Time to the best known cost: IPOPT multistart against the GA-gradient and SciPy-only routes.

For every seed, each route runs on the same problem in this process and every cost evaluation is
timed. The *best known cost* is the lowest final cost of any route and seed in this run; a
route's *time to target* for a seed is the wall time from its start to its first cost evaluation
within 1e-6 relative of that cost. Reported: the median over seeds of each route's time to
target, and ratios against IPOPT multistart (targets of issue 6: GA-gradient / IPOPT >= 5,
SciPy-only / IPOPT >= 100).

- Part A, the problem's full data: IPOPT multistart (``bikeopt.estimation.multistart``, the core
  of ``bikeopt.estimation.fit.fit``, exact gradient and Hessian) against the GA-gradient baseline
  (``bikeopt.estimation.baseline.fit_baseline``); both use bikeopt's compiled cost. The baseline
  runs twice: with the thesis's fitness limit 0.03 (far above this data's costs, so the GA stops
  after its first generation and the route is one finite-difference descent) and with limit 0
  (the GA runs to its stall criterion, as it did on the thesis's data).
- Part B, a short problem (the first ``--short`` seconds of every run, since the SciPy-only
  route evaluates its cost with ``scipy.signal.dlsim`` and is slow): IPOPT multistart against
  ``benchmarks/scipy_route.py`` (``differential_evolution`` then L-BFGS-B with finite
  differences), capped by ``--budget`` seconds per seed. A seed that does not reach the target
  within the budget counts with its whole budget, and the ratio is then a lower bound (">=").

BLAS threads are limited to one (set before NumPy loads): on this shared 2-core machine a
multi-threaded dot product of 12,000 samples measured 11 ms instead of 2 us.

Also reported: the wall time of one IPOPT start on the problem's data (issue 6: under 1 s for
60 s at 200 Hz).

Run: python benchmarks/bench_estimation.py [--problem problems/vdrop_lateral.py] [--speed 2.8]
     [--seeds 10] [--starts 16] [--short 10] [--budget 60] [--skip-scipy]
     [--ga-fitness-limit 0.03 0]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from scipy_route import scipy_route  # noqa: E402

from bikeopt.estimation import load_problem  # noqa: E402
from bikeopt.estimation.baseline import GASettings, fit_baseline  # noqa: E402
from bikeopt.estimation.cost import FitRun, GrayBoxCost  # noqa: E402
from bikeopt.estimation.multistart import multistart  # noqa: E402

RTOL = 1e-6


class Timed:
    """Wraps ``cost.value`` (unchanged values, NaN stays NaN for IPOPT) and times every call."""

    def __init__(self, fn):
        self.fn, self.t0, self.times, self.values = fn, time.perf_counter(), [], []

    def __call__(self, x):
        v = self.fn(x)
        self.times.append(time.perf_counter() - self.t0)
        self.values.append(v)
        return v

    def history(self):
        return np.column_stack([self.times, self.values]).reshape(-1, 2)


def ipopt_route(cost, n_starts, seed):
    before = dict(cost.evaluations)
    timed = Timed(GrayBoxCost.value.__get__(cost))
    cost.value = timed  # run_start builds its Objective from cost.value
    try:
        records, _ = multistart(cost, n_starts, seed)
    finally:
        del cost.value
    seconds = time.perf_counter() - timed.t0
    ok = [r.cost for r in records if r.status == "converged"]
    evals = {k: cost.evaluations[k] - before[k] for k in before}
    evals["value"] = len(timed.values)
    return {"cost": min(ok) if ok else float("nan"), "seconds": seconds,
            "history": timed.history(), "evaluations": evals,
            "converged": len(ok), "starts": len(records),
            "start_seconds": [r.seconds for r in records if r.status == "converged"]}


def time_to(history, target):
    """Seconds to the first evaluation at or below ``target`` (None if never)."""
    v = history[:, 1]
    hit = np.flatnonzero(np.isfinite(v) & (v <= target))
    return float(history[hit[0], 0]) if hit.size else None


def summarize(name, runs, best):
    """Median time to target; unreached seeds count with their total time (a lower bound)."""
    target = best * (1.0 + RTOL)
    times, censored = [], 0
    for r in runs:
        t = time_to(r["history"], target)
        if t is None:
            censored += 1
            t = r["seconds"]
        times.append(t)
    med = float(np.median(times))
    total = float(np.median([r["seconds"] for r in runs]))
    print(f"  {name:<14} reached {len(runs) - censored:>2}/{len(runs)}  median time to target "
          f"{med:8.3f} s{' (lower bound)' if censored else ''}  median total {total:8.3f} s  "
          f"median final cost {np.median([r['cost'] for r in runs]):.10g}")
    return med, censored > 0


def short_cost(cost, seconds):
    n = int(round(seconds / cost.loop.dt))
    runs = [FitRun(r.run_id, r.w[:n], {c: v[:n] for c, v in r.targets.items()})
            for r in cost.runs]
    return GrayBoxCost(cost.loop, runs, cost.terms, cost.free)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default="problems/vdrop_lateral.py")
    ap.add_argument("--speed", type=float, default=2.8)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--starts", type=int, default=16)
    ap.add_argument("--short", type=float, default=10.0, help="seconds of data for part B")
    ap.add_argument("--budget", type=float, default=60.0, help="SciPy route budget per seed [s]")
    ap.add_argument("--skip-scipy", action="store_true")
    ap.add_argument("--ga-fitness-limit", type=float, nargs="+",
                    default=[GASettings().fitness_limit, 0.0],
                    help="the GA's fitness limits to run (thesis 0.03, at which the GA stops "
                         "after one generation on this data; 0 runs it to its stall criterion)")
    args = ap.parse_args(argv)
    problem = load_problem(args.problem, speed=args.speed)
    cost, info = problem.build()
    print(f"problem {problem.name}: {len(cost.runs)} run(s), {cost.n_samples} samples, "
          f"free {', '.join(cost.free)}; {args.seeds} seeds, {args.starts} IPOPT starts")
    cost.value(np.zeros(len(cost.free)))  # load the compiled maps before timing

    limits = args.ga_fitness_limit
    ipopt, ga = [], {lim: [] for lim in limits}
    for seed in range(args.seeds):
        ipopt.append(ipopt_route(cost, args.starts, seed))
        line = (f"  seed {seed}: IPOPT {ipopt[-1]['cost']:.12g} in {ipopt[-1]['seconds']:.2f} s "
                f"({ipopt[-1]['converged']}/{ipopt[-1]['starts']} converged)")
        for lim in limits:
            res = fit_baseline(cost, seed=seed, settings=GASettings(fitness_limit=lim))
            ga[lim].append({"cost": res.cost, "seconds": res.seconds["total"],
                            "history": res.history, "evaluations": res.evaluations})
            line += (f"; GA-gradient (limit {lim:g}) {res.cost:.12g} in "
                     f"{res.seconds['total']:.2f} s ({res.evaluations['total']} evaluations, GA "
                     f"stopped by {res.ga_stop})")
        print(line, flush=True)
    best = float(np.nanmin([r["cost"] for r in ipopt + [g for v in ga.values() for g in v]]))
    print(f"part A: best known cost {best:.12g} (target within {RTOL:g} relative)")
    t_ip, _ = summarize("IPOPT", ipopt, best)
    for lim in limits:
        t_ga, lb = summarize(f"GA {lim:g}", ga[lim], best)
        print(f"  GA-gradient (fitness limit {lim:g}) / IPOPT time to target: "
              f"{'>= ' if lb else ''}{t_ga / t_ip:.1f}x (target >= 5x); median "
              f"{np.median([r['evaluations']['total'] for r in ga[lim]]):.0f} evaluations")
    per_start = np.concatenate([r["start_seconds"] for r in ipopt])
    print(f"  one IPOPT start ({cost.n_samples} samples): median {np.median(per_start):.3f} s, "
          f"max {per_start.max():.3f} s over {per_start.size} converged starts; 1 s / median = "
          f"{1.0 / np.median(per_start):.1f}x (target: under 1 s)")
    print(f"  median IPOPT evaluations: {np.median([r['evaluations']['value'] for r in ipopt]):.0f}"
          f" values + {np.median([r['evaluations']['gradient'] for r in ipopt]):.0f} gradients + "
          f"{np.median([r['evaluations']['hessian'] for r in ipopt]):.0f} Hessians")

    if args.skip_scipy:
        return 0
    short = short_cost(cost, args.short)
    print(f"part B: first {args.short:g} s of data ({short.n_samples} samples), SciPy budget "
          f"{args.budget:g} s per seed")
    ipopt_s, sp = [], []
    for seed in range(args.seeds):
        ipopt_s.append(ipopt_route(short, args.starts, seed))
        r = scipy_route(short, seed, budget=args.budget)
        sp.append({"cost": r.cost, "seconds": r.seconds, "history": r.history})
        print(f"  seed {seed}: IPOPT {ipopt_s[-1]['cost']:.12g} in {ipopt_s[-1]['seconds']:.2f} s;"
              f" SciPy-only {r.cost:.12g} in {r.seconds:.1f} s ({r.evaluations} evaluations"
              f"{', out of time' if r.out_of_time else ''})", flush=True)
    best_s = float(np.nanmin([r["cost"] for r in ipopt_s + sp]))
    print(f"part B: best known cost {best_s:.12g}")
    t_ip_s, _ = summarize("IPOPT", ipopt_s, best_s)
    t_sp, lb = summarize("SciPy-only", sp, best_s)
    print(f"  SciPy-only / IPOPT time to target: {'>= ' if lb else ''}{t_sp / t_ip_s:.0f}x "
          "(target >= 100x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
