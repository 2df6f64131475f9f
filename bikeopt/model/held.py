"""Parameters a fit holds at a value while their truth is known only to lie in a range.

A structural fit (docs/structure.md) frees what the experiment determines. What it does not
determine, the proprioceptive delay under lateral pulls say, it holds; but the estimates of the
free parameters depend on the held value, and an interval that ignores that claims too much.
A :class:`HeldParameter` states the range the rider's true value is believed to lie in, a
rectangular distribution over ``[lower, upper]`` (a type-B evaluation, JCGM 100:2008 4.3.7);
the fit holds the parameter at the rider model's value and its intervals carry the range
through the estimate's sensitivity to it (:mod:`bikeopt.estimation.held`).
"""

from __future__ import annotations

from dataclasses import dataclass

from bikeopt.errors import BikeoptInputError, require_finite
from bikeopt.model.structure import delay_groups


@dataclass(frozen=True)
class HeldParameter:
    """A delay held at the rider model's value, believed uniformly within ``[lower, upper]``.

    Attributes
    ----------
    name : str
        ``tau_<group>``.
    channels : tuple of str
        The channels whose common delay it is.
    lower, upper : float
        The range of the true delay [s].
    """

    name: str
    channels: tuple
    lower: float
    upper: float

    kind = "delay"
    unit = "s"

    def __post_init__(self):
        for label in ("lower", "upper"):
            require_finite(f"{label} of {self.name}", getattr(self, label))
        if not 0 <= self.lower < self.upper:
            raise BikeoptInputError(f"range of held {self.name}", (self.lower, self.upper),
                                    "0 <= lower < upper [s]")

    @property
    def middle(self) -> float:
        """The range's middle [s], the best estimate of a rectangular distribution."""
        return 0.5 * (self.lower + self.upper)

    @property
    def variance(self) -> float:
        """``(upper - lower)^2 / 12`` [s^2]."""
        return (self.upper - self.lower) ** 2 / 12.0

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        return {"name": self.name, "kind": self.kind, "channels": list(self.channels),
                "range": [self.lower, self.upper]}

    @classmethod
    def from_dict(cls, data: dict) -> HeldParameter:
        """The inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : dict

        Returns
        -------
        HeldParameter
        """
        return cls(data["name"], tuple(data["channels"]), *data["range"])


def held_delays(channels, ranges: dict, grouping: str = "modality") -> tuple:
    """The held delays of a rider's channels.

    Parameters
    ----------
    channels : sequence of str
        The rider model's sensed channels.
    ranges : dict of str -> (float, float)
        Group -> ``(lower, upper)`` [s] of its true delay.
    grouping : {"modality", "channel"}

    Returns
    -------
    tuple of HeldParameter
    """
    groups = delay_groups(channels, grouping)
    unknown = [g for g in ranges if g not in groups]
    if unknown:
        raise BikeoptInputError("held delay groups", unknown, f"groups of {sorted(groups)}")
    out = []
    for g, value in ranges.items():
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise BikeoptInputError(f"range of held tau_{g}", value,
                                    "a pair (lower, upper) [s]") from None
        out.append(HeldParameter(f"tau_{g}", groups[g], lo, hi))
    return tuple(out)


def check_held(held, structure, kind: str, delays: dict) -> None:
    """Refuse held parameters a rider model cannot have.

    Parameters
    ----------
    held : sequence of HeldParameter
    structure : sequence of FreeParameter
        What the model frees: a parameter is held or free, not both.
    kind : str
        The rider model's kind.
    delays : dict of str -> float
        Its channel delays [s].

    Raises
    ------
    BikeoptInputError
        For an entry that is not a :class:`HeldParameter`, one also free or given twice, a
        delay of a channel the model does not delay, or a held value outside the range.
    """
    names = [getattr(p, "name", None) for p in held]
    free = {p.name for p in structure}
    if len(set(names)) != len(names) or free & set(names):
        raise BikeoptInputError("held parameters", names, "each once, none also free")
    for p in held:
        if not isinstance(p, HeldParameter):
            raise BikeoptInputError("held parameters", p, "HeldParameter entries")
        if kind == "zero-delay" or any(c not in delays for c in p.channels):
            raise BikeoptInputError(f"held delay {p.name}", p.channels,
                                    f"delayed channels of the {kind} model")
        values = {delays[c] for c in p.channels}
        if len(values) > 1 or not p.lower <= values.pop() <= p.upper:
            raise BikeoptInputError(f"delays of held {p.name}",
                                    {c: delays[c] for c in p.channels},
                                    f"one common delay in [{p.lower:g}, {p.upper:g}] s")
