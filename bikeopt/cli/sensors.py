"""``bikeopt sensors``: raw steer-by-wire logs to a dataset (thesis appendices A-C).

Sub-commands: ``convert`` (raw folder -> dataset), ``calibrate`` (print the calibration),
``figures`` (Figs. B.1, B.3, B.4, C.2, C.4 for one ride) and ``synth`` (a synthetic raw folder
from demo rides or from a synthetic dataset's ground truth).
"""

from __future__ import annotations

import json


def register(sub) -> None:
    """Add ``bikeopt sensors`` and its subcommands ``convert, calibrate, figures, synth``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        Subcommands of the ``bikeopt`` parser (:func:`bikeopt.cli.main.build_parser`).
    """
    p = sub.add_parser("sensors", help="raw steer-by-wire logs to states (appendices A-C)",
                       description="Process the steer-by-wire bicycle's raw 1 kHz logs: IMU "
                       "calibration, roll and heading estimation, rider torque; see "
                       "docs/sensors.md.")
    ss = p.add_subparsers(dest="sensors_command", required=True, metavar="SUBCOMMAND",
                          parser_class=type(p))

    c = ss.add_parser("convert", help="convert a raw folder into a dataset")
    c.add_argument("raw_dir", metavar="RAW_DIR", help="folder with raw.json")
    c.add_argument("--out", required=True, metavar="DATASET_DIR", help="dataset folder to write")
    _estimator_options(c)
    c.add_argument("--rate", type=float, metavar="HZ",
                   help="output sample rate (default: the raw rate; e.g. 200)")
    c.add_argument("--format", choices=["npy", "csv"], default="npy",
                   help="run file format (default npy)")
    c.add_argument("--force", action="store_true", help="replace an existing dataset (only "
                   "the files its manifest names are removed)")
    c.set_defaults(func=run_convert)

    k = ss.add_parser("calibrate", help="print the calibration of a raw folder")
    k.add_argument("raw_dir", metavar="RAW_DIR")
    k.add_argument("--json", action="store_true", help="print one JSON object")
    k.set_defaults(func=run_calibrate)

    f = ss.add_parser("figures", help="Figs. B.1, B.3, B.4, C.2, C.4 for one ride")
    f.add_argument("raw_dir", metavar="RAW_DIR")
    f.add_argument("--out", required=True, metavar="FIG_DIR", help="folder for the PNG files")
    f.add_argument("--run", metavar="RUN_ID", help="ride to draw (default: the first)")
    f.add_argument("--force", action="store_true", help="replace figures of an earlier run "
                   "(regular files only)")
    _estimator_options(f)
    f.set_defaults(func=run_figures)

    s = ss.add_parser("synth", help="write a synthetic raw folder with known ground truth")
    s.add_argument("out", metavar="RAW_DIR", help="raw folder to write")
    s.add_argument("--from-dataset", metavar="DATASET_DIR",
                   help="make raw logs of this dataset's runs (its ground truth if it has one)")
    s.add_argument("--rides", type=int, default=2, help="demo rides without --from-dataset "
                   "(default 2)")
    s.add_argument("--duration", type=float, default=30.0, help="demo ride length [s] "
                   "(default 30)")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    s.add_argument("--no-magnetometer", action="store_true", help="logs without magnetometer")
    s.add_argument("--force", action="store_true", help="replace an existing raw folder (only "
                   "the files its raw.json names are removed)")
    s.set_defaults(func=run_synth)


def _estimator_options(p) -> None:
    from bikeopt.sensors.states import HEADING_METHODS, ROLL_METHODS, ROLL_PSEUDO, Settings

    p.add_argument("--roll", choices=ROLL_METHODS, default=Settings.roll,
                   help=f"roll estimator (default {Settings.roll}: the Kalman filter with its "
                   "backward pass)")
    p.add_argument("--roll-pseudo", choices=ROLL_PSEUDO, default=Settings.roll_pseudo,
                   help=f"pseudo measurement of the roll filters (default "
                   f"{Settings.roll_pseudo}: gravity from the accelerometer, needs "
                   "calibration.imu_position in raw.json; sanjurjo: eq. B.5-B.8)")
    p.add_argument("--heading", choices=HEADING_METHODS, default=Settings.heading,
                   help="heading estimator (default auto: the Kalman smoother with the "
                   "magnetometer, else linear)")
    p.add_argument("--steer", choices=["fork", "handlebar"], default="fork",
                   help="encoder for delta (default fork)")
    p.add_argument("--quiet", type=float, default=0.0, metavar="SECONDS",
                   help="quiet window for runs whose raw.json entry gives none (default 0)")


