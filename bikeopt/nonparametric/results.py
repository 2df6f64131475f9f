"""Machine-readable results of ``bikeopt fir``: JSON summary and NPZ arrays, written atomically.

Files in the output folder:

``fir.json``
    Provenance (bikeopt version, dataset path, kind, rate and manifest SHA-256, settings), each
    run's fit VAFs [%], solver and exclusion, the exclusions with reasons, and per group
    (subset, condition) the median rider with every rider's score.
``irfs.npz``
    ``lags`` [s]; ``raw/<run_id>/<output>`` and ``filtered/<run_id>/<output>`` (per run);
    ``mean/<subset>/<condition>/<speed>/<output>``, ``std/...`` and ``median/...`` (per group).
``nonparametric.npz``
    ``time`` [s] and ``<run_id>/<output>`` (plus ``<run_id>/w``, the measured perturbation) at
    ``sample_rate`` (stored as ``sample_rate``), default 200 Hz, the gray-box fits' rate.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from bikeopt import __version__
from bikeopt.data.fingerprint import arrays_fingerprint
from bikeopt.data.identity import dataset_identity
from bikeopt.data.resample import resample_columns, resample_time
from bikeopt.errors import BikeoptInputError
from bikeopt.io import atomic_write_bytes, atomic_write_text
from bikeopt.products import file_sha256

SUMMARY, IRFS, NONPARAMETRIC = "fir.json", "irfs.npz", "nonparametric.npz"


def strict_json(obj):
    """``obj`` with NaN and infinities replaced by None, recursively (strict JSON).

    Parameters
    ----------
    obj : object
        Nested dicts, lists, tuples and scalars (NumPy scalars included).

    Returns
    -------
    object
        The same structure with dict keys as str, tuples as lists, NumPy numbers as Python
        numbers and non-finite floats as None.
    """
    if isinstance(obj, dict):
        return {str(k): strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_npz(path, arrays: dict) -> Path:
    """``numpy.savez`` into ``path`` through a temporary file and ``os.replace``.

    Parameters
    ----------
    path : str or Path
        Destination file; its folder is created.
    arrays : dict of str -> array_like
        Arrays by name (names may contain ``/``).

    Returns
    -------
    Path
        ``path``.
    """
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def write_json(path, obj) -> Path:
    """Indented strict JSON, atomically.

    Parameters
    ----------
    path : str or Path
        Destination file.
    obj : object
        JSON-serializable content; NaN and infinities are written as null
        (:func:`strict_json`).

    Returns
    -------
    Path
        ``path``.
    """
    import json

    return atomic_write_text(path, json.dumps(strict_json(obj), indent=1, allow_nan=False)
                             + "\n")


def provenance(dataset, settings, digest: str | None = None) -> dict:
    """Where the results came from: bikeopt version, dataset and settings.

    Parameters
    ----------
    dataset : Dataset
        The dataset analysed (its path, kind, sample rate, number of runs and, when loaded
        from a folder, the SHA-256 of its manifest and its identity).
    settings : FirSettings
        The FIR settings (:meth:`~bikeopt.nonparametric.identify.FirSettings.to_json`).
    digest : str, optional
        The dataset's identity (:func:`bikeopt.data.identity.dataset_identity`);
        computed from its folder when not given.

    Returns
    -------
    dict
    """
    info = {"bikeopt_version": __version__, "dataset": {
        "path": str(dataset.path) if dataset.path is not None else None,
        "kind": dataset.kind, "sample_rate": dataset.sample_rate, "runs": len(dataset.runs)}}
    if dataset.path is not None and (Path(dataset.path) / "manifest.json").is_file():
        info["dataset"]["manifest_sha256"] = file_sha256(Path(dataset.path) / "manifest.json")
        info["dataset"]["digest"] = digest or dataset_identity(dataset.path).digest
    info["settings"] = settings.to_json()
    return info


def _speed(v: float) -> str:
    return f"{v:g}"


def summary(firset, analysis, dataset, np_rate: float, digest: str | None = None) -> dict:
    """The content of ``fir.json`` (without the ``files`` record).

    Parameters
    ----------
    firset : FirSet
        FIR models of every run (:func:`~bikeopt.nonparametric.identify.identify_runs`).
    analysis : RiderAnalysis
        Groups and median riders (:func:`~bikeopt.nonparametric.groups.analyse_riders`).
    dataset : Dataset
        The dataset analysed (for the provenance).
    np_rate : float
        Sample rate of ``nonparametric.npz`` [Hz], recorded in the summary.
    digest : str, optional
        The dataset's identity.

    Returns
    -------
    dict
        Provenance, VAF definitions, runs, exclusions, groups and the file names (module
        docstring).
    """
    s = firset.settings
    runs = [{"run_id": r.run_id, "rider": r.rider, "speed": r.speed, "condition": r.condition,
             "subset": r.subset, "fit_vaf_percent": dict(r.fit_vaf), "method": r.method,
             "iterations": r.iterations, "excluded": r.excluded,
             "exclusion_reason": r.exclusion.reason if r.exclusion else None}
            for r in firset.runs]
    groups = [{"subset": g.subset, "condition": g.condition, "speeds": list(g.speeds),
               "median_rider": g.median.rider, "median_score_percent": g.median.score,
               "eligible_riders": list(g.median.eligible),
               "scores_percent": dict(g.median.scores),
               "riders_per_speed": {_speed(v): g.mean.count[v, s.outputs[0]] for v in g.speeds}}
              for g in analysis.groups]
    return {
        **provenance(dataset, s, digest),
        "vaf": {"fit": f"{s.vaf_form} form, measured output against the FIR model output of "
                       "the unfiltered IRF, percent",
                "median_score": "mean over speeds and outputs of the energy-form VAF (eq. 3.13) "
                                "of the rider's filtered IRF against the mean rider's, percent"},
        "taps": firset.runs[0].lags.size, "dt": 1.0 / firset.sample_rate,
        "runs": runs,
        "exclusions": [{"run_id": e.run_id, "output": e.output, "vaf_percent": e.vaf,
                        "threshold_percent": e.threshold, "reason": e.reason}
                       for e in firset.exclusions],
        "groups": groups,
        "nonparametric": {"file": NONPARAMETRIC, "sample_rate": np_rate,
                          "runs": sorted(analysis.nonparametric),
                          "missing": [{"run_id": i, "reason": why}
                                      for i, why in analysis.missing]},
    }


def irf_arrays(firset, analysis) -> dict:
    """The content of ``irfs.npz``.

    Parameters
    ----------
    firset : FirSet
        FIR models of every run.
    analysis : RiderAnalysis
        Groups with their mean, standard deviation and median-rider IRFs.

    Returns
    -------
    dict of str -> ndarray
        ``lags`` [s] and the IRFs keyed as in the module docstring.
    """
    arrays = {"lags": firset.runs[0].lags}
    for r in firset.runs:
        for o in firset.settings.outputs:
            arrays[f"raw/{r.run_id}/{o}"] = r.irf[o]
            arrays[f"filtered/{r.run_id}/{o}"] = r.filtered[o]
    for g in analysis.groups:
        best = g.riders[g.median.rider]
        for (v, o), h in g.mean.mean.items():
            key = f"{g.subset}/{g.condition}/{_speed(v)}/{o}"
            arrays[f"mean/{key}"] = h
            arrays[f"std/{key}"] = g.mean.std[v, o]
            if (v, o) in best:
                arrays[f"median/{key}"] = best[v, o]
    return arrays


def nonparametric_arrays(analysis, dataset, np_rate: float) -> dict:
    """The content of ``nonparametric.npz``: outputs and ``w`` resampled to ``np_rate``.

    Parameters
    ----------
    analysis : RiderAnalysis
        Its ``nonparametric`` outputs (run id -> output -> array at ``analysis.sample_rate``).
    dataset : Dataset
        The dataset analysed (for each run's ``w`` and time).
    np_rate : float
        Output sample rate [Hz].

    Returns
    -------
    dict of str -> ndarray
        ``sample_rate``, ``time`` [s] and ``<run_id>/<name>`` for ``w`` and each output.
    """
    arrays = {"sample_rate": np.array(float(np_rate)), "time": np.empty(0)}
    fs = analysis.sample_rate
    by_id = {r.run_id: r for r in dataset.runs}
    for run_id, outs in analysis.nonparametric.items():
        run = by_id[run_id]
        for name, x in resample_columns({"w": run["w"], **outs}, fs, np_rate).items():
            arrays[f"{run_id}/{name}"] = x
        arrays["time"] = resample_time(run.time, fs, np_rate)
    return arrays


def write_results(out, firset, analysis, dataset, np_rate: float | None = 200.0,
                  digest: str | None = None) -> dict:
    """Write ``fir.json``, ``irfs.npz`` and ``nonparametric.npz`` into folder ``out``.

    Parameters
    ----------
    out : str or Path
        Output folder (created).
    firset, analysis, dataset
        From :func:`~bikeopt.nonparametric.identify.identify_runs` and
        :func:`~bikeopt.nonparametric.groups.analyse_riders` on ``dataset``.
    np_rate : float or None
        Rate of the stored non-parametric outputs [Hz]; None: the data's rate.
    digest : str, optional
        The dataset's identity, if already known.

    Returns
    -------
    dict
        Paths written, by role.

    Notes
    -----
    ``fir.json`` records the fingerprints of both archives
    (:func:`bikeopt.data.fingerprint.arrays_fingerprint`), which fits store to tell, within
    floating-point tolerance, whether results computed again elsewhere are the same.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BikeoptInputError("--out", str(out), "a folder (it is a file)", "bikeopt fir")
    np_rate = float(np_rate or firset.sample_rate)
    paths = {"summary": out / SUMMARY, "irfs": out / IRFS, "nonparametric": out / NONPARAMETRIC}
    irfs = irf_arrays(firset, analysis)
    outputs = nonparametric_arrays(analysis, dataset, np_rate)
    write_npz(paths["irfs"], irfs)
    write_npz(paths["nonparametric"], outputs)
    content = summary(firset, analysis, dataset, np_rate, digest)
    content["fingerprint"] = {"irfs": arrays_fingerprint(irfs),
                              "nonparametric": arrays_fingerprint(outputs)}
    # The summary goes last: its presence means the arrays it describes are complete, and
    # their hashes let a reader notice a file that changed afterwards.
    content["files"] = {role: {"file": paths[role].name, "sha256": file_sha256(paths[role])}
                        for role in ("irfs", "nonparametric")}
    write_json(paths["summary"], content)
    return paths
