"""The terms of the gray-box cost (thesis eq. 3.12 / 4.1): fit and effort terms, each labelled."""

from __future__ import annotations

from dataclasses import dataclass

from bikeopt.errors import BikeoptInputError


@dataclass(frozen=True)
class CostTerm:
    """One term of the cost.

    Attributes
    ----------
    channel : str
        Output name (``delta``, ``psi``, ``phi``, ``T_delta``).
    weight : float
        Weight [-].
    scale : float
        Largest allowable value ``ybar`` [rad or N m].
    kind : {"fit", "effort"}
        ``fit``: ``(yhat - y)^2``; ``effort``: ``yhat^2`` (the simulated signal itself).
    equation : str
        Where the term comes from (e.g. ``"3.12"``), for tables and reports.
    """

    channel: str
    weight: float
    scale: float
    kind: str = "fit"
    equation: str = ""

    def __post_init__(self):
        if self.kind not in ("fit", "effort"):
            raise BikeoptInputError("cost term kind", self.kind, "'fit' or 'effort'")
        if not self.scale > 0:
            raise BikeoptInputError(f"scale of {self.channel}", self.scale, "a scale > 0")
        if not self.weight >= 0:
            raise BikeoptInputError(f"weight of {self.channel}", self.weight, "a weight >= 0")

    def describe(self) -> str:
        """The term as a formula, e.g. ``0.8 (delta_hat - delta)^2 / 0.4^2 (eq. 3.12)``."""
        body = (f"({self.channel}_hat - {self.channel})^2" if self.kind == "fit"
                else f"{self.channel}_hat^2")
        where = f" (eq. {self.equation})" if self.equation else ""
        return f"{self.weight:g} {body} / {self.scale:g}^2{where}"


def fit_term(channel: str, weight: float, scale: float, equation: str = "") -> CostTerm:
    """A fit term ``weight (yhat - y)^2 / scale^2`` on ``channel``.

    Parameters
    ----------
    channel : str
        Output name.
    weight : float
        [-].
    scale : float
        [rad or N m].
    equation : str
        Source label, e.g. ``"3.12"``.

    Returns
    -------
    CostTerm
    """
    return CostTerm(channel, weight, scale, "fit", equation)


def effort_term(channel: str, weight: float, scale: float, equation: str = "") -> CostTerm:
    """An effort term ``weight yhat^2 / scale^2``: the simulated signal itself penalised.

    It regularises the estimate toward small outputs (thesis eq. 3.12's torque term), so an
    estimator with it is not a measurement of the rider's gains (docs/estimators.md).

    Parameters
    ----------
    channel : str
    weight : float
    scale : float
    equation : str

    Returns
    -------
    CostTerm
    """
    return CostTerm(channel, weight, scale, "effort", equation)


def without_effort(terms) -> tuple:
    """The cost terms with every effort term removed (output error only).

    Parameters
    ----------
    terms : sequence of CostTerm

    Returns
    -------
    tuple of CostTerm
    """
    return tuple(t for t in terms if t.kind != "effort")