def _settings(args):
    from bikeopt.errors import BikeoptInputError
    from bikeopt.sensors.states import Settings

    if not args.quiet >= 0:
        raise BikeoptInputError("--quiet", args.quiet, "a number of seconds >= 0")
    return Settings(roll=args.roll, roll_pseudo=args.roll_pseudo, heading=args.heading,
                    steer=args.steer, default_quiet=args.quiet)


def _dataset_out(text: str, force: bool, field: str, owned=None, subfolders=None):
    """A dataset or raw folder to write: the output-path rules, then the folder's own."""
    from bikeopt.cli.outputs import folder_output
    from bikeopt.data.writer import check_folder

    kw = {} if owned is None else {"owned": owned, "subfolders": subfolders}
    check_folder(text, force, field, **kw)
    return folder_output(text, force, field)


def run_convert(args) -> int:
    """Convert a raw folder into a dataset (``bikeopt sensors convert``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt sensors convert`` (``bikeopt sensors convert --help``).

    Returns
    -------
    int
        Exit status: 0.

    Raises
    ------
    BikeoptInputError
        For a bad raw folder, log or option, or an existing dataset without ``--force``.
    """
    from bikeopt.cli.outputs import policy
    from bikeopt.sensors import pipeline

    settings = _settings(args)
    out = _dataset_out(args.out, args.force, "--out")
    with policy(args):
        path = pipeline.convert(args.raw_dir, out, settings, sample_rate=args.rate,
                                file_format=args.format, overwrite=args.force,
                                progress=lambda run_id: print(f"  converted {run_id}"))
    print(f"dataset written to {path}")
    return 0


def _calibration_dict(cal) -> dict:
    m = cal.misalignment
    out = {"misalignment_rad": {"phi": m.phi, "theta": m.theta, "psi": m.psi,
                                "inconsistency": m.inconsistency},
           "R_IMU": m.matrix.tolist(),
           "handlebar": {"inertia": cal.handlebar.inertia, "damping": cal.handlebar.damping,
                         "source": cal.handlebar_source}}
    if cal.hard_iron is not None:
        out["hard_iron_uT"] = {"offset": list(cal.hard_iron.offset),
                               "radius": cal.hard_iron.radius,
                               "rms_residual": cal.hard_iron.rms_residual}
    return out


def run_calibrate(args) -> int:
    """Print the calibration of a raw folder, as text or JSON (``bikeopt sensors calibrate``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt sensors calibrate`` (``bikeopt sensors calibrate --help``).

    Returns
    -------
    int
        Exit status: 0.

    Raises
    ------
    BikeoptInputError
        For a bad raw folder or calibration recording.
    """
    from bikeopt.sensors import pipeline
    from bikeopt.sensors.rawdir import read_raw_manifest

    cal = pipeline.calibrate(read_raw_manifest(args.raw_dir))
    d = _calibration_dict(cal)
    if args.json:
        print(json.dumps(d))
        return 0
    m = d["misalignment_rad"]
    print(f"IMU misalignment (A.3-A.5): phi_o = {m['phi']:.6f}, theta_o = {m['theta']:.6f}, "
          f"psi_o = {m['psi']:.6f} rad")
    print("R_IMU (A.6):")
    for row in d["R_IMU"]:
        print("  " + "  ".join(f"{v:10.6f}" for v in row))
    if "hard_iron_uT" in d:
        h = d["hard_iron_uT"]
        print("hard iron (B.16): V = (" + ", ".join(f"{v:.3f}" for v in h["offset"])
              + f") uT, |B| = {h['radius']:.3f} uT")
    h = d["handlebar"]
    print(f"handlebar (C.2): I_H = {h['inertia']:.5f} kg m^2, b_m = {h['damping']:.5f} "
          f"N m s/rad ({h['source']})")
    return 0


