"""VAFs of the generator's difficulties: FIR fit VAFs and gray-box VAFs (docs/data.md).

For each difficulty (``default``, ``thesis``), speed (2.8 and 5.7 m/s, haptics on) and seed
(one rider each, drawn with the difficulty's spread), a 60 s lateral run at 1000 Hz is generated
into a temporary folder and

1. identified by the FIR step exactly as ``bikeopt fir`` does (3.08 s IRFs at 1000 Hz): the
   *FIR fit VAF* of delta, phi and psi (variance form, eq. 2.8, measured signal against the FIR
   model's output);
2. fitted by the VDROP model, thesis cost (eq. 3.12) with 4 starts, to its non-parametric
   outputs (``lateral_problem(vdrop(), "haptics-on", v, data=NonparametricOutputs(...))``):
   the *gray-box VAF* (energy form, eq. 3.13) of phi, delta and psi against those outputs.

A run whose FIR fit VAF of delta or phi is below 60 % is excluded (as ``bikeopt fir`` does)
and gets no gray-box fit ("-").

First (``--skip-timing`` leaves it out): the spectral radius of every rider model's loop at its
thesis table's gains; the time :func:`~bikeopt.data.synthetic.realize` takes for one 60 s run
at 1000 Hz of a few models; the size of the thesis preset's upper-body term.

``--steering`` adds the cocontraction model on steering runs (2.68 and 5.63 m/s, each rider's
own IRFs, cost eq. 4.1). ``--haptics-off`` adds the FIR fit VAFs of haptics-off runs (the
lightly damped steer modes of those loops are the first to suffer from a strong remnant).

The thesis's values for comparison: Table 3.4 (VDROP, haptics on, median rider) VAF_phi
78.8-82.4 %, VAF_delta 96.1-98.2 %, VAF_psi 93.0-96.1 %; chapter 2 drops runs whose FIR fit
VAF is below 60 %.

Run: python benchmarks/bench_difficulty.py [--seeds 3] [--starts 4] [--difficulties LIST]
[--steering | --only-steering] [--haptics-off]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="riders (seeds) per case")
    parser.add_argument("--difficulties", default="default,thesis",
                        help="comma-separated difficulties (default: default,thesis); "
                             "thesis:remnant, thesis:delays, thesis:upper-body for one "
                             "mechanism of the preset alone")
    parser.add_argument("--starts", type=int, default=4, help="multistart points per fit")
    parser.add_argument("--steering", action="store_true", help="also steering runs")
    parser.add_argument("--only-steering", action="store_true", help="steering runs only")
    parser.add_argument("--haptics-off", action="store_true",
                        help="also the FIR fit VAFs of haptics-off runs")
    parser.add_argument("--skip-timing", action="store_true",
                        help="skip the timing of realize()")
    args = parser.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="bench-difficulty-"))
    os.environ["BIKEOPT_CACHE"] = str(tmp / "cache")  # FIR products of these runs stay here

    try:
        from bikeopt.runtime import single_blas_thread

        single_blas_thread()
        if not args.skip_timing:
            table_stability()
            time_realize()
            upper_body_size()
        cases = [] if args.only_steering else [("vdrop", v, "haptics-on") for v in (2.8, 5.7)]
        if args.haptics_off:
            cases += [("vdrop", v, "haptics-off") for v in (2.8, 5.7)]
        if args.steering or args.only_steering:
            cases += [("cocontraction", v, "haptics-on") for v in (2.68, 5.63)]
        print(f"{'difficulty':17s} {'model':13s} {'cond':11s} {'v':>5s} {'seed':>4s} | "
              f"{'FIR fit VAF [%]: delta':>22s} {'phi':>5s} {'psi':>5s} | "
              f"{'gray-box VAF [%]: phi':>21s} {'delta':>5s} {'psi':>5s} | {'s':>4s}")
        for difficulty in args.difficulties.split(","):
            for model, v, cond in cases:
                rows = []
                for seed in range(1, args.seeds + 1):
                    t = time.perf_counter()
                    fir, gray = one_case(tmp, difficulty, model, v, cond, seed, args.starts)
                    rows.append((fir, gray))
                    print(_row(difficulty, model, cond, v, str(seed), fir, gray,
                               time.perf_counter() - t), flush=True)
                mean_fir, mean_gray = _mean([r[0] for r in rows]), _mean([r[1] for r in rows])
                print(_row(difficulty, model, cond, v, "mean", mean_fir, mean_gray, None))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def table_stability() -> None:
    """Spectral radius of every model's loop at its thesis table's gains (spread 0)."""
    from bikeopt.data import recording
    from bikeopt.data.population import MODEL_TABLES, STEERING_SPEEDS
    from bikeopt.thesis.published import lateral_gains, table_4_1

    print("spectral radius of the 5 ms loop at the table's gains (margin: <= 0.999)")
    for model, table in (*MODEL_TABLES.items(), ("cocontraction", "4.1")):
        kind = "steering" if model == "cocontraction" else "lateral"
        rider = recording.rider_model(kind, model)
        for cond in ("haptics-on", "haptics-off") if kind == "lateral" else ("haptics-on",):
            cells = []
            for v in (STEERING_SPEEDS if kind == "steering" else (2.8, 3.6, 4.7, 5.7)):
                gains = table_4_1(v) if kind == "steering" else lateral_gains(table, cond, v)
                loop = recording.make_loop(kind, cond, v, gains, rider=rider)
                cells.append(f"{v:g}: {loop.spectral_radius:.5f}")
            print(f"  {model:14s} Table {table:3s} {cond:11s} " + ", ".join(cells))
    print()


def upper_body_size(seeds: int = 3) -> None:
    """How large the thesis preset's upper-body term is against the loop's roll."""
    import math

    import numpy as np

    from bikeopt.data import truth_signals
    from bikeopt.data.synthetic import realize, single_run_settings

    print("thesis preset, upper body: peak |phi_ub| [deg] and its share of the recorded roll's "
          "energy, sum phi_ub^2 / sum (phi + phi_ub)^2 (spread 0.1)")
    for v in (2.8, 3.6, 4.7, 5.7):
        cells = []
        for seed in range(1, seeds + 1):
            data = realize(single_run_settings("vdrop", v, difficulty="thesis", spread=0.1,
                                               seed=seed))
            truth = truth_signals(data, data.runs[0].run_id)
            ub, phi = truth["phi_ub"], truth["phi"]
            cells.append(f"{math.degrees(np.max(np.abs(ub))):.2f} deg, "
                         f"{np.sum(ub ** 2) / np.sum((phi + ub) ** 2):.2f}")
        print(f"  {v:g} m/s, seeds 1-{seeds}: " + "; ".join(cells))
    print()


def time_realize(repeats: int = 5) -> None:
    """Wall time of :func:`~bikeopt.data.synthetic.realize` for one 60 s run at 1000 Hz."""
    from bikeopt.data.synthetic import realize, single_run_settings

    print("realize(single_run_settings(...), seed): one 60 s run at 1000 Hz, in memory "
          f"(min / median of {repeats} seeds)")
    for model, v, cond, difficulty in (("vdrop", 2.8, "haptics-on", "default"),
                                       ("vdrop", 2.8, "haptics-on", "thesis"),
                                       ("vdrop", 5.7, "haptics-off", "default"),
                                       ("zero-delay", 3.6, "haptics-on", "default"),
                                       ("cocontraction", 3.68, "haptics-on", "default")):
        settings = single_run_settings(model, v, cond, difficulty=difficulty)
        realize(settings)  # the first call builds the closed-loop maps
        times = []
        for seed in range(1, repeats + 1):
            t = time.perf_counter()
            realize(settings, seed)
            times.append(time.perf_counter() - t)
        times.sort()
        print(f"  {model:13s} {v:5.2f} m/s {cond:11s} {difficulty:8s}: {times[0]:.3f} s / "
              f"{times[len(times) // 2]:.3f} s")
    print()


def one_case(tmp: Path, difficulty: str, model: str, speed: float, condition: str, seed: int,
             starts: int):
    """FIR fit VAFs and (haptics on) gray-box VAFs of one generated run, in percent."""
    from bikeopt.data import load_dataset
    from bikeopt.data.synthetic import single_run_settings, synthesize
    from bikeopt.data.synthsettings import SPREAD
    from bikeopt.estimation import FitSettings, NonparametricOutputs, fit
    from bikeopt.model import riders
    from bikeopt.nonparametric.identify import identify_run
    from bikeopt.thesis.conditions import lateral_problem, steering_problem

    lateral = model != "cocontraction"
    kind = "lateral" if lateral else "steering"
    settings = single_run_settings(model, speed, condition, difficulty=difficulty, seed=seed,
                                   spread=SPREAD[kind])
    folder = tmp / f"{difficulty}-{model}-{condition}-{speed:g}-{seed}"
    synthesize(settings, folder, overwrite=True)
    run = load_dataset(folder).runs[0]
    fir = identify_run(run)
    fir_vaf = {k: fir.fit_vaf[k] for k in ("delta", "phi", "psi")}
    if condition != "haptics-on" or fir.excluded:  # no gray-box fit of an excluded run
        return fir_vaf, {}
    if lateral:
        problem = lateral_problem(riders.vdrop(), "haptics-on", speed,
                                  data=NonparametricOutputs(dataset=str(folder)))
    else:
        problem = steering_problem(riders.cocontraction(), run.rider, speed,
                                   dataset=str(folder))
    result = fit(problem, FitSettings(starts=starts))
    return fir_vaf, dict(result.vaf)


def _mean(dicts) -> dict:
    """Mean of each key over the dicts that have it (NaN left out)."""
    keys = {k for d in dicts for k in d}
    out = {}
    for k in keys:
        values = [d[k] for d in dicts if k in d and d[k] == d[k]]
        if values:
            out[k] = sum(values) / len(values)
    return out


def _row(difficulty, model, cond, v, seed, fir, gray, seconds) -> str:
    def cell(d, k, width):
        return f"{d[k]:{width}.1f}" if k in d and d[k] == d[k] else f"{'-':>{width}s}"

    secs = f"{seconds:4.1f}" if seconds is not None else "    "
    return (f"{difficulty:17s} {model:13s} {cond:11s} {v:5.2f} {seed:>4s} | "
            f"{cell(fir, 'delta', 22)} {cell(fir, 'phi', 5)} {cell(fir, 'psi', 5)} | "
            f"{cell(gray, 'phi', 21)} {cell(gray, 'delta', 5)} {cell(gray, 'psi', 5)} | {secs}")


if __name__ == "__main__":
    main()
