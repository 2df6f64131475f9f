"""``bikeopt data``: generate synthetic perturbation experiments and validate datasets."""

from __future__ import annotations

import argparse
import sys


def register(sub) -> None:
    """Add the ``bikeopt data`` subcommand and its actions ``synth`` and ``check``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        Subcommands of the ``bikeopt`` parser (:func:`bikeopt.cli.main.build_parser`).
    """
    p = sub.add_parser("data", help="synthetic experiments; validate a dataset",
                       description="Perturbation experiments as data (docs/data.md).")
    cmds = p.add_subparsers(dest="data_command", required=True, metavar="ACTION",
                            parser_class=type(p))

    s = cmds.add_parser("synth", help="generate a synthetic dataset with ground truth",
                        description="Generate synthetic lateral-pull (VDROP riders, Table 3.4) "
                                    "or steering-pulse (cocontraction riders, Table 4.1) "
                                    "experiments, deterministic from the seed. A generation "
                                    "that would not fit in memory or on the disk is refused "
                                    "before it starts (docs/limits.md).",
                        formatter_class=_SynthHelp)
    s.add_argument("--kind", required=True, choices=["lateral", "steering"])
    s.add_argument("--riders", type=int, help="number of riders (default {riders_lateral} "
                   "lateral, {riders_steering} steering)")
    s.add_argument("--seed", type=int, help="root seed (default {seed})")
    s.add_argument("--out", required=True, metavar="DIR", help="dataset folder to create")
    s.add_argument("--format", choices=["npy", "csv"], default="npy",
                   help="run file format (default npy; csv is about 2.5x larger)")
    s.add_argument("--duration", type=float, help="seconds per run (default {duration:g})")
    s.add_argument("--spread", type=float, help="inter-subject spread (default "
                   "{spread_lateral:g} relative for lateral, {spread_steering:g} x Table 4.1's "
                   "SD for steering)")
    s.add_argument("--remnant", type=float, metavar="STD", help="remnant standard deviation "
                   "on the neural command [N m] (default {remnant_lateral:g} lateral, "
                   "{remnant_steering:g} steering)")
    s.add_argument("--model", choices=["zero-delay", "variable-delay", "vdrop", "dop",
                                       "cocontraction"],
                   help="rider model of the generated riders, with its thesis table's gains "
                   "(default vdrop lateral, cocontraction steering; docs/data.md)")
    s.add_argument("--workers", type=int, help="processes (default: the cores, at most 4, "
                   "from 4 riders on; the output does not depend on it)")
    s.add_argument("--force", action="store_true", help="replace a dataset already in DIR "
                   "(only the files its manifest names are removed)")
    s.set_defaults(func=run_synth)

    c = cmds.add_parser("check", help="validate a dataset and print a summary",
                        description="Validate every run of a dataset folder and print riders, "
                                    "speeds, conditions, durations and perturbation counts.")
    c.add_argument("dir", metavar="DIR", help="dataset folder (holding manifest.json), or "
                   "default:lateral / default:steering for a built-in dataset (generated into "
                   "the cache on first use, as 'bikeopt run' does)")
    c.add_argument("--no-checksums", action="store_true",
                   help="skip the SHA-256 check of files against the manifest")
    c.set_defaults(func=run_check)


class _SynthHelp(argparse.HelpFormatter):
    """Fills the ``{...}`` defaults of ``data synth --help`` from bikeopt.data.synthetic, so the
    help can never disagree with the code (imported only when help is shown)."""

    def _get_help_string(self, action):
        text = super()._get_help_string(action) or ""
        if "{" not in text:
            return text
        from bikeopt.data import synthetic as syn

        return text.format(
            riders_lateral=syn.default_settings("lateral").riders,
            riders_steering=syn.default_settings("steering").riders, seed=syn.DEFAULT_SEED,
            duration=syn.SynthSettings.duration, spread_lateral=syn.SPREAD["lateral"],
            spread_steering=syn.SPREAD["steering"], remnant_lateral=syn.REMNANT_STD["lateral"],
            remnant_steering=syn.REMNANT_STD["steering"])


def run_synth(args) -> int:
    """Generate a synthetic dataset with ground truth (``bikeopt data synth``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt data synth`` (``bikeopt data synth --help``).

    Returns
    -------
    int
        Exit status: 0.

    Raises
    ------
    BikeoptInputError
        For bad generator settings, a generation that would not fit in memory or on the
        disk, or an existing dataset without ``--force``.
    """
    from bikeopt.cli.outputs import folder_output, policy
    from bikeopt.data.sizes import check_size
    from bikeopt.data.synthetic import default_settings, default_workers, synthesize
    from bikeopt.data.writer import check_folder
    from bikeopt.errors import BikeoptInputError, require_finite

    changes = {}
    for option, name in (("duration", "duration"), ("spread", "spread"),
                         ("remnant", "remnant_std")):
        value = getattr(args, option)
        if value is not None:
            changes[name] = require_finite(f"--{option}", value)
    if args.model is not None:
        changes["model"] = args.model
    if args.workers is not None and args.workers < 1:
        raise BikeoptInputError("--workers", args.workers, "an integer >= 1")
    if args.riders is not None and args.riders < 1:
        raise BikeoptInputError("--riders", args.riders, "an integer >= 1")
    settings = default_settings(args.kind, riders=args.riders, seed=args.seed, **changes)
    workers = args.workers or (default_workers() if settings.riders >= 4 else 1)
    check_folder(args.out, args.force, "--out")
    check_size(settings, "." + args.format, workers, args.out, ("--riders", "--duration"))
    out = folder_output(args.out, args.force)
    n_runs = settings.riders * len(settings.speeds) * len(settings.conditions)
    riders = f"{settings.riders} rider{'s' if settings.riders != 1 else ''}"
    print(f"generating {n_runs} {settings.kind} runs of {settings.duration:g} s ({riders}) "
          f"into {out} ...", flush=True)
    with policy(args):
        path = synthesize(settings, out, file_format=args.format, overwrite=args.force,
                          workers=workers)
    print(f"wrote {n_runs} {settings.kind} runs ({riders}, seed {settings.seed}) to {path}")
    return 0


def run_check(args) -> int:
    """Validate a dataset and print its summary and every problem (``bikeopt data check``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt data check`` (``bikeopt data check --help``).

    Returns
    -------
    int
        Exit status: 0 when every run passed, 2 otherwise.

    Raises
    ------
    BikeoptInputError
        For a missing or invalid manifest.
    """
    from pathlib import Path

    from bikeopt.data.identity import dataset_identity
    from bikeopt.data.loader import check_dataset
    from bikeopt.data.summary import summary_text
    from bikeopt.estimation.experiment import dataset_path

    folder = args.dir
    if folder.startswith("default:") and not Path(folder).exists():  # as problems name data
        folder = dataset_path(folder)
    report = check_dataset(folder, verify_checksums=not args.no_checksums)
    if report.dataset is not None and report.dataset.runs:
        print(summary_text(report.dataset))
    if report.ok:
        print("OK: every run passed validation")
        identity = dataset_identity(folder)
        how = ({"recipe": "by the recipe that generated it: every run matches its hash and "
                          "fingerprint",
                "content": "by the bytes of its files"})[identity.basis]
        print(f"identity {identity.digest[:16]}..., {how} (docs/data.md, 'Identity')")
        return 0
    n = len(report.manifest.runs)
    print(f"FAILED: {len(report.problems)} problem(s) in {n} run(s):", file=sys.stderr)
    for _, message in report.problems:
        print(f"  {message}", file=sys.stderr)
    return 2
