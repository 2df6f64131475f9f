"""A folder of raw steer-by-wire recordings: ``raw.json`` names the rides and calibrations.

Layout (docs/sensors.md, "Raw folder")::

    raw.json                      this manifest
    calibration/upright.csv       static configuration 1 (appendix A), accelerometer columns
    calibration/vertical.csv      static configuration 2 (standing on the rear wheel)
    calibration/magnetometer.csv  optional: the IMU turned through all orientations (B.15)
    calibration/oscillation_*.csv optional: handlebar spring-oscillation tests (C.2)
    runs/<run_id>.csv             one ride log per run (bikeopt.sensors.rawlog columns)
    truth.json, truth/<id>.npy    optional: ground truth of a synthetic experiment

Example ``raw.json``::

    {"format": "bikeopt-raw", "version": 1, "sample_rate": 1000.0,
     "calibration": {"upright": "calibration/upright.csv",
                     "vertical": "calibration/vertical.csv",
                     "magnetometer": "calibration/magnetometer.csv",
                     "oscillation": {"files": ["calibration/oscillation_01.csv"],
                                     "spring_stiffness": 555.0, "moment_arm": 0.1},
                     "handlebar": {"inertia": 0.096, "damping": 0.2663},
                     "imu_position": [0.35, 0.0, -0.95]},
     "runs": [{"run_id": "rider01_v4.5_haptics-on", "file": "runs/rider01_v4.5_haptics-on.csv",
               "rider": "rider01", "speed": 4.5, "condition": "haptics-on",
               "subset": "train", "quiet": 2.0, "trim_start": 2.0}],
     "truth": "truth.json"}

``quiet`` [s] is an initial stretch of steady upright riding (or standing) used for the gyroscope
bias and the initial roll; ``trim_start`` [s] is dropped from the converted run. Both default to 0.
``handlebar`` is used only when there are no oscillation tests; without either, the thesis's
values (C.2) are used. ``imu_position`` [m] is the IMU's position relative to the rear wheel's
contact point in the bicycle frame (x forward, y right, z down, so above the ground ``z < 0``);
the kinematic roll pseudo measurement needs it (docs/sensors.md, "Pseudo measurements").
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from bikeopt.errors import BikeoptInputError
from bikeopt.io import atomic_write_text, inside, read_json

RAW_MANIFEST = "raw.json"
FORMAT_NAME = "bikeopt-raw"
FORMAT_VERSION = 1
_RUN_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_RUN_KEYS = {"run_id", "file", "rider", "speed", "condition", "subset", "quiet", "trim_start"}
_CALIBRATION_KEYS = {"upright", "vertical", "magnetometer", "oscillation", "handlebar",
                     "imu_position"}


@dataclass(frozen=True)
class RawRun:
    """One ride as ``raw.json`` describes it.

    Attributes
    ----------
    run_id : str
        Unique name of the ride: letters, digits and ``_ . + -``.
    file : str
        The ride log, relative to the raw folder.
    rider : str
        Rider identifier.
    speed : float
        Nominal forward speed [m/s].
    condition : {"haptics-on", "haptics-off"}
        Steer-by-wire haptic feedback during the ride.
    subset : {"train", "validation"}
        Which half of the riders the ride belongs to.
    quiet : float
        Initial steady stretch [s] for the gyroscope bias and the initial roll (0: none).
    trim_start : float
        Seconds dropped from the start of the converted run.
    """

    run_id: str
    file: str
    rider: str
    speed: float
    condition: str
    subset: str = "train"
    quiet: float = 0.0
    trim_start: float = 0.0

    def to_json(self) -> dict:
        """The ride as a JSON object of the ``runs`` list of ``raw.json``."""
        return {k: getattr(self, k) for k in ("run_id", "file", "rider", "speed", "condition",
                                               "subset", "quiet", "trim_start")}


@dataclass(frozen=True)
class RawManifest:
    """The parsed ``raw.json``.

    Attributes
    ----------
    folder : Path
        The raw folder; file names are relative to it.
    sample_rate : float
        Sample rate of every recording [Hz].
    upright, vertical : str
        Static calibration files (appendix A).
    magnetometer : str or None
        Magnetometer calibration file (B.15).
    oscillation_files : tuple of str
        Spring-oscillation tests (C.2).
    spring_stiffness, moment_arm : float or None
        ``K`` [N/m] and ``alpha`` [m] of the oscillation tests.
    handlebar : tuple of (float, float) or None
        ``(I_H, b_m)`` given directly.
    runs : tuple of RawRun
        The rides, in ``raw.json`` order.
    truth : str or None
        Ground-truth JSON file, if the recordings are synthetic.
    imu_position : tuple of 3 float or None
        IMU position relative to the rear contact point, bicycle frame, z down [m].
    """

    folder: Path
    sample_rate: float
    upright: str
    vertical: str
    magnetometer: str | None
    oscillation_files: tuple
    spring_stiffness: float | None
    moment_arm: float | None
    handlebar: tuple | None
    runs: tuple
    truth: str | None = None
    imu_position: tuple | None = None

    def path(self, relative: str) -> Path:
        """A file of the folder by its name relative to it.

        Parameters
        ----------
        relative : str
            File name relative to :attr:`folder` (as ``raw.json`` gives it).

        Returns
        -------
        Path
        """
        return self.folder / relative

    def to_json(self) -> dict:
        """The manifest as the JSON object of ``raw.json`` (optional keys only if set)."""
        cal = {"upright": self.upright, "vertical": self.vertical}
        if self.magnetometer:
            cal["magnetometer"] = self.magnetometer
        if self.oscillation_files:
            cal["oscillation"] = {"files": list(self.oscillation_files),
                                  "spring_stiffness": self.spring_stiffness,
                                  "moment_arm": self.moment_arm}
        if self.handlebar:
            cal["handlebar"] = {"inertia": self.handlebar[0], "damping": self.handlebar[1]}
        if self.imu_position is not None:
            cal["imu_position"] = list(self.imu_position)
        out = {"format": FORMAT_NAME, "version": FORMAT_VERSION,
               "sample_rate": self.sample_rate, "calibration": cal,
               "runs": [r.to_json() for r in self.runs]}
        if self.truth:
            out["truth"] = self.truth
        return out


def write_raw_manifest(manifest: RawManifest) -> Path:
    """Write ``raw.json`` into ``manifest.folder``.

    Parameters
    ----------
    manifest : RawManifest
        The manifest; its folder is created if needed.

    Returns
    -------
    Path
        The file written.
    """
    path = manifest.folder / RAW_MANIFEST
    return atomic_write_text(path, json.dumps(manifest.to_json(), indent=1) + "\n")


def read_raw_manifest(folder) -> RawManifest:
    """Read and validate ``folder/raw.json`` (files are checked to exist).

    Parameters
    ----------
    folder : str or Path
        The raw folder.

    Returns
    -------
    RawManifest

    Raises
    ------
    BikeoptInputError
        Naming ``raw.json``, the key and what was expected, for a missing folder or file, bad
        JSON, an unknown key or a bad value.
    """
    folder = Path(folder)
    where = str(folder / RAW_MANIFEST)
    if not (folder / RAW_MANIFEST).is_file():
        raise BikeoptInputError("RAW_DIR", str(folder), f"a folder holding {RAW_MANIFEST}")
    obj = read_json(folder / RAW_MANIFEST, "raw.json")
    if not isinstance(obj, dict) or obj.get("format") != FORMAT_NAME:
        raise BikeoptInputError("format", obj.get("format") if isinstance(obj, dict) else obj,
                                repr(FORMAT_NAME), where)
    if obj.get("version") != FORMAT_VERSION:
        raise BikeoptInputError("version", obj.get("version"), str(FORMAT_VERSION), where)
    rate = _number(obj.get("sample_rate"), "sample_rate", where)
    cal = obj.get("calibration")
    if not isinstance(cal, dict):
        raise BikeoptInputError("calibration", cal, "an object with 'upright' and 'vertical'",
                                where)
    unknown = sorted(set(cal) - _CALIBRATION_KEYS)
    if unknown:
        raise BikeoptInputError("calibration", unknown, f"keys from {sorted(_CALIBRATION_KEYS)}",
                                where)
    upright = _file(folder, cal.get("upright"), "calibration.upright", where)
    vertical = _file(folder, cal.get("vertical"), "calibration.vertical", where)
    magnetometer = None
    if cal.get("magnetometer") is not None:
        magnetometer = _file(folder, cal["magnetometer"], "calibration.magnetometer", where)
    files, stiffness, arm = (), None, None
    if cal.get("oscillation") is not None:
        osc = cal["oscillation"]
        if not isinstance(osc, dict) or not isinstance(osc.get("files"), list) or not osc["files"]:
            raise BikeoptInputError("calibration.oscillation", osc, "an object with a non-empty "
                                    "'files' list, 'spring_stiffness' and 'moment_arm'", where)
        files = tuple(_file(folder, f, f"calibration.oscillation.files[{i}]", where)
                      for i, f in enumerate(osc["files"]))
        stiffness = _number(osc.get("spring_stiffness"), "calibration.oscillation."
                            "spring_stiffness", where)
        arm = _number(osc.get("moment_arm"), "calibration.oscillation.moment_arm", where)
    handlebar = None
    if cal.get("handlebar") is not None:
        h = cal["handlebar"]
        if not isinstance(h, dict):
            raise BikeoptInputError("calibration.handlebar", h, "an object with 'inertia' and "
                                    "'damping'", where)
        handlebar = (_number(h.get("inertia"), "calibration.handlebar.inertia", where),
                     _number(h.get("damping"), "calibration.handlebar.damping", where, zero=True))
    imu_position = None
    if cal.get("imu_position") is not None:
        imu_position = _position(cal["imu_position"], "calibration.imu_position", where)
    runs_obj = obj.get("runs")
    if not isinstance(runs_obj, list) or not runs_obj:
        raise BikeoptInputError("runs", runs_obj, "a non-empty list of run entries", where)
    runs = tuple(_run(folder, r, i, where) for i, r in enumerate(runs_obj))
    ids = [r.run_id for r in runs]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise BikeoptInputError("runs.run_id", dup, "unique run ids", where)
    truth = None
    if obj.get("truth") is not None:
        truth = _file(folder, obj["truth"], "truth", where)
    return RawManifest(folder=folder, sample_rate=rate, upright=upright, vertical=vertical,
                       magnetometer=magnetometer, oscillation_files=files,
                       spring_stiffness=stiffness, moment_arm=arm, handlebar=handlebar,
                       runs=runs, truth=truth, imu_position=imu_position)


def _run(folder: Path, r, i: int, where: str) -> RawRun:
    p = f"runs[{i}]."
    if not isinstance(r, dict):
        raise BikeoptInputError(f"runs[{i}]", r, "a run entry object", where)
    unknown = sorted(set(r) - _RUN_KEYS)
    if unknown:
        raise BikeoptInputError(f"runs[{i}]", unknown, f"keys from {sorted(_RUN_KEYS)}", where)
    run_id = r.get("run_id")
    if not isinstance(run_id, str) or not _RUN_ID.match(run_id):
        raise BikeoptInputError(p + "run_id", run_id, "letters, digits and _ . + - only", where)
    rider = r.get("rider")
    if not isinstance(rider, str) or not rider:
        raise BikeoptInputError(p + "rider", rider, "a non-empty string", where)
    condition = r.get("condition")
    if condition not in ("haptics-on", "haptics-off"):
        raise BikeoptInputError(p + "condition", condition, "'haptics-on' or 'haptics-off'",
                                where)
    subset = r.get("subset", "train")
    if subset not in ("train", "validation"):
        raise BikeoptInputError(p + "subset", subset, "'train' or 'validation'", where)
    return RawRun(run_id=run_id, file=_file(folder, r.get("file"), p + "file", where),
                  rider=rider, speed=_number(r.get("speed"), p + "speed", where),
                  condition=condition, subset=subset,
                  quiet=_number(r.get("quiet", 0.0), p + "quiet", where, zero=True),
                  trim_start=_number(r.get("trim_start", 0.0), p + "trim_start", where,
                                     zero=True))


def _position(value, field: str, where: str) -> tuple:
    expected = ("[x, y, z] in m from the rear contact point, bicycle frame with z down "
                "(an IMU above the ground has z < 0)")
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                  for c in value))
    if not ok or not value[2] < 0:
        raise BikeoptInputError(field, value, expected, where)
    return tuple(float(c) for c in value)


def _number(value, field: str, where: str, zero: bool = False) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not zero):
        raise BikeoptInputError(field, value, "a finite number " + (">= 0" if zero else "> 0"),
                                where)
    return float(value)


def _file(folder: Path, value, field: str, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise BikeoptInputError(field, value, "a file path relative to the raw folder", where)
    p = PurePosixPath(value)
    if p.is_absolute() or ".." in p.parts or "\\" in value:
        raise BikeoptInputError(field, value, "a path inside the raw folder, '/'-separated",
                                where)
    if not (folder / value).is_file():
        raise BikeoptInputError(field, value, f"an existing file in {folder}", where)
    if not inside(folder / value, folder):
        raise BikeoptInputError(field, value, "a file inside the raw folder (this is a link "
                                "to a file outside it)", where)
    return value
