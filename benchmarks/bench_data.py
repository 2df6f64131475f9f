"""Speed of the data layer on the default lateral dataset, with baselines from the same run.

1. Generate the default lateral dataset (20 riders x 4 speeds x 2 conditions x 60 s at
   1000 Hz: 160 runs, 9.6 M rows) with 2 worker processes. Target (issue 4): under 60 s on
   2 cores. Baseline: writing the same bytes with np.save (the I/O floor).
2. Load and validate it (every value, every time step, every checksum). Target: under 10 s.
   Baseline: reading the same files' bytes.
3. Resample it to 200 Hz (anti-alias FIR). Baseline: loading it.

Run: python benchmarks/bench_data.py [--workers N] [--keep DIR]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--keep", metavar="DIR", help="generate into DIR and keep it")
    args = parser.parse_args()

    from bikeopt.data import load_dataset
    from bikeopt.data.synthetic import default_settings, synthesize

    tmp = Path(tempfile.mkdtemp(prefix="bench-data-"))
    out = Path(args.keep) if args.keep else tmp / "lateral"
    settings = default_settings("lateral")
    try:
        t = time.perf_counter()
        synthesize(settings, out, workers=args.workers, overwrite=True)
        t_gen = time.perf_counter() - t
        files = sorted(out.rglob("*.npy"))
        n_bytes = sum(p.stat().st_size for p in files)

        # Baseline 1: np.save of the same number of float64 values (no simulation, no noise).
        rows = settings.riders * len(settings.speeds) * len(settings.conditions)
        block = np.zeros(int(settings.duration * settings.sample_rate) * 9)
        t = time.perf_counter()
        for i in range(rows):
            np.save(tmp / f"floor{i}.npy", block)
        for p in files:
            if p.parent.name == "truth":
                np.save(tmp / "floor-truth.npy", np.zeros(p.stat().st_size // 8))
        t_floor = time.perf_counter() - t

        t = time.perf_counter()
        dataset = load_dataset(out)
        t_load = time.perf_counter() - t
        t = time.perf_counter()
        for p in (out / "runs").iterdir():
            p.read_bytes()
        t_read = time.perf_counter() - t

        t = time.perf_counter()
        low = dataset.resampled(200.0)
        t_res = time.perf_counter() - t
        assert low.sample_rate == 200.0

        print(f"default lateral dataset: {len(dataset)} runs, {n_bytes / 1e6:.0f} MB "
              f"({len(files)} .npy files), workers={args.workers}")
        print(f"{'step':34s} {'seconds':>8s} {'target':>8s} {'x baseline':>11s}  baseline")
        print(f"{'generate (synthesize)':34s} {t_gen:8.1f} {'< 60':>8s} {t_gen / t_floor:11.1f}"
              f"  np.save of the same bytes: {t_floor:.2f} s")
        print(f"{'load + validate (load_dataset)':34s} {t_load:8.2f} {'< 10':>8s} "
              f"{t_load / t_read:11.1f}  reading the run files: {t_read:.2f} s")
        print(f"{'resample to 200 Hz':34s} {t_res:8.2f} {'':>8s} {t_res / t_load:11.1f}"
              f"  load + validate: {t_load:.2f} s")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
