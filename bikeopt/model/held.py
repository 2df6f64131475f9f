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

UNITS = {"omega_c": "rad/s", "zeta": "-"}
"""Units of the filter parameters a fit can hold."""


@dataclass(frozen=True)
class HeldParameter:
    """A delay or filter parameter held at a value, believed uniformly within a range.

    Attributes
    ----------
    name : str
        ``tau_<group>``, ``omega_c`` or ``zeta``.
    channels : tuple of str
        The channels whose common delay it is (empty for a filter parameter).
    lower, upper : float
        The range of the true value, in :attr:`unit`.
    kind : {"delay", "neuromuscular"}
        A delay is held at the rider model's delay; a filter parameter at :attr:`value`.
    value : float or None
        The value a filter parameter is held at (the problem's filter is not the rider
        model's); None for a delay.
    """

    name: str
    channels: tuple
    lower: float
    upper: float
    kind: str = "delay"
    value: float | None = None

    def __post_init__(self):
        for label in ("lower", "upper"):
            require_finite(f"{label} of {self.name}", getattr(self, label))
        if self.kind not in ("delay", "neuromuscular"):
            raise BikeoptInputError(f"kind of held {self.name}", self.kind,
                                    "'delay' or 'neuromuscular'")
        if self.kind == "delay":
            if not 0 <= self.lower < self.upper:
                raise BikeoptInputError(f"range of held {self.name}", (self.lower, self.upper),
                                        "0 <= lower < upper [s]")
            return
        if self.name not in UNITS or self.channels:
            raise BikeoptInputError("held filter parameter", self.name,
                                    "'omega_c' or 'zeta', without channels")
        if not 0 < self.lower < self.upper:
            raise BikeoptInputError(f"range of held {self.name}", (self.lower, self.upper),
                                    f"0 < lower < upper [{UNITS[self.name]}]")
        if self.value is None or not self.lower <= self.value <= self.upper:
            raise BikeoptInputError(f"value of held {self.name}", self.value,
                                    f"a value in [{self.lower:g}, {self.upper:g}]")

    @property
    def unit(self) -> str:
        """``s``, ``rad/s`` or ``-``."""
        return "s" if self.kind == "delay" else UNITS[self.name]

    @property
    def middle(self) -> float:
        """The range's middle [s], the best estimate of a rectangular distribution."""
        return 0.5 * (self.lower + self.upper)

    @property
    def variance(self) -> float:
        """``(upper - lower)^2 / 12`` [unit^2]."""
        return (self.upper - self.lower) ** 2 / 12.0

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        return {"name": self.name, "kind": self.kind, "channels": list(self.channels),
                "range": [self.lower, self.upper],
                **({"value": self.value} if self.value is not None else {})}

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
        return cls(data["name"], tuple(data["channels"]), *data["range"],
                   kind=data.get("kind", "delay"), value=data.get("value"))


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


def held_neuromuscular(ranges: dict) -> tuple:
    """Held filter parameters, each at its range's middle.

    Parameters
    ----------
    ranges : dict of str -> (float, float)
        ``omega_c`` [rad/s] and/or ``zeta`` [-] -> ``(lower, upper)`` of the true value.

    Returns
    -------
    tuple of HeldParameter
    """
    out = []
    for name, value in ranges.items():
        if name not in UNITS:
            raise BikeoptInputError("held filter parameter", name, "'omega_c' or 'zeta'")
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise BikeoptInputError(f"range of held {name}", value,
                                    f"a pair (lower, upper) [{UNITS[name]}]") from None
        out.append(HeldParameter(name, (), lo, hi, kind="neuromuscular",
                                 value=0.5 * (lo + hi)))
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
        if p.kind == "neuromuscular":
            continue  # validated by HeldParameter itself
        if kind == "zero-delay" or any(c not in delays for c in p.channels):
            raise BikeoptInputError(f"held delay {p.name}", p.channels,
                                    f"delayed channels of the {kind} model")
        values = {delays[c] for c in p.channels}
        if len(values) > 1 or not p.lower <= values.pop() <= p.upper:
            raise BikeoptInputError(f"delays of held {p.name}",
                                    {c: delays[c] for c in p.channels},
                                    f"one common delay in [{p.lower:g}, {p.upper:g}] s")
