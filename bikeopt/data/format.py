"""The bikeopt dataset format: channels, the manifest schema, :class:`Run` and :class:`Dataset`.

A dataset is one folder::

    manifest.json        kind, sample rate, channels with units, one entry per run
    runs/<run_id>.csv    one file per run (or .npy, same columns; see bikeopt.data.runfiles)
    truth.json           ground truth, where known (synthetic datasets)
    truth/<run_id>.npy   noise-free signals of each run, where known

The full specification is docs/data.md. This module holds the vocabulary (column names, units,
allowed conditions), the in-memory objects and the manifest parser; reading and validating run
files is :mod:`bikeopt.data.loader`, writing is :mod:`bikeopt.data.writer`.
"""

from __future__ import annotations

import math
import types
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from bikeopt.data.resample import resample_run
from bikeopt.errors import BikeoptInputError

FORMAT_NAME = "bikeopt-dataset"
FORMAT_VERSION = 1

KINDS = ("lateral", "steering")
CONDITIONS = ("haptics-on", "haptics-off")
PERTURBATIONS = ("lateral", "steering")
SUBSETS = ("train", "validation")

SIGNALS = ("w", "phidot", "deltadot", "phi", "delta", "psi", "T_delta", "speed")
"""Measured signals of a run, in file order: the perturbation, the six lateral channels
(docs/conventions.md order) and the forward speed."""

COLUMNS = ("time",) + SIGNALS
"""Columns of every run file (CSV header names, .npy field names)."""

UNITS = {"time": "s", "phidot": "rad/s", "deltadot": "rad/s", "phi": "rad", "delta": "rad",
         "psi": "rad", "T_delta": "N m", "speed": "m/s"}
W_UNITS = {"lateral": "N", "steering": "N m"}
"""Unit of the perturbation ``w``: a lateral force at the seat post, or a steer torque."""


def units_for(kind: str) -> dict[str, str]:
    """Unit of every column for a dataset of ``kind``, in :data:`COLUMNS` order.

    Parameters
    ----------
    kind : {"lateral", "steering"}
        Dataset kind; sets the unit of ``w`` (:data:`W_UNITS`).

    Returns
    -------
    dict of str -> str
        Column name -> unit.
    """
    units = dict(UNITS, w=W_UNITS[kind])
    return {name: units[name] for name in COLUMNS}


