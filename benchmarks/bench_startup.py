"""How fast a fresh worker starts fitting, and the main job end to end (issue 12 targets).

With the data products cached (dataset, FIR results, compiled step maps):

1. **Fresh worker.** A new worker process (the batch's own pool) runs one task of the main job
   (VDROP, haptics on, 2.8 m/s) and records the time from entering the task to the end of the
   first IPOPT iteration: building the cost from the prepared data, drawing the stable starts,
   one IPOPT iteration of the first start (target: under 1 s). The process's start-up before
   the task (interpreter, imports) is reported too. Baseline in the same run: reading and
   validating the dataset the fit comes from, which the worker no longer does.
2. **Main job.** ``bikeopt run problems/vdrop_lateral.py --conditions haptics-on`` as a user
   runs it, in a subprocess, into a temporary folder (target: under 15 s). Baseline in the same
   run: the sum of its four fits' own times (the work a perfectly parallel batch would do).

Run: python benchmarks/bench_startup.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from bikeopt.runtime import single_blas_thread

single_blas_thread()

from bikeopt.batch.runner import prepare_data  # noqa: E402
from bikeopt.batch.tasks import expand  # noqa: E402
from bikeopt.data import load_dataset  # noqa: E402
from bikeopt.estimation import FitResult, load_problem_file  # noqa: E402
from bikeopt.estimation.ipopt import Objective, solve  # noqa: E402
from bikeopt.estimation.multistart import bounds, draw_starts  # noqa: E402
from bikeopt.parallel import ProcessPool  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
WORKER_TARGET, JOB_TARGET = 1.0, 15.0


def process_age() -> float:
    """Seconds since this process started (from /proc, Linux)."""
    ticks = os.sysconf("SC_CLK_TCK")
    start = float(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19]) / ticks
    uptime = float(Path("/proc/uptime").read_text().split()[0])
    return uptime - start


def first_iteration(task) -> dict:
    """Run in a fresh worker: task entry to the end of the first IPOPT iteration."""
    age = process_age()
    t0 = time.perf_counter()
    cost, _ = task.problem.build(task.products)
    t1 = time.perf_counter()
    starts, _ = draw_starts(cost, task.settings.starts, task.settings.seed)
    t2 = time.perf_counter()
    lower, upper = bounds(cost)
    solve(Objective(len(starts[0]), cost.value, cost.gradient, cost.hessian), starts[0], lower,
          upper, {"ipopt.max_iter": 1})
    t3 = time.perf_counter()
    return {"before_task": age, "build": t1 - t0, "starts": t2 - t1, "iteration": t3 - t2,
            "total": t3 - t0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    pfile = load_problem_file(ROOT / "problems" / "vdrop_lateral.py")
    tasks = prepare_data(expand(pfile, {"condition": ["haptics-on"]}, figure=False))
    task = tasks[0]
    t0 = time.perf_counter()
    load_dataset(task.products.path)
    baseline = time.perf_counter() - t0
    # Workers never import the caller's main script (bikeopt.parallel), so the task function
    # travels by this file's module name.
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_startup

    rows = []
    for _ in range(args.repeat):
        with ProcessPool(1) as pool:
            rows.append(pool.submit(bench_startup.first_iteration, replace(task)).result())
    best = min(rows, key=lambda r: r["total"])
    print(f"fresh worker, task start to first IPOPT iteration: {best['total']:.2f} s (build "
          f"{best['build']:.2f}, starts {best['starts']:.2f}, iteration {best['iteration']:.2f};"
          f" best of {args.repeat}); process start-up before the task {best['before_task']:.2f}"
          f" s; load average {os.getloadavg()[0]:.2f}")
    print(f"  target {WORKER_TARGET:g} s / measured = {WORKER_TARGET / best['total']:.1f}x; "
          f"baseline (reading and validating the dataset, {baseline:.2f} s) / measured = "
          f"{baseline / best['total']:.1f}x")
    times = []
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "bikeopt.cli.main", "run",
                            str(ROOT / "problems" / "vdrop_lateral.py"), "--conditions",
                            "haptics-on", "--out", tmp, "--no-progress"], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            times.append(time.perf_counter() - t0)
            fits = [FitResult.load(p) for p in sorted(Path(tmp, "fits").glob("*.json"))]
            work = sum(r.diagnostics["wall_seconds"] for r in fits)
    best_job = min(times)
    print(f"main job end to end: {best_job:.1f} s (best of {args.repeat}: "
          f"{', '.join(f'{t:.1f}' for t in times)} s); target {JOB_TARGET:g} s / measured = "
          f"{JOB_TARGET / best_job:.2f}x; its 4 fits alone {work:.1f} s of one core, "
          f"end to end / (fits / 2 workers) = {best_job / (work / 2):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
