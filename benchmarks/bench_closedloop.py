"""Closed-loop simulation and cost-gradient speed against scipy.signal.dlsim, in one process.

For each model and haptics condition: a 60 s run at 200 Hz (12,000 steps) simulated by bikeopt,
and by ``scipy.signal.dlsim`` on (a) the closed-loop matrices of the form bikeopt runs and (b) the
full state space of the model with all its delay lines (the general form); then a weighted
least-squares cost with its gradient with respect to all gains (exact forward sensitivities),
as a ratio to the simulation alone. Targets (closed-loop issue): simulation at
least 50x faster than dlsim; cost plus gradient at most 5x the simulation.

Run: python benchmarks/bench_closedloop.py
"""

from __future__ import annotations

import time

import numpy as np
import scipy.signal as sig

from bikeopt import bicycle, riders
from bikeopt.closedloop import ClosedLoop

GAINS = {"on": [-94.83, 3.33, -249.80, 58.12, -125.36, 4.24],    # Table 3.4, 3.6 m/s
         "off": [-97.15, 9.68, -249.84, 50.23, -119.20, 7.57]}
COCON = [-37.16, 3.81, -48.48, 8.82, -1.04, 9.54, 30.19]        # Table 4.1, 3.68 m/s


def best(fn, repeat=5):
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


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
                          GAINS[haptics], w))
    cases.append(("cocontraction", bicycle.steering_perturbation(), 3.68,
                  riders.cocontraction(), COCON, w / 20.0))
    print(f"{'case':22s} {'states':>6s} {'sim ms':>8s} {'dlsim/sim':>10s} {'full dlsim/sim':>14s}"
          f" {'grad/sim':>12s}")
    for label, bike, speed, rider, gains, dist in cases:
        loop = ClosedLoop(bike, speed, rider)
        t_sim = best(lambda loop=loop, g=gains, d=dist: loop.simulate(d, g))
        U = loop.inputs(dist).T
        A, B, C, D = loop.matrices(gains)
        t_dlsim = best(lambda m=(A, B, C, D), U=U: sig.dlsim((*m, 0.005), U), repeat=2)
        full = loop
        if loop.structure.form == "delay-free" and rider.predictor:
            twin = bike.with_changes(name="explicit copy")  # forces the general form
            full = ClosedLoop(bike, speed, rider.with_internal_model(twin))
            Af, Bf, Cf, Df = full.matrices(gains)
            Uf = full.inputs(dist).T
            t_full = best(lambda m=(Af, Bf, Cf, Df), U=Uf: sig.dlsim((*m, 0.005), U),
                          repeat=2)
        else:
            t_full = t_dlsim
        target = loop.simulate(dist, np.array(gains) * 1.05)["delta"]

        def cost_and_gradient(loop=loop, g=gains, d=dist, target=target):
            out, jac = loop.derivatives(d, g, order=1)
            resid = out[:, 3] - target
            return resid @ resid, 2.0 * resid @ jac[:, 3, :]

        t_grad = best(cost_and_gradient, repeat=3)
        print(f"{label:22s} {full.structure.n_state:6d} {t_sim * 1e3:8.2f} "
              f"{t_dlsim / t_sim:10.0f} {t_full / t_sim:14.0f} {t_grad / t_sim:12.1f}")


if __name__ == "__main__":
    main()
