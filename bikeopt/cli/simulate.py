"""``bikeopt simulate``: simulate a rider model closing the loop around the bicycle."""

from __future__ import annotations

import argparse

from bikeopt.cli.common import float_list

MODELS = ("zero-delay", "variable-delay", "vdrop", "dop", "cocontraction")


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
        Unless three numbers with ``duration > 0`` and ``start >= 0``.
    """
    try:
        amplitude, duration, start = float_list(text)
    except (ValueError, argparse.ArgumentTypeError):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not AMPLITUDE,DURATION,START (three numbers)") from None
    if duration <= 0 or start < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: need DURATION > 0 and START >= 0")
    return amplitude, duration, start


def register(sub) -> None:
    """Add the ``bikeopt simulate`` subcommand and its options.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        Subcommands of the ``bikeopt`` parser (:func:`bikeopt.cli.main.build_parser`).
    """
    p = sub.add_parser(
        "simulate", help="simulate a rider model on the bicycle",
        description="Simulate the rider-bicycle loop from rest at dt = 5 ms and write a CSV. "
        "Gains in the order of CONVENTIONS.md; write --gains=-111.62,1.8,... when the first "
        "is negative.")
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--speed", required=True, type=float, help="forward speed [m/s]")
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
    p.add_argument("--duration", required=True, type=float, help="seconds to simulate")
    p.add_argument("--out", required=True, metavar="FILE.csv")
    p.add_argument("--plot", metavar="FILE.png", help="also plot the signals")
    p.set_defaults(func=run)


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
        For a bad duration, the wrong number of gains, or ``--haptics off`` with the
        cocontraction model.
    """
    import numpy as np

    from bikeopt.errors import BikeoptInputError
    from bikeopt.io import write_csv
    from bikeopt.loop.closedloop import ClosedLoop
    from bikeopt.model import bicycle, riders

    if not args.duration > 0:
        raise BikeoptInputError("--duration", args.duration, "a duration > 0 s")
    rider = riders.model(args.model)
    if rider.intrinsic and args.haptics == "off":
        raise BikeoptInputError("--haptics", "off", "'on' for the cocontraction model")
    condition = "steering" if rider.intrinsic else f"haptics-{args.haptics}"
    bike = bicycle.plant(condition)
    if rider.predictor:
        rider = rider.with_internal_model(bicycle.learned(condition))
    if len(args.gains) != len(rider.gain_names):
        raise BikeoptInputError("--gains", ",".join(f"{g:g}" for g in args.gains),
                                f"{len(rider.gain_names)} values: {','.join(rider.gain_names)}")
    loop = ClosedLoop(bike, args.speed, rider)
    n = int(round(args.duration / loop.dt))
    t = loop.dt * np.arange(n)
    w = np.zeros(n)
    for amplitude, duration, start in args.pulse:
        w[(t >= start - 1e-12) & (t < start + duration - 1e-12)] += amplitude
    sim = loop.simulate(w, args.gains)
    columns = {"time": t, "w": w}
    names = ("phidot", "deltadot", "phi", "delta") + (("T_delta", "T_ref", "T_int")
                                                      if rider.intrinsic else ("psi", "T_delta"))
    columns.update({name: sim[name] for name in names})
    write_csv(args.out, columns)
    rho = loop.spectral_radius(args.gains)
    print(f"{args.model} at {args.speed} m/s: {n} steps written to {args.out} "
          f"(closed loop {'stable' if rho < 1 else 'UNSTABLE'}, spectral radius {rho:.6f})")
    if args.plot:
        from bikeopt.plots import save
        from bikeopt.plots.closedloop import signals_figure

        save(signals_figure(sim, title=f"{args.model}, {args.speed} m/s"), args.plot)
        print(f"plot written to {args.plot}")
    return 0
