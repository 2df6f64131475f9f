"""The rider model type: named gains, free and fixed gains, bounds, start boxes, delays.

A :class:`RiderModel` is a pure gain on sensed signals, ``a = -K s`` (negative feedback,
docs/conventions.md), followed by the neuromuscular filter; the thesis's five models are built in
:mod:`bikeopt.model.riders`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from bikeopt.errors import BikeoptInputError, require_finite
from bikeopt.model.bicycle import BicycleModel
from bikeopt.model.delays import DelaySet
from bikeopt.model.held import HeldParameter, check_held
from bikeopt.model.structure import FreeParameter, check_structure
from bikeopt.model.structured import StructureOptions

KINDS = ("zero-delay", "variable-delay", "vdrop", "dop", "cocontraction")

_RATE, _ANGLE = "N m s/rad", "N m/rad"
GAIN_UNITS = {"K_phidot": _RATE, "K_deltadot": _RATE, "K_phi": _ANGLE, "K_delta": _ANGLE,
              "K_psi": _ANGLE, "K_Tdelta": "-", "K_int_deltadot": _RATE, "K_int_delta": _ANGLE}
"""Units of every gain (the thesis writes kg m^2/s and kg m^2/s^2 for N m s/rad and N m/rad)."""


@dataclass(frozen=True)
class RiderModel(StructureOptions):
    """A rider control model.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    gain_names : tuple of str
        All gains of the model in their canonical order (docs/conventions.md).
    channels : tuple of str
        Sensed channels fed back by the reflexive gains, same order as the first gains.
    delays : DelaySet
        Delay of every sensed channel.
    fixed : tuple of (str, float)
        Gains held at a value (a removed pathway is a gain fixed at 0).
    bounds : tuple of (str, float, float)
        Lower and upper bound of every gain (may be infinite).
    start_box : tuple of (str, float, float)
        Finite box for space-filling multistart points.
    internal_model : BicycleModel or None
        Bicycle of the rider's internal model for the predictor; None means a perfect internal
        model (the plant itself). Ignored by models without a predictor.
    structure : tuple of FreeParameter
        Delays and neuromuscular parameters estimated with the gains
        (:mod:`bikeopt.model.structure`); empty: the thesis's fixed structure.
    held : tuple of HeldParameter
        Delays a structural fit holds at :attr:`delays` while their truth lies in a range
        (:mod:`bikeopt.model.held`); the intervals carry the range.
    """

    kind: str
    gain_names: tuple
    channels: tuple
    delays: DelaySet
    fixed: tuple = ()
    bounds: tuple = ()
    start_box: tuple = ()
    internal_model: BicycleModel | None = field(default=None, compare=False)
    structure: tuple = ()
    held: tuple = ()

    def __post_init__(self):
        if self.kind not in KINDS:
            raise BikeoptInputError("model", self.kind, f"one of {KINDS}")
        check_structure(self.structure, self.kind, self.delays.as_dict())
        check_held(self.held, self.structure, self.kind, self.delays.as_dict())

    @property
    def parameter_names(self) -> tuple:
        """Names of everything a fit estimates: the free gains, then :attr:`structure`."""
        return self.free_gains + tuple(p.name for p in self.structure)

    @property
    def predictor(self) -> str | None:
        """``"vdrop"``, ``"dop"`` or None."""
        return self.kind if self.kind in ("vdrop", "dop") else None

    @property
    def intrinsic(self) -> bool:
        """Whether the model has the undelayed intrinsic gains (``cocontraction``)."""
        return self.kind == "cocontraction"

    @property
    def fixed_gains(self) -> dict:
        """Gains held at a value: name -> value, in canonical order."""
        return dict(self.fixed)

    @property
    def free_gains(self) -> tuple:
        """Names of the gains left free for estimation, in canonical order."""
        fixed = self.fixed_gains
        return tuple(g for g in self.gain_names if g not in fixed)

    def bounds_of(self, name: str) -> tuple[float, float]:
        """Lower and upper bound of one gain (may be infinite).

        Parameters
        ----------
        name : str
            A gain of :attr:`gain_names`.

        Returns
        -------
        tuple of (float, float)
            ``(lower, upper)`` in the gain's unit (:data:`GAIN_UNITS`).
        """
        return next((lo, hi) for n, lo, hi in self.bounds if n == name)

    def start_box_of(self, name: str) -> tuple[float, float]:
        """The finite box multistart points of one gain are drawn from.

        Parameters
        ----------
        name : str
            A gain of :attr:`gain_names`.

        Returns
        -------
        tuple of (float, float)
            ``(low, high)`` in the gain's unit (:data:`GAIN_UNITS`).
        """
        return next((lo, hi) for n, lo, hi in self.start_box if n == name)

    def units(self) -> dict:
        """Unit of every gain and of every parameter of :attr:`structure` and :attr:`held`."""
        return {**{g: GAIN_UNITS[g] for g in self.gain_names},
                **{p.name: p.unit for p in self.structure + self.held}}

    def without(self, *names: str) -> RiderModel:
        """This model with the pathways of ``names`` removed (gains fixed at 0).

        Parameters
        ----------
        *names : str
            Gains to remove, e.g. ``"K_Tdelta"``; each one of :attr:`gain_names`.

        Returns
        -------
        RiderModel
        """
        return self.fix(**{n: 0.0 for n in names})

    def fix(self, **values: float) -> RiderModel:
        """This model with some gains held at given values.

        Parameters
        ----------
        **values : float
            Gain name -> value in the gain's unit (:data:`GAIN_UNITS`); each name one of
            :attr:`gain_names`, each value finite. Added to the gains already fixed.

        Returns
        -------
        RiderModel
        """
        for name, value in values.items():
            self._check_name(name)
            require_finite(name, value, f"{self.kind} model")
        fixed = dict(self.fixed)
        fixed.update({k: float(v) for k, v in values.items()})
        return replace(self, fixed=tuple((g, fixed[g]) for g in self.gain_names if g in fixed))

    def with_internal_model(self, bicycle: BicycleModel | None) -> RiderModel:
        """This model with a given internal model (None: perfect).

        Parameters
        ----------
        bicycle : BicycleModel or None
            Bicycle of the rider's internal model for the predictor; None means the plant
            itself.

        Returns
        -------
        RiderModel
        """
        return replace(self, internal_model=bicycle)

    def with_delays(self, delays: DelaySet) -> RiderModel:
        """This model with other delays of its sensed channels.

        Parameters
        ----------
        delays : DelaySet
            Delays of exactly :attr:`channels`, in the same order.

        Returns
        -------
        RiderModel
        """
        if tuple(delays.channels) != tuple(self.channels):
            raise BikeoptInputError("delays", delays.as_dict(), f"channels {self.channels}")
        return replace(self, delays=delays)

    def with_start_box(self, **boxes) -> RiderModel:
        """This model with other boxes for the space-filling starts of some gains.

        Parameters
        ----------
        **boxes : tuple of (float, float)
            Gain name -> ``(low, high)`` with ``low < high``, both finite; the box is later
            clipped to the gain's bounds.

        Returns
        -------
        RiderModel
        """
        box = {n: (lo, hi) for n, lo, hi in self.start_box}
        for name, value in boxes.items():
            lo, hi = self._pair(f"start box of {name}", name, value, "(low, high)")
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise BikeoptInputError(f"start box of {name}", (lo, hi),
                                        "finite bounds with low < high", f"{self.kind} model")
            blo, bhi = self.bounds_of(name)
            if hi <= blo or lo >= bhi:
                raise BikeoptInputError(f"start box of {name}", (lo, hi), f"a box that overlaps "
                                        f"the gain's bounds [{blo:g}, {bhi:g}]",
                                        f"{self.kind} model")
            box[name] = (lo, hi)
        return replace(self, start_box=tuple((g, *box[g]) for g in self.gain_names))

    def with_bounds(self, **bounds) -> RiderModel:
        """This model with other bounds on some gains (to check that a bound hides no bias).

        Parameters
        ----------
        **bounds : tuple of (float, float)
            Gain name -> ``(lower, upper)`` with ``lower < upper`` (may be infinite).

        Returns
        -------
        RiderModel
        """
        new = {n: (lo, hi) for n, lo, hi in self.bounds}
        for name, value in bounds.items():
            lo, hi = self._pair(f"bounds of {name}", name, value, "(lower, upper)")
            if not lo < hi:
                raise BikeoptInputError(f"bounds of {name}", (lo, hi), "lower < upper",
                                        f"{self.kind} model")
            new[name] = (lo, hi)
        return replace(self, bounds=tuple((g, *new[g]) for g in self.gain_names))

    def to_dict(self) -> dict:
        """Everything that defines the model, JSON-ready (infinite bounds as None).

        Returns
        -------
        dict
        """
        def bound(v):
            return v if math.isfinite(v) else None

        return {"kind": self.kind, "gain_names": list(self.gain_names),
                "channels": list(self.channels), "delays": self.delays.as_dict(),
                "fixed": dict(self.fixed),
                "bounds": {n: [bound(lo), bound(hi)] for n, lo, hi in self.bounds},
                "start_box": {n: [lo, hi] for n, lo, hi in self.start_box},
                "internal_model": (None if self.internal_model is None
                                   else self.internal_model.to_dict()),
                **({"structure": [p.to_dict() for p in self.structure]} if self.structure
                   else {}), **({"held": [p.to_dict() for p in self.held]} if self.held else {})}

    @classmethod
    def from_dict(cls, data: dict) -> RiderModel:
        """The inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : dict

        Returns
        -------
        RiderModel
        """
        channels = tuple(data["channels"])
        internal = data.get("internal_model")
        return cls(kind=data["kind"], gain_names=tuple(data["gain_names"]), channels=channels,
                   delays=DelaySet.from_dict(data["delays"], channels),
                   fixed=tuple((g, float(v)) for g, v in data["fixed"].items()),
                   bounds=tuple((n, -math.inf if lo is None else lo,
                                 math.inf if hi is None else hi)
                                for n, (lo, hi) in data["bounds"].items()),
                   start_box=tuple((n, lo, hi) for n, (lo, hi) in data["start_box"].items()),
                   internal_model=None if internal is None else BicycleModel.from_dict(internal),
                   structure=tuple(FreeParameter.from_dict(p)
                                   for p in data.get("structure", ())),
                   held=tuple(HeldParameter.from_dict(p) for p in data.get("held", ())))

    def _pair(self, field_name: str, gain: str, value, expected: str) -> tuple:
        self._check_name(gain)
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise BikeoptInputError(field_name, value, f"a pair {expected}",
                                    f"{self.kind} model") from None
        return lo, hi

    def _check_name(self, name: str) -> None:
        if name not in self.gain_names:
            raise BikeoptInputError("gain", name, f"one of {self.gain_names}",
                                    f"{self.kind} model")

    def gain_vector(self, gains) -> np.ndarray:
        """All gains in canonical order from a dict (fixed gains filled in) or a full sequence.

        Parameters
        ----------
        gains : dict or sequence of float
            A dict keyed by gain name (free gains required, fixed ones may be omitted) or a
            sequence with one value per gain of :attr:`gain_names`.

        Returns
        -------
        ndarray, shape (len(gain_names),)
        """
        where = f"{self.kind} model"
        if isinstance(gains, dict):
            for name in gains:
                self._check_name(name)
            values = dict(self.fixed)
            values.update(gains)
            missing = [g for g in self.gain_names if g not in values]
            if missing:
                raise BikeoptInputError("gains", sorted(gains), f"values for {missing}", where)
            out = [values[g] for g in self.gain_names]
        else:
            out = list(gains)
            if len(out) != len(self.gain_names):
                raise BikeoptInputError("gains", out, f"{len(self.gain_names)} values in the "
                                        f"order {', '.join(self.gain_names)}", where)
        return np.array([require_finite(n, v, where) for n, v in
                         zip(self.gain_names, out, strict=True)])

    def gain_dict(self, vector) -> dict:
        """Gains keyed by name from a full vector in canonical order.

        Parameters
        ----------
        vector : sequence of float
            One value per gain of :attr:`gain_names`, in that order.

        Returns
        -------
        dict of str -> float
        """
        return dict(zip(self.gain_names, (float(v) for v in vector), strict=True))
