"""Could any estimator narrow the realistic benchmark's intervals? The Cramer-Rao bound.

For each realization of ``bench_realistic.py`` (its stored ``rows.jsonl``), the rider's data
are generated again and the ``ranges`` fit's cost (``problems/vdrop_own_riders.py``) is set up
at the stored estimate. Under that fit's noise model (the fitted low-pass remnant through the
loop, white sensor noise, white noise on the recorded perturbation: :mod:`bikeopt.estimation
.parametric`), the Fisher information of the free parameters from all fitted channels is, in
the Whittle (frequency-domain) form of a Gaussian stationary residual,

``F = 1/N sum_k Re(D_k^H S_k^-1 D_k)``,

``D_k`` the DFT of the outputs' sensitivities (channels x parameters) and ``S_k`` the residuals'
cross-spectral matrix, ``sigma_r^2 A(w_k) g_k g_k^H + sigma_u^2 u_k u_k^H + diag(sigma_c^2)``
(``g`` and ``u`` the loop's responses to a unit remnant and a unit perturbation, ``A`` the
remnant's unit low-pass spectrum). ``2 x 1.96 sqrt(grad' F^-1 grad)`` is then the narrowest
95 % interval of a quantity any unbiased estimator of this model can give from these data
(asymptotically); the printed ratio is it over the interval bikeopt reports (the output-error
estimator, which weights the channels by fixed scales and ignores the residuals' colour). A
ratio above 1 would be an error of one of the two (the bound cannot exceed a valid estimator's
variance).

Run: python benchmarks/study_information_bound.py [--rows results/realistic/rows.jsonl]
     [--speeds 2.8,5.7] [--realizations 10]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import numpy as np

from bikeopt.runtime import single_blas_thread

single_blas_thread()

from bench_realistic import _dataset, _truth_quantities  # noqa: E402
from bikeopt.problems import vdrop_own_riders  # noqa: E402

from bikeopt.estimation import parametric  # noqa: E402

NORMALIZED = ("K_phidot", "K_phi", "K_psi")
"""Gains whose ``K_i / (1 + K_Tdelta)`` the issue's width target names."""


def cross_spectra(cost, theta, remnant: str) -> list:
    """Per run ``(D, S)``: the sensitivities' DFT (n, channels, p) and the residuals'
    cross-spectral matrices (n, channels, channels) under the fit's noise model."""
    noise = parametric.estimate(cost, theta, remnant=remnant)
    loop = cost.loop_at(theta)
    names = loop.output_names
    channels = [t.channel for t in cost.terms if t.kind == "fit" and t.weight > 0]
    cols = [names.index(c) for c in channels]
    rows = [k for k, t in enumerate(cost.terms) if t.kind == "fit" and t.weight > 0]
    alpha = parametric.pole(noise.remnant_corner, 1.0 / loop.dt)
    sensor = np.diag([noise.sensor_std[c] ** 2 for c in channels])
    parts = []
    for run, sens in zip(cost.runs, cost.sensitivities(theta), strict=True):
        n = run.w.size
        g, u = parametric.impulse_responses(loop, cost.full_gains(theta), n)
        G = np.fft.fft(g[:, cols], axis=0)
        U = np.fft.fft(u[:, cols], axis=0)
        z = np.exp(-2j * np.pi * np.arange(n) / n)
        A = (1.0 - alpha**2) / np.abs(1.0 - alpha * z) ** 2
        S = (noise.remnant_std**2 * A[:, None, None] * G[:, :, None] * G[:, None, :].conj()
             + noise.input_std**2 * U[:, :, None] * U[:, None, :].conj() + sensor[None])
        parts.append((np.fft.fft(sens[:, rows, :], axis=0), S))
    return parts


def information(parts) -> np.ndarray:
    """``F = 1/N sum_k Re(D_k^H S_k^-1 D_k)`` over the runs of :func:`cross_spectra`."""
    info = 0.0
    for D, S in parts:
        info = info + np.real(np.einsum("kcp,kcq->pq", D.conj(), np.linalg.solve(S, D))
                              ) / D.shape[0]
    return info


def bound(cost, theta, remnant: str) -> np.ndarray:
    """``F^-1`` of the free parameters under the fit's noise model (module docstring)."""
    return np.linalg.inv(information(cross_spectra(cost, theta, remnant)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default="results/realistic/rows.jsonl")
    ap.add_argument("--speeds", default="2.8,5.7")
    ap.add_argument("--realizations", type=int, default=10)
    args = ap.parse_args()
    rows = [json.loads(line) for line in Path(args.rows).read_text().splitlines()]
    # The benchmark keeps rows of earlier code beside the newest run's: the newest run only.
    rows = [r for r in rows if r["code"] == rows[-1]["code"]]
    remnant = vdrop_own_riders.SETTINGS.remnant
    for case in args.speeds.split(","):
        ratios = {g: [] for g in NORMALIZED}
        widths = {g: [] for g in NORMALIZED}
        chosen = sorted((r for r in rows if r["case"] == case), key=lambda r: r["seed"])
        for row in chosen[:args.realizations]:
            with tempfile.TemporaryDirectory() as tmp:
                folder, truth = _dataset(float(case), row["seed"], "realistic", tmp)
                truth.setdefault("omega_c", 2 * math.pi * 2.17)
                truth.setdefault("zeta", 1 / math.sqrt(2))
                problem = vdrop_own_riders.problem(speed=float(case), dataset=folder)
                cost, _ = problem.build()
                theta = np.array([row["ranges"]["estimate"][n] for n in cost.free])
                cov = bound(cost, theta, remnant)
            true_q = _truth_quantities(truth)
            est = row["ranges"]["estimate"]
            kt = 1.0 + est["K_Tdelta"]
            for g in NORMALIZED:
                grad = np.zeros(len(cost.free))
                grad[cost.free.index(g)] = 1.0 / kt
                grad[cost.free.index("K_Tdelta")] = -est[g] / kt**2
                lo_hi = row["ranges"]["quantities"][f"{g}/(1+K_Tdelta)"]["interval"]
                best = 2 * 1.959964 * math.sqrt(grad @ cov @ grad)
                ratios[g].append(best / (lo_hi[1] - lo_hi[0]))
                widths[g].append(best / abs(true_q[f"{g}/(1+K_Tdelta)"]))
            print(f"  {case} m/s seed {row['seed']}: bound/reported "
                  + ", ".join(f"{g} {ratios[g][-1]:.2f}" for g in NORMALIZED), flush=True)
        for g in NORMALIZED:
            print(f"{case} m/s {g}/(1+K_Tdelta): narrowest possible width median "
                  f"{100 * np.median(widths[g]):.0f} % (range {100 * min(widths[g]):.0f}-"
                  f"{100 * max(widths[g]):.0f} %), {np.median(ratios[g]):.2f} of bikeopt's "
                  f"({min(ratios[g]):.2f}-{max(ratios[g]):.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
