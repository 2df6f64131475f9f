"""Are the intervals of the determined delays right when the undetermined ones are held?

One synthetic VDROP rider (Table 3.4's gains, delays and filter drawn as the generator draws
them, ``bikeopt.data.riderstructure``), many noise realizations of one 60 s run of lateral pulls
at the generator's default noise (white remnant of ``remnant_std`` on the 5 ms grid, sensor noise
of ``SENSOR_STD``), each fitted with ``problems/vdrop_structure_lateral.py``'s
``delays="determinable"`` (vestibular and visual delays and the filter free). The proprioceptive
and Golgi delays are held at the rider's true values (``--held truth``, no range), or as a user
must hold them, within the problem's 20-40 ms range at its middle (``--held middle``) or at the
thesis's 25 ms (``--held thesis``). Printed per fitted delay: the mean and spread of the
estimates against the median parametric and HAC-sandwich standard deviations of the fits (for
a held range, the noise's share: one rider's held offset is the same in every realization, so
the range's share is checked across riders, by ``bench_structure.py``).

Run: python benchmarks/study_held_delays.py [--speed 2.8] [--runs 16] [--held truth|middle|thesis]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from bikeopt.runtime import single_blas_thread

single_blas_thread()

from bikeopt.data import riderstructure  # noqa: E402
from bikeopt.data.pulses import draw_pulses, pulse_train  # noqa: E402
from bikeopt.data.synthsettings import SENSOR_STD, single_run_settings  # noqa: E402
from bikeopt.estimation import FitRun, FitSettings, GivenRuns, fit  # noqa: E402
from bikeopt.estimation.problemfile import load_problem_file  # noqa: E402
from bikeopt.thesis.published import lateral_gains  # noqa: E402

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "vdrop_structure_lateral.py"
DELAYS = ("tau_vestibular", "tau_visual")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=2.8)
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--held", choices=("truth", "middle", "thesis"), default="truth")
    ap.add_argument("--seed", type=int, default=123)
    args = ap.parse_args()
    make = load_problem_file(PROBLEM).factory
    settings = single_run_settings("vdrop", args.speed, seed=1, structure="drawn")
    problem = make(speed=args.speed)
    rng = np.random.default_rng(args.seed)
    gains = lateral_gains("3.4", "haptics-on", args.speed)
    rider, nm, drawn = riderstructure.draw(rng, problem.rider)
    print("rider: " + ", ".join(f"{k} {v:.5g}" for k, v in drawn.items()))
    truth_loop = replace(problem, rider=replace(rider, structure=()), neuromuscular=nm).loop()
    chosen = make(speed=args.speed, delays="determinable",
                  held_at="model" if args.held == "thesis" else "middle")
    if args.held == "truth":
        chosen = chosen.with_changes(rider=replace(rider, structure=chosen.rider.structure))
    n = int(round(settings.duration / problem.dt))
    rows = []
    for k in range(args.runs):
        w = pulse_train(draw_pulses(rng, settings.pulses, settings.duration), settings.pulses,
                        n, problem.dt)
        sim = truth_loop.simulate(w, gains, remnant=settings.remnant_std * rng.standard_normal(n))
        targets = {c: sim[c] + SENSOR_STD["lateral"][c] / np.sqrt(5.0) * rng.standard_normal(n)
                   for c in ("phi", "delta", "psi", "T_delta")}
        data = GivenRuns((FitRun(f"run{k}", w, targets),), "noise realization", "measured")
        r = fit(chosen.with_changes(data=data), FitSettings(starts=4, seed=k, structure_starts=3))
        if not r.n_converged:
            print(f"  run {k}: no converged fit", flush=True)
            continue
        rows.append({d: (r.estimates[d], r.uncertainty["parametric"]["std"][d],
                         r.uncertainty["sandwich"]["std"][d]) for d in DELAYS})
        print(f"  run {k}: " + ", ".join(f"{d} {1000 * v[0]:.2f} ms (sd {1000 * v[1]:.2f})"
                                        for d, v in rows[-1].items()), flush=True)
    print(f"held delays at the {args.held}; {len(rows)} of {args.runs} fits converged")
    for d in DELAYS:
        e, sp, ss = (np.array([row[d][i] for row in rows]) for i in range(3))
        print(f"{d}: truth {1000 * drawn[d]:.2f} ms, mean {1000 * e.mean():.2f} ms, spread "
              f"{1000 * e.std(ddof=1):.3f} ms; median sd parametric {1000 * np.median(sp):.3f}, "
              f"sandwich {1000 * np.median(ss):.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
