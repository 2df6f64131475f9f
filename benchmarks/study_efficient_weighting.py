"""Why bikeopt prewhitens each channel and does not weight by the full cross-spectrum.

The Cramer-Rao bound of ``study_information_bound.py`` is reached, asymptotically, by the
estimator that weights the residuals' DFT by the inverse of their cross-spectral matrix under
the noise model, ``V = 1/N sum_k E_k^H S_k^-1 E_k`` (the Whittle likelihood). This study tries
it: from the output-error fit of a rider (``problems/vdrop_own_riders.py`` on ``realistic``
riders; or, with ``--difficulty thesis:remnant``, the gains-only fit of a rider that is the
model but for a 1 Hz low-passed remnant), up to ``--steps`` Gauss-Newton steps on ``V`` with
``S_k`` of the output-error estimate, and prints, per realization, the Gauss-Newton decrement
``b' F^-1 b`` of each step (it should fall towards the number of parameters) and the
normalized gains' errors in the resulting standard deviations ``sqrt(diag F^-1)`` (``z``; about
N(0, 1) for an estimator that works).

What it showed (docs/realistic.md): the decrements do not fall and the ``z`` reach tens, on
the realistic riders and on riders that are the model alike. One remnant drives all four
channels, so ``S_k`` is nearly of rank one plus the small sensor noise, and the weighting puts
a weight of ``1 / sigma_sensor^2`` on every residual component outside the remnant's direction:
record-end leakage of the DFT and any small model error there decide the estimate. The
per-channel prewhitening of :mod:`bikeopt.estimation.prewhiten` keeps the weights diagonal:
consistent whatever the weights, and on the realistic riders within a few percent of the
diagonal frequency weighting's width (``--widths`` prints the asymptotic widths of the
weightings compared, from the same spectra).

Run: python benchmarks/study_efficient_weighting.py [--speed 2.8] [--realizations 8]
     [--difficulty realistic] [--steps 3] [--widths]
"""

from __future__ import annotations

import argparse
import math
import tempfile
from dataclasses import replace

import numpy as np

from bikeopt.runtime import single_blas_thread

single_blas_thread()

from bench_realistic import _dataset, _truth_quantities  # noqa: E402
from bikeopt.problems import vdrop_own_riders, vdrop_structure_lateral  # noqa: E402
from study_information_bound import cross_spectra, information  # noqa: E402

from bikeopt.estimation import FitSettings, fit  # noqa: E402

NORMALIZED = ("K_phidot", "K_phi", "K_psi", "K_delta")


def _problem(speed, seed, difficulty, tmp):
    folder, truth = _dataset(speed, seed, difficulty, tmp)
    if difficulty == "realistic":
        return vdrop_own_riders.problem(speed=speed, dataset=folder), truth, "lowpass"
    problem = vdrop_structure_lateral.problem(speed=speed, dataset=folder,
                                              delays="determinable")
    return (problem.with_changes(rider=replace(problem.rider, structure=(), held=())), truth,
            "lowpass")


def _normalized(free, theta, cov, truth_q):
    est = dict(zip(free, theta, strict=True))
    kt = 1.0 + est["K_Tdelta"]
    out = {}
    for g in NORMALIZED:
        grad = np.zeros(len(free))
        grad[free.index(g)] = 1.0 / kt
        grad[free.index("K_Tdelta")] = -est[g] / kt**2
        sd = math.sqrt(max(grad @ cov @ grad, 0.0))
        true = truth_q[f"{g}/(1+K_Tdelta)"]
        out[g] = ((est[g] / kt - true) / sd if sd > 0 else float("nan"),
                  2 * 1.959964 * sd / abs(true))
    return out


