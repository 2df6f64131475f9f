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

from dataclasses import dataclass, field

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
    windows : tuple of int
        Per channel, 0 for a delay of whole steps (``steps``), or the length ``L`` of an
        interpolated delay line: the fed-back measurement is ``sum_j W_j y_{k-j}``,
        ``j = 0..L``, with the weights ``W<i>`` in ``P`` (fractional and fitted delays,
        docs/structure.md). Empty: no interpolated channel. General form without predictor only.
    state_inputs : bool
        Whether ``u`` ends with an injection into every plant state (``n`` inputs): the site
        where a change of the neuromuscular parameters enters (:mod:`bikeopt.loop.extended`).
    """

    form: str
    n: int
    n_channels: int
    steps: tuple
    predictor: str | None
    intrinsic: bool
    # Not in repr: the key of a layout without them, and so its compiled map, stays the same.
    windows: tuple = field(default=(), repr=False)
    state_inputs: bool = field(default=False, repr=False)

    def __post_init__(self):
        if self.form not in FORMS:
            raise BikeoptInputError("form", self.form, f"one of {FORMS}", "loop layout")
        if len(self.steps) != self.n_channels:
            raise BikeoptInputError("steps", self.steps, f"{self.n_channels} delays",
                                    "loop layout")
        if self.windows and (len(self.windows) != self.n_channels or self.form != "general"
                             or self.predictor):
            raise BikeoptInputError("windows", self.windows, f"{self.n_channels} window "
                                    "lengths, in the general form without predictor",
                                    "loop layout")

    @property
    def key(self) -> str:
        """Everything that shapes the step map, as text (``repr`` plus the optional fields)."""
        extra = (f", windows={self.windows}" if any(self.windows) else "") + (
            ", state_inputs=True" if self.state_inputs else "")
        return repr(self) + extra

    def window(self, i: int) -> int:
        """Length of a channel's interpolated delay line (0: whole steps).

        Parameters
        ----------
        i : int
            Channel index.

        Returns
        -------
        int
        """
        return self.windows[i] if self.windows else 0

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
        return self.v_offset + (self.n if self.state_inputs else 0)

    @property
    def v_offset(self) -> int:
        """Index of the first plant-state injection input (:attr:`state_inputs`)."""
        return self.e_offset + (self.n_channels if self.form == "delay-free" else 0)

    @property
    def injection_columns(self) -> list[int]:
        """Input columns where derivative runs inject: ``r`` (``q``), then the state inputs."""
        cols = [1, 2] if self.intrinsic else [1]
        return cols + (list(range(self.v_offset, self.v_offset + self.n))
                       if self.state_inputs else [])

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
        return tuple(self.D if self.predictor else (self.window(i) or d)
                     for i, d in enumerate(self.steps))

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
        blocks += [(f"W{i}", (L + 1, 1)) for i, L in enumerate(self.windows) if L]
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
