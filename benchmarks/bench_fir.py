"""FIR least-squares speed (issue 5), baselines measured in the same process.

1. One 60 s run at 200 Hz (616 taps, the four outputs delta, phi, psi, T_delta): bikeopt's
   structured solver (conjugate gradients with FFT products and a Gohberg-Semencul Toeplitz
   preconditioner) against the dense ``numpy.linalg.lstsq`` on the explicit N x T matrix W of
   eq. 2.5 (building W included). Target: at least 100x faster; the IRFs must agree.
2. The same run at 1000 Hz (3,080 taps). Target: under 1 s. Baseline: bikeopt's exact direct
   path (W^T W built in O(T^2), Cholesky); the dense lstsq would need a 60,000 x 3,080 matrix.
3. The whole default lateral dataset (160 runs at 1 kHz) through ``bikeopt fir``, in process,
   figures included. Target: under 2 minutes on 2 cores.

Run: python benchmarks/bench_fir.py   (generates the default dataset into the cache if needed)
"""

from __future__ import annotations

import tempfile
import time

import numpy as np
import scipy.linalg
from timing import best  # benchmarks/timing.py, beside this script

from bikeopt.cli.main import main as bikeopt_main
from bikeopt.data import default_dataset
from bikeopt.nonparametric.fir import fir_lstsq, n_taps

OUTPUTS = ("delta", "phi", "psi", "T_delta")


def dense(w, y, taps, dt):
    W = scipy.linalg.toeplitz(w, np.zeros(taps)) * dt
    return np.linalg.lstsq(W, y, rcond=None)[0]


def main():
    full = default_dataset("lateral")
    low = default_dataset("lateral", sample_rate=200.0)
    run_id = full.runs[0].run_id
    print(f"run {run_id}: 60 s, outputs {', '.join(OUTPUTS)}")

    run = low.run(run_id)
    w, y, dt, taps = run["w"], run.stack(OUTPUTS), 1 / run.sample_rate, n_taps(3.08, 200.0)
    t_fast = best(lambda: fir_lstsq(w, y, taps, dt))
    t_dense = best(lambda: dense(w, y, taps, dt), repeat=3)
    h, ref = fir_lstsq(w, y, taps, dt).irf, dense(w, y, taps, dt)
    err = np.max(np.abs(h - ref)) / np.max(np.abs(ref))
    print(f"200 Hz, {taps} taps: bikeopt {1e3 * t_fast:.2f} ms, dense lstsq "
          f"{1e3 * t_dense:.1f} ms -> {t_dense / t_fast:.0f}x faster (target >= 100x); "
          f"max IRF difference {err:.1e} of the peak")

    run = full.run(run_id)
    w, y, dt, taps = run["w"], run.stack(OUTPUTS), 1 / run.sample_rate, n_taps(3.08, 1000.0)
    sol = fir_lstsq(w, y, taps, dt)
    t_fast = best(lambda: fir_lstsq(w, y, taps, dt))
    t_chol = best(lambda: fir_lstsq(w, y, taps, dt, method="cholesky"), repeat=2)
    print(f"1000 Hz, {taps} taps: bikeopt {1e3 * t_fast:.1f} ms ({sol.iterations} CG "
          f"iterations; target < 1 s), Cholesky path {1e3 * t_chol:.0f} ms -> "
          f"{t_chol / t_fast:.0f}x")

    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        code = bikeopt_main(["fir", "default:lateral", "--out", out, "--no-progress"])
        elapsed = time.perf_counter() - t
    print(f"bikeopt fir on the default lateral dataset ({len(full.runs)} runs at 1 kHz, "
          f"figures included): {elapsed:.1f} s (exit {code}) = {elapsed / 120:.2f} of the "
          "2-minute target")


if __name__ == "__main__":
    main()
