"""How a fit is solved, apart from what it solves: starts, seed, tolerances, IPOPT options.

One frozen object (python-control's ``config`` idea: settings in one place, not spread over
the problem), passed to :func:`bikeopt.estimation.fit.fit` and recorded in every result.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.prewhiten import MAX_ORDER


def _whole(name: str, value, low: int, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise BikeoptInputError(name, value, f"a whole number >= {low}", where)
    return value


@dataclass(frozen=True)
class FitSettings:
    """Settings of an IPOPT multistart fit.

    Attributes
    ----------
    starts : int
        IPOPT starts from seeded space-filling stable points (16: the thesis's population of
        ten times the gains gave the GA comparable coverage; docs/decisions.md).
    seed : int
        Seed of the starts (non-negative).
    tolerance : float
        Relative cost difference within which a start counts as having reached the best cost.
    ipopt : tuple of (str, object)
        IPOPT options overriding bikeopt's defaults (``bikeopt.estimation.ipopt.solve``),
        e.g. ``(("ipopt.max_iter", 500),)``.
    max_rounds : int
        Latin-hypercube rounds tried when looking for stable starts.
    interval : {"parametric", "sandwich", "white", "thesis"}
        The method of each result's ``interval_95`` (all are reported;
        :mod:`bikeopt.estimation.intervals`).
    scores : {"auto", "fit", "measured"}
        Residuals behind the noise levels and scores: ``fit`` the fitted targets',
        ``measured`` the measured signals' of the same runs, ``auto`` measured for
        non-parametric targets that have them, else the fit's.
    profile : bool
        Profile the gains at or near a bound for their interval.
    correct : {"auto", "on", "off"}
        Bias correction by indirect inference (:mod:`bikeopt.estimation.correction`):
        ``auto`` for estimators on non-parametric outputs (the effort term and the FIR step
        bias them), ``on`` for every fit on a dataset, ``off`` never.
    structure_starts : int
        With delays or neuromuscular parameters free: IPOPT starts of the whole parameter
        vector from the best gains-only fit, the first at the structure's nominal values, the
        others space-filling in its start box (docs/structure.md).
    remnant : {"white", "lowpass"}
        The remnant's model in the noise-model covariance (``parametric`` intervals and the
        quantities the data determine): white (the synthetic generator's default), or a
        first-order low-pass whose corner is fitted to the residuals' spectra
        (:mod:`bikeopt.estimation.parametric`; docs/realistic.md).
    prewhiten : int
        0: output error (thesis eq. 3.12). ``n`` > 0: after the output-error multistart,
        refit with every fitted residual whitened by an AR(``n``) filter of its own
        output-error residual (:mod:`bikeopt.estimation.prewhiten`); for fits to measured
        signals without a bias correction.
    """

    starts: int = 16
    seed: int = 0
    tolerance: float = 1e-6
    ipopt: tuple = ()
    max_rounds: int = 200
    interval: str = "parametric"
    scores: str = "auto"
    profile: bool = True
    correct: str = "auto"
    structure_starts: int = 4
    remnant: str = "white"
    prewhiten: int = 0

    def __post_init__(self):
        where = "fit settings"
        _whole("prewhiten", self.prewhiten, 0, where)
        if self.prewhiten > MAX_ORDER:
            raise BikeoptInputError("prewhiten", self.prewhiten,
                                    f"an autoregressive order from 0 to {MAX_ORDER}", where)
        _whole("starts", self.starts, 1, where)
        _whole("structure_starts", self.structure_starts, 1, where)
        _whole("seed", self.seed, 0, where)
        _whole("max_rounds", self.max_rounds, 1, where)
        if not (isinstance(self.tolerance, (int, float)) and math.isfinite(self.tolerance)
                and self.tolerance > 0):
            raise BikeoptInputError("tolerance", self.tolerance, "a relative tolerance > 0",
                                    where)
        for name, value, allowed in (("interval", self.interval,
                                      ("parametric", "sandwich", "white", "thesis")),
                                     ("scores", self.scores, ("auto", "fit", "measured")),
                                     ("correct", self.correct, ("auto", "on", "off")),
                                     ("remnant", self.remnant, ("white", "lowpass"))):
            if value not in allowed:
                raise BikeoptInputError(name, value, f"one of {allowed}", where)
        if not isinstance(self.profile, bool):
            raise BikeoptInputError("profile", self.profile, "True or False", where)
        try:
            pairs = tuple((str(k), v) for k, v in dict(self.ipopt).items())
        except (TypeError, ValueError):
            raise BikeoptInputError("ipopt", self.ipopt, "IPOPT options as (name, value) "
                                    "pairs or a dict", where) from None
        object.__setattr__(self, "ipopt", pairs)

    def with_changes(self, **changes) -> FitSettings:
        """A copy with some fields replaced (validated again).

        Parameters
        ----------
        **changes
            Field name -> new value.

        Returns
        -------
        FitSettings
        """
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """The fields, JSON-ready."""
        data = asdict(self)
        data["ipopt"] = dict(self.ipopt)
        if not self.prewhiten:
            del data["prewhiten"]  # records made before it existed keep their identity
        return data

    @classmethod
    def from_dict(cls, data: dict) -> FitSettings:
        """The inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : dict

        Returns
        -------
        FitSettings
        """
        return cls(**{**data, "ipopt": tuple(dict(data.get("ipopt", {})).items())})
