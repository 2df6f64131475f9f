"""What steering pulses can identify of the cocontraction model (issue 13 item 6).

Every number of docs/identifiability.md comes from one of these parts, on the built-in
steering dataset (``default:steering``: 14 synthetic cocontraction riders, 4 speeds, remnant
1 N m, sensor noise, truth known):

- ``noisefree``: the case of tests/test_identifiability.py (Table 4.1's mean gains, noise-free
  pulses, white noise levels given): the weakest direction at each speed, a refit from 20
  N m/rad along it, and fits of the noise-free outputs with and without the effort term.
- ``info``: at the generating gains of all 56 rider/speed runs, the information of the measured
  signals (``oe-measured``), white (residual RMS) and HAC (the residuals at the truth are the
  noise realization): the weakest direction, correlations, predicted standard deviations of
  K_delta, K_int_delta, S = K_delta + K_int_delta and D = K_deltadot + K_int_deltadot - T1
  K_delta. Also the noise-free case of tests/test_identifiability.py.
- ``recovery``: the fits in ``--fits`` folders (``bikeopt run`` output; any estimators): errors
  against the truth, and the Markdown section of :mod:`bikeopt.thesis.identifiability_section`.
- ``wide``: the thesis estimator with the stiffness and damping bounds widened to [-300, 500]
  and [-50, 200] at one speed (``--speed``): where its effort term takes the estimate.
- ``mc``: a Monte Carlo at one rider and speed: ``--realizations`` remnant and sensor noise
  draws on the 5 ms grid, each refitted (output error, from the truth); observed spread against
  the HAC and white predictions.
- ``profile``: one ``oe-measured`` fit's profiles of K_delta and K_int_delta calibrated to the
  HAC covariance, with the other gain along each profile, and the eigen-direction chart
  (``--figure``).

Run: python benchmarks/bench_identifiability.py [--parts noisefree,info,recovery,wide,mc,profile]
[--fits DIR ...] [--rider rider03] [--speed 3.68] [--realizations 200]
[--figure results/identifiability/cocontraction_profiles.png]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from bikeopt.data.default import default_dataset_path
from bikeopt.data.loader import load_dataset
from bikeopt.data.truth import truth_gains
from bikeopt.estimation import FitSettings, fit
from bikeopt.estimation.assess import assess, profile_curves
from bikeopt.estimation.combinations import combination
from bikeopt.estimation.cost import FitRun, GrayBoxCost
from bikeopt.estimation.identifiability import best_combination
from bikeopt.estimation.multistart import bounds, run_start
from bikeopt.estimation.result import FitResult
from bikeopt.model.riders import cocontraction
from bikeopt.portable import portable_path
from bikeopt.thesis.conditions import steering_problem
from bikeopt.thesis.identifiability_section import (
    STIFFNESS,
    damping,
    identifiability_section,
    lag,
)

SPEEDS = (2.68, 3.68, 4.49, 5.63)
RIDERS = [f"rider{i:02d}" for i in range(1, 15)]
WIDE = {"K_deltadot": (-50.0, 200.0), "K_delta": (-300.0, 500.0),
        "K_int_deltadot": (-50.0, 200.0), "K_int_delta": (-300.0, 500.0)}


def q(values, digits=3):
    v = np.asarray([x for x in values if np.isfinite(x)])
    return (f"median {np.median(v):.{digits}g}, range [{v.min():.{digits}g}, "
            f"{v.max():.{digits}g}]") if v.size else "-"


def measured(rider, speed):
    path = str(default_dataset_path("steering"))
    problem = steering_problem(cocontraction(), rider, speed, dataset=path)
    return problem.with_estimator("oe-measured"), path


def info_part():
    print("== info: the 56 runs at their generating gains (oe-measured residuals) ==")
    ds = load_dataset(default_dataset_path("steering"))
    rows = []
    products = None
    for rider in RIDERS:
        for v in SPEEDS:
            problem, _ = measured(rider, v)
            products = products or problem.data.prepare()
            cost, info = problem.build(products)
            truth = truth_gains(ds, info["runs"][0])
            theta = np.array([truth[g] for g in cost.free])
            row = {"v": v}
            for form in ("white", "hac"):
                r = assess(cost, theta, form)
                n = r.names
                i = {g: n.index(g) for g in n}
                v0 = r.eigenvectors[:, 0]
                d = v0 * theta
                S = combination(n, theta, r.information, STIFFNESS)
                D = combination(n, theta, r.information, damping(problem))
                B = best_combination(r, ["K_delta", "K_int_delta"])
                row[form] = {
                    "share": v0[i["K_delta"]] ** 2 + v0[i["K_int_delta"]] ** 2
                    + v0[i["K_deltadot"]] ** 2,
                    "r_id": d[i["K_int_delta"]] / d[i["K_delta"]],
                    "r_dd": d[i["K_deltadot"]] / d[i["K_delta"]],
                    "r_idd": d[i["K_int_deltadot"]] / d[i["K_delta"]],
                    "corr": r.correlation[i["K_delta"], i["K_int_delta"]],
                    "corr_dd_id": r.correlation[i["K_deltadot"], i["K_int_delta"]],
                    "corr_d_idd": r.correlation[i["K_delta"], i["K_int_deltadot"]],
                    "sd_Kd": r.std["K_delta"], "sd_Kid": r.std["K_int_delta"],
                    "rel_Kd": r.relative_std["K_delta"], "rel_Kid": r.relative_std["K_int_delta"],
                    "sd_S": S.std, "rel_S": S.relative_std, "sd_D": D.std,
                    "rel_D": D.relative_std,
                    "best": dict(B.coefficients)["K_int_delta"] / dict(B.coefficients)["K_delta"],
                    "rel_best": B.relative_std, "n_eff": r.noise.get("n_effective", np.nan),
                    "determined": set(r.determined)}
            rows.append(row)
    print(f"T1 = tau_delta + 2 zeta / omega_c = {lag(problem):.4f} s")
    for form in ("white", "hac"):
        print(f"-- {form} --")
        for key in ("share", "r_id", "r_dd", "r_idd", "corr", "corr_dd_id", "corr_d_idd",
                    "sd_Kd", "sd_Kid", "rel_Kd", "rel_Kid", "sd_S", "rel_S", "sd_D", "rel_D",
                    "best", "rel_best", "n_eff"):
            print(f"  {key:10s} {q([r[form][key] for r in rows])}")
        for g in ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_Tdelta", "K_int_deltadot",
                  "K_int_delta"):
            print(f"  determined {g:15s} {sum(g in r[form]['determined'] for r in rows)} of 56")
        print(f"  S within 10 %: {sum(r[form]['rel_S'] <= 0.1 for r in rows)} of 56, D: "
              f"{sum(r[form]['rel_D'] <= 0.1 for r in rows)} of 56")
        for v in SPEEDS:
            sel = [r[form] for r in rows if r["v"] == v]
            print(f"  {v:4.2f} m/s: sd K_delta {np.median([s['sd_Kd'] for s in sel]):.1f}, "
                  f"K_int_delta {np.median([s['sd_Kid'] for s in sel]):.1f}, S "
                  f"{np.median([s['sd_S'] for s in sel]):.2f} (rel "
                  f"{np.median([s['rel_S'] for s in sel]):.3f}), corr "
                  f"{np.median([s['corr'] for s in sel]):.3f}")


def steering_run(speed, seconds=60.0):
    """Noise-free steering pulses (5 N m, 0.2 s, alternating, every 4.3 s) at Table 4.1's mean
    gains: the case of tests/test_identifiability.py."""
    from bikeopt.loop.closedloop import ClosedLoop
    from bikeopt.model import bicycle
    from bikeopt.thesis.published import table_4_1

    loop = ClosedLoop(bicycle.plant("steering"), speed, cocontraction())
    mean = table_4_1(speed, "mean")
    truth = np.array([mean[g] for g in loop.rider.free_gains])
    n = int(round(seconds / 0.005))
    t = 0.005 * np.arange(n)
    w = np.zeros(n)
    for k, t0 in enumerate(np.arange(2.0, seconds - 3.0, 4.3)):
        w[(t >= t0) & (t < t0 + 0.2)] = 5.0 if k % 2 == 0 else -5.0
    sim = loop.simulate(w, truth)
    return loop, FitRun("steering", w, {c: sim[c].copy() for c in ("delta", "phi",
                                                                   "T_delta")}), truth


def noisefree_part(starts):
    from bikeopt.estimation import GivenRuns
    from bikeopt.thesis.conditions import STEERING_COST

    print("== noisefree: Table 4.1 mean gains, noise-free pulses, white sd delta 3e-3, "
          "phi 2e-3 ==")
    for v in SPEEDS:
        loop, run, truth = steering_run(v)
        names = loop.rider.free_gains
        fit_terms = tuple(t for t in STEERING_COST if t.kind == "fit")
        cost = GrayBoxCost(loop, [run], fit_terms, names)
        r = assess(cost, truth, "white", sigma={"delta": 3e-3, "phi": 2e-3})
        i = {g: names.index(g) for g in names}
        v0 = r.eigenvectors[:, 0]
        d = v0 * truth
        share = v0[i["K_delta"]] ** 2 + v0[i["K_int_delta"]] ** 2 + v0[i["K_deltadot"]] ** 2
        lower, upper = bounds(cost)
        rec = run_start(cost, 0, truth + 20.0 * d / d[i["K_delta"]], lower, upper)
        back = np.max(np.abs(np.array(rec.x) / truth - 1))
        print(f"{v:4.2f} m/s: share {share:.3f}, dK_int_delta/dK_delta "
              f"{d[i['K_int_delta']] / d[i['K_delta']]:.3f}, dK_deltadot/dK_delta "
              f"{d[i['K_deltadot']] / d[i['K_delta']]:.3f}, dK_int_deltadot/dK_delta "
              f"{d[i['K_int_deltadot']] / d[i['K_delta']]:.3f}, corr "
              f"{r.correlation[i['K_delta'], i['K_int_delta']]:.3f}, rel sd K_delta "
              f"{r.relative_std['K_delta']:.4f}, S "
              f"{combination(names, truth, r.information, STIFFNESS).relative_std:.4f}; "
              f"refit from +20 along it: {rec.status}, max rel error {back:.1e}")
        base = steering_problem(cocontraction(), "rider01", v)
        for est, terms in (("oe", fit_terms), ("thesis", STEERING_COST)):
            problem = base.with_changes(data=GivenRuns((run,), "noise-free pulses"),
                                        cost=terms)
            e = fit(problem, FitSettings(starts=starts, seed=0)).estimates
            worst = max(abs(e[g] / truth[i[g]] - 1) for g in names)
            print(f"    {est:6s} fit (largest relative error {worst:.1e}): K_delta "
                  f"{e['K_delta']:7.2f} ({truth[i['K_delta']]:.2f}), "
                  f"K_int_delta {e['K_int_delta']:7.2f} ({truth[i['K_int_delta']]:.2f}), S "
                  f"{e['K_delta'] + e['K_int_delta']:7.2f} "
                  f"({truth[i['K_delta']] + truth[i['K_int_delta']]:.2f}), K_deltadot "
                  f"{e['K_deltadot']:6.2f} ({truth[i['K_deltadot']]:.2f})")


def load_fits(folders):
    from bikeopt.thesis.reproduction import truth_of

    fits = []
    for folder in folders:
        for f in sorted(Path(folder).glob("*.json")):
            if f.name.endswith(".failed.json"):
                continue
            r = FitResult.load(f)
            if r.problem.model == "cocontraction":
                fits.append(r)
    return fits, [truth_of(r) for r in fits]


def recovery_part(folders):
    print("== recovery: fits in", ", ".join(portable_path(f) for f in folders), "==")
    fits, truths = load_fits(folders)
    t0 = time.perf_counter()
    lines = identifiability_section(fits, truths)
    print("\n".join(lines))
    print(f"({len(fits)} fits, section in {time.perf_counter() - t0:.1f} s)")
    by = {}
    for r, t in zip(fits, truths, strict=True):
        if not (r.succeeded and t):
            continue
        e = r.estimates
        rel = {g: abs(e[g] - t[g]) / abs(t[g]) for g in e}
        s_est, s_tru = e["K_delta"] + e["K_int_delta"], t["K_delta"] + t["K_int_delta"]
        rel["S"] = abs(s_est - s_tru) / s_tru
        by.setdefault(r.problem.estimator, []).append(rel)
    for est, rels in sorted(by.items()):
        print(f"{est}: median relative error " + ", ".join(
            f"{g} {100 * np.median([x[g] for x in rels]):.0f} %" for g in rels[0]))


def wide_part(speed, starts):
    print(f"== wide: thesis estimator at {speed} m/s, bounds widened to {WIDE} ==")
    ds = load_dataset(default_dataset_path("steering"))
    path = str(default_dataset_path("steering"))
    model = cocontraction()
    wide = replace(model, bounds=tuple((n, *WIDE.get(n, (lo, hi))) for n, lo, hi in
                                       model.bounds))
    rows = []
    for rider in RIDERS:
        for label, m in (("default", model), ("wide", wide)):
            problem = steering_problem(m, rider, speed, dataset=path)
            r = fit(problem, FitSettings(starts=starts, seed=0))
            t = truth_gains(ds, r.diagnostics["data"]["runs"][0])
            e = r.estimates
            rows.append((rider, label, e, t))
            print(f"{rider} {label:7s} K_delta {e['K_delta']:8.1f} ({t['K_delta']:6.1f})  "
                  f"K_int_delta {e['K_int_delta']:8.1f} ({t['K_int_delta']:6.1f})  S "
                  f"{e['K_delta'] + e['K_int_delta']:7.1f} ({t['K_delta'] + t['K_int_delta']:6.1f})"
                  f"  K_deltadot {e['K_deltadot']:6.2f} ({t['K_deltadot']:5.2f})")
    for label in ("default", "wide"):
        sel = [(e, t) for _, lab, e, t in rows if lab == label]
        ratio = [(e["K_int_delta"] - t["K_int_delta"]) / (e["K_delta"] - t["K_delta"])
                 for e, t in sel]
        s_err = [abs(e["K_delta"] + e["K_int_delta"] - t["K_delta"] - t["K_int_delta"])
                 / (t["K_delta"] + t["K_int_delta"]) for e, t in sel]
        kd_err = [abs(e["K_delta"] - t["K_delta"]) / t["K_delta"] for e, t in sel]
        print(f"{label}: error ratio dK_int_delta/dK_delta {q(ratio)}; |S error| {q(s_err)}; "
              f"|K_delta error| {q(kd_err)}")


def mc_part(rider, speed, n_real, seed=7):
    print(f"== mc: {rider} at {speed} m/s, {n_real} realizations ==")
    ds = load_dataset(default_dataset_path("steering"))
    problem, _ = measured(rider, speed)
    cost0, info = problem.build()
    truth_d = truth_gains(ds, info["runs"][0])
    truth = np.array([truth_d[g] for g in cost0.free])
    loop, w = cost0.loop, cost0.runs[0].w
    settings = ds.truth["generator"]["settings"]
    remnant = settings["remnant_std"]
    # White 1 kHz sensor noise after the anti-alias resampling to 200 Hz keeps ~1/5 of its
    # variance (pass band 100 of 500 Hz).
    sensor = {c: settings["sensor_std"][c] / np.sqrt(5.0) for c in ("delta", "phi")}
    terms = tuple(t for t in cost0.terms if t.kind == "fit")
    names = cost0.free
    rng = np.random.default_rng(seed)
    est, hac_sd, white_sd = [], [], []
    combos = {"S": STIFFNESS, "D": damping(problem)}
    t0 = time.perf_counter()
    for k in range(n_real):
        sim = loop.simulate(w, truth, remnant=remnant * rng.standard_normal(w.size))
        targets = {c: sim[c] + sensor[c] * rng.standard_normal(w.size) for c in sensor}
        cost = GrayBoxCost(loop, [FitRun(f"mc{k}", w, targets)], terms, names)
        lower, upper = bounds(cost)
        rec = run_start(cost, 0, truth, lower, upper)
        if rec.status != "converged":
            print(f"  realization {k}: {rec.status}")
            continue
        x = np.array(rec.x)
        est.append(x)
        for form, out in (("hac", hac_sd), ("white", white_sd)):
            r = assess(cost, x, form)
            row = [r.std[g] for g in names]
            row += [combination(names, x, r.information, c).std for c in combos.values()]
            out.append(row)
    est = np.array(est)
    vals = np.column_stack([est] + [est @ np.array([c.get(g, 0.0) for g in names])
                                    for c in combos.values()])
    obs = vals.std(axis=0, ddof=1)
    hac, white = np.median(hac_sd, axis=0), np.median(white_sd, axis=0)
    print(f"  {len(est)} converged in {time.perf_counter() - t0:.0f} s")
    for j, g in enumerate(list(names) + list(combos)):
        tv = truth @ np.array([combos[g].get(h, 0.0) for h in names]) if g in combos else \
            truth[j]
        print(f"  {g:15s} truth {tv:8.2f}  mean {vals[:, j].mean():8.2f}  observed sd "
              f"{obs[j]:7.3f}  HAC/obs {hac[j] / obs[j]:5.2f}  white/obs {white[j] / obs[j]:5.2f}")
    i, j = names.index("K_delta"), names.index("K_int_delta")
    print(f"  observed corr(K_delta, K_int_delta) {np.corrcoef(est[:, i], est[:, j])[0, 1]:.3f}")


def profile_part(rider, speed, figure):
    print(f"== profile: oe-measured fit of {rider} at {speed} m/s ==")
    from bikeopt.plots import save
    from bikeopt.plots.identifiability import identifiability_figure

    ds = load_dataset(default_dataset_path("steering"))
    problem, _ = measured(rider, speed)
    r = fit(problem, FitSettings(starts=8, seed=0))
    cost, info = problem.build()
    truth = truth_gains(ds, info["runs"][0])
    theta = np.array([r.estimates[g] for g in cost.free])
    res = assess(cost, theta, "hac")
    print("\n".join(res.lines()))
    S = combination(cost.free, theta, res.information, STIFFNESS)
    print(f"S = {S.value:.2f} +- {S.std:.2f}, 95 % [{S.lower:.2f}, {S.upper:.2f}] (truth "
          f"{truth['K_delta'] + truth['K_int_delta']:.2f})")
    lower, upper = bounds(cost)
    t0 = time.perf_counter()
    curves = profile_curves(cost, theta, res, gains=["K_delta", "K_int_delta"], lower=lower,
                            upper=upper, max_steps=16)
    for c in curves:
        j = {"K_delta": "K_int_delta", "K_int_delta": "K_delta"}[c.gain]
        k = list(cost.free).index(j)
        ok = np.isfinite(c.rise)
        slope = np.polyfit(c.values[ok], c.thetas[ok, k], 1)[0]
        print(f"{c.gain}: estimate {c.estimate:.2f}, profile [{c.lower:.2f}, {c.upper:.2f}], "
              f"Wald [{c.wald[0]:.2f}, {c.wald[1]:.2f}], truth {truth[c.gain]:.2f}; along it "
              f"d{j}/d{c.gain} = {slope:.3f}; {len(c.failures)} failures")
    print(f"profiles in {time.perf_counter() - t0:.0f} s")
    save(identifiability_figure(res, curves, title=f"cocontraction, {rider}, {speed} m/s, "
                                "oe-measured, HAC", paths=(("K_delta", "K_int_delta"),
                                                           ("K_int_delta", "K_delta"))), figure)
    print(f"wrote {figure}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", default="noisefree,info,recovery,wide,mc,profile")
    ap.add_argument("--fits", nargs="*", default=["results/reproduction/cocontraction_steering"
                                                  "/fits"])
    ap.add_argument("--rider", default="rider03")
    ap.add_argument("--speed", type=float, default=3.68)
    ap.add_argument("--realizations", type=int, default=200)
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--figure", default="results/identifiability/cocontraction_profiles.png")
    args = ap.parse_args()
    parts = args.parts.split(",")
    if "noisefree" in parts:
        noisefree_part(args.starts)
    if "info" in parts:
        info_part()
    if "recovery" in parts:
        recovery_part(args.fits)
    if "wide" in parts:
        wide_part(args.speed, args.starts)
    if "mc" in parts:
        mc_part(args.rider, args.speed, args.realizations)
    if "profile" in parts:
        profile_part(args.rider, args.speed, args.figure)


if __name__ == "__main__":
    main()
