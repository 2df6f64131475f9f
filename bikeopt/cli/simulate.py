"""``bikeopt simulate``: simulate a rider model closing the loop around the bicycle."""

from __future__ import annotations

import argparse
import math

from bikeopt.cli.common import expected, float_list
from bikeopt.cli.outputs import add_force

MODELS = ("zero-delay", "variable-delay", "vdrop", "dop", "cocontraction")

BYTES_PER_STEP = 1000
"""Peak memory per 5 ms step: 688 B measured for vdrop (the largest of the five models), with a
margin (docs/limits.md)."""
CSV_BYTES_PER_STEP = 250
"""Largest CSV row: up to ten columns of ``%.17g`` numbers (166 B measured for zero-delay)."""
BASE_BYTES = 200_000_000
"""Memory of the process before the simulation (imports, compiled maps: 124 MB measured)."""


def pulse(text: str) -> tuple[float, float, float]:
    """``AMPLITUDE,DURATION,START`` (N or N m, s, s).

    Parameters
    ----------
    text : str
        The value of one ``--pulse`` option.

    Returns
    -------
    amplitude, duration, start : float
        Pulse height [N, or N m for the cocontraction model], length [s] and onset [s].

    Raises
    ------
    argparse.ArgumentTypeError
        Unless three finite numbers with ``duration > 0`` and ``start >= 0``.
    """
    try:
        amplitude, duration, start = float_list(text)
    except (ValueError, argparse.ArgumentTypeError):
        raise expected(text, "AMPLITUDE,DURATION,START (three numbers)") from None
    if not all(math.isfinite(x) for x in (amplitude, duration, start)):
        raise expected(text, "three finite numbers")
    if duration <= 0 or start < 0:
        raise expected(text, "DURATION > 0 and START >= 0")
    return amplitude, duration, start


def register(sub) -> None:
    """Add the ``bikeopt simulate`` subcommand and its options.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        Subcommands of the ``bikeopt`` parser (:func:`bikeopt.cli.main.build_parser`).
    """
    from bikeopt.limits import MAX_SPEED

    p = sub.add_parser(
        "simulate", help="simulate a rider model on the bicycle",
        description="Simulate the rider-bicycle loop from rest at dt = 5 ms and write a CSV. "
        "Gains in the order of docs/conventions.md; write --gains=-111.62,1.8,... when the first "
        "is negative. Limits (speed, duration, pulse size) are in docs/limits.md.")
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--speed", required=True, type=float,
                   help=f"forward speed [m/s], 0 < v <= {MAX_SPEED:g}")
    p.add_argument("--gains", required=True, type=float_list, metavar="G1,G2,...",
                   help="lateral: K_phidot,K_deltadot,K_phi,K_delta,K_psi,K_Tdelta; "
                   "cocontraction: K_phidot,K_deltadot,K_phi,K_delta,K_Tdelta,"
                   "K_int_deltadot,K_int_delta")
    p.add_argument("--haptics", choices=["on", "off"], default="on",
                   help="steer-by-wire haptics (off: predictors keep the haptics-on internal "
                   "model)")
    p.add_argument("--pulse", type=pulse, action="append", required=True,
                   metavar="AMPLITUDE,DURATION,START",
                   help="w = AMPLITUDE for START <= t < START + DURATION (N; N m for "
                   "cocontraction); repeatable")
    p.add_argument("--duration", required=True, type=float,
                   help="seconds to simulate (at most what fits in memory: about 1 kB per "
                   "5 ms step)")
    p.add_argument("--out", required=True, metavar="FILE.csv")
    p.add_argument("--plot", metavar="FILE.png", help="also plot the signals (any format "
                   "matplotlib writes: .png, .pdf, .svg, ...)")
    add_force(p, "--out and --plot files")
    p.set_defaults(func=run)


def _rider_and_bike(args):
    from bikeopt.errors import BikeoptInputError
    from bikeopt.model import bicycle, riders

    rider = riders.model(args.model)
    if rider.intrinsic and args.haptics == "off":
        raise BikeoptInputError("--haptics", "off", "'on' for the cocontraction model")
    condition = "steering" if rider.intrinsic else f"haptics-{args.haptics}"
    if rider.predictor:
        rider = rider.with_internal_model(bicycle.learned(condition))
    return rider, bicycle.plant(condition)


def _check_gains(gains, rider) -> list[float]:
    from bikeopt.errors import BikeoptInputError, require_finite

    if len(gains) != len(rider.gain_names):
        raise BikeoptInputError("--gains", ",".join(f"{g:g}" for g in gains),
                                f"{len(rider.gain_names)} values: {','.join(rider.gain_names)}")
    return [require_finite(f"--gains {name}", g) for name, g in zip(rider.gain_names, gains,
                                                                     strict=True)]


