"""Mean and median riders of a dataset and its non-parametric outputs (3.2 steps 3-4).

Runs are grouped by subset (train/validation) and condition (haptics on/off). Within a group,
each rider's IRF at a speed is its filtered IRF (the mean over its included runs at that speed
and condition, if it has several); the mean rider is per speed and output; the median rider is
one rider per group, chosen over all outputs and speeds together
(:func:`~bikeopt.nonparametric.riders.median_rider`). Excluded runs take no part in the mean
or the choice, but every run of a group (excluded or not) gets a non-parametric output: the
median rider's IRFs at the run's speed convolved with the run's measured ``w``.
"""

from __future__ import annotations

import types
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.nonparametric.riders import MeanRider, MedianRider, mean_rider, median_rider
from bikeopt.nonparametric.riders import nonparametric_output as _convolve


@dataclass(frozen=True, eq=False)
class RiderGroup:
    """Riders of one subset and condition.

    Attributes
    ----------
    subset : str
    condition : str
    speeds : tuple of float
        Speeds with at least one included run [m/s].
    outputs : tuple of str
    riders : Mapping[str, Mapping[(float, str), ndarray (T,)]]
        ``riders[rider][speed, output]``: the rider's filtered IRF.
    mean : MeanRider
        Keys ``(speed, output)``.
    median : MedianRider
    """

    subset: str
    condition: str
    speeds: tuple
    outputs: tuple
    riders: Mapping
    mean: MeanRider
    median: MedianRider

    @property
    def median_irfs(self) -> dict:
        """``(speed, output) -> IRF`` of the median rider."""
        return dict(self.riders[self.median.rider])


@dataclass(frozen=True, eq=False)
class RiderAnalysis:
    """Mean and median riders per group and the non-parametric outputs.

    Attributes
    ----------
    sample_rate : float
        [Hz].
    outputs : tuple of str
    groups : tuple of RiderGroup
    nonparametric : Mapping[str, Mapping[str, ndarray (N,)]]
        ``nonparametric[run_id][output]`` at the data's rate.
    missing : tuple of (str, str)
        ``(run_id, reason)`` of runs without a non-parametric output.
    """

    sample_rate: float
    outputs: tuple
    groups: tuple
    nonparametric: Mapping
    missing: tuple

    def group(self, subset: str, condition: str) -> RiderGroup:
        """The group of one subset and condition.

        Parameters
        ----------
        subset : {"train", "validation"}
            Subset of the riders.
        condition : {"haptics-on", "haptics-off"}
            Condition.

        Returns
        -------
        RiderGroup

        Raises
        ------
        BikeoptInputError
            If the analysis has no such group (naming the groups it has).
        """
        for g in self.groups:
            if g.subset == subset and g.condition == condition:
                return g
        have = [(g.subset, g.condition) for g in self.groups]
        raise BikeoptInputError("group", (subset, condition), f"one of {have}", "rider analysis")


def analyse_riders(firset, dataset) -> RiderAnalysis:
    """Mean rider, median rider and non-parametric outputs of every subset and condition.

    Parameters
    ----------
    firset : FirSet
        From :func:`~bikeopt.nonparametric.identify.identify_runs` on ``dataset``.
    dataset : bikeopt.data.Dataset
        The runs (their measured ``w`` make the non-parametric outputs).

    Returns
    -------
    RiderAnalysis
    """
    outputs = firset.settings.outputs
    by_id = {r.run_id: r for r in dataset.runs}
    for r in firset.runs:
        if r.run_id not in by_id:
            raise BikeoptInputError("run_id", r.run_id, "a run of the dataset the FIR set was "
                                    "identified from", "rider analysis")
    keys = sorted({(r.subset, r.condition) for r in firset.runs})
    groups, nonparametric, missing = [], {}, []
    for subset, condition in keys:
        members = [r for r in firset.runs if r.subset == subset and r.condition == condition]
        included = [r for r in members if not r.excluded]
        if not included:
            missing += [(r.run_id, f"every run of {subset}/{condition} was excluded")
                        for r in members]
            continue
        group = _group(subset, condition, included, outputs)
        groups.append(group)
        best = group.riders[group.median.rider]
        for r in members:
            if (r.speed, outputs[0]) not in best:
                missing.append((r.run_id, f"median rider {group.median.rider} has no included "
                                          f"run at {r.speed:g} m/s"))
                continue
            irfs = {o: best[r.speed, o] for o in outputs}
            nonparametric[r.run_id] = types.MappingProxyType(
                _convolve(irfs, by_id[r.run_id]["w"], firset.sample_rate))
    return RiderAnalysis(sample_rate=firset.sample_rate, outputs=outputs, groups=tuple(groups),
                         nonparametric=types.MappingProxyType(nonparametric),
                         missing=tuple(missing))


def _group(subset, condition, included, outputs) -> RiderGroup:
    stacks: dict = {}
    for r in included:
        for o in outputs:
            stacks.setdefault(r.rider, {}).setdefault((r.speed, o), []).append(r.filtered[o])
    riders = {rider: types.MappingProxyType({k: np.mean(v, axis=0) for k, v in per.items()})
              for rider, per in sorted(stacks.items())}
    mean = mean_rider(riders)
    return RiderGroup(subset=subset, condition=condition,
                      speeds=tuple(sorted({r.speed for r in included})), outputs=outputs,
                      riders=types.MappingProxyType(riders), mean=mean,
                      median=median_rider(riders, mean))


def nonparametric_dataset(analysis: RiderAnalysis, dataset):
    """``dataset`` with each identified output replaced by its non-parametric output.

    The perturbation ``w``, the speed and the channels that were not identified keep their
    measured values; runs without a non-parametric output (``analysis.missing``) are left out.
    The result has the data's rate; ``.resampled(200)`` gives the fits' rate.

    Parameters
    ----------
    analysis : RiderAnalysis
    dataset : bikeopt.data.Dataset

    Returns
    -------
    bikeopt.data.Dataset
    """
    runs = []
    for run in dataset.runs:
        outs = analysis.nonparametric.get(run.run_id)
        if outs is None:
            continue
        signals = dict(run.signals)
        signals.update(outs)
        runs.append(run.with_signals(run.time, signals, run.sample_rate))
    return replace(dataset, runs=tuple(runs), path=None)