FIGURES = ("fig_b1_roll.png", "fig_b3_hard_iron.png", "fig_b4_heading.png", "fig_c2_steer.png",
           "fig_c4_oscillation.png")
"""What ``sensors figures`` may write into ``--out``."""


def run_figures(args) -> int:
    """Write Figs. B.1, B.3, B.4, C.2 and C.4 for one ride (``bikeopt sensors figures``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt sensors figures`` (``bikeopt sensors figures --help``).

    Returns
    -------
    int
        Exit status: 0.

    Raises
    ------
    BikeoptInputError
        For a bad raw folder, ride or option, or figures of an earlier run without
        ``--force``.
    """
    from bikeopt.cli.outputs import folder_output, policy
    from bikeopt.plots.sensors import raw_folder_figures

    settings = _settings(args)
    out = folder_output(args.out, args.force, "--out", FIGURES)
    with policy(args):
        paths = raw_folder_figures(args.raw_dir, out, args.run, settings)
    for path in paths:
        print(f"  wrote {path}")
    return 0


RAW_MEMORY_PER_SAMPLE = 1000
"""Peak memory per raw sample of a demo ride (477 B measured: 30 s and 300 s rides)."""
RAW_DISK_PER_SAMPLE = 300
"""Disk per raw sample of a demo ride: its log and truth files (264 B measured)."""


def _check_raw_size(args, rate: float) -> None:
    """Refuse demo rides that would not fit in memory (one at a time) or on the disk."""
    from bikeopt.errors import require_finite
    from bikeopt.limits import check_disk, check_memory

    samples = (require_finite("--duration", args.duration) + 2.0) * rate  # 2 s lead-in
    what = f"{args.rides:,} ride(s) of {args.duration:g} s at {rate:g} Hz"
    check_memory("--duration", args.duration, 3e8 + samples * RAW_MEMORY_PER_SAMPLE, what)
    check_disk("--rides", args.rides, args.rides * samples * RAW_DISK_PER_SAMPLE, args.out, what)


def run_synth(args) -> int:
    """Write a synthetic raw folder with known ground truth (``bikeopt sensors synth``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``bikeopt sensors synth`` (``bikeopt sensors synth --help``).

    Returns
    -------
    int
        Exit status: 0.

    Raises
    ------
    BikeoptInputError
        For a non-lateral ``--from-dataset``, bad ``--rides``/``--duration`` (also rides
        that would not fit in memory or on the disk), or an existing folder without
        ``--force``.
    """
    from bikeopt.cli.outputs import policy
    from bikeopt.errors import BikeoptInputError
    from bikeopt.sensors import synthdir
    from bikeopt.sensors.synthetic import SensorModel

    out = _dataset_out(args.out, args.force, "RAW_DIR", synthdir.RAW_OWNED,
                       synthdir.RAW_SUBFOLDERS)
    model = SensorModel(magnetometer=not args.no_magnetometer)
    if args.from_dataset:
        from bikeopt.data import load_dataset

        dataset = load_dataset(args.from_dataset)
        if dataset.kind != "lateral":
            raise BikeoptInputError("--from-dataset", dataset.kind, "a lateral dataset (raw "
                                    "logs carry a lateral force transducer)")
        rides = synthdir.truths_from_dataset(dataset)
        source = args.from_dataset
    else:
        if args.rides < 1:
            raise BikeoptInputError("--rides", args.rides, "at least 1")
        if not args.duration >= 5:
            raise BikeoptInputError("--duration", args.duration, "at least 5 s")
        _check_raw_size(args, model.sample_rate)
        rides = synthdir.demo_rides(args.rides, args.seed, args.duration)
        source = None
    with policy(args):
        manifest = synthdir.write_synthetic_raw_dir(out, rides, seed=args.seed, model=model,
                                                    truth_source=source, overwrite=args.force)
    print(f"raw folder with {len(manifest.runs)} rides written to {manifest.folder}")
    return 0
