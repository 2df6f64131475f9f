"""The 36 lateral fits of Tables 3.2-3.4 on the default dataset, on 2 worker processes.

Three models (zero delay, variable delay, VDROP) x three conditions x four speeds, each with
its problem file's 16 IPOPT starts, on the built-in default lateral dataset (issue 6 target:
under 10 minutes on 2 cores). The step maps are compiled (or loaded from the cache) and the
non-parametric outputs computed before the clock starts, as in a second run of ``bikeopt
reproduce``; both are reported separately. The batch runs through
:func:`bikeopt.thesis.reproduction.run` (worker start-up included, as a user sees it) into a
temporary folder.

Reported: the batch's wall time in minutes and as a ratio against the target, the serial time
of one warm VDROP fit (2.8 m/s) measured in the same run as the baseline for a "fit
equivalent", and per model the converged starts, the starts that reached the best cost and
the median start time.

Run: python benchmarks/bench_lateral_fits.py [--workers 2] [--starts 16]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bikeopt.batch.executors import ExecutorSpec  # noqa: E402
from bikeopt.estimation import FitSettings, fit  # noqa: E402
from bikeopt.thesis import reproduction as report  # noqa: E402

TARGET_MINUTES = 10.0
ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--starts", type=int, default=None, help="default: each problem's (16)")
    args = ap.parse_args(argv)
    changes = {"starts": args.starts} if args.starts else None
    with tempfile.TemporaryDirectory() as tmp:
        p = report.plan(ROOT / "problems", tmp, only=["3.2", "3.3", "3.4"], changes=changes,
                        figure=False)
        t0 = time.perf_counter()
        warm = {}
        for t in p.tasks:  # compile every structure and compute the FIR outputs once
            key = (t.problem.model, t.problem.condition)
            if key not in warm:
                warm[key] = fit(t.problem, FitSettings(starts=1))
        prep = time.perf_counter() - t0
        one = next(t for t in p.tasks if (t.problem.model, t.problem.condition, t.problem.speed)
                   == ("vdrop", "haptics-on", 2.8))
        t0 = time.perf_counter()
        fit(one.problem, one.settings)
        single = time.perf_counter() - t0
        print(f"{len(p.tasks)} fits; preparation (compile or load, FIR) {prep:.1f} s; one warm "
              f"VDROP fit at 2.8 m/s ({one.settings.starts} starts) {single:.1f} s serially; "
              f"load average {os.getloadavg()[0]:.2f}", flush=True)
        summary = report.run(p, ExecutorSpec(workers=args.workers), resume=False,
                             progress=True, figures=False)
        minutes = summary.wall_seconds / 60.0
        print(f"batch on {args.workers} workers: {minutes:.2f} min ({summary.done} fitted, "
              f"{len(summary.failed)} failed); {TARGET_MINUTES:g} min target / measured = "
              f"{TARGET_MINUTES / minutes:.1f}x; batch / one VDROP fit = "
              f"{summary.wall_seconds / single:.1f} fit equivalents")
        by_model = defaultdict(list)
        for t, r in zip(p.tasks, summary.results, strict=True):
            by_model[t.problem.model].append(r)
        for model, results in by_model.items():
            starts = [s for r in results for s in r.starts]
            ok = [s["seconds"] for s in starts if s["status"] == "converged"]
            print(f"  {model:<15} {len(results)} fits: {len(ok)}/{len(starts)} starts "
                  f"converged, {sum(r.n_at_best for r in results)} at the best cost, median "
                  f"start {np.median(ok) if ok else float('nan'):.2f} s, fits "
                  f"{sum(r.diagnostics['wall_seconds'] for r in results) / 60:.2f} min in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
