"""Built-in default datasets and resampled copies, kept as data products.

A synthetic dataset is the product ``synthetic`` of its generator settings
(:meth:`SynthSettings.to_json`, the generator name and version); a resampled copy is the
product ``resampled`` of its source dataset's identity
(:func:`bikeopt.data.identity.dataset_identity`), the output rate and the resampler's settings
and version. Both live below ``<cache>/products/`` (:mod:`bikeopt.products`), are verified
file by file before use and rebuilt, with a message, when they do not verify.

``default_dataset(kind)`` is the generated dataset at its recording rate (1000 Hz);
``default_dataset(kind, sample_rate=200)`` its copy at the fits' rate.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from bikeopt.data.format import Dataset
from bikeopt.data.identity import dataset_identity
from bikeopt.data.loader import load_dataset
from bikeopt.data.manifest import read_manifest
from bikeopt.data.resample import GENERATOR as RESAMPLER
from bikeopt.data.resample import rational_ratio, resample_run
from bikeopt.data.resample import settings as resampler_settings
from bikeopt.data.synthetic import default_workers, synthesize
from bikeopt.data.synthsettings import (
    GENERATOR,
    GENERATOR_VERSION,
    SynthSettings,
    default_settings,
)
from bikeopt.data.writer import TRUTH_DIR, DatasetWriter
from bikeopt.errors import BikeoptInputError
from bikeopt.products import Product, find, obtain


def synthetic_product(settings: SynthSettings, *, cache=None, workers: int | None = None,
                      verbose: bool = True, generate: bool = True) -> Product:
    """The generated dataset of ``settings`` as a verified product (generated if needed).

    Parameters
    ----------
    settings : SynthSettings
    cache : str or Path, optional
        Cache folder (default :func:`bikeopt.runtime.cache_root`).
    workers : int, optional
        Processes for a (re)generation; default :func:`default_workers`.
    verbose : bool
        Say on stderr when the dataset is generated (it takes tens of seconds).
    generate : bool
        False: only a dataset already in the cache, else a :class:`BikeoptInputError`.

    Returns
    -------
    Product
        Its folder is the dataset folder.
    """
    inputs = {"generator": GENERATOR, "version": GENERATOR_VERSION,
              "settings": settings.to_json()}
    if not generate:
        found = find("synthetic", inputs, root=cache)
        if found is None:
            raise BikeoptInputError("dataset", f"default:{settings.kind}", "a built-in dataset "
                                    "already generated in this machine's cache")
        return found

    def make(folder: Path) -> None:
        if verbose:
            print(f"bikeopt: generating the synthetic {settings.kind} dataset (seed "
                  f"{settings.seed}; once, it is kept in the cache)", file=sys.stderr)
        synthesize(settings, folder, workers=workers or default_workers(), overwrite=True)

    return obtain("synthetic", inputs, make, root=cache,
                  describe=f"the synthetic {settings.kind} dataset")


def resampled_product(path, sample_rate: float, *, cache=None) -> Product:
    """The dataset at ``path`` resampled to ``sample_rate`` [Hz], as a verified product.

    The truth signals (5 ms grid whatever the recording rate) are copied unchanged.

    Parameters
    ----------
    path : str or Path
        Source dataset folder.
    sample_rate : float
        Output rate [Hz].
    cache : str or Path, optional

    Returns
    -------
    Product
    """
    path = Path(path)
    manifest = read_manifest(path)
    rational_ratio(manifest.sample_rate, sample_rate)  # bad rates fail before work
    inputs = {"source": dataset_identity(path).digest, "sample_rate": float(sample_rate),
              "resampler": resampler_settings()}

    def make(folder: Path) -> None:
        dataset = load_dataset(path)
        writer = DatasetWriter(folder, dataset.kind, sample_rate, "npy", overwrite=True)
        for run in dataset.runs:
            writer.add(resample_run(run, sample_rate))
        truth = dict(dataset.truth) if dataset.truth else None
        if truth is not None:
            if (path / TRUTH_DIR).is_dir():
                shutil.copytree(path / TRUTH_DIR, folder / TRUTH_DIR)
            writer.truth_runs = dict(truth.pop("signals", {}))
        writer.close(truth=truth, generator={"name": RESAMPLER, **inputs},
                     description=f"{manifest.description} Resampled to {sample_rate:g} Hz "
                                 "(anti-alias FIR, zero phase; w as the mean over each step).")

    return obtain("resampled", inputs, make, root=cache,
                  describe=f"the {sample_rate:g} Hz copy of {path}")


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
        Say on stderr when a dataset is being generated.

    Returns
    -------
    Dataset
        Validated, with ``truth`` set.
    """
    path = default_dataset_path(kind, sample_rate, cache=cache, workers=workers,
                                verbose=verbose)
    return load_dataset(path)


def default_dataset_path(kind: str = "lateral", sample_rate: float | None = None, *,
                         cache=None, workers: int | None = None, verbose: bool = True,
                         generate: bool = True) -> Path:
    """Folder of a built-in dataset (verified, generated if needed), without loading it.

    Parameters
    ----------
    kind : {"lateral", "steering"}
    sample_rate : float, optional
        [Hz]; default the recording rate.
    cache : str or Path, optional
    workers : int, optional
    verbose : bool
    generate : bool
        False: only a dataset (at the recording rate) already in the cache.

    Returns
    -------
    Path
    """
    settings = default_settings(kind)
    path = synthetic_product(settings, cache=cache, workers=workers, verbose=verbose,
                             generate=generate).folder
    if sample_rate is None or float(sample_rate) == settings.sample_rate:
        return path
    return resampled_product(path, sample_rate, cache=cache).folder
