"""``bikeopt eig``: eigenvalues against speed, weave and capsize speeds, root-locus plot."""

from __future__ import annotations

import json

from bikeopt.cli.common import speed_range
from bikeopt.cli.outputs import add_force


def register(sub) -> None:
    """Add the ``bikeopt eig`` subcommand and its options.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        Subcommands of the ``bikeopt`` parser (:func:`bikeopt.cli.main.build_parser`).
    """
    p = sub.add_parser("eig", help="eigenvalues against speed; weave and capsize speeds",
                       description="Eigenvalues of the bicycle against forward speed (Fig. 3.3).")
    p.add_argument("--bicycle", required=True, choices=["benchmark", "steer-by-wire"],
                   help="bicycle preset")
    p.add_argument("--haptics", choices=["on", "off"], default="on",
                   help="steer-by-wire haptic feedback (default on)")
    p.add_argument("--speeds", type=speed_range, default=(0.0, 10.0, 0.01),
                   metavar="START:STOP:STEP", help="speed grid in m/s, within 0-20 "
                   "(default 0:10:0.01)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="write the root-locus plot")
    add_force(p, "the --plot file")
    p.set_defaults(func=run)


def run(args) -> int:
    """Print the weave and capsize speeds and the stable range; optionally plot the root locus.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt eig`` (``bikeopt eig --help``).

    Returns
    -------
    int
        Exit status: 0.

    Raises
    ------
    BikeoptInputError
        For ``--haptics off`` with the benchmark bicycle, speeds outside 0-20 m/s, or a
        ``--plot`` file that may not be written.
    """
    from bikeopt.cli.outputs import plot_output, policy
    from bikeopt.errors import BikeoptInputError
    from bikeopt.limits import check_speed
    from bikeopt.model import bicycle, eigen

    if args.bicycle == "benchmark" and args.haptics == "off":
        raise BikeoptInputError("--haptics", "off", "'on' for the benchmark bicycle "
                                "(haptics off exists only for steer-by-wire)")
    start, stop, _ = args.speeds
    for label, value in (("START", start), ("STOP", stop)):
        check_speed(f"--speeds {label}", value, allow_zero=True)
    plot = plot_output(args.plot, args.force)
    bike = bicycle.preset(args.bicycle, args.haptics)
    analysis = eigen.analyse(bike, eigen.speed_grid(*args.speeds))
    if plot is not None:
        from bikeopt.plots import save
        from bikeopt.plots.bicycle import root_locus

        with policy(args):
            save(root_locus(analysis), plot, field="--plot")
    if args.json:
        print(json.dumps(analysis.to_dict()))
    else:
        def fmt(v):
            return "none in range" if v is None else f"{v:.12g} m/s"

        print(f"{analysis.bicycle}")
        print(f"  weave speed:   {fmt(analysis.weave_speed)}")
        print(f"  capsize speed: {fmt(analysis.capsize_speed)}")
        ranges = ", ".join(f"{lo:.4g}-{hi:.4g} m/s" for lo, hi in analysis.stable_ranges)
        print(f"  stable range:  {ranges or 'none in range'}")
        if args.plot:
            print(f"  plot written to {args.plot}")
    return 0
