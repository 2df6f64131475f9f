"""A raw folder to a dataset: calibrate from its recordings, estimate and convert every ride.

:func:`calibrate` reads the calibration recordings of a raw folder (appendix A misalignment,
B.15 hard iron, C.2-C.4 handlebar) into a :class:`~bikeopt.sensors.states.SensorCalibration`;
:func:`convert` estimates the states of every ride of the folder with
:func:`bikeopt.sensors.states.estimate_states` and writes them as a dataset with
:mod:`bikeopt.data`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from bikeopt.data import Run
from bikeopt.data.resample import resample_run
from bikeopt.data.writer import DatasetWriter
from bikeopt.errors import BikeoptInputError
from bikeopt.sensors import rawlog, torque
from bikeopt.sensors.calibration import from_static_logs
from bikeopt.sensors.magnetometer import fit_hard_iron
from bikeopt.sensors.rawdir import RawManifest, RawRun, read_raw_manifest
from bikeopt.sensors.states import SensorCalibration, Settings, estimate_states
from bikeopt.sensors.steerbywire import Handlebar
from bikeopt.sensors.synthdir import read_signal_table


def calibrate(manifest: RawManifest, knot_spacing: float = 0.05) -> SensorCalibration:
    """Calibrate from the recordings named in a raw manifest.

    Parameters
    ----------
    manifest : RawManifest
    knot_spacing : float
        Spline knot spacing for the oscillation tests [s] (their oscillation is slow, about
        1.7 Hz, and a wider spacing keeps encoder quantization out of the accelerations).
    """
    rate = manifest.sample_rate
    upright = rawlog.load_raw_log(manifest.path(manifest.upright), "static", rate)
    vertical = rawlog.load_raw_log(manifest.path(manifest.vertical), "static", rate)
    mis = from_static_logs(upright, vertical)
    hard_iron = None
    if manifest.magnetometer:
        log = rawlog.load_raw_log(manifest.path(manifest.magnetometer), "magnetometer", rate)
        hard_iron = fit_hard_iron(log.vectors(rawlog.MAGNETOMETER), where=log.path)
    if manifest.oscillation_files:
        tests = []
        for f in manifest.oscillation_files:
            log = rawlog.load_raw_log(manifest.path(f), "oscillation", rate)
            tests.append((log.time, log["handlebar_angle_rad"]))
        fit = torque.fit_handlebar(tests, manifest.spring_stiffness, manifest.moment_arm,
                                   knot_spacing=knot_spacing)
        return SensorCalibration(mis, hard_iron, fit.handlebar, "oscillation tests",
                                 manifest.imu_position)
    if manifest.handlebar:
        return SensorCalibration(mis, hard_iron, Handlebar(*manifest.handlebar), "raw.json",
                                 manifest.imu_position)
    return SensorCalibration(mis, hard_iron, imu_position=manifest.imu_position)

def convert(raw_dir, out, settings: Settings | None = None, sample_rate: float | None = None,
            file_format: str = "npy", overwrite: bool = False, progress=None) -> Path:
    """Convert every run of a raw folder into a dataset folder.

    Parameters
    ----------
    raw_dir : path-like
        Folder with ``raw.json`` (:mod:`bikeopt.sensors.rawdir`).
    out : path-like
        Dataset folder to create (:mod:`bikeopt.data` format).
    settings : Settings, optional
        Default ``Settings()``.
    sample_rate : float, optional
        Output rate [Hz] (anti-alias resampled with :mod:`bikeopt.data.resample`); default the
        raw rate.
    file_format : {"npy", "csv"}
    overwrite : bool
        Replace a dataset already in ``out``.
    progress : callable, optional
        Called with each run id as it is done.

    Returns
    -------
    Path
        ``out``.
    """
    settings = settings or Settings()
    manifest = read_raw_manifest(raw_dir)
    calibration = calibrate(manifest)
    rate = manifest.sample_rate if sample_rate is None else float(sample_rate)
    if not (math.isfinite(rate) and rate > 0):
        raise BikeoptInputError("sample_rate", sample_rate, "a rate > 0 Hz")
    truth, truth_files = _read_truth(manifest)
    writer = DatasetWriter(out, "lateral", rate, file_format, overwrite)
    for entry in manifest.runs:
        run = _convert_run(manifest, entry, calibration, settings)
        if rate != manifest.sample_rate:
            run = resample_run(run, rate)
        truth_signals = truth_files.get(entry.run_id)
        writer.add(run, truth_signals=truth_signals[0] if truth_signals else None,
                   truth_order=truth_signals[1] if truth_signals else None)
        if progress:
            progress(entry.run_id)
    writer.close(truth=truth, description=_description(manifest, calibration, settings))
    return Path(out)


def _convert_run(manifest: RawManifest, entry: RawRun, calibration: SensorCalibration,
                 settings: Settings):
    log = rawlog.load_raw_log(manifest.path(entry.file), "ride", manifest.sample_rate)
    states = estimate_states(log, calibration, settings, entry.quiet or settings.default_quiet,
                             entry.trim_start)
    return Run(run_id=entry.run_id, rider=entry.rider, speed=entry.speed,
               condition=entry.condition, perturbation="lateral", subset=entry.subset,
               sample_rate=manifest.sample_rate, time=states.time, signals=states.signals)


def _read_truth(manifest: RawManifest):
    """Ground truth carried over from a synthetic raw folder: (truth.json object, run id ->
    (signals, order))."""
    if manifest.truth is None:
        return None, {}

    where = str(manifest.path(manifest.truth))
    try:
        truth = json.loads(manifest.path(manifest.truth).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BikeoptInputError("truth", where, f"valid JSON ({exc})") from None
    files = {}
    for run_id, info in dict(truth.get("signals") or {}).items():
        path = manifest.path(info["file"])
        if path.is_file() and path.suffix == ".npy":
            signals = read_signal_table(path)
            files[run_id] = (signals, tuple(signals))
    truth = {k: v for k, v in truth.items() if k not in ("signals", "format")}
    return truth, files


def _description(manifest: RawManifest, calibration: SensorCalibration,
                 settings: Settings) -> str:
    mis = calibration.misalignment
    return (f"Converted from the raw steer-by-wire logs in {manifest.folder} by bikeopt sensors "
            f"(roll {settings.roll}, roll pseudo measurement {settings.roll_pseudo}, heading "
            f"{settings.heading}); IMU misalignment "
            f"({mis.phi:.6f}, {mis.theta:.6f}, {mis.psi:.6f}) rad; handlebar I_H = "
            f"{calibration.handlebar.inertia:.5g} kg m^2, b_m = "
            f"{calibration.handlebar.damping:.5g} N m s/rad ({calibration.handlebar_source}).")
