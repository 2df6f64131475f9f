"""Recovery of sensory delays and the neuromuscular filter, and the cost of estimating them.

Each realization is one synthetic VDROP rider (spread 0: the thesis's Table 3.4 gains, with and
without torque feedback) whose
delays per modality and neuromuscular ``omega_c``, ``zeta`` are drawn
(``SynthSettings.structure = "drawn"``, ranges in :data:`bikeopt.data.riderstructure.RANGES`), at
one speed, haptics on, 60 s at 1 kHz, default noise, seeded. As a user would: the dataset is
written, ``problems/vdrop_structure_lateral.py`` builds the problem on it, and then

1. the identifiability analysis at the truth (HAC information of the problem's residuals there,
   delays on a 25 ms scale so that "determined" means a predicted sd of at most 2.5 ms,
   ``bikeopt.estimation.structural.DELAY_SCALE``) says which parameters the pulls determine;
2. the fit of everything (gains, four delays, filter; ``--starts`` gains-only starts, 2
   structural starts) gives estimates and 95 % intervals (noise-model covariance; bounds where
   the analysis at the estimate does not call a parameter determined): the check that what the
   analysis calls undetermined comes with a wide interval that covers the truth;
3. the fit a user makes after the analysis, ``delays="determinable"`` (the vestibular and
   visual delays and the filter free; the proprioceptive and Golgi delays held at 30 ms, the
   middle of the 20-40 ms range the problem file assumes and the riders are drawn from, and
   their range carried into the intervals, :mod:`bikeopt.estimation.held`; 4 structural
   starts): the recovery of the determined delays and the coverage of their intervals;
4. the gains-only fit of the same data at the thesis's structure is timed alongside.

Per case and parameter the table gives how often the analysis calls it determined, the bias and
spread of the estimates, how often a delay lands within 5 ms of the truth (``omega_c``: within
5 %), the coverage of the intervals, and their calibration, for both fits: the standard
deviation of ``z = (truth - middle) / (half-width / 1.96)`` over the intervals that are not the
parameter's bounds (1 for honest intervals; its 95 % range for ``n`` of them is about
``1 +- 1.96 / sqrt(2 (n - 1))``). Targets (issue 15): for every delay the
analysis determines in most realizations, within 5 ms in at least 90 % and coverage 90-98 %
(determinable fit); for the others an interval covering the truth in at least 90 % (full fit);
``omega_c`` within 5 % where determined, else covered; a full structural fit at most 10
gains-only fits (median ratio of wall times, same run).

Rows are appended to ``OUT/rows.jsonl`` as realizations finish: a rerun continues.

Run: python benchmarks/bench_structure.py [--realizations 30] [--workers 1] [--starts 8]
     [--cases vdrop-2.8,vdrop-5.7,vdrop-ntf-2.8,vdrop-ntf-5.7] [--out results/structure]
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from bikeopt.runtime import code_identity, single_blas_thread

single_blas_thread()

from realizations import run_realizations, stored_rows  # noqa: E402

from bikeopt.data import riderstructure, synthetic  # noqa: E402
from bikeopt.data.loader import load_dataset  # noqa: E402
from bikeopt.data.pulses import draw_pulses, pulse_train  # noqa: E402
from bikeopt.data.synthsettings import SENSOR_STD, single_run_settings  # noqa: E402
from bikeopt.data.truth import truth_gains, truth_structure  # noqa: E402
from bikeopt.estimation import FitRun, FitSettings, GivenRuns, fit  # noqa: E402
from bikeopt.estimation.assess import assess  # noqa: E402
from bikeopt.estimation.problemfile import load_problem_file  # noqa: E402
from bikeopt.model.structure import DELAY_BOUNDS, NEUROMUSCULAR_BOUNDS  # noqa: E402
from bikeopt.thesis.published import lateral_gains  # noqa: E402

CASES = {"vdrop-2.8": ("haptics-on", 2.8), "vdrop-5.7": ("haptics-on", 5.7),
         "vdrop-ntf-2.8": ("no-torque-feedback", 2.8), "vdrop-ntf-5.7": ("no-torque-feedback", 5.7)}
"""Case -> (model condition, speed). Without torque feedback the generator has no riders (its
tables are the thesis's with ``T_delta`` feedback): those runs are simulated here with the
generator's default noise (white remnant of ``remnant_std`` on the 5 ms grid; the sensor noise
of ``SENSOR_STD``, white at 1 kHz, so ``std / sqrt(5)`` on the 5 ms grid after resampling)."""
PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "vdrop_structure_lateral.py"


def _generated(condition, speed, seed, tmp):
    """The problem on a generated dataset (haptics on) or on simulated runs, and the truth."""
    factory = load_problem_file(PROBLEM)
    settings = single_run_settings("vdrop", speed, seed=3000 + seed, structure="drawn")
    if condition == "haptics-on":
        folder = synthetic.synthesize(settings, Path(tmp) / "data", workers=1)
        dataset = load_dataset(folder)
        run = dataset.runs[0].run_id
        truth = {**truth_gains(dataset, run), **truth_structure(dataset, run)}
        return factory.factory(condition=condition, speed=speed, dataset=str(folder),
                               rider="rider01"), truth
    problem = factory.factory(condition=condition, speed=speed)
    rng = np.random.default_rng(np.random.SeedSequence(3000 + seed))
    gains = {**lateral_gains("3.4", condition, speed), "K_Tdelta": 0.0}
    for _ in range(100):  # as the generator does: a rider whose loop is stable
        rider, nm, drawn = riderstructure.draw(rng, problem.rider)
        loop = replace(problem, rider=replace(rider, structure=()), neuromuscular=nm).loop()
        if loop.spectral_radius(gains) < settings.max_spectral_radius:
            break
    n = int(round(settings.duration / problem.dt))
    w = pulse_train(draw_pulses(rng, settings.pulses, settings.duration), settings.pulses, n,
                    problem.dt)
    sim = loop.simulate(w, gains, remnant=settings.remnant_std * rng.standard_normal(n))
    sensor = SENSOR_STD["lateral"]
    targets = {c: sim[c] + sensor[c] / np.sqrt(5.0) * rng.standard_normal(n)
               for c in ("phi", "delta", "psi", "T_delta")}
    data = GivenRuns((FitRun(f"seed{seed}", w, targets),), f"simulated rider {seed}", "measured")
    truth = {**{g: gains[g] for g in problem.rider.free_gains}, **drawn}
    return problem.with_changes(data=data), truth


def _summary(result) -> dict:
    return {"estimate": result.estimates, "interval_95": result.interval_95,
            "method": result.interval_method, "converged": result.n_converged,
            "cost": result.cost,
            "determined_at_estimate": result.diagnostics.get("identifiability", {}).get(
                "determined")}


def realization(case: str, seed: int, starts: int) -> list:
    """Generate, analyse and fit one realization (the module docstring's steps 1-4)."""
    condition, speed = CASES[case]
    with tempfile.TemporaryDirectory() as tmp:
        problem, truth = _generated(condition, speed, seed, tmp)
        products = problem.data.prepare() if hasattr(problem.data, "dataset") else None
        cost, _ = problem.build(products)
        theta = np.array([truth[n] for n in cost.free])
        analysis = assess(cost, theta, noise="hac", scale=cost.scales(theta))
        predicted = {n: float(v) for n, v in analysis.std.items()}
        t0 = time.perf_counter()
        full = fit(problem, FitSettings(starts=starts, seed=seed, structure_starts=2),
                   products=products)
        structural = time.perf_counter() - t0
        # The rider model of the determinable problem: delays freed, held and their ranges.
        chosen = problem.with_changes(rider=load_problem_file(PROBLEM).factory(
            condition=condition, speed=speed, delays="determinable").rider)
        determinable = fit(chosen, FitSettings(starts=starts, seed=seed, structure_starts=4),
                           products=products)
        gains_only = problem.with_changes(rider=replace(problem.rider, structure=()))
        t0 = time.perf_counter()
        plain = fit(gains_only, FitSettings(starts=starts, seed=seed, structure_starts=2),
                    products=products)
        plain_seconds = time.perf_counter() - t0
        if products is not None:
            shutil.rmtree(products.fir, ignore_errors=True)
    return [{"case": case, "seed": seed, "code": code_identity(),
             "truth": {n: truth[n] for n in cost.free},
             "determined": list(analysis.determined), "predicted_std": predicted,
             **_summary(full), "determinable": _summary(determinable),
             "seconds": structural, "gains_only_seconds": plain_seconds,
             "gains_only_estimate": plain.estimates}]


def _cells(rs, name, fit=None):
    """Bias, spread, within and covered of one parameter over the rows (``fit``: a sub-fit)."""
    pairs = [(r["truth"], r[fit] if fit else r) for r in rs]
    pairs = [(t, f) for t, f in pairs if f["converged"] > 0 and name in f["estimate"]]
    if not pairs:
        return None
    truth = np.array([t[name] for t, _ in pairs])
    est = np.array([f["estimate"][name] for _, f in pairs])
    lo, hi = np.array([f["interval_95"][name] for _, f in pairs], dtype=float).T
    err = est - truth
    within = (int(np.sum(np.abs(err) <= 0.005)) if name.startswith("tau_") else
              int(np.sum(np.abs(err) <= 0.05 * np.abs(truth))) if name == "omega_c" else None)
    # Calibration: the truth's distance from the interval's middle in units of its half-width
    # / 1.96, over the intervals that are not a parameter's bounds; sd 1 for honest intervals.
    narrow = np.isfinite(lo) & np.isfinite(hi) & ((hi - lo) < 0.5 * _bound_width(name))
    a, b = lo[narrow], hi[narrow]
    z = (truth[narrow] - 0.5 * (a + b)) / (0.5 * (b - a) / 1.959964)
    return {"n": len(pairs), "bias": float(err.mean()), "spread": float(err.std(ddof=1)),
            "within": within, "covered": int(np.sum((lo <= truth) & (truth <= hi))),
            "z_sd": float(z.std(ddof=1)) if z.size > 2 else float("nan"), "n_z": int(z.size)}


def _bound_width(name):
    """Width of the bounds a structural parameter's interval is set to where it is not
    determined (the problem file's defaults); 0 for a gain: the calibration is of the
    structure."""
    lo, hi = (DELAY_BOUNDS if name.startswith("tau_")
              else NEUROMUSCULAR_BOUNDS.get(name, (0.0, 0.0)))
    return hi - lo


def _format(c, name):
    if c is None:
        return " " * 46
    scale, unit = (1000.0, "ms") if name.startswith("tau_") else (1.0, "")
    within = f"{c['within']:>5}/{c['n']:<3}" if c["within"] is not None else " " * 9
    z = f"{c['z_sd']:>6.2f} ({c['n_z']:>2})" if c["n_z"] > 2 else " " * 12
    return (f"{scale * c['bias']:>8.3g}{unit:<2}{scale * c['spread']:>7.3g}{unit:<2}{within}"
            f"{c['covered']:>4}/{c['n']:<3}{z}")


def table(rows: list, out=sys.stdout) -> list:
    """Print the recovery table; returns the target failures."""
    failures = []
    for case in sorted({r["case"] for r in rows}):
        rs = [r for r in rows if r["case"] == case]
        n = len(rs)
        ok = sum(r["converged"] > 0 for r in rs)
        ok_d = sum(r["determinable"]["converged"] > 0 for r in rs)
        print(f"\n{case}: {n} realizations; converged fits: all free {ok}, "
              f"determinable {ok_d}", file=out)
        print(f"  {'':<20}{'':>13}{'':>10}{'-- all free ' + '-' * 34:>46}"
              f"{'-- determinable ' + '-' * 30:>46}", file=out)
        print(f"  {'parameter':<20}{'determined':>13}{'pred. sd':>10}"
              + f"{'bias':>10}{'spread':>9}{'within':>9}{'covered':>8}{'z sd (n)':>12}" * 2,
              file=out)
        for name in rs[0]["truth"]:
            det = sum(name in r["determined"] for r in rs)
            pred = np.median([r["predicted_std"][name] for r in rs])
            scale, unit = (1000.0, "ms") if name.startswith("tau_") else (1.0, "")
            full, chosen = _cells(rs, name), _cells(rs, name, "determinable")
            print(f"  {name:<20}{det:>8}/{n:<4}{scale * pred:>8.3g}{unit:<2}"
                  f"{_format(full, name)}{_format(chosen, name)}", file=out)
            if not (name.startswith("tau_") or name == "omega_c"):
                continue
            if det >= 0.5 * n and name.startswith("tau_"):
                c = chosen or full
                if c["within"] < 0.9 * c["n"]:
                    failures.append(f"{case} {name}: within 5 ms in {c['within']}/{c['n']}")
                if not 0.9 * c["n"] <= c["covered"] <= 0.98 * c["n"]:
                    failures.append(f"{case} {name}: covered {c['covered']}/{c['n']}")
            elif det >= 0.5 * n:
                if full["within"] < 0.9 * full["n"]:
                    failures.append(f"{case} omega_c: within 5 % in {full['within']}/{full['n']}")
            elif full["covered"] < 0.9 * full["n"]:
                failures.append(f"{case} {name} (not determined): interval covers the truth "
                                f"in {full['covered']}/{full['n']}")
    ratio = np.median([r["seconds"] / r["gains_only_seconds"] for r in rows])
    print(f"\nstructural fit (all free) / gains-only fit, same data and run: median {ratio:.2f} "
          "(target <= 10)", file=out)
    if ratio > 10:
        failures.append(f"structural fit costs {ratio:.1f} gains-only fits")
    return failures


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realizations", type=int, default=30)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--out", default="results/structure")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "rows.jsonl"
    rows = stored_rows(path)
    done = {(r["case"], r["seed"]) for r in rows}
    todo = [(c, s) for s in range(args.realizations) for c in args.cases.split(",")
            if (c, s) not in done]
    print(f"{len(done)} realizations stored, {len(todo)} to do on {args.workers} workers; "
          f"load average {os.getloadavg()[0]:.2f}", flush=True)
    # The pool hides the parent's __main__ from its workers: they import this file by name.
    work = importlib.import_module(Path(__file__).stem).realization
    rows += run_realizations(work, todo, args.workers, path, (args.starts,))
    mine = rows  # every case stored with this code: a run of some cases keeps the others' rows
    failures = table(mine)
    text_out = out / "table.txt"
    with open(text_out, "w") as fh:
        table(mine, fh)
        print("\ntargets met" if not failures else "\ntargets missed:\n  "
              + "\n  ".join(failures), file=fh)
    print("targets met" if not failures else "targets missed:\n  " + "\n  ".join(failures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
