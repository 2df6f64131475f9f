"""Write a synthetic raw folder (:mod:`bikeopt.sensors.rawdir`) from ground-truth trajectories.

:func:`write_synthetic_raw_dir` takes truths (from :func:`~bikeopt.sensors.truth.demo_truth` or
from the runs of a synthetic dataset, :func:`truths_from_dataset`) and writes the ride logs, the
two static calibrations, a magnetometer calibration and handlebar oscillation tests, all through
one seeded random generator, plus ``raw.json``. Each ride gets ``lead_in`` seconds of steady
straight running in front (the quiet window), which the conversion trims again, so converted
runs line up sample by sample with their truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from bikeopt.data.runfiles import encode_run
from bikeopt.data.writer import dumps_json, prepare_folder
from bikeopt.errors import BikeoptInputError
from bikeopt.io import atomic_write_bytes, inside, path_kind
from bikeopt.sensors import rawlog, synthetic
from bikeopt.sensors.rawdir import RAW_MANIFEST, RawManifest, RawRun, write_raw_manifest
from bikeopt.sensors.steerbywire import DoublePDGains, Handlebar
from bikeopt.sensors.truth import Truth, demo_truth


@dataclass(frozen=True)
class RideSpec:
    """Metadata of one synthetic ride and its truth.

    Attributes
    ----------
    run_id : str
        Name of the ride (its log file's stem).
    rider : str
        Rider identifier.
    speed : float
        Nominal forward speed [m/s].
    condition : {"haptics-on", "haptics-off"}
        Steer-by-wire haptic feedback.
    subset : {"train", "validation"}
        Which half of the riders the ride belongs to.
    truth : Truth
        The ride's true states and inputs, from which the raw logs are synthesized.
    """

    run_id: str
    rider: str
    speed: float
    condition: str
    subset: str
    truth: Truth


def write_synthetic_raw_dir(out, rides, seed: int = 0,
                            model: synthetic.SensorModel | None = None,
                            gains: DoublePDGains | None = None,
                            handlebar: Handlebar | None = None, lead_in: float = 2.0,
                            n_oscillation: int = 3, spring_stiffness: float = 555.0,
                            moment_arm: float = 0.1, truth_source=None,
                            overwrite: bool = False) -> RawManifest:
    """Write synthetic raw recordings of ``rides`` into folder ``out``.

    Parameters
    ----------
    out : path-like
        Folder to create.
    rides : sequence of RideSpec
    seed : int
        Seed of every random draw (sensor noise of all recordings).
    model, gains, handlebar : optional
        Sensor errors, steer-by-wire controller and handlebar (:mod:`bikeopt.sensors.synthetic`;
        defaults: ``SensorModel()``, ``DoublePDGains()``, ``Handlebar()``).
    lead_in : float
        Seconds of steady straight running prepended to each ride (quiet window, trimmed on
        conversion).
    n_oscillation : int
        Number of handlebar spring-oscillation tests (0: none; the handlebar values are then
        written into ``raw.json``).
    spring_stiffness, moment_arm : float
        ``K`` [N/m] and ``alpha`` [m] of the oscillation tests.
    truth_source : path-like, optional
        A dataset folder whose ``truth.json`` and ``truth/`` files are copied along. Without
        it, the rides' own truths are written (``truth/<run_id>.npy``, fields
        :data:`TRUTH_SIGNALS`, at the rides' rate, lead-in excluded).
    overwrite : bool
        Replace an existing raw folder.

    Returns
    -------
    RawManifest
    """
    model = model or synthetic.SensorModel()
    gains = gains or DoublePDGains()
    handlebar = handlebar or Handlebar()
    out = Path(out)

    prepare_folder(out, overwrite, owned=RAW_OWNED, subfolders=RAW_SUBFOLDERS,
                   manifest=RAW_MANIFEST)
    rides = list(rides)
    if not rides:
        raise BikeoptInputError("rides", 0, "at least one ride", str(out))
    rng = np.random.default_rng(seed)
    upright, vertical = synthetic.static_logs(model, rng=rng)
    rawlog.write_raw_log(out / "calibration/upright.csv", upright)
    rawlog.write_raw_log(out / "calibration/vertical.csv", vertical)
    mag = None
    if model.magnetometer:
        mag = "calibration/magnetometer.csv"
        rawlog.write_raw_log(out / mag, synthetic.magnetometer_calibration_log(model, rng=rng))
    osc = []
    for i in range(n_oscillation):
        amplitude = float(rng.uniform(0.15, 0.35) * rng.choice([-1.0, 1.0]))
        name = f"calibration/oscillation_{i + 1:02d}.csv"
        rawlog.write_raw_log(out / name, synthetic.oscillation_log(
            handlebar, spring_stiffness, moment_arm, amplitude, model=model))
        osc.append(name)
    runs = []
    for ride in rides:
        columns = synthetic.ride_log(ride.truth.shifted(lead_in), model, gains, handlebar, rng)
        name = f"runs/{ride.run_id}.csv"
        rawlog.write_raw_log(out / name, columns)
        runs.append(RawRun(run_id=ride.run_id, file=name, rider=ride.rider, speed=ride.speed,
                           condition=ride.condition, subset=ride.subset, quiet=lead_in,
                           trim_start=lead_in))
    truth = "truth.json"
    if truth_source is not None:
        source = Path(truth_source)
        if (source / "truth.json").is_file():
            _copy_truth(source, out)
        else:
            truth = None
    else:
        _write_truth(out, rides, seed, lead_in)
    manifest = RawManifest(
        folder=out, sample_rate=model.sample_rate, upright="calibration/upright.csv",
        vertical="calibration/vertical.csv", magnetometer=mag, oscillation_files=tuple(osc),
        spring_stiffness=spring_stiffness if osc else None,
        moment_arm=moment_arm if osc else None,
        handlebar=None if osc else (handlebar.inertia, handlebar.damping),
        runs=tuple(runs), truth=truth, imu_position=tuple(model.imu_position))
    write_raw_manifest(manifest)
    return manifest


RAW_OWNED = (RAW_MANIFEST, "truth.json")
RAW_SUBFOLDERS = ("runs", "calibration", "truth")
"""What a raw folder holds: ``prepare_folder`` refuses these when taken (without overwrite)."""


def _copy_truth(source: Path, out: Path) -> None:
    """Copy a dataset's truth.json and the regular files of its truth/ folder (links and files
    outside the dataset are skipped), each atomically."""
    atomic_write_bytes(out / "truth.json", (source / "truth.json").read_bytes())
    if path_kind(source / "truth") != "a folder":
        return
    for file in sorted((source / "truth").iterdir()):
        if path_kind(file) == "a regular file" and inside(file, source):
            atomic_write_bytes(out / "truth" / file.name, file.read_bytes())


TRUTH_SIGNALS = ("time", "w", "phidot", "deltadot", "phi", "delta", "psi", "psidot", "T_delta",
                 "speed")
"""Fields of the ``truth/<run_id>.npy`` files a synthetic raw folder writes for its rides."""


def _write_truth(out: Path, rides, seed: int, lead_in: float) -> None:
    signals = {}
    for ride in rides:
        t = ride.truth
        cols = {k: getattr(t, k) for k in TRUTH_SIGNALS if k != "time"}
        cols["time"] = t.time - t.time[0]
        rel = f"truth/{ride.run_id}.npy"
        atomic_write_bytes(out / rel, encode_run(cols, TRUTH_SIGNALS, ".npy"))
        signals[ride.run_id] = {"file": rel}
    atomic_write_bytes(out / "truth.json", dumps_json({
        "generator": {"name": "bikeopt.sensors.synthdir", "seed": seed, "lead_in": lead_in},
        "signals": signals}))


def demo_rides(n: int = 2, seed: int = 0, duration: float = 30.0,
               speeds=(2.6, 3.7, 4.5, 5.6)) -> list:
    """``n`` seeded demo rides, alternating the conditions and cycling through ``speeds``.

    Parameters
    ----------
    n : int
        Number of rides, each with its own rider ``demo01``, ``demo02``, ...
    seed : int
        Seed of the first ride's :func:`~bikeopt.sensors.truth.demo_truth`; ride ``i`` uses
        ``seed + i``.
    duration : float
        Length of each ride [s].
    speeds : sequence of float
        Forward speeds [m/s], used in turn.

    Returns
    -------
    list of RideSpec
    """
    rides = []
    for i in range(n):
        speed = float(speeds[i % len(speeds)])
        condition = ("haptics-on", "haptics-off")[i % 2]
        rides.append(RideSpec(run_id=f"demo{i + 1:02d}_v{speed:g}_{condition}",
                              rider=f"demo{i + 1:02d}", speed=speed, condition=condition,
                              subset="train", truth=demo_truth(seed + i, duration, speed,
                                                               condition)))
    return rides


def read_signal_table(path) -> dict:
    """The fields of a structured ``.npy`` file (a dataset's ``truth/<run_id>.npy``).

    Parameters
    ----------
    path : str or Path
        A one-dimensional structured ``.npy`` array.

    Returns
    -------
    dict of str -> ndarray, shape (N,)
        Field name -> float array, in field order.

    Raises
    ------
    BikeoptInputError
        If the file cannot be read or is not such an array.
    """
    path = Path(path)
    try:
        table = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise BikeoptInputError("file", str(path), f"a readable .npy file ({exc})") from None
    if table.dtype.names is None or table.ndim != 1:
        raise BikeoptInputError("file", str(path), "a one-dimensional structured .npy array")
    return {name: np.asarray(table[name], dtype=float) for name in table.dtype.names}


def truths_from_dataset(dataset) -> list:
    """One :class:`RideSpec` per run of a loaded dataset (:func:`bikeopt.data.load_dataset`).

    Uses the noise-free ``truth/<run_id>.npy`` signals where the dataset has them (synthetic
    experiments, 5 ms grid), otherwise the measured signals. The truth is extended to the
    run's duration by holding its last sample, so the converted run has the same length.

    Parameters
    ----------
    dataset : Dataset
        A loaded lateral dataset.

    Returns
    -------
    list of RideSpec
        In the dataset's run order, each truth at the dataset's sample rate.
    """
    files = ((dataset.truth or {}).get("signals") or {}) if dataset.path else {}
    rides = []
    for run in dataset.runs:
        info = files.get(run.run_id)
        if info and (Path(dataset.path) / info["file"]).is_file():
            path = Path(dataset.path) / info["file"]
            sig = read_signal_table(path)
            source = SimpleNamespace(time=sig["time"], speed=run.speed, signals=sig,
                                     condition=run.condition, run_id=run.run_id)
            truth = Truth.from_run(source).resampled(run.sample_rate)
        else:
            truth = Truth.from_run(SimpleNamespace(
                time=run.time, speed=run.speed, signals=run.signals, condition=run.condition,
                run_id=run.run_id))
        truth = _hold_to(truth, run.n_samples)
        rides.append(RideSpec(run.run_id, run.rider, run.speed, run.condition, run.subset,
                              truth))
    return rides


def _hold_to(truth: Truth, n: int) -> Truth:
    extra = n - truth.time.size
    if extra <= 0:
        return truth
    t = truth.time[0] + truth.dt * np.arange(n)
    values = {k: np.concatenate([getattr(truth, k), np.full(extra, getattr(truth, k)[-1])])
              for k in ("speed", "phi", "delta", "psi", "phidot", "deltadot", "psidot",
                        "T_delta", "w")}
    return Truth(time=t, condition=truth.condition, **values)
