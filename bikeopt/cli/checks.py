"""``bikeopt checks FIT.json``: a fit's model checks, printed, and their figure."""

from __future__ import annotations

from bikeopt.cli.outputs import add_force


def register(sub) -> None:
    """Add the ``bikeopt checks`` subcommand and its options.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        Subcommands of the ``bikeopt`` parser (:func:`bikeopt.cli.main.build_parser`).
    """
    p = sub.add_parser("checks", help="a fit's residual tests (model checks) and their figure",
                       description="Print a fit's model checks (residuals against the past "
                       "perturbation per channel, Ljung 1999 sec. 16.6; held-out VAF) with "
                       "their verdict, and draw them.")
    p.add_argument("fit", metavar="FIT.json", help="a fit result written by bikeopt")
    p.add_argument("--plot", metavar="FILE.png",
                   help="write the cross-correlations against lag with their bands")
    add_force(p, "the --plot file")
    p.set_defaults(func=run)


def run(args) -> int:
    """Print the fit's model checks; optionally draw them.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt checks`` (``bikeopt checks --help``).

    Returns
    -------
    int
        Exit status: 0 when the model passes, 3 when the checks reject it.

    Raises
    ------
    BikeoptInputError
        For a file that is not a fit result, a fit without model checks (made before them),
        or a ``--plot`` file that may not be written.
    """
    from bikeopt.cli.outputs import plot_output, policy
    from bikeopt.errors import BikeoptInputError
    from bikeopt.estimation.modelchecks import ModelChecks
    from bikeopt.estimation.result import FitResult

    plot = plot_output(args.plot, args.force)
    result = FitResult.load(args.fit)
    record = result.diagnostics.get("model_checks")
    if not isinstance(record, dict) or "cross_correlation" not in record:
        why = record.get("error") if isinstance(record, dict) else None
        raise BikeoptInputError("fit", args.fit, "a fit with model checks (a fit made before "
                                "bikeopt had them has none: refit it)"
                                + (f"; its checks failed: {why}" if why else ""))
    checks = ModelChecks.from_dict(record)
    print(f"{result.problem.name} ({result.estimator} estimator): model checks at level "
          f"{checks.level:g}")
    for line in checks.lines():
        print(f"  {line}")
    if plot is not None:
        from bikeopt.plots import save
        from bikeopt.plots.modelchecks import plot_model_checks

        with policy(args):
            save(plot_model_checks(checks, title=result.problem.name), plot, field="--plot")
        print(f"wrote {plot}")
    return 3 if checks.rejected else 0
