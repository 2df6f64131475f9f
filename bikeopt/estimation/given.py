"""Runs already in memory as the data of a problem (simulations, tests, replicates)."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

from bikeopt.data.fingerprint import fingerprint, set_fingerprint


def runs_fingerprint(runs) -> dict:
    """Set fingerprint of fit runs' disturbances and targets (:mod:`bikeopt.data.fingerprint`).

    Parameters
    ----------
    runs : sequence of FitRun

    Returns
    -------
    dict
        As :func:`bikeopt.data.fingerprint.set_fingerprint`.
    """
    return set_fingerprint(fingerprint({"w": r.w, **r.targets}) for r in runs)


@dataclass(frozen=True, eq=False)
class GivenRuns:
    """Runs already in memory (simulations, tests, bootstrap replicates).

    Attributes
    ----------
    runs : tuple of FitRun
        On the fit's time grid.
    label : str
        What they are, for results.
    source : str
        ``measured``, ``nonparametric`` or ``simulated``: what the targets are.
    recorded : dict or None
        The fingerprint of runs no longer in memory (a problem read back from a result).
    """

    runs: tuple = field(default=())
    label: str = "given runs"
    source: str = "simulated"
    recorded: dict | None = None

    def describe(self) -> str:
        """One line for tables and reports."""
        return f"{self.label} ({len(self.runs)} runs, {self.source} targets)"

    @functools.cached_property
    def fingerprint(self) -> dict | None:
        """Fingerprint of every run's disturbance and targets, or the recorded one.

        As :func:`runs_fingerprint`; None for runs read back from a record without one.
        """
        return runs_fingerprint(self.runs) if self.runs else self.recorded

    def to_dict(self) -> dict:
        """Label, source, run ids and fingerprint (the arrays themselves are not stored)."""
        return {"source": "given", "label": self.label, "targets": self.source,
                "runs": [r.run_id for r in self.runs], "fingerprint": self.fingerprint}

    def prepare(self, progress: bool | None = None) -> None:
        """Nothing to prepare.

        Parameters
        ----------
        progress : bool, optional
            Unused (the runs are in memory).
        """
        return None

    def load(self, speed: float, channels, products=None, rate: float = 200.0):
        """The runs as given, with the provenance of :meth:`Experiment.load`.

        Parameters
        ----------
        speed, channels
            Unused (the runs are the problem's; see :meth:`Experiment.load`).
        products : None
        rate : float
            [Hz].

        Returns
        -------
        runs : list of FitRun
        info : dict
        """
        return list(self.runs), {"source": self.source, "label": self.label,
                                 "runs": [r.run_id for r in self.runs],
                                 "sample_rate": float(rate), "fingerprint": self.fingerprint}