def _sandwich(parts, weights):
    """Asymptotic covariance of ``sum_k E^H W_k E`` minimisers (weights per frequency)."""
    H, M = 0.0, 0.0
    for (D, S), W in zip(parts, weights, strict=True):
        WD = W @ D
        H = H + np.real(np.einsum("kcp,kcq->pq", D.conj(), WD)) / D.shape[0]
        M = M + np.real(np.einsum("kcp,kcd,kdq->pq", WD.conj(), S, WD)) / D.shape[0]
    Hi = np.linalg.inv(H)
    return Hi @ M @ Hi


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=2.8)
    ap.add_argument("--realizations", type=int, default=8)
    ap.add_argument("--difficulty", default="realistic", choices=("realistic", "thesis:remnant"))
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--widths", action="store_true")
    args = ap.parse_args()
    zs = {"output error": [], "cross-spectrum": []}
    for seed in range(args.realizations):
        with tempfile.TemporaryDirectory() as tmp:
            problem, truth, remnant = _problem(args.speed, seed, args.difficulty, tmp)
            oe = fit(problem, FitSettings(starts=8, seed=0, structure_starts=4,
                                          remnant=remnant, profile=False))
            cost, _ = problem.build()
            free = list(cost.free)
            theta0 = np.array([oe.estimates[n] for n in free])
            parts = cross_spectra(cost, theta0, remnant)
            names = cost.loop_at(theta0).output_names
            fitted = [k for k, t in enumerate(cost.terms) if t.kind == "fit" and t.weight > 0]
            cols = [names.index(cost.terms[k].channel) for k in fitted]
            inverse = [np.linalg.inv(S) for _, S in parts]
            theta, decrements = theta0.copy(), []
            for _ in range(args.steps):
                F, b = 0.0, 0.0
                for run, sens, out, Si in zip(cost.runs, cost.sensitivities(theta),
                                              cost.outputs(theta), inverse, strict=True):
                    e = np.column_stack([out[:, c] - run.targets[cost.terms[k].channel]
                                         for k, c in zip(fitted, cols, strict=True)])
                    E = np.fft.fft(e, axis=0)
                    D = np.fft.fft(sens[:, fitted, :], axis=0)
                    SD = Si @ D
                    F = F + np.real(np.einsum("kcp,kcq->pq", D.conj(), SD)) / e.shape[0]
                    b = b + np.real(np.einsum("kcp,kc->p", SD.conj(), E)) / e.shape[0]
                step = np.linalg.solve(F, b)
                decrements.append(float(b @ step))
                theta = theta - step
            truth_q = _truth_quantities({"omega_c": 2 * math.pi * 2.17, "zeta": 1 / math.sqrt(2),
                                         **truth})
            whittle = _normalized(free, theta, np.linalg.inv(information(parts)), truth_q)
            # Output error's own intervals of the same quantities (the fit's reported ones).
            plain = {g: ((oe.quantities[f"{g}/(1+K_Tdelta)"]["value"]
                          - truth_q[f"{g}/(1+K_Tdelta)"]) / oe.quantities[f"{g}/(1+K_Tdelta)"]
                         ["std"], 0.0) for g in NORMALIZED}
        zs["output error"].append([plain[g][0] for g in NORMALIZED])
        zs["cross-spectrum"].append([whittle[g][0] for g in NORMALIZED])
        print(f"seed {seed}: Gauss-Newton decrements " + ", ".join(f"{d:.3g}" for d in decrements)
              + f" ({len(free)} parameters); z output error "
              + ", ".join(f"{g} {plain[g][0]:+.2f}" for g in NORMALIZED)
              + "; z cross-spectrum weighting "
              + ", ".join(f"{g} {whittle[g][0]:+.2f}" for g in NORMALIZED), flush=True)
        if args.widths:
            diagonal = [np.einsum("ki,ij->kij", 1.0 / np.real(np.einsum("kii->ki", S)),
                                  np.eye(S.shape[1])) for _, S in parts]
            scales = np.diag([1.0 / cost.terms[k].scale ** 2 for k in fitted])
            for label, W in (("eq. 3.12 scales", [np.broadcast_to(scales, S.shape)
                                                  for _, S in parts]),
                             ("diagonal 1/S_cc(f)", diagonal),
                             ("full S(f)^-1", inverse)):
                cov = _sandwich(parts, W)
                widths = _normalized(free, theta0, cov, truth_q)
                print(f"    asymptotic widths, {label}: "
                      + ", ".join(f"{g} {100 * widths[g][1]:.0f} %" for g in NORMALIZED))
    for label, z in zs.items():
        z = np.array(z)
        print(f"{label}: |z| median {np.nanmedian(np.abs(z)):.2f}, max {np.nanmax(np.abs(z)):.1f}"
              f" over {z.shape[0]} realizations")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
