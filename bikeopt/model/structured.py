"""Rider model methods that set which delays and filter parameters a fit frees or holds.

:class:`StructureOptions` is a base of :class:`~bikeopt.model.ridermodel.RiderModel`; its
methods return a copy with another ``structure`` (:mod:`bikeopt.model.structure`) or ``held``
(:mod:`bikeopt.model.held`).
"""

from __future__ import annotations

from dataclasses import replace

from bikeopt.errors import BikeoptInputError
from bikeopt.model.delays import DelaySet
from bikeopt.model.held import held_delays, held_neuromuscular
from bikeopt.model.structure import free_delays, free_neuromuscular


class StructureOptions:
    """Methods of a rider model that set what a fit estimates besides the gains."""

    def with_free_delays(self, grouping: str = "modality", bounds=None, start_box=None,
                         only=None) -> StructureOptions:
        """This model with its sensory delays estimated (docs/structure.md).

        Parameters
        ----------
        grouping : {"modality", "channel"}
            One delay per sensory modality (:data:`bikeopt.model.structure.MODALITIES`) or
            per channel. The channels of a group must have equal delays now.
        bounds : tuple or dict, optional
            ``(lower, upper)`` [s] for all groups or per group (default 0-0.3 s).
        start_box : dict, optional
            Per group ``(low, high)`` [s].
        only : sequence of str, optional
            Free only these groups (e.g. ``["visual"]``).

        Returns
        -------
        RiderModel
        """
        if self.kind == "zero-delay":
            raise BikeoptInputError("model", self.kind, "a model with delays")
        new = free_delays(self.channels, grouping, bounds, start_box, only)
        kept = tuple(p for p in self.structure if p.kind != "delay")
        freed = {p.name for p in new}
        return replace(self, structure=tuple(new) + kept,
                       held=tuple(p for p in self.held if p.name not in freed))

    def with_held_delays(self, ranges: dict, grouping: str = "modality", at: str = "middle"
                         ) -> StructureOptions:
        """This model with delays held in a structural fit, each true within a range.

        Parameters
        ----------
        ranges : dict of str -> (float, float)
            Group -> ``(lower, upper)`` [s] of its true delay (:mod:`bikeopt.model.held`).
        grouping : {"modality", "channel"}
        at : {"middle", "model"}
            Hold each at its range's middle, or at the model's delay now.

        Returns
        -------
        RiderModel
        """
        held = held_delays(self.channels, ranges, grouping)
        if at not in ("middle", "model"):
            raise BikeoptInputError("at", at, "'middle' or 'model'")
        delays = self.delays.as_dict()
        for p in held if at == "middle" else ():
            delays.update({c: p.middle for c in p.channels})
        names = {p.name for p in held}
        return replace(self, delays=DelaySet.from_dict(delays, self.channels),
                       structure=tuple(p for p in self.structure if p.name not in names),
                       held=tuple(p for p in self.held if p.name not in names) + held)

    def with_held_neuromuscular(self, ranges: dict) -> StructureOptions:
        """This model with filter parameters held, each true within a stated range.

        The fit holds each at its range's middle (the problem's filter does not enter) and
        carries the range into every interval, re-optimising the estimate over it
        (:mod:`bikeopt.estimation.held`): with torque feedback, ``omega_c`` held within
        1.7-2.7 Hz lets the gains move by the factor ``(2.7 / 1.7)^2`` along the family of
        docs/structure.md, far from linear.

        Parameters
        ----------
        ranges : dict of str -> (float, float)
            ``omega_c`` [rad/s] and/or ``zeta`` [-] -> ``(lower, upper)``.

        Returns
        -------
        RiderModel
        """
        held = held_neuromuscular(ranges)
        names = {p.name for p in held}
        return replace(self, structure=tuple(p for p in self.structure if p.name not in names),
                       held=tuple(p for p in self.held if p.name not in names) + held)

    def with_free_neuromuscular(self, names=("omega_c", "zeta"), bounds=None, start_box=None
                                ) -> StructureOptions:
        """This model with neuromuscular parameters estimated.

        Parameters
        ----------
        names : sequence of {"omega_c", "zeta"}
        bounds, start_box : dict of str -> (float, float), optional
            Per name, [rad/s] for ``omega_c`` and [-] for ``zeta``.

        Returns
        -------
        RiderModel
        """
        kept = tuple(p for p in self.structure if p.kind != "neuromuscular")
        new = free_neuromuscular(names, bounds, start_box)
        freed = {p.name for p in new}
        return replace(self, structure=kept + new,
                       held=tuple(p for p in self.held if p.name not in freed))