def _frozen_array(a) -> np.ndarray:
    a = np.array(a, dtype=float)  # a private copy, so read-only cannot be undone by the caller
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Run:
    """One recorded (or simulated) trial: one rider, one speed, one condition.

    Attributes
    ----------
    run_id : str
        Unique name within the dataset (also the file stem).
    rider : str
        Rider identifier.
    speed : float
        Nominal forward speed [m/s] (the ``speed`` signal holds the measured one).
    condition : {"haptics-on", "haptics-off"}
        Steer-by-wire haptic feedback during the trial.
    perturbation : {"lateral", "steering"}
        Lateral pull at the seat post (``w`` in N) or steer-torque pulse (``w`` in N m).
    subset : {"train", "validation"}
        Which half of the riders the run belongs to.
    sample_rate : float
        Samples per second [Hz].
    time : ndarray, shape (N,)
        Sample times [s], regular at ``1 / sample_rate``.
    signals : Mapping[str, ndarray]
        Every name of :data:`SIGNALS` -> read-only array of shape (N,), in the units of
        :func:`units_for`.
    """

    run_id: str
    rider: str
    speed: float
    condition: str
    perturbation: str
    subset: str
    sample_rate: float
    time: np.ndarray
    signals: Mapping[str, np.ndarray]

    def __post_init__(self):
        where = f"run {self.run_id!r}"
        _check_choice("condition", self.condition, CONDITIONS, where)
        _check_choice("perturbation", self.perturbation, PERTURBATIONS, where)
        _check_choice("subset", self.subset, SUBSETS, where)
        for name in ("speed", "sample_rate"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise BikeoptInputError(name, value, "a finite number > 0", where)
        time = _frozen_array(self.time)
        missing = [s for s in SIGNALS if s not in self.signals]
        extra = [s for s in self.signals if s not in SIGNALS]
        if missing or extra:
            raise BikeoptInputError("signals", sorted(self.signals),
                                    f"exactly {list(SIGNALS)} (missing {missing}, extra {extra})",
                                    where)
        signals = {}
        for name in SIGNALS:
            a = _frozen_array(self.signals[name])
            if a.shape != time.shape:
                raise BikeoptInputError(f"signals[{name!r}]", a.shape,
                                        f"shape {time.shape} like time", where)
            signals[name] = a
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "signals", types.MappingProxyType(signals))
        object.__setattr__(self, "speed", float(self.speed))
        object.__setattr__(self, "sample_rate", float(self.sample_rate))

    @property
    def n_samples(self) -> int:
        """Number of samples ``N``."""
        return int(self.time.shape[0])

    @property
    def duration(self) -> float:
        """Recorded duration ``N / sample_rate`` [s]."""
        return self.n_samples / self.sample_rate

    def __getitem__(self, name: str) -> np.ndarray:
        """A column by name: ``run["phi"]``, ``run["time"]``."""
        if name == "time":
            return self.time
        if name not in self.signals:
            raise BikeoptInputError("signal", name, f"one of {list(COLUMNS)}",
                                    f"run {self.run_id!r}")
        return self.signals[name]

    def stack(self, names: Iterable[str]) -> np.ndarray:
        """Columns ``names`` side by side, shape (N, len(names)).

        Parameters
        ----------
        names : iterable of str
            Column names of :data:`COLUMNS`, in the order wanted.

        Returns
        -------
        ndarray, shape (N, len(names))
        """
        return np.column_stack([self[n] for n in names])

    def with_signals(self, time, signals, sample_rate: float) -> Run:
        """A copy with new samples (same metadata), e.g. after resampling.

        Parameters
        ----------
        time : array_like, shape (M,)
            New sample times [s].
        signals : Mapping[str, array_like]
            Every name of :data:`SIGNALS` -> shape (M,) array, in the units of :func:`units_for`.
        sample_rate : float
            The new sample rate [Hz].

        Returns
        -------
        Run
            Validated like a new run.
        """
        return replace(self, time=time, signals=signals, sample_rate=sample_rate)

    def metadata(self) -> dict[str, Any]:
        """The manifest fields of this run (without ``file``, ``n_samples``, ``sha256``)."""
        return {"run_id": self.run_id, "rider": self.rider, "speed": self.speed,
                "condition": self.condition, "perturbation": self.perturbation,
                "subset": self.subset}


def _as_set(values) -> set | None:
    if values is None:
        return None
    if isinstance(values, (str, int, float)):
        return {values}
    return set(values)


