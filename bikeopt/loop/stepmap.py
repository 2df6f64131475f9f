"""CasADi step maps of the rider-bicycle loop: ``(z, u, K, P) -> (z_next, out)``.

Two forms share one signature:

- the **delay-free form** (state = the plant, 6 or 7 states) for the zero-delay model and for
  VDROP/DOP with a perfect internal model, where the predictor error is a precomputed filter of
  the disturbance fed in as the input ``E`` (see :func:`bikeopt.loop.predictor.disturbance_filter`);
- the **general form** with explicit delay lines (shift registers) for the measurements, the
  efference copy, the internal neuromuscular model and past predictions, used by the
  variable-delay and cocontraction models and by VDROP/DOP with an imperfect internal model.

The plant and predictor matrices enter as the numeric parameter vector ``P`` rather than as
constants, so one (compiled) map serves every speed, condition and internal model of a structure.
Maps are built once per :class:`Structure` and cached.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca


@dataclass(frozen=True)
class Structure:
    """Everything that shapes a step map (and nothing that is only a number).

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

    @property
    def D(self) -> int:
        return max(self.steps) if self.steps else 0

    @property
    def n_gains(self) -> int:
        return self.n_channels + (2 if self.intrinsic else 0)

    @property
    def n_inputs(self) -> int:
        """Per-step inputs: ``[w, remnant]``, an intrinsic-torque injection ``q`` (cocontraction),
        then ``E`` (one per channel) in the delay-free form."""
        return self.e_offset + (self.n_channels if self.form == "delay-free" else 0)

    @property
    def e_offset(self) -> int:
        """Index of the first ``E`` input."""
        return 3 if self.intrinsic else 2

    @property
    def n_outputs(self) -> int:
        """Per-step outputs: the sensed channels, ``a``, for cocontraction ``T_ref, T_int``, then
        the signals the rider feeds back (``s``, one per channel)."""
        return 2 * self.n_channels + 1 + (2 if self.intrinsic else 0)

    @property
    def history(self) -> tuple:
        """Length of each channel's measurement delay line."""
        if self.form == "delay-free":
            return tuple(0 for _ in self.steps)
        return tuple(self.D if self.predictor else d for d in self.steps)

    @property
    def n_state(self) -> int:
        """Length of the loop state ``z``."""
        if self.form == "delay-free":
            return self.n
        size = self.n + sum(self.history)
        if self.predictor:
            size += 2 + 2 * self.D  # internal neuromuscular state, its T' history, a history
            if self.predictor == "vdrop":
                size += sum(self.steps)
        return size

    @property
    def segment_bounds(self) -> list[tuple[int, int]]:
        from bikeopt.loop.predictor import levels

        lv = levels(self.steps)
        return list(zip(lv[:-1], lv[1:], strict=True))

    @property
    def n_params(self) -> int:
        """Length of ``P``: plant ``A, B, H``, then predictor segments and internal NM model."""
        m = 2 if self.intrinsic else 1
        size = self.n * self.n + self.n * m + self.n
        if self.form == "general" and self.predictor:
            for start, stop in self.segment_bounds:
                size += self.n * self.n + self.n * (start - stop)
            size += 4 + 2
        return size


def _take(P, offset, rows, cols):
    block = ca.reshape(P[offset: offset + rows * cols], rows, cols)
    return block, offset + rows * cols


