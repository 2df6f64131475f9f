"""CasADi step maps of the rider-bicycle loop: ``(z, u, K, P) -> (z_next, out)``.

Two forms share one signature and one :class:`~bikeopt.loop.layout.Layout`:

- :func:`delay_free_step` (state = the plant) for the zero-delay model and for VDROP/DOP with a
  perfect internal model, where the predictor error is the input ``E``;
- :func:`general_step` with explicit delay lines for the measurements, the efference copy, the
  internal neuromuscular model and past predictions: the variable-delay and cocontraction
  models, and VDROP/DOP with an imperfect internal model.

Inputs ``u = [w, r(, q), E...]``: the disturbance, the remnant added to the neural command
(``a = -K s + r``), for cocontraction an injection ``q`` where the intrinsic torque enters, and
in the delay-free form the predictor error of each channel. Outputs: the sensed channels, ``a``,
for cocontraction ``T_ref, T_int``, then the fed-back signals ``s``. Maps are built once per
layout and cached.
"""

from __future__ import annotations

import functools

import casadi as ca

from bikeopt.loop.layout import Layout


def _symbols(s: Layout):
    z = ca.SX.sym("z", s.n_state)
    u = ca.SX.sym("u", s.n_inputs)
    K = ca.SX.sym("K", s.n_gains)
    P = ca.SX.sym("P", s.n_params)
    return z, u, K, P


def _sensed(s: Layout, x, u, K):
    """The plant's sensed channels ``y`` and, for cocontraction, the intrinsic torque."""
    nch = s.n_channels
    y = [x[i] for i in range(nch)]
    T_int = None
    if s.intrinsic:
        # K = [..reflexive.., K_int_deltadot, K_int_delta]; delta' is state 1, delta state 3.
        # q injects a torque where T_int acts: it gives the gradient by the adjoint method.
        T_int = -(K[nch] * x[1] + K[nch + 1] * x[3]) + u[2]
        y[nch - 1] = y[nch - 1] + T_int  # sensed torque is the total steer torque
    return y, T_int


def _close(s: Layout, blocks, x, u, K, y, T_int, sensed):
    """Neural command, next plant state and the outputs, common to both forms."""
    nch = s.n_channels
    a = -ca.dot(K[:nch], ca.vertcat(*sensed)) + u[1]
    xn = ca.mtimes(blocks["A"], x) + blocks["B"][:, 0] * a + blocks["H"] * u[0]
    if s.state_inputs:
        xn = xn + u[s.v_offset: s.v_offset + s.n]
    if s.intrinsic:
        xn = xn + blocks["B"][:, 1] * T_int
    outs = y + [a] + ([x[nch - 1], T_int] if s.intrinsic else []) + sensed
    return a, xn, ca.vertcat(*outs)


def delay_free_step(s: Layout) -> ca.Function:
    """The step map of the delay-free form: ``s_k = y_k - E_k``.

    Parameters
    ----------
    s : Layout
        With ``form == "delay-free"``.

    Returns
    -------
    casadi.Function
    """
    z, u, K, P = _symbols(s)
    blocks = s.unpack(P)
    x = z[: s.n]
    y, T_int = _sensed(s, x, u, K)
    sensed = [y[i] - u[s.e_offset + i] for i in range(s.n_channels)]
    _, xn, out = _close(s, blocks, x, u, K, y, T_int, sensed)
    return ca.Function("step", [z, u, K, P], [xn, out], ["z", "u", "K", "P"],
                       ["z_next", "out"])


def _predict(s: Layout, blocks, state, y_at, y):
    """The VDROP/DOP prediction ``p_k`` (docs/conventions.md steps 1-3), segment by segment."""
    n, nch, D = s.n, s.n_channels, s.D
    if D == 0:
        return list(y)
    xi = ca.vertcat(*[y_at(i, D) for i in range(nch)], *[state["nm_hist"][D - 1]] * (n - nch))
    for k, (start, stop) in enumerate(s.segment_bounds):
        window = ca.vertcat(*[state["a_hist"][j - 1] for j in range(stop + 1, start + 1)])
        xi = ca.mtimes(blocks[f"Phi{k}"], xi) + ca.mtimes(blocks[f"G{k}"], window)
        rows = [xi[i] for i in range(n)]
        for i, d in enumerate(s.steps):
            if d == stop:
                rows[i] = y_at(i, d)
        xi = ca.vertcat(*rows)
    return [xi[i] for i in range(nch)]


def general_step(s: Layout) -> ca.Function:
    """The step map of the general form, with every delay line in the state.

    Parameters
    ----------
    s : Layout
        With ``form == "general"``.

    Returns
    -------
    casadi.Function
    """
    z, u, K, P = _symbols(s)
    blocks = s.unpack(P)
    state = s.split_state(z)
    x = z[: s.n]
    y, T_int = _sensed(s, x, u, K)
    ybuf = [state[f"y{i}"] for i in range(s.n_channels)]  # ybuf[i][j]: y_i at k-1-j

    def y_at(i, lag):
        return y[i] if lag == 0 else ybuf[i][lag - 1]

    def measured(i, d):
        L = s.window(i)
        if not L:
            return y_at(i, d)
        W = blocks[f"W{i}"]
        return sum(W[j] * y_at(i, j) for j in range(L + 1))

    meas = [measured(i, d) for i, d in enumerate(s.steps)]
    if s.predictor:
        pred = _predict(s, blocks, state, y_at, y)
        if s.predictor == "vdrop":
            sensed = [pred[i] + meas[i] - (pred[i] if d == 0 else state[f"p{i}"][d - 1])
                      for i, d in enumerate(s.steps)]
        else:
            sensed = pred
    else:
        sensed = meas
    a, xn, out = _close(s, blocks, x, u, K, y, T_int, sensed)
    parts = [xn]
    for i, h in enumerate(s.history):
        parts += ([y[i]] + ybuf[i][:-1]) if h else []
    if s.predictor:
        nm = ca.vertcat(*state["nm"])
        parts.append(ca.mtimes(blocks["A_nm"], nm) + blocks["B_nm"] * a)
        if s.D:
            parts += [nm[1]] + state["nm_hist"][:-1]
            parts += [a] + state["a_hist"][:-1]
        if s.predictor == "vdrop":
            for i, d in enumerate(s.steps):
                parts += ([pred[i]] + state[f"p{i}"][:-1]) if d else []
    return ca.Function("step", [z, u, K, P], [ca.vertcat(*parts), out], ["z", "u", "K", "P"],
                       ["z_next", "out"])


@functools.lru_cache(maxsize=64)
def step_map(s: Layout) -> ca.Function:
    """The SX step function of a layout (built once, cached).

    Parameters
    ----------
    s : Layout

    Returns
    -------
    casadi.Function
        ``(z, u, K, P) -> (z_next, out)``.
    """
    return delay_free_step(s) if s.form == "delay-free" else general_step(s)
