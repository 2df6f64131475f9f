"""Integration error against time step (thesis Fig. D.9).

The plant is discretized exactly (zero-order hold), so the only error of a coarser step is the
rider's command being held over the step. The zero-delay model with the Table 3.2 gains at
2.8 m/s responds to a 100 N, 0.2 s pull; every step size is compared with a 0.5 ms reference at
the common sample times. Prints the RMS roll and steer errors relative to the response's RMS and
writes results/figures/timestep_study.png.

Run: python benchmarks/study_timestep.py
"""

from __future__ import annotations

import numpy as np

from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders
from bikeopt.plots import save

GAINS = [-77.17, 2.26, -164.88, 32.75, -63.22, 3.51]  # Table 3.2, 2.8 m/s


def response(dt, seconds=6.0):
    n = int(round(seconds / dt))
    t = dt * np.arange(n)
    w = np.where((t >= 0.5) & (t < 0.7), 100.0, 0.0)
    sim = ClosedLoop(bicycle.steer_by_wire("on"), 2.8, riders.zero_delay(), dt=dt).simulate(
        w, GAINS)
    return t, sim


def main():
    import matplotlib.pyplot as plt

    ref_dt = 0.0005
    t_ref, ref = response(ref_dt)
    steps = [0.001, 0.002, 0.005, 0.01, 0.02]
    errors = []
    print(f"{'dt [ms]':>8s} {'roll err [%]':>13s} {'steer err [%]':>14s}")
    for dt in steps:
        t, sim = response(dt)
        stride = int(round(dt / ref_dt))
        row = []
        for name in ("phi", "delta"):
            r = ref[name][::stride][: t.size]
            row.append(100 * np.sqrt(np.mean((sim[name] - r) ** 2) / np.mean(r**2)))
        errors.append(row)
        print(f"{dt * 1e3:8.1f} {row[0]:13.3f} {row[1]:14.3f}")
    errors = np.array(errors)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.loglog(np.array(steps) * 1e3, errors[:, 0], "o-", label="roll")
    ax.loglog(np.array(steps) * 1e3, errors[:, 1], "s-", label="steer")
    ax.axvline(5, color="k", ls=":", lw=1)
    ax.set_xlabel("time step [ms]")
    ax.set_ylabel("RMS error vs 0.5 ms [%]")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    print("wrote", save(fig, "results/figures/timestep_study.png"))


if __name__ == "__main__":
    main()
