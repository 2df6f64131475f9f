"""The layout of a loop's vectors: the state ``z``, the inputs ``u`` and the parameters ``P``.

The step maps (:mod:`bikeopt.loop.stepmap`) read ``z`` and ``P`` block by block, and
:class:`~bikeopt.loop.closedloop.ClosedLoop` fills ``P`` with the plant and predictor matrices of
a speed and condition; both go through one :class:`Layout`, so the two can never disagree on
where a block lives. A layout holds everything that shapes a step map and nothing that is only a
number, so one (compiled) map serves every speed, condition and internal model of a layout.

Two forms:

- **delay-free**: ``z`` is the plant state (6 or 7); for the zero-delay model, and for VDROP and
  DOP with a perfect internal model, whose predictor error is a precomputed filter of the
  disturbance fed in as inputs ``E`` (:func:`bikeopt.loop.predictor.disturbance_filter`);
- **general**: ``z`` adds delay lines (shift registers) for the measurements, the efference
  copy, the internal neuromuscular model and past predictions.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.loop.predictor import levels

FORMS = ("delay-free", "general")


@dataclass(frozen=True)
class Layout:
    """Everything that shapes a step map.

    Attributes
    ----------
    form : {"delay-free", "general"}
    n : int
        Plant states.
    n_channels : int
        Sensed channels (channel ``i`` is plant state ``i``, except the torque channel of the
        cocontraction model, which is ``T_ref + T_int``).
    steps : tuple of int
        Delay of every channel in steps (all zero in the delay-free form).
    predictor : {None, "vdrop", "dop"}
    intrinsic : bool
        Cocontraction: two undelayed intrinsic gains act on ``delta'`` and ``delta`` and add a
        steer torque through the plant's second input column.
    """

    form: str
    n: int
    n_channels: int
    steps: tuple
    predictor: str | None
    intrinsic: bool

    def __post_init__(self):
        if self.form not in FORMS:
            raise BikeoptInputError("form", self.form, f"one of {FORMS}", "loop layout")
        if len(self.steps) != self.n_channels:
            raise BikeoptInputError("steps", self.steps, f"{self.n_channels} delays",
                                    "loop layout")

    @property
    def D(self) -> int:
        """The longest delay [steps]."""
        return max(self.steps) if self.steps else 0

    @property
    def n_gains(self) -> int:
        """Reflexive gains, plus the two intrinsic ones of the cocontraction model."""
        return self.n_channels + (2 if self.intrinsic else 0)

    @property
    def n_inputs(self) -> int:
        """Number of per-step inputs of the step map.

        ``[w, remnant]``, an intrinsic-torque injection ``q`` (cocontraction), then ``E`` (one
        per channel) in the delay-free form.
        """
        return self.e_offset + (self.n_channels if self.form == "delay-free" else 0)

    @property
    def e_offset(self) -> int:
        """Index of the first ``E`` input."""
        return 3 if self.intrinsic else 2

    @property
    def n_outputs(self) -> int:
        """Number of per-step outputs of the step map.

        The sensed channels, ``a``, for cocontraction ``T_ref, T_int``, then the signals the
        rider feeds back (``s``, one per channel).
        """
        return 2 * self.n_channels + 1 + (2 if self.intrinsic else 0)

    @property
    def history(self) -> tuple:
        """Length of each channel's measurement delay line."""
        if self.form == "delay-free":
            return tuple(0 for _ in self.steps)
        return tuple(self.D if self.predictor else d for d in self.steps)

    @property
    def segment_bounds(self) -> list[tuple[int, int]]:
        """``(start, stop)`` delay levels between which the predictor runs without resets."""
        lv = levels(self.steps)
        return list(zip(lv[:-1], lv[1:], strict=True))

    def state_blocks(self) -> list[tuple[str, int]]:
        """The blocks of ``z`` in order: ``(name, length)``.

        ``x`` (plant); per channel ``y<i>`` (its measurement history); with a predictor ``nm``
        (internal neuromuscular state), ``nm_hist`` (its ``T'`` history), ``a_hist``
        (efference copy) and, for VDROP, ``p<i>`` (past predictions of channel ``i``).
        """
        blocks = [("x", self.n)]
        if self.form == "delay-free":
            return blocks
        blocks += [(f"y{i}", h) for i, h in enumerate(self.history)]
        if self.predictor:
            blocks += [("nm", 2), ("nm_hist", self.D), ("a_hist", self.D)]
            if self.predictor == "vdrop":
                blocks += [(f"p{i}", d) for i, d in enumerate(self.steps)]
        return blocks

    @property
    def n_state(self) -> int:
        """Length of the loop state ``z``."""
        return sum(size for _, size in self.state_blocks())

    def param_blocks(self) -> list[tuple[str, tuple[int, int]]]:
        """The blocks of ``P`` in order: ``(name, (rows, columns))``, each stored column-major.

        ``A``, ``B`` (``[a(, T_int)]``), ``H`` of the plant; with a predictor in the general form,
        per segment ``Phi<k>`` and ``G<k>`` (:func:`bikeopt.loop.predictor.segments`), then the
        internal neuromuscular model ``A_nm``, ``B_nm``.
        """
        n, m = self.n, 2 if self.intrinsic else 1
        blocks = [("A", (n, n)), ("B", (n, m)), ("H", (n, 1))]
        if self.form == "general" and self.predictor:
            for k, (start, stop) in enumerate(self.segment_bounds):
                blocks += [(f"Phi{k}", (n, n)), (f"G{k}", (n, start - stop))]
            blocks += [("A_nm", (2, 2)), ("B_nm", (2, 1))]
        return blocks

    @property
    def n_params(self) -> int:
        """Length of ``P``."""
        return sum(r * c for _, (r, c) in self.param_blocks())

    def pack(self, blocks: dict) -> np.ndarray:
        """``P`` from its blocks.

        Parameters
        ----------
        blocks : dict of str -> array_like
            Every name of :meth:`param_blocks`, each of its shape (vectors for one column).

        Returns
        -------
        ndarray, shape (n_params,)
        """
        parts = []
        for name, shape in self.param_blocks():
            a = np.asarray(blocks[name], dtype=float).reshape(shape, order="F")
            parts.append(a.ravel("F"))
        return np.concatenate(parts)

    def unpack(self, P) -> dict:
        """The blocks of a (symbolic) ``P``, reshaped, by name (inverse of :meth:`pack`).

        Parameters
        ----------
        P : casadi.SX, shape (n_params, 1)

        Returns
        -------
        dict of str -> casadi.SX
        """
        out, offset = {}, 0
        for name, (rows, cols) in self.param_blocks():
            out[name] = ca.reshape(P[offset: offset + rows * cols], rows, cols)
            offset += rows * cols
        return out

    def split_state(self, z) -> dict:
        """The blocks of a (symbolic) ``z`` as lists of elements, by name.

        Parameters
        ----------
        z : casadi.SX, shape (n_state, 1)

        Returns
        -------
        dict of str -> list
        """
        out, offset = {}, 0
        for name, size in self.state_blocks():
            out[name] = [z[offset + j] for j in range(size)]
            offset += size
        return out
