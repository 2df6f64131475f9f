"""Honest gains for riders unlike the thesis's assumptions (issue 23): bias, coverage, width.

Each realization is one synthetic VDROP rider of the ``realistic`` difficulty
(:data:`bikeopt.data.synthsettings.DIFFICULTIES`): Table 3.4's gains (spread 0), delays and
neuromuscular filter drawn per rider (:data:`bikeopt.data.riderstructure.RANGES`), a low-pass
remnant (0.5 N m, 1 Hz corner) and the thesis difficulty's unmodelled upper body; one 60 s run,
haptics on with torque feedback, seeded. As a researcher with real riders would, three fits of
the measured signals (estimator ``oe-measured``):

``fixed``
    the gains only, at the thesis's delays and filter, bounds widened: what every thesis table
    assumes;
``determinable``
    ``problems/vdrop_structure_lateral.py`` with ``delays="determinable"`` (vestibular and
    visual delays and the filter free, proprioceptive and Golgi delays held within 20-40 ms);
``ranges``
    ``problems/vdrop_own_riders.py``: the same free delays, ``zeta`` free, ``omega_c`` held
    within 1.7-2.7 Hz and the proprioceptive and Golgi delays within 20-40 ms, the ranges
    carried into every interval by re-optimising over them, its noise model (a low-pass
    remnant whose corner is fitted; the other two take the remnant as white) and its residuals
    prewhitened per channel (``FitSettings(prewhiten=8)``; the other two are output error).

and, for the model checks' false-alarm rate, the fixed fit of a correctly specified rider
(``default`` difficulty: the thesis's structure, white remnant; the same seed). For every
reported quantity (gains, delays, filter, the normalized gains and filter combinations of
:mod:`bikeopt.estimation.estimable`) the table gives the median absolute error relative to the
truth, how often the interval holds the truth, the calibration ``sd of z = (truth - middle) /
(half-width / 1.96)`` over finite intervals (1 for honest intervals), and the median width
relative to ``|truth|``; and per fit how often the model checks reject it.

Rows are appended to ``OUT/rows.jsonl`` as realizations finish; a rerun continues (rows of
other code are set aside).

Run: python benchmarks/bench_realistic.py [--realizations 30] [--workers 2] [--starts 8]
     [--speeds 2.8,5.7] [--out results/realistic]
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from bikeopt.runtime import code_identity, single_blas_thread

single_blas_thread()

from bikeopt.problems import vdrop_own_riders, vdrop_structure_lateral  # noqa: E402
from realizations import run_realizations, stored_rows  # noqa: E402

from bikeopt.batch.outputs import unidentified  # noqa: E402
from bikeopt.data import synthetic  # noqa: E402
from bikeopt.data.loader import load_dataset  # noqa: E402
from bikeopt.data.synthsettings import single_run_settings  # noqa: E402
from bikeopt.data.truth import truth_gains, truth_structure  # noqa: E402
from bikeopt.estimation import FitSettings, fit  # noqa: E402

FITS = ("fixed", "determinable", "ranges")


def _truth_quantities(truth: dict) -> dict:
    """The estimable quantities' true values from the generating parameters."""
    k = 1.0 + truth["K_Tdelta"]
    out = {f"{g}/(1+K_Tdelta)": truth[g] / k
           for g in ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_psi")}
    out["omega_c^2(1+K_Tdelta)"] = truth["omega_c"] ** 2 * k
    out["zeta*omega_c"] = truth["zeta"] * truth["omega_c"]
    return out


def _summary(result) -> dict:
    checks = result.diagnostics.get("model_checks") or {}
    return {"estimate": result.estimates, "interval_95": result.interval_95,
            "converged": result.n_converged, "cost": result.cost, "vaf": result.vaf,
            "unidentified": unidentified(result),
            "quantities": {k: v for k, v in result.quantities.items()
                           if isinstance(v, dict) and v.get("kind") == "structure"},
            "model_check": {"rejected": checks.get("rejected"),
                            "p_values": {c: t.get("p_value") for c, t in
                                         (checks.get("cross_correlation") or {}).items()}},
            "held_check": next((u["details"]["held_check"] for u in result.uncertainty.values()
                                if "held_check" in u.get("details", {})), None),
            "noise": {k: (result.uncertainty.get("parametric") or {}).get("details", {}).get(k)
                      for k in ("remnant_std", "remnant_corner")},
            "seconds": result.diagnostics.get("wall_seconds"),
            "prewhitened": (result.diagnostics.get("prewhitening") or {}).get("applied")}


def _dataset(speed, seed, difficulty, tmp):
    settings = single_run_settings("vdrop", speed, seed=5000 + seed, difficulty=difficulty)
    folder = synthetic.synthesize(settings, Path(tmp) / difficulty, workers=1)
    dataset = load_dataset(folder)
    run = dataset.runs[0].run_id
    return str(folder), {**truth_gains(dataset, run), **truth_structure(dataset, run)}


def realization(case: str, seed: int, starts: int) -> list:
    """Generate one realistic rider (and one correctly specified), fit it three ways."""
    speed = float(case)
    settings = FitSettings(starts=starts, seed=seed, structure_starts=2)
    row = {"case": case, "seed": seed, "code": code_identity()}
    with tempfile.TemporaryDirectory() as tmp:
        folder, truth = _dataset(speed, seed, "realistic", tmp)
        truth.setdefault("omega_c", 2 * math.pi * 2.17)
        truth.setdefault("zeta", 1 / math.sqrt(2))
        row["truth"] = {**truth, **_truth_quantities(truth)}
        determinable = vdrop_structure_lateral.problem(
            speed=speed, dataset=folder, delays="determinable")
        fixed = determinable.with_changes(rider=replace(determinable.rider, structure=(),
                                                        held=()))
        ranges = vdrop_own_riders.problem(speed=speed, dataset=folder)
        # The problems' own settings: the thesis's white remnant and output error for the
        # first two, the fitted low-pass and prewhitening of problems/vdrop_own_riders.py for
        # the third.
        own = settings.with_changes(remnant=vdrop_own_riders.SETTINGS.remnant,
                                    prewhiten=vdrop_own_riders.SETTINGS.prewhiten)
        for name, problem, how in (("fixed", fixed, settings),
                                   ("determinable", determinable, settings),
                                   ("ranges", ranges, own)):
            try:
                row[name] = _summary(fit(problem, how))
            except Exception as exc:  # one failed fit is recorded; the others go on
                row[name] = {"error": f"{type(exc).__name__}: {exc}", "converged": 0}
        folder, truth_c = _dataset(speed, seed, "default", tmp)
        correct = vdrop_structure_lateral.problem(speed=speed, dataset=folder,
                                                  delays="determinable")
        correct = correct.with_changes(rider=replace(correct.rider, structure=(), held=()))
        row["correct"] = _summary(fit(correct, settings))
        row["correct_truth"] = truth_c
    return [row]


def _cell(rows, fit_name, name):
    """Error, coverage, calibration and width of one quantity in one fit over the rows."""
    err, covered, z, width, n = [], 0, [], [], 0
    for r in rows:
        f = r.get(fit_name) or {}
        if not f.get("converged") or name not in r["truth"]:
            continue
        q = f.get("quantities", {}).get(name)
        if q is not None:
            value, (lo, hi) = q["value"], q["interval"]
        elif name in f.get("estimate", {}):
            value, (lo, hi) = f["estimate"][name], f["interval_95"][name]
        else:
            continue
        lo = -math.inf if lo is None else lo
        hi = math.inf if hi is None else hi
        t = r["truth"][name]
        n += 1
        err.append(abs(value - t) / abs(t))
        covered += lo <= t <= hi
        width.append((hi - lo) / abs(t))
        if math.isfinite(lo) and math.isfinite(hi) and hi > lo:
            z.append((t - 0.5 * (lo + hi)) / (0.5 * (hi - lo) / 1.959964))
    if not n:
        return None
    return {"n": n, "median_abs_error": float(np.median(err)), "covered": covered,
            "z_sd": float(np.std(z, ddof=1)) if len(z) > 2 else float("nan"),
            "n_z": len(z), "median_width": float(np.median(width))}


QUANTITIES = ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_psi", "K_Tdelta",
              "tau_vestibular", "tau_visual", "omega_c", "zeta",
              "K_phidot/(1+K_Tdelta)", "K_deltadot/(1+K_Tdelta)", "K_phi/(1+K_Tdelta)",
              "K_delta/(1+K_Tdelta)", "K_psi/(1+K_Tdelta)", "omega_c^2(1+K_Tdelta)",
              "zeta*omega_c")


