"""Load and validate a dataset folder.

:func:`load_dataset` reads the manifest, then every run file, and checks each run against the
rules of docs/data.md before anything is returned:

- the manifest names only files that exist (and the truth file, if it names one);
- each file has exactly the columns of :data:`~bikeopt.data.format.COLUMNS`;
- it has the manifest's ``n_samples`` rows (``runs of mismatched length``);
- every value is finite (no NaN, no infinity);
- time increases strictly, at the manifest's sample rate (median step within
  :data:`RATE_TOLERANCE`), on a regular grid (every step within :data:`JITTER_TOLERANCE`);
- every signal stays within its physical plausibility limit (:data:`bikeopt.limits.PLAUSIBLE`);
- the measured ``speed`` column averages to the run's nominal speed within
  :data:`SPEED_TOLERANCE`;
- every file lies inside the dataset folder once links are resolved (a link to a file outside
  is refused unread), and no two runs name the same file;
- the file's SHA-256 matches the manifest, where the manifest gives one;
- conditions, subsets, perturbation kinds and units are the known ones (manifest parser).

A failure raises :class:`~bikeopt.errors.BikeoptInputError` naming the file, the column or row,
and what was expected. ``skip_invalid=True`` instead leaves bad runs out, warns, and lists them in
``Dataset.skipped``: nothing is ever loaded half-way silently.
"""

from __future__ import annotations

import hashlib
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bikeopt.data.format import COLUMNS, SIGNALS, Dataset, Run
from bikeopt.data.manifest import Manifest, RunEntry, read_manifest
from bikeopt.data.runfiles import decode_run
from bikeopt.errors import BikeoptInputError
from bikeopt.io import inside, read_json
from bikeopt.limits import plausible_limit

RATE_TOLERANCE = 1e-3
"""Largest relative difference between the median time step and ``1 / sample_rate``."""
JITTER_TOLERANCE = 1e-2
"""Largest deviation of any single time step from ``1 / sample_rate``, relative to it."""
SPEED_TOLERANCE = 0.1
"""Largest relative difference between the mean measured speed and the nominal run speed."""


@dataclass(frozen=True)
class CheckReport:
    """What :func:`check_dataset` found: the manifest, the runs that passed and the problems.

    Attributes
    ----------
    manifest : Manifest
        The parsed manifest.
    dataset : Dataset or None
        The runs that passed validation (the failed ones listed in its ``skipped``).
    problems : tuple of (str, str)
        ``(file, message)`` pairs, the file being a run file or the truth file; empty when the
        dataset is valid.
    """

    manifest: Manifest
    dataset: Dataset | None
    problems: tuple

    @property
    def ok(self) -> bool:
        """Whether no problem was found."""
        return not self.problems


def load_dataset(path, *, skip_invalid: bool = False, verify_checksums: bool = True) -> Dataset:
    """Load the dataset in folder ``path``, validating every run.

    Parameters
    ----------
    path : str or Path
        Dataset folder (holding ``manifest.json``).
    skip_invalid : bool
        Leave out runs that fail validation (with a warning, and listed in
        ``Dataset.skipped``) instead of raising on the first. Manifest errors always raise.
    verify_checksums : bool
        Check each file's SHA-256 against the manifest where it gives one.

    Returns
    -------
    Dataset

    Raises
    ------
    BikeoptInputError
        The first problem found, naming the file, the column or row, and what was expected.
    """
    folder = Path(path)
    manifest = read_manifest(folder)
    shared = _shared_files(folder, manifest)
    if shared:
        raise BikeoptInputError(*shared[0][1:], str(folder / "manifest.json"))
    truth = _read_truth(folder, manifest)
    runs, skipped = [], []
    for entry in manifest.runs:
        try:
            runs.append(load_run(folder, entry, manifest.sample_rate, verify_checksums))
        except BikeoptInputError as exc:
            if not skip_invalid:
                raise
            skipped.append((entry.run_id, str(exc)))
    if skipped:
        warnings.warn(f"{folder}: {len(skipped)} of {len(manifest.runs)} runs failed validation "
                      f"and were left out (first: {skipped[0][1]})", stacklevel=2)
    return Dataset(kind=manifest.kind, sample_rate=manifest.sample_rate, runs=tuple(runs),
                   path=folder, truth=truth, skipped=tuple(skipped))


