"""``bikeopt fir``: FIR identification of every run, mean and median riders, non-parametric
outputs (thesis 2.3.4, 3.2 steps 1-4)."""

from __future__ import annotations

import sys
from pathlib import Path

from bikeopt.cli.common import names
from bikeopt.cli.outputs import add_force, folder_output, policy
from bikeopt.data import load_dataset
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.experiment import dataset_path
from bikeopt.nonparametric.groups import analyse_riders
from bikeopt.nonparametric.identify import FirSettings, identify_runs
from bikeopt.nonparametric.results import IRFS, NONPARAMETRIC, SUMMARY, write_results
from bikeopt.nonparametric.riders import MeanRider
from bikeopt.plots import save
from bikeopt.plots.nonparametric import fir_vaf_boxplot, mean_irfs, rider_irfs


def add_dataset_arguments(p) -> None:
    """The dataset and FIR options shared by ``bikeopt fir`` and ``bikeopt haptics``.

    Parameters
    ----------
    p : argparse.ArgumentParser
    """
    p.add_argument("dir", metavar="DIR", help="dataset folder (holding manifest.json), or "
                   "default:lateral / default:steering for the built-in synthetic dataset")
    p.add_argument("--out", required=True, metavar="OUT", help="output folder")
    p.add_argument("--length", type=float, default=3.08, help="IRF length [s] (default 3.08)")
    p.add_argument("--threshold", type=float, default=60.0, metavar="VAF",
                   help="exclude runs whose FIR fit VAF [%%] of an exclusion output is below "
                        "this (default 60)")
    p.add_argument("--exclusion-outputs", type=names, default=("delta", "phi"), metavar="LIST",
                   help="outputs checked against the threshold (default delta,phi)")
    p.add_argument("--cutoff", type=float, default=10.0, metavar="HZ",
                   help="zero-phase low-pass of the IRFs [Hz] (default 10)")
    p.add_argument("--method", choices=["pcg", "cholesky"], default="pcg",
                   help="least-squares solver (default pcg)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_force(p, "the files of an earlier run in OUT")


def register(sub) -> None:
    """Add the ``fir`` subcommand to ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    p = sub.add_parser("fir", help="FIR impulse responses, median riders, non-parametric "
                                   "outputs",
                       description="Identify the impulse responses from the perturbation to "
                                   "each output of every run (causal FIR least squares), "
                                   "filter them, exclude poorly fitted runs, pick the mean and "
                                   "median rider per subset and condition, and convolve the "
                                   "median rider's IRFs with every run's perturbation.")
    add_dataset_arguments(p)
    p.add_argument("--outputs", type=names, default=("delta", "phi", "psi", "T_delta"),
                   metavar="LIST", help="outputs to identify (default delta,phi,psi,T_delta)")
    p.add_argument("--np-rate", type=float, default=200.0, metavar="HZ",
                   help="rate of the stored non-parametric outputs [Hz] (default 200, the "
                        "fits' rate; 0: the data's rate)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.set_defaults(func=run)


def open_dataset(text: str):
    """The dataset named on the command line (a folder or ``default:KIND``), loaded.

    Parameters
    ----------
    text : str

    Returns
    -------
    Dataset
    """
    if not text.startswith("default:") and not Path(text).is_dir():
        raise BikeoptInputError("DIR", text, "an existing dataset folder (or default:lateral)")
    return load_dataset(dataset_path(text))


def settings_from(args, outputs) -> FirSettings:
    """The FIR settings of the command line.

    Parameters
    ----------
    args : argparse.Namespace
    outputs : tuple of str
        Signals to identify.

    Returns
    -------
    FirSettings
    """
    return FirSettings(length=args.length, outputs=outputs, vaf_threshold=args.threshold,
                       exclusion_outputs=args.exclusion_outputs, cutoff=args.cutoff,
                       method=args.method)


def check_out(args, files=(), patterns=()) -> Path:
    """``--out`` checked before any work (:func:`bikeopt.cli.outputs.folder_output`).

    Parameters
    ----------
    args : argparse.Namespace
        With ``out`` and ``force``.
    files : sequence of str
        Files the command writes in the folder.
    patterns : sequence of str
        Glob patterns of files it may write.

    Returns
    -------
    Path
    """
    return folder_output(args.out, args.force, "--out", files, patterns)


def print_exclusions(firset) -> None:
    """Print how many runs were identified and why each excluded one was.

    Parameters
    ----------
    firset : FirSet
    """
    excluded = firset.exclusions
    print(f"  runs: {len(firset.runs)} identified, {len(excluded)} excluded "
          f"(FIR fit VAF < {firset.settings.vaf_threshold:g} %)")
    for e in excluded:
        print(f"    excluded {e.run_id}: {e.reason}")


def run(args) -> int:
    """Identify, analyse and write the results (and figures).

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
    """
    if args.np_rate < 0:
        raise BikeoptInputError("--np-rate", args.np_rate, "a rate >= 0 Hz (0: the data's)")
    figures = () if args.no_figures else ("figures/fir-vaf.png",)
    patterns = () if args.no_figures else ("figures/rider-irfs-*.png", "figures/mean-irfs-*.png")
    out = check_out(args, (SUMMARY, IRFS, NONPARAMETRIC) + figures, patterns)
    dataset = open_dataset(args.dir)
    settings = settings_from(args, args.outputs)
    firset = identify_runs(dataset, settings, progress=not args.no_progress)
    analysis = analyse_riders(firset, dataset)
    with policy(args):
        paths = write_results(out, firset, analysis, dataset, args.np_rate or None)
        if not args.no_figures:
            paths.update(write_figures(out / "figures", firset, analysis, dataset.kind))
    print(f"bikeopt fir: {dataset.kind} dataset {dataset.path or args.dir} "
          f"({dataset.sample_rate:g} Hz, {firset.runs[0].lags.size} taps)")
    print_exclusions(firset)
    for g in analysis.groups:
        print(f"  median rider {g.subset}/{g.condition}: {g.median.rider} "
              f"(mean VAF against the mean rider {g.median.score:.1f} %)")
    for run_id, why in analysis.missing:
        print(f"    no non-parametric output for {run_id}: {why}")
    print("  written:")
    for role, path in paths.items():
        print(f"    {role}: {path}")
    sys.stdout.flush()
    return 0


def write_figures(folder: Path, firset, analysis, kind: str) -> dict:
    """Fig. 4.3 (fit VAFs), Fig. 4.4 (rider IRFs per group), Fig. 2.4-style mean bands.

    Parameters
    ----------
    folder : Path
    firset : FirSet
    analysis : RiderAnalysis
    kind : {"lateral", "steering"}

    Returns
    -------
    dict
        Role -> path written.
    """
    lags = firset.runs[0].lags
    outputs = firset.settings.outputs
    paths = {"fig-fir-vaf": save(fir_vaf_boxplot(firset, firset.settings.exclusion_outputs),
                                 folder / "fir-vaf.png")}
    shown = [o for o in ("phi", "delta") if o in outputs] or list(outputs[:2])
    for g in analysis.groups:
        name = f"rider-irfs-{g.subset}-{g.condition}"
        paths[f"fig-{name}"] = save(rider_irfs(g, lags, shown, kind), folder / f"{name}.png")
    for subset in sorted({g.subset for g in analysis.groups}):
        groups = [g for g in analysis.groups if g.subset == subset]
        keyed = {k: {(g.condition,) + key: getattr(g.mean, k)[key] for g in groups
                     for key in g.mean.mean} for k in ("mean", "std", "count")}
        speeds = sorted({v for g in groups for v in g.speeds})
        fig = mean_irfs(MeanRider(**keyed), lags, speeds, outputs,
                        [g.condition for g in groups], kind)
        paths[f"fig-mean-irfs-{subset}"] = save(fig, folder / f"mean-irfs-{subset}.png")
    return paths
