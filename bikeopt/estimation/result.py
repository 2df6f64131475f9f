"""The frozen result of a gray-box fit, with its problem, JSON round trip and provenance."""

from __future__ import annotations

import json
import math
import platform
from dataclasses import asdict, dataclass, field

import casadi
import numpy
import scipy

from bikeopt import __version__
from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.problem import IdentificationProblem
from bikeopt.estimation.settings import FitSettings
from bikeopt.io import write_json
from bikeopt.runtime import blas_kernels, code_identity

NAN_FIELDS = ("cv_thesis", "cv_asymptotic", "std_asymptotic", "std_thesis", "vaf")
"""Fields whose values may be NaN (stored as null in JSON)."""


def versions() -> dict:
    """Versions of bikeopt and the libraries that shape its numbers.

    ``bikeopt_code`` is :func:`bikeopt.runtime.code_identity` (version and source digest),
    ``blas`` :func:`bikeopt.runtime.blas_kernels` (the CPU kernel shapes the last bits).
    """
    return {"bikeopt": __version__, "bikeopt_code": code_identity(),
            "casadi": casadi.__version__, "numpy": numpy.__version__,
            "scipy": scipy.__version__, "python": platform.python_version(),
            "blas": blas_kernels()}


def clean(obj):
    """JSON-safe copy of ``obj``: NaN and infinities as None, tuples as lists, NumPy scalars.

    NumPy scalars become Python numbers.

    Parameters
    ----------
    obj : object

    Returns
    -------
    object
    """
    if isinstance(obj, (float, numpy.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, numpy.integer):
        return int(obj)
    return obj


@dataclass(frozen=True)
class FitResult:
    """What a fit found, with the problem and settings that made it.

    Attributes
    ----------
    problem : IdentificationProblem
        The problem fitted (everything needed to rerun it).
    settings : FitSettings
        How it was solved.
    estimates : dict
        Free gains at the best start, by name (units in :attr:`units`).
    fixed : dict
        Gains held fixed.
    units : dict
        Unit of every gain.
    cost : float
        ``V_N`` at the estimate.
    cv_thesis : dict
        Eq. 3.16 with the covariance of eq. 3.14, by gain (NaN for gains at a bound).
    cv_asymptotic : dict
        CVs of the white-noise asymptotic covariance ``2 V_N / (m - p) H^-1``.
    std_asymptotic : dict
        Standard deviations of that covariance.
    std_thesis : dict
        Standard deviations of eq. 3.14's covariance.
    at_bound : tuple of str
        Gains at one of their bounds.
    vaf : dict
        Energy-form VAF (eq. 3.13) [%] of ``phi``, ``delta``, ``psi`` against the fitted data.
    starts : tuple of dict
        One record per start (see :class:`~bikeopt.estimation.multistart.StartRecord`).
    n_converged : int
        Starts that converged to a stable loop.
    n_at_best : int
        Starts within the tolerance of the best cost.
    rejected_starts : int
        Candidate starts set aside because their loop was unstable.
    interval_95 : dict
        Gain -> ``[lower, upper]``: the 95 % interval of :attr:`interval_method`.
    interval_method : str
        How :attr:`interval_95` was formed (``sandwich``: the HAC sandwich with fixed-b
        critical values, profile intervals at bounds; :mod:`bikeopt.estimation.intervals`).
    uncertainty : dict
        Every method's intervals, standard deviations, correlation matrix and details.
    estimate_corrected : dict or None
        Bias-corrected estimates where a correction applies (the thesis estimator), by gain.
    diagnostics : dict
        Cost evaluations, wall time, Hessian condition, data provenance.
    provenance : dict
        Versions, seed, problem file and hash.
    quantities : dict
        What the data determine beyond the parameters one by one, by name
        (:mod:`bikeopt.estimation.estimable`): the normalized gains ``K_i/(1+K_Tdelta)`` and the
        filter combinations of a rider with torque feedback, the problem's own quantities, and
        the Hessian's eigen-combinations where a parameter is not determined; each with its
        expression, unit, value, standard deviation, 95 % interval and whether it is
        determined (:meth:`~bikeopt.estimation.estimable.Quantity.to_dict`).
    """

    problem: IdentificationProblem
    settings: FitSettings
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
    interval_95: dict = field(default_factory=dict)
    interval_method: str = ""
    uncertainty: dict = field(default_factory=dict)
    estimate_corrected: dict | None = None
    diagnostics: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    quantities: dict = field(default_factory=dict)

    @property
    def succeeded(self) -> bool:
        """Whether at least one start converged."""
        return self.n_converged > 0

    @property
    def estimator(self) -> str:
        """The problem's estimator (see :data:`bikeopt.estimation.problem.ESTIMATORS`)."""
        return self.problem.estimator

    def to_dict(self) -> dict:
        """Every field, JSON-ready (the problem and settings as dicts)."""
        data = {k: getattr(self, k) for k in self.__dataclass_fields__}
        data["problem"] = self.problem.to_dict()
        data["settings"] = self.settings.to_dict()
        data["starts"] = [asdict(s) if hasattr(s, "__dataclass_fields__") else s
                          for s in self.starts]
        return clean(data)

    def save(self, path):
        """Write the result as JSON, atomically.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        return write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, data: dict) -> FitResult:
        """The inverse of :meth:`to_dict` (None back to NaN where values may be missing).

        Parameters
        ----------
        data : dict

        Returns
        -------
        FitResult
        """
        data = dict(data)
        for key in NAN_FIELDS:
            data[key] = {k: (float("nan") if v is None else v) for k, v in data[key].items()}
        data["problem"] = IdentificationProblem.from_dict(data["problem"])
        data["settings"] = FitSettings.from_dict(data["settings"])
        data["interval_95"] = {k: [float("nan") if v is None else v for v in pair]
                               for k, pair in data.get("interval_95", {}).items()}
        data["at_bound"] = tuple(data["at_bound"])
        data["starts"] = tuple(data["starts"])
        data["cost"] = float("nan") if data["cost"] is None else data["cost"]
        return cls(**data)

    @classmethod
    def load(cls, path) -> FitResult:
        """Read a result written by :meth:`save` (or by a batch).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        FitResult
        """
        try:
            return cls.from_dict(json.loads(open(path).read()))
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
            raise BikeoptInputError("file", str(path), f"a fit result written by bikeopt "
                                    f"({type(exc).__name__}: {exc})") from None
