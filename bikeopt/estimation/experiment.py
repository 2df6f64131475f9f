"""The data a gray-box fit sees: non-parametric outputs of the chosen rider at the fit rate.

Thesis 3.2 steps 1-4: every run is turned into FIRs, the IRFs are filtered, the median rider of a
subset is found, and its IRFs are convolved with each run's measured disturbance. The outputs of
``bikeopt fir`` hold exactly that (``fir.json`` and ``nonparametric.npz`` at 200 Hz); for a
dataset without such a folder, bikeopt runs the FIR step once and caches its results beside the
dataset cache, keyed by the dataset's manifest.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.cost import FitRun


@dataclass(frozen=True)
class DataSpec:
    """Which data a problem fits.

    Attributes
    ----------
    dataset : str
        ``default:lateral``, ``default:steering`` or a dataset folder.
    subset : {"train", "validation"}
    condition : {"haptics-on", "haptics-off"}
        Condition of the *data* (the thesis fits all three model conditions to haptics-on data).
    rider : str
        ``median`` (the subset's median rider, fitted to the median rider's IRFs convolved
        with its runs' disturbances: chapter 3) or a rider name (that rider's own IRFs: the
        individual fits of chapter 4; the subset is then the rider's own).
    source : {"nonparametric", "measured"}
        Fit the non-parametric outputs (the thesis) or the measured signals.
    fir : str or None
        Folder of ``bikeopt fir`` results to use; default: computed once and cached.
    """

    dataset: str = "default:lateral"
    subset: str = "train"
    condition: str = "haptics-on"
    rider: str = "median"
    source: str = "nonparametric"
    fir: str | None = None

    def __post_init__(self):
        if self.source not in ("nonparametric", "measured"):
            raise BikeoptInputError("data source", self.source, "'nonparametric' or 'measured'")


def load_dataset_spec(name: str):
    """A dataset by name: ``default:KIND`` or a folder."""
    from bikeopt.data import default_dataset, load_dataset

    if name.startswith("default:"):
        return default_dataset(name.split(":", 1)[1])
    return load_dataset(name)


def _fir_cache(dataset) -> Path:
    root = Path(os.environ.get("BIKEOPT_CACHE") or Path.home() / ".cache" / "bikeopt")
    manifest = Path(dataset.path) / "manifest.json"
    key = hashlib.sha256(manifest.read_bytes()).hexdigest()[:16]
    return root / "nonparametric" / f"{Path(dataset.path).name}-{key}"


@functools.lru_cache(maxsize=4)
def cached_dataset(name: str):
    return load_dataset_spec(name)


@functools.lru_cache(maxsize=8)
def fir_results(dataset_name: str, fir: str | None = None):
    """``(summary, sample_rate, outputs)`` of the FIR step for a dataset (cached)."""
    from bikeopt.nonparametric import load_nonparametric

    folder = fir_folder(dataset_name, fir)
    summary = json.loads((folder / "fir.json").read_text())
    rate, _, outputs = load_nonparametric(folder)
    return summary, rate, outputs


@functools.lru_cache(maxsize=8)
def fir_folder(dataset_name: str, fir: str | None = None) -> Path:
    """Folder of ``bikeopt fir`` results for a dataset, computed into the cache if needed."""
    from bikeopt.nonparametric import analyse_riders, identify_runs
    from bikeopt.nonparametric.results import write_results

    if fir is None:
        dataset = cached_dataset(dataset_name)
        folder = _fir_cache(dataset)
        if not (folder / "fir.json").is_file():
            firset = identify_runs(dataset, progress=True)
            write_results(folder, firset, analyse_riders(firset, dataset), dataset, 200.0)
    else:
        folder = Path(fir)
        if not (folder / "fir.json").is_file():
            raise BikeoptInputError("fir", fir, "a folder written by 'bikeopt fir'")
    return folder


def own_outputs(spec: DataSpec, run_id: str, rate: float) -> dict:
    """A rider's own filtered IRFs convolved with its run's ``w``, resampled to ``rate``."""
    from bikeopt.data import resample
    from bikeopt.nonparametric import nonparametric_output

    run = cached_dataset(spec.dataset).select(run_id=run_id).runs[0]
    with np.load(fir_folder(spec.dataset, spec.fir) / "irfs.npz") as arrays:
        prefix = f"filtered/{run_id}/"
        irfs = {k[len(prefix):]: arrays[k] for k in arrays.files if k.startswith(prefix)}
    outs = nonparametric_output(irfs, run["w"], run.sample_rate)
    names = ["w", *outs]
    stacked = resample(np.vstack([run["w"]] + [outs[o] for o in outs]), run.sample_rate, rate,
                       axis=1)
    return dict(zip(names, stacked, strict=True))


def measured_signals(spec: DataSpec, run_id: str, rate: float, channels) -> dict:
    """The run's measured signals at ``rate`` (for figures of measured against model)."""
    from bikeopt.data import resample

    run = cached_dataset(spec.dataset).select(run_id=run_id).runs[0]
    names = [c for c in channels if c in run.signals]
    stacked = resample(np.vstack([run[c] for c in names]), run.sample_rate, rate, axis=1)
    return dict(zip(names, stacked, strict=True))


def fit_runs(spec: DataSpec, speed: float, channels) -> tuple[list[FitRun], dict]:
    """The runs of ``spec`` at ``speed`` with their targets for ``channels``.

    Returns
    -------
    runs : list of FitRun
        On the 200 Hz grid of the fits.
    info : dict
        Rider, run ids, dataset and sample rate (for the result's provenance).
    """
    summary, rate, outputs = fir_results(spec.dataset, spec.fir)
    rider = spec.rider
    if rider == "median":
        group = next((g for g in summary["groups"] if g["subset"] == spec.subset
                      and g["condition"] == spec.condition), None)
        if group is None:
            raise BikeoptInputError("data", f"{spec.subset}/{spec.condition}",
                                    "a subset and condition present in the dataset")
        rider = group["median_rider"]
    own = spec.rider != "median"
    chosen = [r for r in summary["runs"] if r["rider"] == rider
              and (own or r["subset"] == spec.subset)
              and r["condition"] == spec.condition and abs(r["speed"] - speed) < 0.05]
    if not chosen:
        speeds = sorted({r["speed"] for r in summary["runs"] if r["rider"] == rider})
        raise BikeoptInputError("speed", speed, f"one of the speeds of rider {rider}: {speeds}")
    runs = []
    if spec.source == "nonparametric":
        for r in chosen:
            data = own_outputs(spec, r["run_id"], rate) if own else outputs.get(r["run_id"])
            if data is None:
                continue
            runs.append(FitRun(r["run_id"], np.asarray(data["w"]),
                               {c: np.asarray(data[c]) for c in channels if c in data},
                               measured_signals(spec, r["run_id"], rate, channels)))
    else:
        dataset = cached_dataset(spec.dataset).resampled(rate)
        for r in chosen:
            run = dataset.select(run_id=r["run_id"]).runs[0]
            runs.append(FitRun(r["run_id"], np.asarray(run["w"]),
                               {c: np.asarray(run[c]) for c in channels}))
    if not runs:
        raise BikeoptInputError("runs", [r["run_id"] for r in chosen],
                                "at least one run with non-parametric outputs")
    info = {"dataset": spec.dataset, "rider": rider, "runs": [r.run_id for r in runs],
            "sample_rate": rate, "source": spec.source, "subset": spec.subset,
            "condition": spec.condition}
    return runs, info