@functools.lru_cache(maxsize=64)
def step_map(s: Structure) -> ca.Function:
    """The SX step function for a structure (built once, cached)."""
    n, nch, m = s.n, s.n_channels, (2 if s.intrinsic else 1)
    z = ca.SX.sym("z", s.n_state)
    u = ca.SX.sym("u", s.n_inputs)
    K = ca.SX.sym("K", s.n_gains)
    P = ca.SX.sym("P", s.n_params)
    A, off = _take(P, 0, n, n)
    B, off = _take(P, off, n, m)
    H, off = _take(P, off, n, 1)
    w, r = u[0], u[1]
    x = z[:n]
    Kref = K[:nch]
    if s.intrinsic:
        # K = [..reflexive.., K_int_deltadot, K_int_delta]; delta' is state 1, delta state 3.
        # q injects a torque where T_int acts: it gives the gradient by the adjoint method.
        T_int = -(K[nch] * x[1] + K[nch + 1] * x[3]) + u[2]
    y = [x[i] for i in range(nch)]
    if s.intrinsic:
        y[nch - 1] = y[nch - 1] + T_int  # sensed torque is the total steer torque

    if s.form == "delay-free":
        sensed = [y[i] - u[s.e_offset + i] for i in range(nch)]
        a = -ca.dot(Kref, ca.vertcat(*sensed)) + r
        xn = ca.mtimes(A, x) + B[:, 0] * a + H * w
        if s.intrinsic:
            xn = xn + B[:, 1] * T_int
        outs = y + [a] + ([x[nch - 1], T_int] if s.intrinsic else []) + sensed
        return ca.Function("step", [z, u, K, P], [xn, ca.vertcat(*outs)],
                           ["z", "u", "K", "P"], ["z_next", "out"])

    # General form: unpack the delay lines. buf[j] holds the value at step k-1-j.
    pos = n
    ybuf = []
    for h in s.history:
        ybuf.append([z[pos + j] for j in range(h)])
        pos += h
    D = s.D

    def y_at(i, lag):
        return y[i] if lag == 0 else ybuf[i][lag - 1]

    meas = [y_at(i, d) for i, d in enumerate(s.steps)]
    if s.predictor:
        nm = z[pos: pos + 2]
        pos += 2
        nbuf = [z[pos + j] for j in range(D)]
        pos += D
        abuf = [z[pos + j] for j in range(D)]
        pos += D
        if s.predictor == "vdrop":
            pbuf = []
            for d in s.steps:
                pbuf.append([z[pos + j] for j in range(d)])
                pos += d
        if D == 0:
            pred = list(y)
        else:
            xi = ca.vertcat(*[y_at(i, D) for i in range(nch)], *[nbuf[D - 1]] * (n - nch))
            for start, stop in s.segment_bounds:
                Phi, off = _take(P, off, n, n)
                G, off = _take(P, off, n, start - stop)
                window = ca.vertcat(*[abuf[j - 1] for j in range(stop + 1, start + 1)])
                xi = ca.mtimes(Phi, xi) + ca.mtimes(G, window)
                rows = [xi[i] for i in range(n)]
                for i, d in enumerate(s.steps):
                    if d == stop:
                        rows[i] = y_at(i, d)
                xi = ca.vertcat(*rows)
            pred = [xi[i] for i in range(nch)]
        Anm, off = _take(P, off, 2, 2)
        Bnm, off = _take(P, off, 2, 1)
        if s.predictor == "vdrop":
            sensed = [pred[i] + meas[i] - (pred[i] if d == 0 else pbuf[i][d - 1])
                      for i, d in enumerate(s.steps)]
        else:
            sensed = pred
    else:
        sensed = meas
    a = -ca.dot(Kref, ca.vertcat(*sensed)) + r
    xn = ca.mtimes(A, x) + B[:, 0] * a + H * w
    if s.intrinsic:
        xn = xn + B[:, 1] * T_int
    parts = [xn]
    for i, h in enumerate(s.history):
        parts += ([y[i]] + ybuf[i][:-1]) if h else []
    if s.predictor:
        parts.append(ca.mtimes(Anm, nm) + Bnm * a)
        parts += ([nm[1]] + nbuf[:-1]) if D else []
        parts += ([a] + abuf[:-1]) if D else []
        if s.predictor == "vdrop":
            for i, d in enumerate(s.steps):
                parts += ([pred[i]] + pbuf[i][:-1]) if d else []
    outs = y + [a] + ([x[nch - 1], T_int] if s.intrinsic else []) + sensed
    return ca.Function("step", [z, u, K, P], [ca.vertcat(*parts), ca.vertcat(*outs)],
                       ["z", "u", "K", "P"], ["z_next", "out"])
