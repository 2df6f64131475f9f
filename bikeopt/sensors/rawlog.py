"""The steer-by-wire bicycle's raw 1 kHz CSV logs: columns, loader and validation.

A raw log is a CSV file with one header line and one row per sample. Columns (SI units, the unit
in the name):

=============================  ========  =================================================
column                         unit      meaning
=============================  ========  =================================================
``time_s``                     s         sample time, uniform at the sample rate
``handlebar_angle_rad``        rad       handlebar encoder ``theta``
``fork_angle_rad``             rad       fork encoder ``delta``
``torque_handlebar_Nm``        N m       handlebar controller output ``T_PDH`` (eq. 2.2)
``torque_fork_Nm``             N m       fork controller output ``T_PDF`` (eq. 2.1)
``velocity_ms``                m/s       forward speed
``accelerometer_{x,y,z}_ms2``  m/s^2     IMU specific force, sensor axes (nominally x
                                         forward, y right, z down)
``gyroscope_{x,y,z}_rads``     rad/s     IMU angular velocity, sensor axes
``magnetometer_{x,y,z}_uT``    uT        optional (all three or none)
``analog_force_transducer_N``  N         lateral perturbation force at the seat post
=============================  ========  =================================================

The column names of the bicycle's own firmware log are accepted as aliases (``angle_hand_rad``,
``accelX_mss``, ``start_time`` in microseconds, ...) and its bookkeeping columns are ignored; see
:data:`ALIASES` and :data:`IGNORED`. Every problem raises
:class:`~bikeopt.errors.BikeoptInputError` naming the file, the column or row and what was
expected.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bikeopt.errors import BikeoptInputError, require_positive
from bikeopt.io import atomic_write_text

TIME = "time_s"
ACCELEROMETER = ("accelerometer_x_ms2", "accelerometer_y_ms2", "accelerometer_z_ms2")
GYROSCOPE = ("gyroscope_x_rads", "gyroscope_y_rads", "gyroscope_z_rads")
MAGNETOMETER = ("magnetometer_x_uT", "magnetometer_y_uT", "magnetometer_z_uT")
RIDE_COLUMNS = (TIME, "handlebar_angle_rad", "fork_angle_rad", "torque_handlebar_Nm",
                "torque_fork_Nm", "velocity_ms") + ACCELEROMETER + GYROSCOPE + (
                "analog_force_transducer_N",)
"""Required columns of a ride log, in the order :func:`write_raw_log` writes them."""
KNOWN_COLUMNS = RIDE_COLUMNS + MAGNETOMETER

KINDS = {
    "ride": RIDE_COLUMNS,
    "static": (TIME,) + ACCELEROMETER,
    "magnetometer": (TIME,) + MAGNETOMETER,
    "oscillation": (TIME, "handlebar_angle_rad"),
}
"""Required columns per kind of recording: a ride, a static calibration configuration
(appendix A), a magnetometer calibration (B.15) and a handlebar spring-oscillation test (C.2)."""

ALIASES = {
    "angle_hand_rad": ("handlebar_angle_rad", 1.0),
    "angle_fork_rad": ("fork_angle_rad", 1.0),
    "accelX_mss": ("accelerometer_x_ms2", 1.0),
    "accelY_mss": ("accelerometer_y_ms2", 1.0),
    "accelZ_mss": ("accelerometer_z_ms2", 1.0),
    "gyroX_rads": ("gyroscope_x_rads", 1.0),
    "gyroY_rads": ("gyroscope_y_rads", 1.0),
    "gyroZ_rads": ("gyroscope_z_rads", 1.0),
    "start_time": (TIME, 1e-6),
}
"""Firmware header name -> (column, scale to SI)."""
IGNORED = frozenset({"write_time_us", "index", "end_time", "pedal_cadence_rads", "countspedal",
                     "countswheel", "analog_torque_sensor_Nm"})
"""Firmware bookkeeping columns that are read past."""


@dataclass(frozen=True, eq=False)
class RawLog:
    """A validated raw recording.

    Attributes
    ----------
    path : str
        The file it came from.
    kind : str
        One of :data:`KINDS`.
    sample_rate : float
        Nominal sample rate [Hz].
    columns : dict of str -> ndarray, shape (N,)
        Every known column present, by canonical name (``time_s`` included).
    """

    path: str
    kind: str
    sample_rate: float
    columns: dict

    @property
    def time(self) -> np.ndarray:
        """Sample times [s] (the ``time_s`` column), shape (N,)."""
        return self.columns[TIME]

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise BikeoptInputError("column", name, f"one of {sorted(self.columns)}", self.path)
        return self.columns[name]

    def vectors(self, names) -> np.ndarray:
        """Columns stacked as an (N, 3) array, e.g. ``log.vectors(GYROSCOPE)``.

        Parameters
        ----------
        names : sequence of str
            Three canonical column names (x, y, z), e.g. :data:`GYROSCOPE`.

        Returns
        -------
        ndarray, shape (N, 3)
            In the columns' unit, sensor axes.
        """
        return np.stack([self[n] for n in names], axis=-1)

    @property
    def has_magnetometer(self) -> bool:
        """Whether the log has the three magnetometer columns."""
        return all(n in self.columns for n in MAGNETOMETER)


def write_raw_log(path, columns: dict) -> Path:
    """Write columns (canonical names, arrays of equal length) as a raw-log CSV file.

    Parameters
    ----------
    path : str or Path
        The CSV file (its folder is created); written through a temporary file and
        ``os.replace``.
    columns : dict of str -> array_like, shape (N,)
        Canonical column names (module docstring) -> values in their SI unit; written in the
        canonical column order with 9 significant digits.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    order = [c for c in KNOWN_COLUMNS if c in columns]
    unknown = sorted(set(columns) - set(KNOWN_COLUMNS))
    if unknown:
        raise BikeoptInputError("columns", unknown, f"names from {list(KNOWN_COLUMNS)}", str(path))
    data = np.column_stack([np.asarray(columns[c], dtype=float) for c in order])
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", header=",".join(order), comments="", fmt="%.9g")
    return atomic_write_text(path, buf.getvalue())