@dataclass(frozen=True, eq=False)
class Dataset:
    """A validated collection of runs.

    Attributes
    ----------
    kind : {"lateral", "steering"}
        Perturbation kind of every run.
    sample_rate : float
        Common sample rate of the runs [Hz].
    runs : tuple of Run
        In manifest order.
    path : Path or None
        Folder the dataset was loaded from (None if built in memory).
    truth : Mapping or None
        Parsed ``truth.json`` (gains, noise levels, seed) where the ground truth is known.
    skipped : tuple of (str, str)
        ``(run_id, reason)`` of runs left out by ``load_dataset(..., skip_invalid=True)``;
        empty for a complete dataset.
    """

    kind: str
    sample_rate: float
    runs: tuple
    path: Path | None = None
    truth: Mapping | None = None
    skipped: tuple = field(default=())

    def __post_init__(self):
        _check_choice("kind", self.kind, KINDS, "dataset")
        object.__setattr__(self, "runs", tuple(self.runs))
        ids = [r.run_id for r in self.runs]
        if len(set(ids)) != len(ids):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            raise BikeoptInputError("run_id", dup, "unique run ids", "dataset")
        for r in self.runs:
            if r.perturbation != self.kind:
                raise BikeoptInputError("perturbation", r.perturbation,
                                        f"{self.kind!r} like the dataset", f"run {r.run_id!r}")
            if not math.isclose(r.sample_rate, self.sample_rate, rel_tol=1e-12):
                raise BikeoptInputError("sample_rate", r.sample_rate,
                                        f"{self.sample_rate} Hz like the dataset",
                                        f"run {r.run_id!r}")

    def __len__(self) -> int:
        return len(self.runs)

    def __iter__(self):
        return iter(self.runs)

    def run(self, run_id: str) -> Run:
        """The run named ``run_id``.

        Parameters
        ----------
        run_id : str
            Id of a run of this dataset.

        Returns
        -------
        Run

        Raises
        ------
        BikeoptInputError
            If no run has that id.
        """
        for r in self.runs:
            if r.run_id == run_id:
                return r
        raise BikeoptInputError("run_id", run_id, "the id of a run in the dataset", "dataset")

    @property
    def riders(self) -> tuple[str, ...]:
        """Riders, sorted."""
        return tuple(sorted({r.rider for r in self.runs}))

    @property
    def speeds(self) -> tuple[float, ...]:
        """Nominal speeds [m/s], sorted."""
        return tuple(sorted({r.speed for r in self.runs}))

    @property
    def conditions(self) -> tuple[str, ...]:
        """Conditions present, in :data:`CONDITIONS` order."""
        present = {r.condition for r in self.runs}
        return tuple(c for c in CONDITIONS if c in present)

    def select(self, *, rider=None, speed=None, condition=None, subset=None,
               run_id=None) -> Dataset:
        """The runs matching every given filter (each a value or a collection of values).

        Speeds match to 1e-9 m/s. Selecting nothing is allowed (an empty dataset).

        Parameters
        ----------
        rider : str or collection of str, optional
            Rider identifiers.
        speed : float or collection of float, optional
            Nominal speeds [m/s].
        condition : str or collection of str, optional
            Conditions, each one of :data:`CONDITIONS`.
        subset : str or collection of str, optional
            Subsets, each one of :data:`SUBSETS`.
        run_id : str or collection of str, optional
            Run ids.

        Returns
        -------
        Dataset
            The same dataset with only the matching runs, in their order.
        """
        riders, conds, subsets, ids = map(_as_set, (rider, condition, subset, run_id))
        speeds = _as_set(speed)
        for name, values, allowed in (("condition", conds, CONDITIONS),
                                      ("subset", subsets, SUBSETS)):
            for v in values or ():
                _check_choice(name, v, allowed, "select")

        def keep(r: Run) -> bool:
            return ((riders is None or r.rider in riders)
                    and (conds is None or r.condition in conds)
                    and (subsets is None or r.subset in subsets)
                    and (ids is None or r.run_id in ids)
                    and (speeds is None or any(abs(r.speed - float(s)) < 1e-9 for s in speeds)))

        return replace(self, runs=tuple(r for r in self.runs if keep(r)))

    def resampled(self, sample_rate: float) -> Dataset:
        """Every run resampled to ``sample_rate`` [Hz], anti-alias filtered.

        Parameters
        ----------
        sample_rate : float
            Target rate [Hz]; the ratio to the current rate must be a modest rational
            (:func:`bikeopt.data.resample.resample_run`).

        Returns
        -------
        Dataset
        """
        runs = tuple(resample_run(r, sample_rate) for r in self.runs)
        return replace(self, runs=runs, sample_rate=float(sample_rate))


def _check_choice(name: str, value, allowed, where: str):
    if value not in allowed:
        raise BikeoptInputError(name, value, f"one of {list(allowed)}", where)
