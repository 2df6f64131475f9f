"""Closed-loop simulation and cost-gradient speed against scipy.signal.dlsim, in one process.

For each model and haptics condition: a 60 s run at 200 Hz (12,000 steps) simulated by bikeopt,
and by ``scipy.signal.dlsim`` on (a) the closed-loop matrices of the form bikeopt runs and (b) the
full state space of the model with all its delay lines (the general form); then a weighted
least-squares cost with its gradient with respect to all gains (the adjoint method),
as a ratio to the simulation alone. Targets (closed-loop issue): simulation at
least 50x faster than dlsim; cost plus gradient at most 5x the simulation.

Run: python benchmarks/bench_closedloop.py
"""

from __future__ import annotations

import numpy as np
import scipy.signal as sig
from timing import best  # benchmarks/timing.py, beside this script

from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders

# Thesis gains at 3.6 m/s for each model and condition (Tables 3.2-3.4, with T_delta feedback);
# the DOP uses the zero-delay gains as in the thesis's Fig. 3.17.
GAINS = {
    ("zero-delay", "on"): [-109.94, 8.22, -248.47, 50.78, -132.13, 4.52],
    ("zero-delay", "off"): [-78.28, 9.09, -229.14, 53.16, -103.75, 6.89],
    ("variable-delay", "on"): [-51.02, 2.50, -120.51, 16.58, -43.06, 3.42],
    ("variable-delay", "off"): [-21.25, 2.79, -76.41, 17.14, -13.30, 3.09],
    ("vdrop", "on"): [-94.83, 3.33, -249.80, 58.12, -125.36, 4.24],
    ("vdrop", "off"): [-97.15, 9.68, -249.84, 50.23, -119.20, 7.57],
}
GAINS[("dop", "on")] = GAINS[("zero-delay", "on")]
GAINS[("dop", "off")] = GAINS[("zero-delay", "off")]
COCON = [-37.16, 3.81, -48.48, 8.82, -1.04, 9.54, 30.19]        # Table 4.1, 3.68 m/s


def best_of(fn, repeat=5):
    return best(fn, repeat, warmup=3)


def main():
    n = 12000
    w = np.zeros(n)
    for start in range(200, n, 800):
        w[start:start + 40] = 100.0
    cases = []
    for kind in ("zero-delay", "variable-delay", "vdrop", "dop"):
        for haptics in ("on", "off"):
            rider = riders.model(kind)
            if haptics == "off" and rider.predictor:
                rider = rider.with_internal_model(bicycle.steer_by_wire("on"))
            cases.append((f"{kind}/{haptics}", bicycle.steer_by_wire(haptics), 3.6, rider,
                          GAINS[kind, haptics], w))
    cases.append(("cocontraction", bicycle.steering_perturbation(), 3.68,
                  riders.cocontraction(), COCON, w / 20.0))
    print(f"{'case':22s} {'states':>6s} {'sim ms':>8s} {'dlsim/sim':>10s} {'full dlsim/sim':>14s}"
          f" {'grad/sim':>12s}")
    for label, bike, speed, rider, gains, dist in cases:
        loop = ClosedLoop(bike, speed, rider)
        t_sim = best_of(lambda loop=loop, g=gains, d=dist: loop.simulate(d, g))
        U = loop.inputs(dist)
        A, B, C, D = loop.matrices(gains)
        t_dlsim = best_of(lambda m=(A, B, C, D), U=U: sig.dlsim((*m, 0.005), U), repeat=2)
        full = loop
        if loop.layout.form == "delay-free" and rider.predictor:
            twin = bike.with_changes(name="explicit copy")  # forces the general form
            full = ClosedLoop(bike, speed, rider.with_internal_model(twin))
            Af, Bf, Cf, Df = full.matrices(gains)
            Uf = full.inputs(dist)
            t_full = best_of(lambda m=(Af, Bf, Cf, Df), U=Uf: sig.dlsim((*m, 0.005), U),
                          repeat=2)
        else:
            t_full = t_dlsim
        target = loop.run(loop.inputs(dist), np.array(gains) * 1.05)[:, 3]  # steer angle

        def cost_and_gradient(loop=loop, g=gains, d=dist, target=target):
            out = loop.run(loop.inputs(d), np.asarray(g, dtype=float))
            e = out[:, 3] - target
            d_out = np.zeros_like(out)
            d_out[:, 3] = 2.0 * e
            return np.sum(e * e), loop.gradient(d, g, d_out, out=out)

        t_grad = best_of(cost_and_gradient, repeat=7)
        print(f"{label:22s} {full.layout.n_state:6d} {t_sim * 1e3:8.2f} "
              f"{t_dlsim / t_sim:10.0f} {t_full / t_sim:14.0f} {t_grad / t_sim:12.1f}")


if __name__ == "__main__":
    main()
