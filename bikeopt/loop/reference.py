"""A literal NumPy implementation of the closed loop, step by step as docs/conventions.md writes it.

It shares no code with the CasADi step maps except the plant matrices and is slow (a Python loop
with the full ``D``-step predictor at every step); it is the independent second formulation the
tests compare the fast paths with.
"""

from __future__ import annotations

import numpy as np

from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.loop.predictor import predict_literal
from bikeopt.model.plant import discrete_plant


def simulate_reference(loop: ClosedLoop, w, gains, remnant=None, predictions: bool = False):
    """Simulate ``loop`` literally.

    Parameters
    ----------
    loop : ClosedLoop
    w : array_like, shape (N,)
    gains : dict or sequence
    remnant : array_like, shape (N,), optional

    predictions : bool
        Also return what the rider feeds back: the predictor output ``p`` and the corrected
        signals ``s`` (for models without a predictor, ``p`` is NaN).

    Returns
    -------
    out : ndarray, shape (N, n_outputs)
        Columns in the order of :attr:`ClosedLoop.output_names`.
    p, s : ndarray, shape (N, n_channels)
        Only with ``predictions=True``.
    """
    rider, p = loop.rider, loop.plant
    K = rider.gain_vector(gains)
    w = np.asarray(w, dtype=float)
    r = np.zeros_like(w) if remnant is None else np.asarray(remnant, dtype=float)
    steps, nch = list(loop.steps), len(rider.channels)
    D = max(steps)
    internal = p if rider.internal_model is None else discrete_plant(
        rider.internal_model, loop.speed, loop.neuromuscular, loop.dt)
    A_nm, B_nm = internal.A[-2:, -2:], internal.B[-2:, 0]
    x = np.zeros(p.A.shape[0])
    n_int = np.zeros(2)
    Y, A_hist, P_hist, Tdot_hist, outs, S_hist = [], [], [], [], [], []
    for k in range(w.size):
        y = x[:nch].copy()
        if rider.intrinsic:
            T_int = -(K[nch] * x[1] + K[nch + 1] * x[3])
            y[nch - 1] += T_int
        Y.append(y)

        def y_hist(i, lag, k=k):
            return Y[k - lag][i] if k - lag >= 0 else 0.0

        m = np.array([y_hist(i, d) for i, d in enumerate(steps)])
        if rider.predictor:
            pred = predict_literal(
                internal.A, internal.B[:, 0], steps, y_hist,
                lambda lag, k=k: A_hist[k - lag] if k - lag >= 0 else 0.0,
                Tdot_hist[k - D] if k - D >= 0 else 0.0)
            P_hist.append(pred)
            if rider.predictor == "vdrop":
                old = np.array([P_hist[k - d][i] if k - d >= 0 else 0.0
                                for i, d in enumerate(steps)])
                s = pred + (m - old)
            else:
                s = pred
        else:
            s = m
        a = -K[:nch] @ s + r[k]
        S_hist.append(s)
        A_hist.append(a)
        Tdot_hist.append(n_int[1])
        n_int = A_nm @ n_int + B_nm * a
        outs.append([*y, a] + ([x[nch - 1], T_int] if rider.intrinsic else []) + list(s))
        x = p.A @ x + p.B[:, 0] * a + p.H * w[k]
        if rider.intrinsic:
            x = x + p.B[:, 1] * T_int
    if not predictions:
        return np.array(outs)
    p_out = np.array(P_hist) if P_hist else np.full((w.size, nch), np.nan)
    return np.array(outs), p_out, np.array(S_hist)
