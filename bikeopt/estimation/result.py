"""The frozen result of a gray-box fit, with JSON round trip and provenance."""

from __future__ import annotations

import json
import math
import platform
from dataclasses import asdict, dataclass, field

from bikeopt.io import write_json


def versions() -> dict:
    """Versions of bikeopt and the libraries that shape its numbers."""
    import casadi
    import numpy
    import scipy

    from bikeopt import __version__

    return {"bikeopt": __version__, "casadi": casadi.__version__, "numpy": numpy.__version__,
            "scipy": scipy.__version__, "python": platform.python_version()}


def _clean(obj):
    """JSON-safe: NaN and infinities become None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


@dataclass(frozen=True)
class FitResult:
    """What a fit found.

    Attributes
    ----------
    problem : dict
        The :class:`IdentificationProblem` as a dict (everything needed to rerun it).
    estimates : dict
        Free gains at the best start, by name (units in :attr:`units`).
    fixed : dict
        Gains held fixed.
    units : dict
    cost : float
        ``V_N`` at the estimate.
    cv_thesis : dict
        Eq. 3.16 with the covariance of eq. 3.14, by gain (NaN for gains at a bound).
    cv_asymptotic, std_asymptotic, std_thesis : dict
    at_bound : tuple of str
    vaf : dict
        Energy-form VAF (eq. 3.13) [%] of ``phi``, ``delta``, ``psi`` against the fitted data.
    starts : tuple of dict
        One record per start (see :class:`~bikeopt.estimation.multistart.StartRecord`).
    n_converged, n_at_best, rejected_starts : int
    diagnostics : dict
        Cost evaluations, wall time, Hessian condition, data provenance.
    provenance : dict
        Versions, seed, problem file and hash.
    """

    problem: dict
    estimates: dict
    fixed: dict
    units: dict
    cost: float
    cv_thesis: dict
    cv_asymptotic: dict
    std_asymptotic: dict
    std_thesis: dict
    at_bound: tuple
    vaf: dict
    starts: tuple
    n_converged: int
    n_at_best: int
    rejected_starts: int
    diagnostics: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    @property
    def succeeded(self) -> bool:
        return self.n_converged > 0

    def to_dict(self) -> dict:
        return _clean(asdict(self))

    def save(self, path):
        """Write the result as JSON, atomically."""
        return write_json(path, self.to_dict())

    @classmethod
    def load(cls, path) -> FitResult:
        data = json.loads(open(path).read())

        def nan(d):
            return {k: (float("nan") if v is None else v) for k, v in d.items()}

        for key in ("cv_thesis", "cv_asymptotic", "std_asymptotic", "std_thesis", "vaf"):
            data[key] = nan(data[key])
        data["at_bound"] = tuple(data["at_bound"])
        data["starts"] = tuple(data["starts"])
        data["cost"] = float("nan") if data["cost"] is None else data["cost"]
        return cls(**data)
