"""What each estimator does on data without noise: the bias of the effort term and of the FIR
step, with the thesis's bounds and with them widened, before and after bias correction.

One synthetic VDROP rider with exactly thesis Table 3.4's gains (spread 0, haptics on), no
remnant and no sensor noise, 60 s at 1 kHz, at each speed. Every estimator of
``bikeopt.estimation.ESTIMATORS`` is fitted to it (16 starts) with the thesis's bounds
(``K_phi``, ``K_psi`` in [-250, 250]) and with them widened to [-1000, 1000]; each line gives the
relative error of every gain against the generating gains, for the estimate and, where the fit
corrects it (estimators on non-parametric outputs), for the corrected estimate.

Run: python benchmarks/bench_estimators.py [--speeds 2.8,5.7] [--starts 16]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from bikeopt.runtime import single_blas_thread

single_blas_thread()

from bikeopt.data import synthetic  # noqa: E402
from bikeopt.data.synthetic import SENSOR_STD  # noqa: E402
from bikeopt.estimation import ESTIMATORS, FitSettings, NonparametricOutputs, fit  # noqa: E402
from bikeopt.model.riders import vdrop  # noqa: E402
from bikeopt.thesis.conditions import lateral_problem  # noqa: E402
from bikeopt.thesis.published import lateral_gains  # noqa: E402

WIDE = {"K_phi": (-1000.0, 1000.0), "K_psi": (-1000.0, 1000.0)}


def errors(values: dict, truth: dict) -> str:
    return " ".join(f"{100 * (values[g] - v) / abs(v):+6.1f}" for g, v in truth.items())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", default="2.8,5.7")
    ap.add_argument("--starts", type=int, default=16)
    args = ap.parse_args()
    for speed in (float(v) for v in args.speeds.split(",")):
        truth = lateral_gains("3.4", "haptics-on", speed)
        with tempfile.TemporaryDirectory() as tmp:
            settings = synthetic.default_settings(
                "lateral", riders=1, speeds=(speed,), conditions=("haptics-on",), spread=0.0,
                remnant_std=0.0, sensor_std={k: 0.0 for k in SENSOR_STD["lateral"]})
            folder = synthetic.synthesize(settings, Path(tmp) / "data", workers=1)
            base = lateral_problem(vdrop(), "haptics-on", speed,
                                   data=NonparametricOutputs(dataset=str(folder),
                                                             rider="rider01"))
            print(f"{speed:g} m/s, noise-free VDROP rider, error against Table 3.4 [%]: "
                  + " ".join(f"{g:>6}" for g in truth))
            for bounds in ("thesis", "wide"):
                rider = base.rider if bounds == "thesis" else base.rider.with_bounds(**WIDE)
                for name in ESTIMATORS:
                    problem = base.with_changes(rider=rider).with_estimator(name)
                    t0 = time.perf_counter()
                    r = fit(problem, FitSettings(starts=args.starts))
                    line = f"  {bounds:<6} {name:<17} estimate  {errors(r.estimates, truth)}"
                    if r.estimate_corrected:
                        line += f" | corrected {errors(r.estimate_corrected, truth)}"
                    at = ",".join(r.at_bound) or "-"
                    print(f"{line}  (at a bound: {at}; {time.perf_counter() - t0:.1f} s)",
                          flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
