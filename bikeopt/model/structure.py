"""What a fit may estimate besides the gains: sensory delays and neuromuscular parameters.

The thesis fixed the delays (3.3.2) and the neuromuscular filter (eq. 3.10-3.11) and fitted
gains only. A :class:`FreeParameter` frees one of them; a rider model lists them in its
``structure`` (docs/structure.md):

- a delay per sensory modality (``grouping="modality"``, :data:`MODALITIES`) or per channel
  (``grouping="channel"``), named ``tau_<group>`` [s], that sets the delay of every channel of
  its group;
- ``omega_c`` [rad/s] and ``zeta`` [-] of the neuromuscular filter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bikeopt.errors import BikeoptInputError, require_finite

MODALITIES = {"vestibular": ("phidot",), "proprioceptive": ("deltadot", "delta"),
              "golgi": ("T_delta",), "visual": ("phi", "psi")}
"""Sensory modality -> the channels it senses (thesis 3.3.2): the vestibular organ senses roll
rate, muscle spindles steer rate and angle, Golgi tendon organs steer torque, vision roll and
heading."""

DELAY_BOUNDS = (0.0, 0.3)
"""Default bounds of a fitted delay [s]: none to 300 ms, beyond any sensory delay reported for
balance (visual 150-250 ms, vestibular 40-100 ms, spindle and tendon reflexes 20-50 ms)."""

DELAY_START = {"vestibular": (0.02, 0.12), "proprioceptive": (0.01, 0.08),
               "golgi": (0.01, 0.08), "visual": (0.1, 0.3)}
"""Start boxes of the modality delays [s], around the physiological ranges."""

NEUROMUSCULAR_BOUNDS = {"omega_c": (2 * math.pi * 0.5, 2 * math.pi * 10.0), "zeta": (0.1, 3.0)}
"""Default bounds: a cut-off of 0.5-10 Hz [rad/s] and a damping ratio of 0.1-3 [-]."""

NEUROMUSCULAR_START = {"omega_c": (2 * math.pi * 1.5, 2 * math.pi * 3.5), "zeta": (0.4, 1.2)}
"""Start boxes around Schwab et al. (2013)'s 2.17 Hz and 0.707."""

UNITS = {"delay": "s", "omega_c": "rad/s", "zeta": "-"}


@dataclass(frozen=True)
class FreeParameter:
    """A delay or a neuromuscular parameter estimated with the gains.

    Attributes
    ----------
    name : str
        ``tau_<group>``, ``omega_c`` or ``zeta``.
    kind : {"delay", "neuromuscular"}
    channels : tuple of str
        The channels whose common delay it is (empty for a neuromuscular parameter).
    lower, upper : float
        Bounds, in :attr:`unit`.
    start_low, start_high : float
        Box of the space-filling starts, in :attr:`unit`.
    """

    name: str
    kind: str
    channels: tuple
    lower: float
    upper: float
    start_low: float
    start_high: float

    def __post_init__(self):
        if self.kind not in ("delay", "neuromuscular"):
            raise BikeoptInputError(f"kind of {self.name}", self.kind,
                                    "'delay' or 'neuromuscular'")
        for label in ("lower", "upper", "start_low", "start_high"):
            require_finite(f"{label} of {self.name}", getattr(self, label))
        if not self.lower < self.upper:
            raise BikeoptInputError(f"bounds of {self.name}", (self.lower, self.upper),
                                    "lower < upper")
        if self.kind == "delay" and self.lower < 0:
            raise BikeoptInputError(f"bounds of {self.name}", (self.lower, self.upper),
                                    "a lower bound >= 0 s")
        if self.kind == "neuromuscular" and self.lower <= 0:
            raise BikeoptInputError(f"bounds of {self.name}", (self.lower, self.upper),
                                    "a lower bound > 0")
        if not (self.start_low < self.start_high and self.start_high > self.lower
                and self.start_low < self.upper):
            raise BikeoptInputError(f"start box of {self.name}",
                                    (self.start_low, self.start_high),
                                    f"low < high, overlapping [{self.lower:g}, {self.upper:g}]")

    @property
    def unit(self) -> str:
        """``s``, ``rad/s`` or ``-``."""
        return UNITS["delay" if self.kind == "delay" else self.name]

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        return {"name": self.name, "kind": self.kind, "channels": list(self.channels),
                "bounds": [self.lower, self.upper], "start_box": [self.start_low,
                                                                   self.start_high]}

    @classmethod
    def from_dict(cls, data: dict) -> FreeParameter:
        """The inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : dict

        Returns
        -------
        FreeParameter
        """
        return cls(data["name"], data["kind"], tuple(data["channels"]), *data["bounds"],
                   *data["start_box"])


