"""How long a record meets a width target: the realistic benchmark's ``ranges`` fit, longer runs.

One VDROP rider of the ``realistic`` difficulty per seed (the same rider as
``bench_realistic.py``'s realization of that seed, but recorded for ``--duration`` seconds),
fitted by ``problems/vdrop_own_riders.py`` with its low-pass remnant model and the benchmark's
settings (8 starts, 2 structure starts). Printed per quantity the data determine: the 95 %
interval's width relative to the truth, whether it holds the truth, the error, and the noise's
share of the interval's standard deviation (the rest is the held ranges'). Issue 23: one 60 s
run at 5.7 m/s gives the normalized gains median widths of 64-91 %; the noise-model
covariance falls as one over the record's length, which this checks.

Run: python benchmarks/study_record_length.py [--speed 5.7] [--seeds 0,1] [--duration 480]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

from bikeopt.runtime import single_blas_thread

single_blas_thread()

from bench_realistic import _truth_quantities  # noqa: E402
from bikeopt.problems import vdrop_own_riders  # noqa: E402

from bikeopt.data import synthetic  # noqa: E402
from bikeopt.data.loader import load_dataset  # noqa: E402
from bikeopt.data.synthsettings import single_run_settings  # noqa: E402
from bikeopt.data.truth import truth_gains, truth_structure  # noqa: E402
from bikeopt.estimation import FitSettings, fit  # noqa: E402

QUANTITIES = ("K_phidot/(1+K_Tdelta)", "K_phi/(1+K_Tdelta)", "K_psi/(1+K_Tdelta)",
              "K_delta/(1+K_Tdelta)", "omega_c^2(1+K_Tdelta)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=5.7)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--duration", type=float, default=480.0)
    args = ap.parse_args()
    for seed in (int(s) for s in args.seeds.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            settings = single_run_settings("vdrop", args.speed, seed=5000 + seed,
                                           difficulty="realistic", duration=args.duration)
            folder = synthetic.synthesize(settings, Path(tmp) / "data", workers=1)
            dataset = load_dataset(folder)
            run = dataset.runs[0].run_id
            truth = {**truth_gains(dataset, run), **truth_structure(dataset, run)}
            truth.setdefault("omega_c", 2 * math.pi * 2.17)
            truth.setdefault("zeta", 1 / math.sqrt(2))
            truth = _truth_quantities(truth)
            problem = vdrop_own_riders.problem(speed=args.speed, dataset=str(folder))
            start = time.perf_counter()
            result = fit(problem, FitSettings(starts=8, seed=seed, structure_starts=2,
                                              remnant=vdrop_own_riders.SETTINGS.remnant))
            print(f"seed {seed}, {args.duration:g} s at {args.speed:g} m/s: fit "
                  f"{time.perf_counter() - start:.0f} s")
            for name in QUANTITIES:
                q = result.quantities[name]
                lo, hi = q["interval"]
                t = truth[name]
                print(f"  {name:24} width {100 * (hi - lo) / abs(t):6.1f} %, holds the truth "
                      f"{lo <= t <= hi}, error {100 * abs(q['value'] - t) / abs(t):5.1f} %, "
                      f"noise share of sd {q['std_noise'] / q['std']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