def load_raw_log(path, kind: str = "ride", sample_rate: float = 1000.0,
                 tolerance: float = 0.1) -> RawLog:
    """Read and validate a raw log.

    Parameters
    ----------
    path : path-like
        CSV file.
    kind : {"ride", "static", "magnetometer", "oscillation"}
        Which columns are required (:data:`KINDS`); other known columns may be present.
    sample_rate : float
        Expected sample rate [Hz].
    tolerance : float
        Largest accepted deviation of one sample interval from ``1/sample_rate``, as a fraction
        of it (timer jitter).

    Returns
    -------
    RawLog

    Raises
    ------
    BikeoptInputError
        Missing file, missing, unknown or duplicate columns, a partial magnetometer, empty,
        non-numeric, NaN or infinite cells, too few rows, non-increasing or irregular time, or a
        sample rate other than ``sample_rate``.
    """
    where = str(path)
    if kind not in KINDS:
        raise BikeoptInputError("kind", kind, f"one of {sorted(KINDS)}", where)
    sample_rate = require_positive("sample_rate", sample_rate, where)
    if not Path(path).is_file():
        raise BikeoptInputError("file", where, "an existing CSV file")
    header, scales, rows = _read_csv(Path(path))
    names = list(header)
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise BikeoptInputError("columns", duplicates, "each column once", where)
    missing = [c for c in KINDS[kind] if c not in names]
    present_mag = [c for c in MAGNETOMETER if c in names]
    if present_mag and len(present_mag) < 3:
        missing += [c for c in MAGNETOMETER if c not in names]
    if missing:
        raise BikeoptInputError("columns", missing, f"present (a {kind} log needs "
                                f"{list(KINDS[kind])})", where)
    data = _to_array(rows, header, where)
    columns = {name: data[:, j] * scales[j] for j, name in enumerate(header)}
    _check_time(columns[TIME], sample_rate, tolerance, where)
    return RawLog(path=where, kind=kind, sample_rate=sample_rate, columns=columns)