def table(rows, out=sys.stdout) -> None:
    """Print the benchmark's table per speed and fit."""
    for case in sorted({r["case"] for r in rows}, key=float):
        rs = [r for r in rows if r["case"] == case]
        print(f"\n{case} m/s: {len(rs)} realizations", file=out)
        for fit_name in FITS:
            ok = sum(bool((r.get(fit_name) or {}).get("converged")) for r in rs)
            rej = sum(bool(((r.get(fit_name) or {}).get("model_check") or {}).get("rejected"))
                      for r in rs)
            print(f"  {fit_name}: {ok} converged; model checks reject {rej} of {len(rs)}",
                  file=out)
            print(f"    {'quantity':<24}{'med |err|':>10}{'covered':>10}{'z sd (n)':>12}"
                  f"{'med width':>11}", file=out)
            for name in QUANTITIES:
                c = _cell(rs, fit_name, name)
                if c is None:
                    continue
                z = f"{c['z_sd']:.2f} ({c['n_z']})" if c["n_z"] > 2 else "-"
                print(f"    {name:<24}{100 * c['median_abs_error']:>9.1f}%"
                      f"{c['covered']:>6}/{c['n']:<3}{z:>12}"
                      f"{100 * c['median_width']:>10.0f}%", file=out)
        rej = sum(bool((r["correct"].get("model_check") or {}).get("rejected")) for r in rs)
        print(f"  correctly specified rider, fixed fit: model checks reject {rej} of {len(rs)}",
              file=out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realizations", type=int, default=30)
    ap.add_argument("--speeds", default="2.8,5.7")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--out", default="results/realistic")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "rows.jsonl"
    rows = stored_rows(path)
    done = {(r["case"], r["seed"]) for r in rows}
    todo = [(c, s) for s in range(args.realizations) for c in args.speeds.split(",")
            if (c, s) not in done]
    print(f"{len(done)} realizations stored, {len(todo)} to do on {args.workers} workers",
          flush=True)
    # By module name, so that spawned workers can import it.
    work = importlib.import_module(Path(__file__).stem).realization
    rows += run_realizations(work, todo, args.workers, path, (args.starts,))
    with open(out / "table.txt", "w") as fh:
        table(rows, fh)
    table(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
