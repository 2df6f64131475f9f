"""``bikeopt haptics``: the chapter-2 comparison of haptic feedback on and off (thesis 2.3.5,
2.4): PSC of the steer angle, VAF of the roll IRFs, relative steer delay, t-tests."""

from __future__ import annotations

from bikeopt.cli.fir import (
    add_dataset_arguments,
    check_out,
    open_dataset,
    print_exclusions,
    settings_from,
)


def register(sub) -> None:
    """Add the ``bikeopt haptics`` subcommand and its options.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        Subcommands of the ``bikeopt`` parser (:func:`bikeopt.cli.main.build_parser`).
    """
    p = sub.add_parser("haptics", help="chapter 2: haptics on against off (PSC, VAF, delay, "
                                       "t-tests)",
                       description="Compare the haptics-on and haptics-off runs of a lateral "
                                   "dataset per speed: power spectral centroid of the steer "
                                   "angle (two-sample t-test), VAF between the roll IRFs and "
                                   "the relative delay of the steer IRFs (one-sample t-test).")
    add_dataset_arguments(p)
    p.add_argument("--psc-signal", choices=["measured", "fir"], default="measured",
                   help="steer signal of the PSC: measured, or the smoothed FIR model output "
                        "(default measured)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.set_defaults(func=run)


FILES = ("haptics.json", "haptics.md")
FIGURES = ("figures/psc.png", "figures/mean-irfs.png", "figures/vaf-delay.png")


def run(args) -> int:
    """Compare haptics on and off per speed; write the JSON, the Markdown report and figures.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt haptics`` (``bikeopt haptics --help``).

    Returns
    -------
    int
        Exit status: 0.

    Raises
    ------
    BikeoptInputError
        For a bad dataset, output folder (earlier files without ``--force``, a link) or FIR
        setting.
    """
    from bikeopt.cli.outputs import policy
    from bikeopt.nonparametric import report
    from bikeopt.nonparametric.haptics import analyse_haptics
    from bikeopt.nonparametric.identify import identify_runs

    out = check_out(args, FILES + (() if args.no_figures else FIGURES))
    dataset = open_dataset(args.dir)
    settings = settings_from(args, ("delta", "phi"))
    firset = identify_runs(dataset, settings, progress=not args.no_progress)
    analysis = analyse_haptics(firset, dataset, psc_signal=args.psc_signal)
    table = report.table(analysis)
    lines = report.sentences(analysis)
    with policy(args):
        paths = _write(out, args, firset, analysis, dataset, settings, table, lines)
    print(f"bikeopt haptics: {dataset.kind} dataset {dataset.path or args.dir}")
    print_exclusions(firset)
    print(table)
    for line in lines:
        print(line)
    print("written:")
    for role, path in paths.items():
        print(f"  {role}: {path}")
    return 0


def _markdown(table: str, lines: list[str], analysis) -> str:
    head = ("# Haptic feedback on against off (thesis chapter 2)\n\n"
            f"PSC of the {analysis.psc_signal} steer angle below 5 Hz (eq. 2.7), two-sample "
            "t-test on against off; VAF_phi between the off and on roll IRFs (variance form, "
            "eq. 2.8); relative steer delay by maximum cross-correlation (negative: haptics on "
            "lags), one-sample t-test against 0. M, SD: mean and sample standard deviation "
            "over riders.\n\n")
    excluded = ", ".join(analysis.excluded) or "none"
    return head + table + "\n\n" + "\n".join(f"- {s}" for s in lines) + \
        f"\n\nExcluded runs: {excluded}\n"


def _write(out, args, firset, analysis, dataset, settings, table, lines) -> dict:
    from bikeopt.io import atomic_write_text
    from bikeopt.nonparametric import report
    from bikeopt.nonparametric.results import provenance, write_json

    paths = {"json": write_json(out / FILES[0],
                                {**provenance(dataset, settings), **report.to_json(analysis)}),
             "report": atomic_write_text(out / FILES[1], _markdown(table, lines, analysis))}
    if not args.no_figures:
        from bikeopt.plots import save
        from bikeopt.plots.nonparametric import haptics_boxplots, mean_irfs, psc_scatter

        lags = firset.runs[0].lags
        speeds = [c.speed for c in analysis.speeds]
        figures = out / "figures"
        paths["fig-psc"] = save(psc_scatter(analysis), figures / "psc.png")
        paths["fig-mean-irfs"] = save(mean_irfs(analysis.mean, lags, speeds,
                                                kind=dataset.kind), figures / "mean-irfs.png")
        paths["fig-vaf-delay"] = save(haptics_boxplots(analysis), figures / "vaf-delay.png")
    return paths