def check_dataset(path, *, verify_checksums: bool = True) -> CheckReport:
    """Validate every run of the dataset at ``path`` and collect all problems.

    Used by ``bikeopt data check``. Manifest errors raise, since no run can be read without it.

    Parameters
    ----------
    path : str or Path
        Dataset folder (holding ``manifest.json``).
    verify_checksums : bool
        Check each file's SHA-256 against the manifest where it gives one.

    Returns
    -------
    CheckReport

    Raises
    ------
    BikeoptInputError
        For a missing or invalid manifest.
    """
    folder = Path(path)
    manifest = read_manifest(folder)
    problems = [(file, str(BikeoptInputError(*args, str(folder / "manifest.json"))))
                for file, *args in _shared_files(folder, manifest)]
    try:
        truth = _read_truth(folder, manifest)
    except BikeoptInputError as exc:
        truth = None
        problems.append((manifest.truth, str(exc)))
    runs = []
    for entry in manifest.runs:
        try:
            runs.append(load_run(folder, entry, manifest.sample_rate, verify_checksums))
        except BikeoptInputError as exc:
            problems.append((entry.file, str(exc)))
    dataset = Dataset(kind=manifest.kind, sample_rate=manifest.sample_rate, runs=tuple(runs),
                      path=folder, truth=truth,
                      skipped=tuple((f, m) for f, m in problems if f != manifest.truth))
    return CheckReport(manifest=manifest, dataset=dataset, problems=tuple(problems))


def _shared_files(folder: Path, manifest: Manifest) -> list:
    """``(file, field, value, expected)`` for each run whose file, links resolved, is another
    run's file too (the manifest parser already caught two spellings of one path)."""
    owner: dict[str, int] = {}
    found = []
    for i, entry in enumerate(manifest.runs):
        real = os.path.realpath(folder / entry.file)
        if real in owner:
            found.append((entry.file, f"runs[{i}].file", entry.file,
                          f"a file of its own (it is the file of runs[{owner[real]}], "
                          f"{manifest.runs[owner[real]].file!r}, through a link)"))
        owner.setdefault(real, i)
    return found


def _inside_file(folder: Path, relative: str, field: str, what: str) -> Path:
    """``folder / relative`` after checking it is a regular file inside ``folder`` once links
    are resolved; a file outside is refused without being opened (nothing of it is echoed)."""
    path = folder / relative
    where = str(folder / "manifest.json")
    if not path.is_file():
        raise BikeoptInputError(field, relative, f"an existing file ({what}; looked for "
                                f"{path})", where)
    if not inside(path, folder):
        raise BikeoptInputError(field, relative, f"a file inside the dataset folder ({what}; "
                                "it is a link to a file outside, which bikeopt does not read)",
                                where)
    return path


def _read_truth(folder: Path, manifest: Manifest):
    if manifest.truth is None:
        return None
    path = _inside_file(folder, manifest.truth, "truth", "named by the manifest's truth")
    return read_json(path, "truth")


def read_run_bytes(folder: Path, entry: RunEntry, verify_checksum: bool = True) -> bytes:
    """The bytes of a run's file, checked to lie inside the dataset folder and to match.

    The file must exist inside the folder once links are resolved, and match its checksum.

    Parameters
    ----------
    folder : Path
        Dataset folder.
    entry : RunEntry
        The run's manifest entry (its ``file`` and ``sha256``).
    verify_checksum : bool
        Compare the SHA-256 of the bytes with ``entry.sha256`` where the manifest gives one.

    Returns
    -------
    bytes

    Raises
    ------
    BikeoptInputError
        If the file is missing, lies outside the folder, or its checksum differs.
    """
    path = _inside_file(folder, entry.file, "file",
                        f"named by the manifest for run {entry.run_id!r}")
    data = path.read_bytes()
    if verify_checksum and entry.sha256 is not None:
        digest = hashlib.sha256(data).hexdigest()
        if digest != entry.sha256:
            raise BikeoptInputError("sha256", digest, f"{entry.sha256} (the manifest's "
                                    "checksum: the file changed after it was written)", str(path))
    return data


