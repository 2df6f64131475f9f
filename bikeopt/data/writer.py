"""Write datasets: run files, ground truth and the manifest, each file atomically.

Every file is written to a temporary name and moved into place (:mod:`bikeopt.io`: links and
special files are never replaced), and the manifest is written last: a generation that is
killed half-way leaves a folder without a manifest (or with the previous manifest removed
first), never a dataset that looks complete.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from bikeopt.data.fingerprint import fingerprint
from bikeopt.data.format import COLUMNS, FORMAT_NAME, Run, units_for
from bikeopt.data.manifest import MANIFEST, Manifest, RunEntry
from bikeopt.data.runfiles import encode_run
from bikeopt.errors import BikeoptInputError
from bikeopt.io import atomic_write_bytes, files_named_by, path_kind

TRUTH = "truth.json"
TRUTH_DIR = "truth"
FILE_FORMATS = ("npy", "csv")


def dumps_json(obj) -> bytes:
    """Canonical JSON bytes (sorted keys, no NaN): the same object gives the same bytes.

    Parameters
    ----------
    obj : object
        A JSON-serializable object without NaN or infinity.

    Returns
    -------
    bytes
        UTF-8 JSON with an indentation of 1 and a final newline.
    """
    return (json.dumps(obj, indent=1, sort_keys=True, allow_nan=False) + "\n").encode("utf-8")


def write_run(folder: Path, run: Run, suffix: str = ".npy", truth_signals: dict | None = None,
              truth_order: tuple | None = None) -> tuple[RunEntry, dict | None]:
    """Write ``runs/<run_id><suffix>`` (and ``truth/<run_id>.npy``) atomically.

    Parameters
    ----------
    folder : str or Path
        Dataset folder.
    run : Run
        The run to write.
    suffix : {".npy", ".csv"}
        Run file format.
    truth_signals : dict of str -> ndarray, optional
        Noise-free signals of the run, written to ``truth/<run_id>.npy``.
    truth_order : tuple of str, optional
        Field order of the truth file (default: the dict's order).

    Returns
    -------
    entry : RunEntry
        The manifest entry, with the file's SHA-256 and the fingerprint of its columns (the
        columns decode from either format to exactly these values).
    truth_info : dict or None
        ``{"file", "sha256"}`` of the truth file, if one was written.
    """
    folder = Path(folder)
    columns = {"time": run.time, **run.signals}
    data = encode_run(columns, COLUMNS, suffix)
    rel = f"runs/{run.run_id}{suffix}"
    atomic_write_bytes(folder / rel, data)
    entry = RunEntry(file=rel, n_samples=run.n_samples,
                     sha256=hashlib.sha256(data).hexdigest(), **run.metadata(),
                     fingerprint=fingerprint(columns))
    truth_info = None
    if truth_signals is not None:
        order = tuple(truth_order or truth_signals)
        tdata = encode_run(truth_signals, order, ".npy")
        trel = f"{TRUTH_DIR}/{run.run_id}.npy"
        atomic_write_bytes(folder / trel, tdata)
        truth_info = {"file": trel, "sha256": hashlib.sha256(tdata).hexdigest()}
    return entry, truth_info


def check_folder(path, overwrite: bool, field: str = "path", owned=(MANIFEST, TRUTH),
                 subfolders=("runs", TRUTH_DIR)) -> list[str]:
    """Check that a dataset (or raw folder) may be written into ``path``; nothing is changed.

    ``path`` must be a folder or not exist. Without ``overwrite`` it must not hold any of
    ``owned`` or a non-empty one of ``subfolders``. Links among them are refused either way,
    since writing there would write outside the folder.

    Parameters
    ----------
    path : str or Path
        The folder to write.
    overwrite : bool
        Whether earlier output may be replaced (``--force``).
    field : str
        Named in errors (``--out``).
    owned : tuple of str
        Files of the folder's format (a manifest, the truth).
    subfolders : tuple of str
        Folders of the format (``runs``, ``truth``).

    Returns
    -------
    list of str
        The names of ``owned`` and ``subfolders`` that are taken.
    """
    path = Path(path)
    kind = path_kind(path)
    if kind == "a symbolic link":
        raise BikeoptInputError(field, str(path), "a folder that is not a symbolic link "
                                "(bikeopt never writes through a link)")
    if kind not in (None, "a folder"):
        raise BikeoptInputError(field, str(path), f"a folder (this is {kind})")
    for name in (*owned, *subfolders):
        if path_kind(path / name) == "a symbolic link":
            raise BikeoptInputError(field, str(path / name), "a file or folder that is not a "
                                    "symbolic link (it would write outside the folder)")
    taken = [n for n in owned if path_kind(path / n) is not None]
    taken += [n + "/" for n in subfolders
              if path_kind(path / n) == "a folder" and any((path / n).iterdir())]
    if taken and not overwrite:
        raise BikeoptInputError(field, str(path), f"a folder without earlier output (it "
                                f"holds {', '.join(taken)}; --force, or overwrite=True, "
                                "replaces the files bikeopt wrote there)")
    return taken


def prepare_folder(path, overwrite: bool, owned=(MANIFEST, TRUTH),
                   subfolders=("runs", TRUTH_DIR), manifest: str = MANIFEST) -> None:
    """Make ``path`` ready for a new dataset (or raw folder), destroying nothing foreign.

    Nothing bikeopt did not write is removed (docs/limits.md, "Overwrite rules"). After
    :func:`check_folder`, with ``overwrite`` the previous manifest is removed first (a killed
    generation never looks complete), then the regular files it named inside the folder
    (:func:`bikeopt.io.files_named_by`); any other file stays.

    Parameters
    ----------
    path : str or Path
        The folder to write (created).
    overwrite : bool
        Whether earlier output may be replaced.
    owned, subfolders : tuple of str
        As for :func:`check_folder`.
    manifest : str
        The manifest's file name, whose named files are removed with ``overwrite``.
    """
    path = Path(path)
    if check_folder(path, overwrite, "path", owned, subfolders):
        previous = files_named_by(path, manifest)
        if path_kind(path / manifest) == "a regular file":
            (path / manifest).unlink()
        for file in previous:
            if path_kind(file) == "a regular file":
                file.unlink()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BikeoptInputError("path", str(path), f"a folder bikeopt can create "
                                f"({exc.strerror})") from None


class DatasetWriter:
    """Write a dataset run by run (so a large one never has to be held in memory).

    Parameters
    ----------
    path : str or Path
        Dataset folder (created).
    kind : {"lateral", "steering"}
        Perturbation kind of every run.
    sample_rate : float
        Sample rate of every run [Hz].
    file_format : {"npy", "csv"}
        Run file format (docs/data.md); CSV for small sets and exchange, npy for large ones.
    overwrite : bool
        Replace an existing dataset in ``path`` (see :func:`prepare_folder`).

    Notes
    -----
    Use :meth:`add` for each run, then :meth:`close` (which writes truth and manifest).
    """

    def __init__(self, path, kind: str, sample_rate: float, file_format: str = "npy",
                 overwrite: bool = False):
        if file_format not in FILE_FORMATS:
            raise BikeoptInputError("file_format", file_format, f"one of {list(FILE_FORMATS)}")
        self.path = Path(path)
        self.kind = kind
        self.sample_rate = float(sample_rate)
        self.suffix = "." + file_format
        self.entries: list[RunEntry] = []
        self.truth_runs: dict[str, dict] = {}
        units_for(kind)  # unknown kinds fail here, before anything is written
        prepare_folder(self.path, overwrite)

    def add(self, run: Run, truth_signals: dict | None = None,
            truth_order: tuple | None = None) -> RunEntry:
        """Write one run file (and its noise-free truth signals, if given).

        Parameters
        ----------
        run : Run
            The run; its perturbation and sample rate must be the dataset's.
        truth_signals : dict of str to ndarray, optional
            Noise-free signals and inputs of the run, written to ``truth/<run_id>.npy``.
        truth_order : tuple of str, optional
            Field order of the truth file (default: the dict's order).

        Returns
        -------
        RunEntry
            The run's manifest entry, with the file's SHA-256.
        """
        if run.perturbation != self.kind or run.sample_rate != self.sample_rate:
            raise BikeoptInputError(f"run {run.run_id!r}", (run.perturbation, run.sample_rate),
                                    f"({self.kind!r}, {self.sample_rate}) like the dataset")
        entry, truth_info = write_run(self.path, run, self.suffix, truth_signals, truth_order)
        self.add_written(entry, truth_info)
        return entry

    def add_written(self, entry: RunEntry, truth_info: dict | None = None) -> None:
        """Record a run whose files :func:`write_run` already wrote (e.g. in a worker process).

        Parameters
        ----------
        entry : RunEntry
            The manifest entry :func:`write_run` returned.
        truth_info : dict, optional
            ``{"file", "sha256"}`` of the run's truth file, if one was written.
        """
        self.entries.append(entry)
        if truth_info is not None:
            self.truth_runs[entry.run_id] = truth_info

    def close(self, truth: dict | None = None, description: str = "",
              generator: dict | None = None) -> Manifest:
        """Write ``truth.json`` (if ``truth`` is given) and then the manifest.

        The truth's ``signals`` key is filled with the truth file of each run.

        Parameters
        ----------
        truth : dict, optional
            Ground truth (generator settings, gains per run, ...) for ``truth.json``.
        description : str
            Free text for the manifest.
        generator : dict, optional
            Generator name, version, settings and their hash, for the manifest.

        Returns
        -------
        Manifest
            The manifest written.

        Raises
        ------
        BikeoptInputError
            If no run was added.
        """
        if not self.entries:
            raise BikeoptInputError("runs", 0, "at least one run before close()", str(self.path))
        truth_name = None
        if truth is not None:
            truth = dict(truth, format=FORMAT_NAME + "-truth",
                         signals={k: self.truth_runs[k] for k in sorted(self.truth_runs)})
            atomic_write_bytes(self.path / TRUTH, dumps_json(truth))
            truth_name = TRUTH
        units = units_for(self.kind)
        manifest = Manifest(kind=self.kind, sample_rate=self.sample_rate,
                            channels=tuple((c, units[c]) for c in COLUMNS),
                            runs=tuple(self.entries), truth=truth_name,
                            description=description, generator=generator)
        atomic_write_bytes(self.path / MANIFEST, manifest.dumps().encode("utf-8"))
        return manifest


def write_dataset(path, runs, *, kind: str | None = None, file_format: str = "npy",
                  truth: dict | None = None, description: str = "",
                  overwrite: bool = False) -> Path:
    """Write ``runs`` (a :class:`~bikeopt.data.format.Dataset` or runs) as a dataset folder.

    Parameters
    ----------
    path : str or Path
        Folder to create.
    runs : Dataset or iterable of Run
        All with the same perturbation kind and sample rate.
    kind : str, optional
        Default: the first run's perturbation.
    file_format : {"npy", "csv"}
        Run file format.
    truth : dict, optional
        Ground truth to write as ``truth.json`` (a loaded dataset's own truth is not copied
        unless given here).
    description : str
        Free text for the manifest.
    overwrite : bool
        Replace an existing dataset in ``path``.

    Returns
    -------
    Path
        The dataset folder.
    """
    runs = tuple(runs.runs if hasattr(runs, "runs") else runs)
    if not runs:
        raise BikeoptInputError("runs", 0, "at least one run to write", str(path))
    kind = kind or runs[0].perturbation
    writer = DatasetWriter(path, kind, runs[0].sample_rate, file_format, overwrite)
    for run in runs:
        writer.add(run)
    writer.close(truth=truth, description=description)
    return Path(path)
