"""Synthetic perturbation experiments with known ground truth, deterministic from a seed.

:func:`synthesize` writes a dataset in the bikeopt format (docs/data.md) plus its ground truth;
:func:`realize` returns the same dataset in memory, without writing a file:

- riders drawn around the published gains of their model and accepted only if every run's
  closed loop is stable with margin (:func:`bikeopt.data.synthruns.draw_rider`);
- per run, seeded pulses and a remnant on the neural command on the 5 ms grid, the closed loop
  at 5 ms, the record at the recording rate, sensor noise
  (:func:`bikeopt.data.synthruns.simulate_run`);
- a seeded train/validation split of the riders (half and half, as thesis 3.2 step 3);
- ``truth.json`` (settings, seed, noise levels, model, every run's gains and pulses) and
  ``truth/<run_id>.npy`` (noise-free 5 ms signals, the remnant and the disturbance).

The settings (:class:`SynthSettings`, :func:`default_settings`, :func:`single_run_settings`,
the difficulties) live in :mod:`bikeopt.data.synthsettings`, the drawing and simulation in
:mod:`bikeopt.data.synthruns`; both are re-exported here.
"""

from __future__ import annotations

import hashlib
import types
from dataclasses import replace
from pathlib import Path

import numpy as np

from bikeopt.data import recording
from bikeopt.data.format import FORMAT_NAME, Dataset, Run
from bikeopt.data.runfiles import encode_run
from bikeopt.data.synthruns import (
    UnstableGainsError,
    draw_rider,
    rider_name,
    run_id,
    simulate_run,
    split_riders,
)
from bikeopt.data.synthsettings import (
    DEFAULT_SEED,
    DIFFICULTIES,
    GENERATOR,
    GENERATOR_VERSION,
    REMNANT_STD,
    SENSOR_STD,
    SPREAD,
    SynthSettings,
    default_settings,
    single_run_settings,
)
from bikeopt.data.writer import TRUTH_DIR, DatasetWriter, write_run
from bikeopt.model.neuromuscular import schwab2013
from bikeopt.parallel import ProcessPool
from bikeopt.runtime import available_cores

__all__ = ["DEFAULT_SEED", "DIFFICULTIES", "GENERATOR", "GENERATOR_VERSION", "REMNANT_STD",
           "SENSOR_STD", "SPREAD", "SynthSettings", "UnstableGainsError", "default_settings",
           "default_workers", "draw_rider", "realize", "rider_name", "run_id", "simulate_run",
           "single_run_settings", "split_riders", "synthesize"]


def _rider_runs(settings: SynthSettings, index: int, subset: str):
    """Draw rider ``index`` and simulate its runs (speed-major, condition-minor order).

    Returns the rider's name, its truth record and, per run, ``(Run, truth signals, facts)``.
    """
    gains, loops, z, attempts, structure = draw_rider(settings, index)
    rider = rider_name(index)
    n = int(round(settings.duration * settings.sample_rate))
    time = np.arange(n) / settings.sample_rate
    runs = []
    for si, v in enumerate(settings.speeds):
        for ci, cond in enumerate(settings.conditions):
            measured, truth, facts = simulate_run(settings, loops[cond, v], (index, si, ci), v,
                                                  cond)
            run = Run(run_id=run_id(rider, v, cond), rider=rider, speed=v, condition=cond,
                      perturbation=settings.kind, subset=subset,
                      sample_rate=settings.sample_rate, time=time, signals=measured)
            facts.update(rider=rider, speed=v, condition=cond)
            runs.append((run, truth, facts))
    record = {"subset": subset, "z": [float(v) for v in z], "attempts": attempts}
    if structure is not None:
        record["structure"] = structure
    return rider, record, runs


def _make_rider(settings: SynthSettings, index: int, subset: str, folder: str, suffix: str):
    """Draw rider ``index``, simulate and write all its runs; returns what the manifest and
    truth need."""
    rider, record, runs = _rider_runs(settings, index, subset)
    results = []
    for run, truth, facts in runs:
        entry, truth_info = write_run(Path(folder), run, suffix, truth, tuple(truth))
        results.append((entry, truth_info, facts))
    return rider, record, results


def synthesize(settings: SynthSettings, out, *, file_format: str = "npy",
               overwrite: bool = False, workers: int | None = None) -> Path:
    """Generate the dataset of ``settings`` into folder ``out``.

    Parameters
    ----------
    settings : SynthSettings
        What to generate.
    out : str or Path
        Dataset folder to create.
    file_format : {"npy", "csv"}
        Run file format.
    overwrite : bool
        Replace a dataset already in ``out``.
    workers : int, optional
        Processes (riders are generated independently; the bytes do not depend on it).
        Default: :func:`default_workers` from 4 riders on, else 1 (starting a process costs
        about a second).

    Returns
    -------
    Path
        ``out``.
    """
    if workers is None:
        workers = default_workers() if settings.riders >= 4 else 1
    writer = DatasetWriter(out, settings.kind, settings.sample_rate, file_format, overwrite)
    subsets = split_riders(settings)
    args = [(settings, i, subsets[rider_name(i)], str(writer.path), writer.suffix)
            for i in range(settings.riders)]
    if workers > 1 and settings.riders > 1:
        with ProcessPool(min(workers, settings.riders)) as pool:
            futures = [pool.submit(_make_rider, *a) for a in args]
            done = [f.result() for f in futures]
    else:
        done = [_make_rider(*a) for a in args]
    rider_records, run_facts = {}, {}
    for rider, record, results in done:
        rider_records[rider] = record
        for entry, truth_info, facts in results:
            writer.add_written(entry, truth_info)
            run_facts[entry.run_id] = facts
    truth = _truth(settings, rider_records, run_facts)
    writer.close(truth=truth, description=_description(settings), generator={
        "name": GENERATOR, "version": GENERATOR_VERSION, "settings_sha256": settings.digest()})
    return writer.path


