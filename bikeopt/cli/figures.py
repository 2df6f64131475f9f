"""``bikeopt figures closedloop``: the closed-loop figures with the thesis gains."""

from __future__ import annotations

from bikeopt.cli.outputs import add_force

FILES = ("models_after_first_pull.png", "prediction_roll_rate.png", "torque_decomposition.png")
"""What ``closedloop_figures`` writes into ``--out``."""


def register(sub) -> None:
    """Add the ``bikeopt figures`` subcommand and its options.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        Subcommands of the ``bikeopt`` parser (:func:`bikeopt.cli.main.build_parser`).
    """
    p = sub.add_parser("figures", help="closed-loop figures (Figs. 3.15-3.17, 4.9)",
                       description="Write the closed-loop figures with the thesis's gains.")
    p.add_argument("topic", choices=["closedloop"])
    p.add_argument("--out", default="results/figures", help="folder (default results/figures)")
    add_force(p, "figures of an earlier run")
    p.set_defaults(func=run)


def run(args) -> int:
    """Write the closed-loop figures with the thesis's gains into ``--out``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt figures`` (``bikeopt figures --help``).

    Returns
    -------
    int
        Exit status: 0.
    """
    from bikeopt.cli.outputs import folder_output, policy
    from bikeopt.plots.thesis_figures import closedloop_figures

    out = folder_output(args.out, args.force, "--out", FILES)
    with policy(args):
        paths = closedloop_figures(out)
    for path in paths:
        print(f"wrote {path}")
    return 0
