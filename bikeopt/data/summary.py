"""A compact text summary of a dataset: riders, speeds, conditions, durations, perturbations."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bikeopt.data.format import CONDITIONS, SUBSETS, Dataset
from bikeopt.data.pulses import find_pulses


@dataclass(frozen=True)
class GroupSummary:
    """Runs of one (speed, condition): count, riders, durations, perturbations found.

    Attributes
    ----------
    speed : float
        Nominal speed [m/s].
    condition : str
        One of :data:`~bikeopt.data.format.CONDITIONS`.
    runs : int
        Number of runs.
    riders : int
        Number of distinct riders.
    duration_min, duration_mean, duration_max : float
        Shortest, mean and longest run [s].
    pulses : int
        Perturbation pulses found in the runs' ``w`` (:func:`~bikeopt.data.pulses.find_pulses`).
    """

    speed: float
    condition: str
    runs: int
    riders: int
    duration_min: float
    duration_mean: float
    duration_max: float
    pulses: int


def summarize(dataset: Dataset) -> list[GroupSummary]:
    """One :class:`GroupSummary` per (speed, condition) present, sorted by speed then condition.

    Perturbations are counted with :func:`bikeopt.data.pulses.find_pulses` on each run's ``w``.

    Parameters
    ----------
    dataset : Dataset
        The dataset to summarize.

    Returns
    -------
    list of GroupSummary
    """
    groups: dict = {}
    for r in dataset.runs:
        groups.setdefault((r.speed, r.condition), []).append(r)
    out = []
    for (speed, cond), runs in sorted(groups.items(),
                                      key=lambda kv: (kv[0][0], CONDITIONS.index(kv[0][1]))):
        durations = np.array([r.duration for r in runs])
        n_pulses = sum(len(find_pulses(r.signals["w"], r.sample_rate)) for r in runs)
        out.append(GroupSummary(speed=speed, condition=cond, runs=len(runs),
                                riders=len({r.rider for r in runs}),
                                duration_min=float(durations.min()),
                                duration_mean=float(durations.mean()),
                                duration_max=float(durations.max()), pulses=n_pulses))
    return out


def summary_text(dataset: Dataset) -> str:
    """The table printed by ``bikeopt data check``.

    Parameters
    ----------
    dataset : Dataset
        The dataset to summarize.

    Returns
    -------
    str
        A header (kind, rate, runs, riders per subset), one row per (speed, condition) of
        :func:`summarize` and a total row, newline-separated.
    """
    subsets = {s: len({r.rider for r in dataset.runs if r.subset == s}) for s in SUBSETS}
    lines = [f"dataset {dataset.path}: {dataset.kind}, {dataset.sample_rate:g} Hz, "
             f"{len(dataset)} runs, ground truth: {'yes' if dataset.truth else 'no'}",
             f"riders: {len(dataset.riders)} (" + ", ".join(f"{s} {n}" for s, n in
                                                            subsets.items()) + ")",
             f"{'speed [m/s]':>11}  {'condition':<11}  {'runs':>4}  {'riders':>6}  "
             f"{'duration [s] min/mean/max':>25}  {'pulses':>6}"]
    rows = summarize(dataset)
    for g in rows:
        lines.append(f"{g.speed:>11g}  {g.condition:<11}  {g.runs:>4}  {g.riders:>6}  "
                     f"{g.duration_min:>7.1f} /{g.duration_mean:>6.1f} /{g.duration_max:>6.1f}"
                     f"  {g.pulses:>6}")
    total = sum(r.duration for r in dataset.runs)
    lines.append(f"{'all':>11}  {'':<11}  {len(dataset):>4}  {len(dataset.riders):>6}  "
                 f"{f'{total:.1f} total':>25}  {sum(g.pulses for g in rows):>6}")
    return "\n".join(lines)
