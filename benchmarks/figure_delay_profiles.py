"""The README's figure: profile likelihoods of the four modality delays of one synthetic rider.

One realization of ``benchmarks/bench_structure.py`` (VDROP, haptics on, drawn delays and
filter, default noise, seed ``--seed``) is fitted with ``problems/vdrop_structure_lateral.py``;
then each delay is held at values around its estimate while every other parameter is
re-optimised (``bikeopt.estimation.profile.profile_values``). The deviance
``n_eff (p(v) - V_hat) / V_hat`` uses the effective number of samples of the fit's own
identifiability record (HAC), so that 3.84 is the 95 % level of a chi-square with one degree of
freedom.

Run: python benchmarks/figure_delay_profiles.py [--seed 0] [--speed 2.8]
     [--out docs/figures/delay_profiles.png]
"""

from __future__ import annotations

import argparse
import tempfile

import numpy as np

from bikeopt.runtime import single_blas_thread

single_blas_thread()

from bench_structure import _generated  # noqa: E402

from bikeopt.estimation import FitSettings, fit  # noqa: E402
from bikeopt.estimation.multistart import bounds  # noqa: E402
from bikeopt.estimation.profile import profile_values  # noqa: E402
from bikeopt.plots import save  # noqa: E402
from bikeopt.plots.estimation import delay_profiles  # noqa: E402

DELAYS = ("tau_vestibular", "tau_proprioceptive", "tau_golgi", "tau_visual")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speed", type=float, default=2.8)
    ap.add_argument("--half-width", type=float, default=0.03, help="[s] around the estimate "
                    "for a delay the analysis leaves free (others: 8 predicted sd, >= 10 ms)")
    ap.add_argument("--points", type=int, default=13)
    ap.add_argument("--out", default="docs/figures/delay_profiles.png")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        problem, truth = _generated("haptics-on", args.speed, args.seed, tmp)
        products = problem.data.prepare()
        result = fit(problem, FitSettings(starts=4, seed=args.seed, structure_starts=2),
                     products=products)
        cost, _ = problem.build(products)
    theta = np.array([result.estimates[n] for n in cost.free])
    v_hat = cost.value(theta)
    n_eff = result.diagnostics["identifiability"]["noise"]["n_effective"]
    lower, upper = bounds(cost)
    curves = []
    for name in DELAYS:
        i = cost.free.index(name)
        sd = result.diagnostics["identifiability"]["std"].get(name)
        # Wide enough that a determined delay's profile crosses 3.84 on both sides.
        half = args.half_width if sd is None or not np.isfinite(sd) or sd > 0.025 else max(
            8.0 * sd, 0.010)
        grid = np.clip(theta[i] + np.linspace(-half, half, args.points), lower[i], upper[i])
        values, costs = profile_values(cost, theta, lower, upper, i, np.unique(grid))
        deviance = n_eff * (costs - v_hat) / v_hat
        lo, hi = result.interval_95[name]
        label = (f"{name}: est {1000 * theta[i]:.1f} ms, truth {1000 * truth[name]:.1f} ms")
        curves.append({"name": name, "values": values, "deviance": deviance,
                       "estimate": theta[i], "truth": truth[name], "label": label})
        inside = values[deviance <= 3.84]
        print(f"{name}: estimate {1000 * theta[i]:.1f} ms, truth {1000 * truth[name]:.1f} ms, "
              f"interval [{1000 * lo:.1f}, {1000 * hi:.1f}] ms, profile below 3.84 on "
              f"[{1000 * inside.min():.1f}, {1000 * inside.max():.1f}] ms of the grid, "
              f"max deviance {np.nanmax(deviance):.1f}")
    save(delay_profiles(curves, title=f"{problem.name}, seed {args.seed}, n_eff {n_eff:.0f}"),
         args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
