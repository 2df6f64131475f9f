"""Built-in default datasets, generated on first use into a seed-checked cache.

The cache folder is ``$BIKEOPT_CACHE`` or ``~/.cache/bikeopt``; datasets live in its
``datasets/`` sub-folder, named ``<kind>-seed<seed>-<key>`` where ``key`` starts the SHA-256
of the generator version and all generator settings (:meth:`SynthSettings.digest`). A cached
dataset is used only if its manifest carries that same settings hash and every file matches its
SHA-256 (checked while loading); otherwise it is regenerated. Generation writes into a temporary
folder that is renamed into place when complete, so a killed generation never leaves a dataset
that looks complete, and two processes generating at once do not mix their files.

``default_dataset(kind, sample_rate=200)`` returns the default dataset resampled to 200 Hz (the
fits' rate); the resampled copy is cached too, keyed by the source's manifest hash and the
anti-alias filter settings.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import uuid
from pathlib import Path

from bikeopt.data import resample as resampling
from bikeopt.data.format import Dataset
from bikeopt.data.loader import load_dataset
from bikeopt.data.manifest import MANIFEST, read_manifest
from bikeopt.data.synthetic import SynthSettings, default_settings, default_workers, synthesize
from bikeopt.data.writer import TRUTH_DIR, DatasetWriter
from bikeopt.errors import BikeoptInputError

RESAMPLER_VERSION = 1


def cache_root(cache=None) -> Path:
    """Folder of cached datasets: ``cache`` or ``$BIKEOPT_CACHE`` or ``~/.cache/bikeopt``,
    plus ``datasets``."""
    base = cache or os.environ.get("BIKEOPT_CACHE") or Path.home() / ".cache" / "bikeopt"
    return Path(base) / "datasets"


def default_dataset(kind: str = "lateral", sample_rate: float | None = None, *, cache=None,
                    workers: int | None = None, verbose: bool = True) -> Dataset:
    """The built-in synthetic dataset of ``kind``, generated into the cache on first use.

    Parameters
    ----------
    kind : {"lateral", "steering"}
        ``lateral``: 20 riders x (2.8, 3.6, 4.7, 5.7 m/s) x haptics on/off, 60 s each, VDROP
        riders around thesis Table 3.4. ``steering``: 14 riders x (2.68, 3.68, 4.49, 5.63 m/s),
        cocontraction riders from Table 4.1. Both recorded at 1000 Hz with ground truth.
    sample_rate : float, optional
        Resample to this rate [Hz] (e.g. 200 for the fits); default: as recorded (1000 Hz).
    cache : str or Path, optional
        Cache folder (default ``$BIKEOPT_CACHE`` or ``~/.cache/bikeopt``).
    workers : int, optional
        Processes for a (re)generation; default: the available cores, at most 4.
    verbose : bool
        Say on stderr when a dataset is being generated (it takes tens of seconds).

    Returns
    -------
    Dataset
        Validated, with ``truth`` set.
    """
    settings = default_settings(kind)
    if sample_rate is not None and sample_rate != settings.sample_rate:
        # A valid resampled copy of an intact source does not need the 1000 Hz data in memory.
        source = _synthetic_path(settings, cache)
        if _manifest_matches(source, settings):
            derived, key = _resampled_path_key(source, sample_rate)
            low = _try_load(derived, lambda m: m.generator == key)
            if low is not None:
                return low
    dataset = cached_synthetic(settings, cache=cache, workers=workers, verbose=verbose)
    if sample_rate is None or sample_rate == dataset.sample_rate:
        return dataset
    return cached_resampled(dataset, sample_rate)


def _synthetic_path(settings: SynthSettings, cache) -> Path:
    return cache_root(cache) / f"{settings.kind}-seed{settings.seed}-{settings.digest()[:16]}"


def _manifest_matches(path: Path, settings: SynthSettings) -> bool:
    try:
        return (read_manifest(path).generator or {}).get("settings_sha256") == settings.digest()
    except BikeoptInputError:
        return False


def _resampled_path_key(path: Path, sample_rate: float):
    """Folder and manifest key of the resampled copy of the dataset at ``path``."""
    source_hash = hashlib.sha256((path / MANIFEST).read_bytes()).hexdigest()
    key = {"name": "bikeopt.data.resample", "version": RESAMPLER_VERSION,
           "source_manifest_sha256": source_hash, "sample_rate": float(sample_rate),
           "pass_fraction": resampling.PASS_FRACTION,
           "attenuation_db": resampling.ATTENUATION_DB}
    return path.with_name(f"{path.name}-{float(sample_rate):g}Hz"), key


def cached_synthetic(settings: SynthSettings, *, cache=None, workers: int | None = None,
                     verbose: bool = True) -> Dataset:
    """The synthetic dataset of ``settings`` from the cache, generated (or regenerated, if
    missing or corrupt) as needed. :func:`default_dataset` uses it with the default settings."""
    path = _synthetic_path(settings, cache)

    def make(tmp: Path) -> None:
        if verbose:
            print(f"bikeopt: generating the synthetic {settings.kind} dataset into {path} "
                  "(once; it is cached)", file=sys.stderr)
        synthesize(settings, tmp, workers=workers or default_workers())

    return _cached(path, lambda m: (m.generator or {}).get("settings_sha256")
                   == settings.digest(), make)


def cached_resampled(dataset: Dataset, sample_rate: float) -> Dataset:
    """``dataset`` (loaded from a folder) resampled to ``sample_rate`` [Hz], cached beside it
    as ``<folder>-<rate>Hz`` and keyed by the source manifest's hash and the filter settings."""
    path = Path(dataset.path)
    resampling.rational_ratio(dataset.sample_rate, sample_rate)  # bad rates fail before writing
    derived, key = _resampled_path_key(path, sample_rate)

    def make(tmp: Path) -> None:
        writer = DatasetWriter(tmp, dataset.kind, sample_rate, "npy")
        for run in dataset.runs:
            writer.add(resampling.resample_run(run, sample_rate))
        truth = dict(dataset.truth) if dataset.truth else None
        if truth is not None:
            # The truth signals are on the 5 ms simulation grid whatever the recording rate.
            if (path / TRUTH_DIR).is_dir():
                shutil.copytree(path / TRUTH_DIR, tmp / TRUTH_DIR)
            writer.truth_runs = dict(truth.pop("signals", {}))
        writer.close(truth=truth, generator=key,
                     description=f"{read_manifest(path).description} Resampled to "
                                 f"{sample_rate:g} Hz (anti-alias FIR, zero phase).")

    return _cached(derived, lambda m: m.generator == key, make)


def _cached(path: Path, matches, make) -> Dataset:
    """Load the dataset at ``path`` if its manifest ``matches`` and it validates; otherwise
    build it with ``make(tmp)`` in a temporary folder, move it into place and load it."""
    dataset = _try_load(path, matches)
    if dataset is not None:
        return dataset
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        make(tmp)
        if path.exists():
            # Another process may have finished first; keep its copy if it is good.
            if _try_load(path, matches) is None:
                shutil.rmtree(path)
        if not path.exists():
            os.rename(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    dataset = _try_load(path, matches)
    if dataset is None:
        raise BikeoptInputError("cache", str(path), "a dataset that validates after "
                                "generation (is the cache folder writable and not full?)")
    return dataset


def _try_load(path: Path, matches) -> Dataset | None:
    if not (path / MANIFEST).is_file():
        return None
    try:
        if not matches(read_manifest(path)):
            return None
        return load_dataset(path)
    except BikeoptInputError:
        return None
