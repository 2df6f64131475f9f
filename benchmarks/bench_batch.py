"""Batch throughput: 2 worker processes against 1 on the same batch, in the same run.

The batch is a grid of small gray-box fits (VDROP with torque feedback, haptics on, and the
zero delay model, at the four speeds; ``--starts`` IPOPT starts each) on a synthetic lateral
dataset of ``--riders`` riders and ``--duration`` seconds per run generated into a temporary
folder. A warm-up fit first compiles the step maps, so neither measured run pays for
compilation. Each configuration then runs the whole batch into a fresh folder through
:func:`bikeopt.batch.run_batch` (worker start-up included, as a user sees it). Reported: wall
time and throughput of each, the ratio 2 workers / 1 worker (target of issue 7: >= 1.7), and
whether the two runs gave identical numbers (checksums of every result).

The machine is shared: other processes on its cores lower the ratio; run it on an idle machine.

Run: python benchmarks/bench_batch.py [--starts 4] [--duration 40] [--riders 2] [--repeat 1]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from bikeopt.batch import ExecutorSpec, expand, result_digest, run_batch
from bikeopt.cli.main import main as bikeopt
from bikeopt.data import synthetic
from bikeopt.estimation import FitSettings, fit, load_problem_file
from bikeopt.runtime import available_cores

PROBLEM = '''
from bikeopt.estimation import FitSettings, NonparametricOutputs
from bikeopt.model.riders import model as rider_model
from bikeopt.thesis.conditions import lateral_problem

GRID = {{"model": ["vdrop", "zero-delay"], "speed": [2.8, 3.6, 4.7, 5.7]}}
SETTINGS = FitSettings(starts={starts}, seed=0)


def problem(model="vdrop", speed=2.8):
    return lateral_problem(rider_model(model), "haptics-on", speed,
                           data=NonparametricOutputs(dataset={dataset!r}, fir={fir!r}))
'''


def digests(out: Path) -> dict:
    return {p.stem: result_digest(json.loads(p.read_text()))
            for p in (out / "fits").glob("*.json") if not p.name.endswith(".failed.json")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=4)
    parser.add_argument("--duration", type=float, default=40.0)
    parser.add_argument("--riders", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=1, help="measurements per configuration")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        settings = synthetic.default_settings("lateral", riders=args.riders,
                                              duration=args.duration)
        dataset = synthetic.synthesize(settings, tmp / "data")
        bikeopt(["fir", str(dataset), "--out", str(tmp / "fir"), "--no-progress",
                 "--no-figures"])
        path = tmp / "bench.py"
        path.write_text(PROBLEM.format(starts=args.starts, dataset=str(dataset),
                                       fir=str(tmp / "fir")))
        tasks = expand(load_problem_file(path), figure=False)
        for t in {t.problem.model: t for t in tasks}.values():  # compile each structure once
            fit(t.problem, FitSettings(starts=1))
        print(f"batch: {len(tasks)} fits of {args.starts} starts on {args.duration:g} s runs; "
              f"{available_cores()} cores available, load average "
              f"{os.getloadavg()[0]:.2f}")
        rates, sums = {}, {}
        for workers in (1, 2):
            best = None
            for k in range(args.repeat):
                out = tmp / f"out{workers}_{k}"
                s = run_batch(tasks, out, ExecutorSpec(workers=workers), progress=False)
                assert s.done == len(tasks) and not s.failed, s.lines()
                best = s if best is None or s.wall_seconds < best.wall_seconds else best
                sums[workers] = digests(out)
            rates[workers] = best.throughput
            label = f"{workers} worker{'s' if workers > 1 else ' '}"
            print(f"  {label}: wall {best.wall_seconds:6.1f} s, throughput "
                  f"{best.throughput:7.1f} fits/h")
        print(f"throughput ratio 2 workers / 1 worker: {rates[2] / rates[1]:.2f} (target >= 1.7)")
        print(f"identical results: {sums[1] == sums[2]}")


if __name__ == "__main__":
    main()