def load_run(folder: Path, entry: RunEntry, sample_rate: float,
             verify_checksum: bool = True) -> Run:
    """Read one run file and validate it (see the module docstring).

    Parameters
    ----------
    folder : str or Path
        Dataset folder.
    entry : RunEntry
        The run's manifest entry.
    sample_rate : float
        The manifest's sample rate [Hz], which the time column must match.
    verify_checksum : bool
        Compare the file's SHA-256 with ``entry.sha256`` where the manifest gives one.

    Returns
    -------
    Run

    Raises
    ------
    BikeoptInputError
        The first rule the file breaks, naming the file, the column or row.
    """
    folder = Path(folder)
    data = read_run_bytes(folder, entry, verify_checksum)
    where = str(folder / entry.file)
    columns = decode_run(data, Path(entry.file).suffix, where)
    validate_columns(columns, entry, sample_rate, where)
    return Run(run_id=entry.run_id, rider=entry.rider, speed=entry.speed,
               condition=entry.condition, perturbation=entry.perturbation, subset=entry.subset,
               sample_rate=sample_rate, time=columns["time"],
               signals={name: columns[name] for name in SIGNALS})


def validate_columns(columns: dict, entry: RunEntry, sample_rate: float, where: str) -> None:
    """Check the decoded columns of a run against the manifest entry (module docstring rules).

    Parameters
    ----------
    columns : dict of str -> ndarray
        Every name of :data:`~bikeopt.data.format.COLUMNS` -> shape (N,) array, as decoded by
        :func:`~bikeopt.data.runfiles.decode_run`.
    entry : RunEntry
        The run's manifest entry (``n_samples`` and nominal ``speed``).
    sample_rate : float
        The manifest's sample rate [Hz].
    where : str
        The file, for the error message.

    Raises
    ------
    BikeoptInputError
        Naming ``where`` (the file), the column and row, and what was expected.
    """
    n = columns["time"].shape[0]
    if n != entry.n_samples:
        raise BikeoptInputError("rows", n, f"{entry.n_samples} samples (the manifest's n_samples "
                                f"for run {entry.run_id!r})", where)
    for name in COLUMNS:
        bad = np.flatnonzero(~np.isfinite(columns[name]))
        if bad.size:
            row = int(bad[0])
            raise BikeoptInputError(f"column {name!r}, row {row}", float(columns[name][row]),
                                    f"a finite number ({bad.size} non-finite value(s) in this "
                                    "column)", where)
    for name in SIGNALS:
        limit, unit, reason = plausible_limit(name, entry.perturbation)
        bad = np.flatnonzero(np.abs(columns[name]) > limit)
        if bad.size:
            row = int(bad[0])
            raise BikeoptInputError(f"column {name!r}, row {row}", float(columns[name][row]),
                                    f"|{name}| <= {limit:.6g} {unit}, its physical plausibility "
                                    f"limit ({reason}; docs/limits.md); {bad.size} value(s) "
                                    "outside", where)
    _validate_time(columns["time"], sample_rate, where)
    mean_speed = float(np.mean(columns["speed"]))
    if abs(mean_speed - entry.speed) > SPEED_TOLERANCE * entry.speed:
        raise BikeoptInputError("column 'speed' (mean)", round(mean_speed, 6),
                                f"within {SPEED_TOLERANCE:.0%} of the run's nominal speed "
                                f"{entry.speed} m/s", where)


def _validate_time(t: np.ndarray, sample_rate: float, where: str) -> None:
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        row = int(bad[0]) + 1
        raise BikeoptInputError(f"column 'time', row {row}", float(t[row]),
                                f"a time after the previous row's {float(t[row - 1])!r} s "
                                "(time must increase strictly)", where)
    period = 1.0 / sample_rate
    measured = 1.0 / float(np.median(dt))
    if not math.isclose(measured, sample_rate, rel_tol=RATE_TOLERANCE):
        raise BikeoptInputError("sample rate (from column 'time')", f"{measured:.6g} Hz",
                                f"{sample_rate:g} Hz (the manifest's sample_rate)", where)
    irregular = np.flatnonzero(np.abs(dt - period) > JITTER_TOLERANCE * period)
    if irregular.size:
        row = int(irregular[0]) + 1
        raise BikeoptInputError(f"column 'time', row {row}", f"step {dt[row - 1]:.6g} s",
                                f"a regular step of {period:.6g} s (within "
                                f"{JITTER_TOLERANCE:.0%}); resample irregular recordings "
                                "onto a regular grid first", where)