def realize(settings: SynthSettings, seed: int | None = None) -> Dataset:
    """The dataset of ``settings`` in memory: what :func:`synthesize` writes, without files.

    Meant for small datasets (e.g. :func:`single_run_settings`) generated many times, as in a
    Monte Carlo study; everything is computed in this process.

    Parameters
    ----------
    settings : SynthSettings
        What to generate.
    seed : int, optional
        Replaces ``settings.seed`` (one realization per seed).

    Returns
    -------
    Dataset
        Runs at the recording rate with the very values :func:`synthesize` writes for the same
        settings (``path`` None). ``truth`` is the content of its ``truth.json`` (file names and
        SHA-256 of the truth files included) plus ``signal_arrays``: run id -> the noise-free
        signals of ``truth/<run_id>.npy`` (read them with
        :func:`bikeopt.data.truth.truth_signals`).
    """
    if seed is not None:
        settings = replace(settings, seed=seed)
    subsets = split_riders(settings)
    runs, rider_records, run_facts, files, arrays = [], {}, {}, {}, {}
    for i in range(settings.riders):
        rider, record, results = _rider_runs(settings, i, subsets[rider_name(i)])
        rider_records[rider] = record
        for run, truth, facts in results:
            runs.append(run)
            run_facts[run.run_id] = facts
            data = encode_run(truth, tuple(truth), ".npy")
            files[run.run_id] = {"file": f"{TRUTH_DIR}/{run.run_id}.npy",
                                 "sha256": hashlib.sha256(data).hexdigest()}
            arrays[run.run_id] = types.MappingProxyType(dict(truth))
    truth = dict(_truth(settings, rider_records, run_facts), format=FORMAT_NAME + "-truth",
                 signals={k: files[k] for k in sorted(files)}, signal_arrays=arrays)
    return Dataset(kind=settings.kind, sample_rate=settings.sample_rate, runs=tuple(runs),
                   truth=truth)


def _truth(settings: SynthSettings, rider_records: dict, run_facts: dict) -> dict:
    model = recording.rider_model(settings.kind, settings.model, settings.delay_scale)
    nm = schwab2013()
    if settings.remnant_cutoff == 0:
        remnant = "white Gaussian, added to the neural command a on the 5 ms grid (held over " \
                  "each step)"
    else:
        remnant = (f"Gaussian, first-order low-pass with corner {settings.remnant_cutoff:g} Hz "
                   "(stationary, remnant_std its standard deviation), added to the neural "
                   "command a on the 5 ms grid (held over each step)")
    described = {"rider": model.kind, "gain_names": list(model.gain_names),
                 "delays": model.delays.as_dict(), "dt": recording.DT,
                 "neuromuscular": {"omega_c": nm.omega_c, "zeta": nm.zeta},
                 "plants": {c: recording.plant_bicycle(settings.kind, c).name
                            for c in settings.conditions},
                 "internal_model": (model.internal_model.name if model.internal_model
                                    else "the plant")}
    if settings.delay_scale != 1.0:
        described["delay_scale"] = settings.delay_scale
    if settings.upper_body is not None:
        described["upper_body"] = dict(
            settings.upper_body.to_json(),
            description="frame roll relative to the trunk, phi_ub'' + 2 zeta omega phi_ub' + "
                        "omega^2 phi_ub = omega^2 compliance w (omega = 2 pi frequency), added "
                        "to the recorded phi and phidot, outside the loop")
    return {
        "generator": {"name": GENERATOR, "version": GENERATOR_VERSION,
                      "settings": settings.to_json(), "settings_sha256": settings.digest()},
        "seed": settings.seed,
        "noise": {"remnant_std": settings.remnant_std,
                  "remnant": remnant,
                  "sensor_std": dict(settings.sensor_std),
                  "sensor": f"white Gaussian, added to each measured column at "
                            f"{settings.sample_rate:g} Hz"},
        "model": described,
        "riders": rider_records,
        "runs": run_facts,
    }


def _description(settings: SynthSettings) -> str:
    n_runs = settings.riders * len(settings.speeds) * len(settings.conditions)
    return (f"Synthetic {settings.kind} perturbation experiments: {settings.riders} riders, "
            f"{n_runs} runs of {settings.duration:g} s at {settings.sample_rate:g} Hz, seed "
            f"{settings.seed} ({GENERATOR} v{GENERATOR_VERSION}).")


def default_workers() -> int:
    """Processes for a large generation: the cores available, at most 4.

    Returns
    -------
    int
    """
    return max(1, min(4, available_cores()))
