"""Which bandwidth gives the effective number of samples that calibrates the likelihood?

Monte Carlo: ``--realizations`` riders of one model (its thesis gains, default noise), three
runs of 60 s each, fitted by output error with the true model. For each, the white
likelihood-ratio statistic of the estimate against the truth, ``LR = 2 (l(theta_hat) -
l(theta_true))``, and the information inflation ``c = tr(H^-1 Omega) / p`` of the scores
(:func:`bikeopt.estimation.evidence.inflation`) at several bandwidths of ``Omega``. If ``c`` is
right, ``LR / c`` is about chi-square with ``p`` degrees of freedom: mean ``p``, median
``p - 2/3``; so the Monte Carlo's own ``c`` is ``mean(LR) / p``. The residual-based
``n_eff / N`` (Bartlett, per channel) is printed beside it.

Run: python benchmarks/study_neff_bandwidth.py [--model vdrop] [--realizations 12] [--speed 2.8]
"""

from __future__ import annotations

import argparse

import numpy as np

from bikeopt.runtime import single_blas_thread

single_blas_thread()

from bikeopt.data import synthetic  # noqa: E402
from bikeopt.data.resample import resample_run  # noqa: E402
from bikeopt.data.truth import truth_gains  # noqa: E402
from bikeopt.estimation import FitRun, FitSettings, GivenRuns, fit, without_effort  # noqa: E402
from bikeopt.estimation.evidence import evidence_of, inflation  # noqa: E402
from bikeopt.thesis.candidates import lateral_rider  # noqa: E402
from bikeopt.thesis.conditions import LATERAL_COST, lateral_problem  # noqa: E402

BANDWIDTHS = ("andrews", "newey-west", 100.0, 200.0, 400.0, 800.0, 1600.0, "plateau")


def one(model: str, speed: float, seed: int) -> list:
    runs, truth = [], None
    for j in range(3):
        data = synthetic.realize(synthetic.single_run_settings(model, speed,
                                                               seed=900_000 + 10 * seed + j))
        truth = truth_gains(data, data.runs[0].run_id)
        run = resample_run(data.runs[0], 200.0)
        runs.append(FitRun(f"r{j}", np.asarray(run["w"]),
                           {c: np.asarray(run[c]) for c in ("delta", "psi")}))
    problem = lateral_problem(lateral_rider(model, "haptics-on"), "haptics-on", speed,
                              cost=without_effort(LATERAL_COST),
                              data=GivenRuns(tuple(runs), "study", "measured"))
    result = fit(problem, FitSettings(starts=3, seed=seed, interval="white", profile=False))
    cost = problem.build()[0]
    hat = np.array([result.estimates[g] for g in cost.free])
    true = np.array([truth[g] for g in cost.free])
    ev_hat, ev_true = evidence_of(cost, hat), evidence_of(cost, true)
    lr = 2.0 * sum(a.loglik_white - b.loglik_white for a, b in zip(ev_hat, ev_true,
                                                                    strict=True))
    cs = [inflation(cost, hat, ev_hat, bandwidth=bw)[0] for bw in BANDWIDTHS]
    ratio = np.mean([c.n_eff / c.n for c in ev_hat])
    return [lr, *cs, ratio]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="vdrop")
    ap.add_argument("--realizations", type=int, default=12)
    ap.add_argument("--speed", type=float, default=2.8)
    args = ap.parse_args()
    rows = np.array([one(args.model, args.speed, s) for s in range(args.realizations)])
    p = 6
    lr = rows[:, 0]
    print(f"{args.model} at {args.speed:g} m/s, {args.realizations} realizations, p = {p}")
    print(f"white LR: mean {lr.mean():.1f}, median {np.median(lr):.1f}; Monte Carlo c = "
          f"mean(LR)/p = {lr.mean() / p:.1f}, median(LR)/(p - 2/3) = "
          f"{np.median(lr) / (p - 2 / 3):.1f}")
    print(f"{'bandwidth':>12}{'mean c':>9}{'mean LR/c':>11}{'median LR/c':>13}")
    for k, bw in enumerate(BANDWIDTHS):
        c = rows[:, 1 + k]
        print(f"{bw!s:>12}{c.mean():>9.1f}{np.mean(lr / c):>11.2f}{np.median(lr / c):>13.2f}")
    print(f"residual n_eff / N (plateau, mean over channels): {rows[:, -1].mean():.4f} "
          f"(1 / that = {1 / rows[:, -1].mean():.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