def delay_groups(channels, grouping: str = "modality") -> dict:
    """Group -> channels of the delays to estimate.

    Parameters
    ----------
    channels : sequence of str
        The rider model's sensed channels.
    grouping : {"modality", "channel"}
        One delay per sensory modality (:data:`MODALITIES`) or per channel.

    Returns
    -------
    dict of str -> tuple of str
        Only groups with at least one of ``channels``.
    """
    if grouping == "channel":
        return {c: (c,) for c in channels}
    if grouping != "modality":
        raise BikeoptInputError("grouping", grouping, "'modality' or 'channel'")
    return {g: tuple(c for c in chans if c in channels) for g, chans in MODALITIES.items()
            if any(c in channels for c in chans)}


def free_delays(channels, grouping: str = "modality", bounds=None, start_box=None,
                only=None) -> tuple:
    """The delay parameters of a rider's channels.

    Parameters
    ----------
    channels : sequence of str
        The rider model's sensed channels.
    grouping : {"modality", "channel"}
    bounds : tuple of (float, float) or dict of str -> tuple, optional
        ``(lower, upper)`` [s] for every group, or per group (default :data:`DELAY_BOUNDS`).
    start_box : dict of str -> tuple, optional
        Per group ``(low, high)`` [s] (default :data:`DELAY_START`, or the bounds' span for a
        channel grouping's channels).
    only : str or sequence of str, optional
        Free only these groups.

    Returns
    -------
    tuple of FreeParameter
    """
    groups = delay_groups(channels, grouping)
    if only is not None:
        only = (only,) if isinstance(only, str) else tuple(only)
        unknown = [g for g in only if g not in groups]
        if unknown:
            raise BikeoptInputError("delay groups", unknown, f"groups of {sorted(groups)}")
        groups = {g: groups[g] for g in only}
    out = []
    for g, chans in groups.items():
        lo, hi = (bounds.get(g, DELAY_BOUNDS) if isinstance(bounds, dict)
                  else bounds or DELAY_BOUNDS)
        modality = next((m for m, cs in MODALITIES.items() if chans[0] in cs), None)
        slo, shi = (start_box or {}).get(g, DELAY_START.get(g) or DELAY_START[modality])
        out.append(FreeParameter(f"tau_{g}", "delay", tuple(chans), float(lo), float(hi),
                                 max(float(slo), lo), min(float(shi), hi)))
    return tuple(out)


def free_neuromuscular(names=("omega_c", "zeta"), bounds=None, start_box=None) -> tuple:
    """The neuromuscular parameters to estimate.

    Parameters
    ----------
    names : sequence of {"omega_c", "zeta"}
    bounds, start_box : dict of str -> (float, float), optional
        Per name (defaults :data:`NEUROMUSCULAR_BOUNDS`, :data:`NEUROMUSCULAR_START`).

    Returns
    -------
    tuple of FreeParameter
    """
    out = []
    for n in names:
        if n not in NEUROMUSCULAR_BOUNDS:
            raise BikeoptInputError("neuromuscular parameter", n, "'omega_c' or 'zeta'")
        lo, hi = (bounds or {}).get(n, NEUROMUSCULAR_BOUNDS[n])
        slo, shi = (start_box or {}).get(n, NEUROMUSCULAR_START[n])
        out.append(FreeParameter(n, "neuromuscular", (), float(lo), float(hi),
                                 max(float(slo), lo), min(float(shi), hi)))
    return tuple(out)


def check_structure(structure, kind: str, delays: dict) -> None:
    """Refuse a structure a rider model cannot have.

    Parameters
    ----------
    structure : sequence of FreeParameter
    kind : str
        The rider model's kind.
    delays : dict of str -> float
        Its channel delays [s].

    Raises
    ------
    BikeoptInputError
        For an entry that is not a :class:`FreeParameter`, a delay of a channel the model
        does not delay, a group whose channels' delays differ, or a name given twice.
    """
    names = [getattr(p, "name", None) for p in structure]
    if len(set(names)) != len(names):
        raise BikeoptInputError("structure", names, "each parameter once")
    for p in structure:
        if not isinstance(p, FreeParameter):
            raise BikeoptInputError("structure", p, "FreeParameter entries")
        if p.kind == "delay":
            if kind == "zero-delay" or any(c not in delays for c in p.channels):
                raise BikeoptInputError(f"delay parameter {p.name}", p.channels,
                                        f"delayed channels of the {kind} model")
            if len({delays[c] for c in p.channels}) > 1:
                raise BikeoptInputError(f"delays of {p.name}",
                                        {c: delays[c] for c in p.channels},
                                        "one common delay for the channels of a group")