def _read_csv(path: Path):
    where = str(path)
    try:
        with open(path, newline="") as fh:
            reader = csv.reader(fh)
            raw_header = next(reader, None)
            rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise BikeoptInputError("file", where, f"a readable CSV text file ({exc})") from None
    if raw_header is None:
        raise BikeoptInputError("file", where, "a header line and data rows (file is empty)")
    raw_header = [h.strip() for h in raw_header]
    # The firmware ends every line with a comma: drop a trailing empty column.
    trailing = bool(raw_header) and raw_header[-1] == ""
    if trailing:
        raw_header = raw_header[:-1]
    keep, header, scales, unknown = [], [], [], []
    for j, name in enumerate(raw_header):
        if name in IGNORED:
            continue
        canonical, scale = ALIASES.get(name, (name, 1.0))
        if canonical not in KNOWN_COLUMNS:
            unknown.append(name or f"<empty name in column {j + 1}>")
            continue
        keep.append(j)
        header.append(canonical)
        scales.append(scale)
    if unknown:
        raise BikeoptInputError("columns", unknown, f"known raw-log columns {list(KNOWN_COLUMNS)}"
                                " (or firmware names)", where)
    width = len(raw_header)
    table = []
    for i, row in enumerate(rows, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if trailing and len(row) == width + 1 and not row[-1].strip():
            row = row[:-1]
        if len(row) != width:
            raise BikeoptInputError(f"row {i}", f"{len(row)} fields", f"{width} fields like the "
                                    "header", where)
        table.append([row[j] for j in keep])
    if not table:
        raise BikeoptInputError("file", where, "at least one data row after the header")
    return header, np.array(scales), table


def _to_array(rows, header, where) -> np.ndarray:
    try:
        data = np.array(rows, dtype=float)
    except ValueError:
        for i, row in enumerate(rows, start=2):
            for name, cell in zip(header, row, strict=True):
                try:
                    float(cell)
                except ValueError:
                    raise BikeoptInputError(f"{name} (row {i})", cell, "a number",
                                            where) from None
        raise  # pragma: no cover - float() accepted every cell but the array did not
    bad = ~np.isfinite(data)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise BikeoptInputError(f"{header[j]} (row {i + 2})", data[i, j], "a finite number",
                                where)
    return data


def _check_time(t: np.ndarray, sample_rate: float, tolerance: float, where: str) -> None:
    if t.size < 2:
        raise BikeoptInputError("rows", t.size, "at least 2 samples", where)
    steps = np.diff(t)
    back = np.flatnonzero(steps <= 0)
    if back.size:
        i = back[0]
        raise BikeoptInputError(f"{TIME} (row {i + 3})", float(t[i + 1]),
                                f"a time after the previous row's {t[i]!r} s (strictly "
                                "increasing)", where)
    dt = 1.0 / sample_rate
    median = float(np.median(steps))
    if abs(median - dt) > tolerance * dt:
        raise BikeoptInputError("sample rate", f"{1.0 / median:.6g} Hz",
                                f"{sample_rate:g} Hz (median interval {dt:g} s)", where)
    off = np.flatnonzero(np.abs(steps - dt) > tolerance * dt)
    if off.size:
        i = off[0]
        raise BikeoptInputError(f"{TIME} (row {i + 3})", float(t[i + 1]),
                                f"{t[i] + dt:.9g} s: interval {steps[i]:.6g} s is not "
                                f"{dt:g} s within {100 * tolerance:g} % (irregular time)", where)
