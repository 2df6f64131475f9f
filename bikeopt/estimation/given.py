"""Runs already in memory as the data of a problem (simulations, tests, replicates)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np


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
    recorded : str
        The digest of runs no longer in memory (a problem read back from a result).
    """

    runs: tuple = field(default=())
    label: str = "given runs"
    source: str = "simulated"
    recorded: str = ""

    def describe(self) -> str:
        """One line for tables and reports."""
        return f"{self.label} ({len(self.runs)} runs, {self.source} targets)"

    @property
    def digest(self) -> str:
        """SHA-256 of every run's disturbance and targets."""
        if not self.runs and self.recorded:
            return self.recorded
        h = hashlib.sha256()
        for r in self.runs:
            h.update(r.run_id.encode())
            for name in ("w", *sorted(r.targets)):
                h.update(name.encode())
                h.update(np.ascontiguousarray(r.w if name == "w" else r.targets[name],
                                              dtype=float).tobytes())
        return h.hexdigest()

    def to_dict(self) -> dict:
        """Label, source, run ids and digest (the arrays themselves are not stored)."""
        return {"source": "given", "label": self.label, "targets": self.source,
                "runs": [r.run_id for r in self.runs], "digest": self.digest}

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
                                 "sample_rate": float(rate), "digest": self.digest}