def _disturbance(pulses, n: int, dt: float, kind: str):
    """w per step from the pulses, after checking each is inside the run and plausible."""
    import numpy as np

    from bikeopt.errors import BikeoptInputError
    from bikeopt.limits import plausible_limit

    limit, unit, reason = plausible_limit("w", kind)
    t = dt * np.arange(n)
    w = np.zeros(n)
    for amplitude, duration, start in pulses:
        text = f"{amplitude:g},{duration:g},{start:g}"
        if abs(amplitude) > limit:
            raise BikeoptInputError("--pulse AMPLITUDE", text, f"|AMPLITUDE| <= {limit:g} "
                                    f"{unit} ({reason})")
        on = (t >= start - 1e-12) & (t < start + duration - 1e-12)
        if not on.any():
            where = (f"a START before the end of the run ({n * dt:g} s)" if start >= n * dt
                     else f"a DURATION covering at least one {dt * 1000:g} ms step")
            raise BikeoptInputError("--pulse", text, where)
        w[on] += amplitude
    if not np.any(w):
        raise BikeoptInputError("--pulse", [f"{a:g},{d:g},{s:g}" for a, d, s in pulses],
                                "a perturbation that is not zero throughout (from rest, zero "
                                "input gives zero output)")
    return t, w


def _check_plausible(columns: dict, kind: str, rho: float) -> None:
    """Refuse a simulation that leaves the plausibility ranges (inf and NaN included)."""
    import numpy as np

    from bikeopt.errors import BikeoptInputError
    from bikeopt.limits import plausible_limit

    first = None
    for name, x in columns.items():
        if name in ("time", "w"):
            continue
        limit, unit, reason = plausible_limit("T_delta" if name.startswith("T_") else name,
                                              kind)
        bad = np.flatnonzero(~(np.abs(x) <= limit))
        if bad.size and (first is None or bad[0] < first[0]):
            first = (int(bad[0]), name, limit, unit, reason)
    if first is None:
        return
    k, name, limit, unit, reason = first
    t = float(columns["time"][k])
    state = "stable" if rho < 1 else "UNSTABLE"
    hint = f"a --duration under {t:.3f} s shows the divergence; " if k > 1 else ""
    raise BikeoptInputError(f"simulated {name} at t = {t:.3f} s", float(columns[name][k]),
                            f"|{name}| <= {limit:.6g} {unit} ({reason}); with these --gains "
                            f"and --pulse the loop diverges (closed loop {state}, spectral "
                            f"radius {rho:.6g}); {hint}nothing was written")


def _spectral_radius(loop, gains) -> float:
    import numpy as np

    with np.errstate(all="ignore"):
        try:
            rho = loop.spectral_radius(gains)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return math.inf
    return rho if math.isfinite(rho) else math.inf


def run(args) -> int:
    """Simulate the rider-bicycle loop; write the signals as CSV and optionally plot them.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt simulate`` (``bikeopt simulate --help``).

    Returns
    -------
    int
        Exit status: 0.

    Raises
    ------
    BikeoptInputError
        For a speed outside 0-20 m/s, a duration that is not finite, shorter than two steps
        or too large for the memory, non-finite or the wrong number of gains, a pulse outside
        the run or beyond the plausible amplitude, ``--haptics off`` with the cocontraction
        model, an output that may not be written, or a simulation that diverges out of the
        plausibility ranges (nothing is written then).
    """
    import numpy as np

    from bikeopt.cli.outputs import file_output, plot_output, policy
    from bikeopt.errors import BikeoptInputError, require_finite
    from bikeopt.io import write_csv
    from bikeopt.limits import check_fits, check_speed
    from bikeopt.loop.closedloop import ClosedLoop

    speed = check_speed("--speed", args.speed)
    duration = require_finite("--duration", args.duration)
    rider, bike = _rider_and_bike(args)
    gains = _check_gains(args.gains, rider)
    dt = 0.005
    n = int(round(duration / dt)) if duration > 0 else 0
    if n < 2:
        raise BikeoptInputError("--duration", args.duration, f"a duration of at least two "
                                f"{dt * 1000:g} ms steps (>= {2 * dt:g} s)")
    out = file_output(args.out, args.force)
    plot = plot_output(args.plot, args.force, other=out)
    check_fits("--duration", args.duration, BASE_BYTES + BYTES_PER_STEP * n,
               CSV_BYTES_PER_STEP * n, out.parent, f"{n:.3g} steps of 5 ms")
    kind = "steering" if rider.intrinsic else "lateral"
    loop = ClosedLoop(bike, speed, rider)
    t, w = _disturbance(args.pulse, n, loop.dt, kind)
    rho = _spectral_radius(loop, gains)
    with np.errstate(all="ignore"):  # divergence is reported below, not as NumPy warnings
        sim = loop.simulate(w, gains)
    columns = {"time": t, "w": w}
    names = ("phidot", "deltadot", "phi", "delta") + (("T_delta", "T_ref", "T_int")
                                                      if rider.intrinsic else ("psi", "T_delta"))
    columns.update({name: sim[name] for name in names})
    _check_plausible(columns, kind, rho)
    with policy(args):
        write_csv(out, columns, field="--out")
        radius = f"{rho:.6f}" if rho < 1e3 else f"{rho:.6g}"
        print(f"{args.model} at {speed:g} m/s: {n} steps written to {out} "
              f"(closed loop {'stable' if rho < 1 else 'UNSTABLE'}, spectral radius {radius})")
        if plot is not None:
            from bikeopt.plots import save
            from bikeopt.plots.closedloop import signals_figure

            save(signals_figure(sim, title=f"{args.model}, {speed:g} m/s"), plot, field="--plot")
            print(f"plot written to {plot}")
    return 0
