"""HAC sandwich: cost of the long-run covariance, and coverage on a closed loop with remnant.

Part 1 times :func:`bikeopt.estimation.longrun.select_bandwidth` and
:func:`~bikeopt.estimation.longrun.long_run_covariance` (FFT, and the direct lag sum for
comparison) on AR(1) scores (rho 0.99, p = 6) of 12,000 and 100,000 samples.

Part 2 is the Monte Carlo of tests/test_robust.py for every kernel and bandwidth rule: the
regression ``y = b0 + b1 x + e`` with ``x`` and ``e`` AR(1) (rho 0.95), N = 4000, 300
realizations per seed, coverage of the 95 % intervals; and the simulated fixed-b critical values
against Kiefer & Vogelsang (2005, Table 1, Bartlett).

Part 3 is issue 13's situation: the zero-delay rider (Table 3.2 gains, 2.8 m/s, haptics on)
driven by lateral pulls (thesis-like, every 4 s) and a white remnant on the neural command; the
fit targets are the outputs with that remnant, so the residuals at the truth are the loop's
coloured response to the remnant. Each realization draws a new remnant, refits from the truth
(the question is the spread, not the search) and forms the white covariance
``2 V_N / (m - p) H^-1``, the thesis one ``V_N H^-1`` and the HAC sandwich (QS, Andrews
bandwidth) from ``GrayBoxCost.jacobian``'s scores. Reported per gain: observed standard
deviation of the estimates, each predicted one over it (mean over realizations) and the
coverage of the 95 % intervals (for the sandwich also with its fixed-b critical value).

Part 4 profiles every gain of one such fit (:func:`bikeopt.estimation.profile
.profile_intervals`, calibrated to the sandwich with its fixed-b critical value) and prints
each interval against the Wald one, with the time taken.

Run: python benchmarks/bench_hac.py [--realizations 200] [--seconds 60] [--remnant 2.0]
[--skip-timing] [--skip-ar1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.signal import lfilter

from bikeopt.estimation.cost import CostTerm, FitRun, GrayBoxCost
from bikeopt.estimation.longrun import long_run_covariance, select_bandwidth
from bikeopt.estimation.multistart import bounds, run_start
from bikeopt.estimation.profile import profile_intervals
from bikeopt.estimation.robust import fixed_b_critical_value, hac_covariance, scores_from_stacked
from bikeopt.estimation.uncertainty import covariances
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders

TRUTH = np.array([-77.17, 2.26, -164.88, 32.75, -63.22, 3.51])  # Table 3.2, 2.8 m/s


def timing():
    rng = np.random.default_rng(0)
    for n in (12_000, 100_000):
        g = lfilter([1.0], [1.0, -0.99], rng.normal(size=(n, 6)), axis=0)
        for kern in ("bartlett", "qs"):
            t0 = time.perf_counter()
            s = select_bandwidth(g, kern)
            t1 = time.perf_counter()
            long_run_covariance(g, kern, s, method="fft")
            t2 = time.perf_counter()
            print(f"N {n:6d} {kern:8s} bandwidth {s:7.1f}  rule {1e3 * (t1 - t0):6.1f} ms  "
                  f"FFT sum {1e3 * (t2 - t1):6.1f} ms")
        t0 = time.perf_counter()
        long_run_covariance(g, "bartlett", 500.0, method="direct")
        t1 = time.perf_counter()
        long_run_covariance(g, "bartlett", 500.0, method="fft")
        t2 = time.perf_counter()
        print(f"N {n:6d} bartlett S = 500: direct {1e3 * (t1 - t0):6.1f} ms, FFT "
              f"{1e3 * (t2 - t1):6.1f} ms")


def ar1_coverage(seeds=(0, 1, 2), n=4000, reps=300, rho=0.95):
    configs = [("bartlett", "andrews"), ("parzen", "andrews"), ("qs", "andrews"),
               ("bartlett", "newey-west"), ("qs", "newey-west")]
    truth = np.array([1.0, 2.0])
    print("coverage of b0, b1 (95 %), AR(1) rho 0.95 regressor and errors, N 4000, 300 reps")
    for seed in seeds:
        rng = np.random.default_rng(seed)
        hits = {c: np.zeros(2) for c in ["white", *configs]}
        bws = {c: [] for c in configs}
        for _ in range(reps):
            X = np.column_stack([np.ones(n), lfilter([1.0], [1.0, -rho], rng.normal(size=n))])
            y = X @ truth + lfilter([1.0], [1.0, -rho], rng.normal(size=n))
            theta = np.linalg.lstsq(X, y, rcond=None)[0]
            r = X @ theta - y
            H = 2.0 / n * X.T @ X
            white = 2.0 * np.mean(r**2) / (n - 2) * np.linalg.inv(H)
            hits["white"] += np.abs(theta - truth) <= 1.959964 * np.sqrt(np.diag(white))
            for c in configs:
                h = hac_covariance(2.0 * r[:, None] * X, H, kernel=c[0], bandwidth=c[1])
                hits[c] += np.abs(theta - truth) <= 1.959964 * h.std
                bws[c].append(h.bandwidth)
        print(f"seed {seed}: white {hits['white'][0] / reps:.2f} {hits['white'][1] / reps:.2f}; "
              + "; ".join(f"{k}/{r} {hits[(k, r)][0] / reps:.2f} {hits[(k, r)][1] / reps:.2f} "
                          f"(S {np.median(bws[(k, r)]):.0f})" for k, r in configs))
    print("fixed-b 95 % critical values, one run, Bartlett: simulated (seeds 0, 5) vs KV Table 1")
    for b in (0.0, 0.02, 0.1, 0.3, 0.5, 1.0):
        sim = [fixed_b_critical_value([12_000], "bartlett", b * 12_000, 0.95, seed=s)
               for s in (0, 5)]
        kv = 1.96 + 2.9694 * b + 0.4160 * b**2 - 0.5324 * b**3
        print(f"b {b:4.2f}: {sim[0]:.3f} {sim[1]:.3f}  KV {kv:.3f}")


def pulls(n, dt=0.005, every=4.0, amplitude=100.0, duration=0.2):
    t = dt * np.arange(n)
    return np.where(((t - 0.5) % every) < duration, amplitude, 0.0) * (t >= 0.5)


def remnant_study(realizations, seconds, remnant_std, seed=1):
    loop = ClosedLoop(bicycle.steer_by_wire("on"), 2.8, riders.zero_delay())
    terms = (CostTerm("delta", 1.0, 1.0), CostTerm("psi", 1.0, 1.0))
    n = int(round(seconds / loop.dt))
    w = pulls(n)
    rng = np.random.default_rng(seed)
    est, std = [], {"white": [], "thesis": [], "hac": []}
    bw, neff, cv, t0 = [], [], [], time.perf_counter()
    for _ in range(realizations):
        sim = loop.simulate(w, TRUTH, remnant=remnant_std * rng.normal(size=n))
        run = FitRun("mc", w, {c: sim[c].copy() for c in ("delta", "psi")})
        cost = GrayBoxCost(loop, [run], terms, loop.rider.free_gains)
        lower, upper = bounds(cost)
        rec = run_start(cost, 0, TRUTH, lower, upper)
        if rec.status != "converged":
            continue
        theta = np.array(rec.x)
        H = cost.hessian(theta)
        m = len(terms) * n
        unc = covariances(cost.free, theta, rec.cost, H, m, lower, upper)
        e, J = cost.jacobian(theta)
        scores = scores_from_stacked(e, J, [n], len(terms))
        hac = hac_covariance(scores, H, n_residuals=m, at_bound=[g in unc.at_bound
                                                                  for g in cost.free])
        est.append(theta)
        std["white"].append(np.sqrt(np.diag(unc.asymptotic_cov)))
        std["thesis"].append(np.sqrt(np.diag(unc.thesis_cov)))
        std["hac"].append(hac.std)
        bw.append(hac.bandwidth)
        cv.append(hac.critical_value(0.95, fixed_b=True))
        neff.append(hac.n_effective)
    est = np.array(est)
    obs = est.std(axis=0, ddof=1)
    print(f"{len(est)} of {realizations} fits converged, {seconds} s runs ({n} samples), "
          f"remnant {remnant_std} N m, {time.perf_counter() - t0:.0f} s")
    print(f"HAC bandwidth median {np.median(bw):.0f} samples, N_eff median {np.median(neff):.0f}")
    print(f"fixed-b critical value median {np.median(cv):.2f}")
    print("gain        observed  " + "  ".join(f"{k}/obs  cover" for k in std)
          + "  fixed-b cover")
    for i, name in enumerate(cost.free):
        row = f"{name:10s} {obs[i]:9.3g}  "
        for v in std.values():
            s = np.array(v)[:, i]
            cover = np.mean(np.abs(est[:, i] - TRUTH[i]) <= 1.959964 * s)
            row += f"{np.mean(s) / obs[i]:8.2f}  {cover:5.2f}  "
        s = np.array(std["hac"])[:, i]
        row += f"{np.mean(np.abs(est[:, i] - TRUTH[i]) <= np.array(cv) * s):13.2f}"
        print(row)


def profile_study(seconds, remnant_std, seed=2):
    loop = ClosedLoop(bicycle.steer_by_wire("on"), 2.8, riders.zero_delay())
    terms = (CostTerm("delta", 1.0, 1.0), CostTerm("psi", 1.0, 1.0))
    n = int(round(seconds / loop.dt))
    w = pulls(n)
    sim = loop.simulate(w, TRUTH, remnant=remnant_std * np.random.default_rng(seed).normal(
        size=n))
    cost = GrayBoxCost(loop, [FitRun("p", w, {c: sim[c].copy() for c in ("delta", "psi")})],
                       terms, loop.rider.free_gains)
    lower, upper = bounds(cost)
    theta = np.array(run_start(cost, 0, TRUTH, lower, upper).x)
    H = cost.hessian(theta)
    e, J = cost.jacobian(theta)
    hac = hac_covariance(scores_from_stacked(e, J, [n], 2), H, n_residuals=2 * n)
    z = hac.critical_value(0.95, fixed_b=True)
    t0 = time.perf_counter()
    res = profile_intervals(cost, theta, lower, upper, hac.cov, z=z, hessian=H)
    print(f"profiles of {len(res)} gains in {time.perf_counter() - t0:.1f} s (z = {z:.2f}, "
          f"{sum(r.values.size for r in res)} points)")
    for name, r in zip(cost.free, res, strict=True):
        sd = np.sqrt(hac.cov[r.index, r.index])
        print(f"{name:10s} {theta[r.index]:9.3f}  profile [{r.lower:9.3f}, {r.upper:9.3f}]  "
              f"Wald [{theta[r.index] - z * sd:9.3f}, {theta[r.index] + z * sd:9.3f}]  "
              f"bounds hit {r.lower_at_bound}/{r.upper_at_bound}  failures {len(r.failures)}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realizations", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--remnant", type=float, default=2.0)
    ap.add_argument("--skip-timing", action="store_true")
    ap.add_argument("--skip-ar1", action="store_true")
    args = ap.parse_args()
    if not args.skip_timing:
        timing()
    if not args.skip_ar1:
        ar1_coverage()
    remnant_study(args.realizations, args.seconds, args.remnant)
    profile_study(args.seconds, args.remnant)


if __name__ == "__main__":
    main()
