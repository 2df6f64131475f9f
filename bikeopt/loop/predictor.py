"""The variable delay reafferent optimal predictor (VDROP) and the DOP (thesis 3.2.2, Fig. 3.7-3.8).

docs/conventions.md fixes the algorithm. At step ``k``, with ``D = max_i d_i`` and an internal model
``(A_m, B_m)``:

1. the register ``xi`` estimates ``x_{k-D}``: sensed components from ``y_{k-D}``, the unsensed
   ``T_delta'`` from the internal neuromuscular model driven by the efference copy;
2. for ``j = D, ..., 1``: ``xi := A_m xi + B_m a_{k-j}``, then every channel with
   ``d_i == j - 1`` is reset to its newest measurement ``y_{i,k-d_i}``;
3. the prediction is ``p_k = xi[:n_y]``;
4. VDROP adds the reafferent (Smith) correction ``s_i = p_i + (m_i - p_{i,k-d_i})``; the DOP uses
   ``s = p``.

Between two consecutive delay levels the register evolves without resets, so the ``D`` one-step
updates collapse into a few segments ``xi := A_m^L xi + G a_window`` (:func:`segments`); that is
the form the CasADi step maps use.

With a perfect internal model the prediction error is driven by the disturbance alone, so
``s_k = y_k - E_k`` with ``E_k`` a fixed finite filter of ``w`` (:func:`disturbance_filter`): the
whole VDROP loop is then a 7-state loop. The tests check both forms against the literal
algorithm (:func:`predict_literal`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Segment:
    """One stretch of the tapped delay line between two delay levels.

    Attributes
    ----------
    start, stop : int
        The register goes from an estimate of ``x_{k-start}`` to one of ``x_{k-stop}``.
    Phi : ndarray, shape (n, n)
        ``A_m^(start - stop)``.
    G : ndarray, shape (n, start - stop)
        Column ``c`` multiplies ``a_{k-j}`` with ``j = stop + 1 + c``: ``A_m^(j - stop - 1) B_m``.
    resets : tuple of int
        Channels reset to their newest measurement at the end (those with ``d_i == stop``).
    """

    start: int
    stop: int
    Phi: np.ndarray
    G: np.ndarray
    resets: tuple


def levels(steps) -> list[int]:
    """Distinct delay levels from ``D`` down to 0.

    Parameters
    ----------
    steps : sequence of int
        Delay of each sensed channel in steps.

    Returns
    -------
    list of int
        The distinct delays and 0, in decreasing order.
    """
    return sorted(set(steps) | {0}, reverse=True)


def segments(A_m: np.ndarray, B_m: np.ndarray, steps) -> list[Segment]:
    """Collapse the one-step predictor updates into segments between delay levels.

    Parameters
    ----------
    A_m : ndarray, shape (n, n)
        Internal model state matrix (discrete).
    B_m : ndarray, shape (n,)
        Internal model input vector for the neural command ``a``.
    steps : sequence of int
        Delay of each sensed channel in steps (channel ``i`` is state ``i``).
    """
    B_m = np.asarray(B_m).reshape(-1)
    out = []
    lv = levels(steps)
    for start, stop in zip(lv[:-1], lv[1:], strict=True):
        L = start - stop
        powers = [np.eye(len(B_m))]
        for _ in range(L):
            powers.append(A_m @ powers[-1])
        G = np.column_stack([powers[j - stop - 1] @ B_m for j in range(stop + 1, start + 1)])
        resets = tuple(i for i, d in enumerate(steps) if d == stop)
        out.append(Segment(start, stop, powers[L], G, resets))
    return out


def disturbance_filter(A: np.ndarray, H: np.ndarray, steps, smith: bool) -> np.ndarray:
    """Taps of the sensed-signal error for a perfect internal model.

    With ``A_m = A`` the predictor error ``e = x - xi`` starts at zero (``xi`` is exact at
    ``k - D``) and evolves as ``e := A e + H w_{k-j}`` with the same resets, so the error of every
    sensed signal is a finite filter of the disturbance:
    ``s_{i,k} = y_{i,k} - sum_l E[i, l] w_{k-l}``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    H : ndarray, shape (n,)
    steps : sequence of int
        Delay of each sensed channel (channel ``i`` is state ``i``).
    smith : bool
        True for VDROP (Smith correction), False for the DOP alone.

    Returns
    -------
    ndarray, shape (n_channels, D + max(steps) + 1)
        Tap ``l`` multiplies ``w_{k-l}``; tap 0 is always zero.
    """
    steps = list(steps)
    nch, D = len(steps), max(steps)
    pred = np.zeros((nch, D + 1))
    for lag in range(1, D + 1):
        e = np.zeros(A.shape[0])
        for j in range(D, 0, -1):
            e = A @ e + (H if j == lag else 0.0)
            for i, d in enumerate(steps):
                if d == j - 1:
                    e[i] = 0.0
        pred[:, lag] = e[:nch]
    if not smith:
        return np.pad(pred, ((0, 0), (0, max(steps))))
    taps = np.zeros((nch, D + max(steps) + 1))
    taps[:, : D + 1] += pred
    for i, d in enumerate(steps):
        taps[i, d : d + D + 1] -= pred[i]
    return taps


def _corner_filter(A: np.ndarray, H: np.ndarray, steps, smith: bool, length: int) -> np.ndarray:
    """:func:`disturbance_filter` for all lags at once, padded to ``length`` taps."""
    steps = list(steps)
    nch, D = len(steps), max(steps)
    pred = np.zeros((nch, D + 1))
    if D:
        E = np.zeros((A.shape[0], D + 1))  # column l: the error driven by w_{k-l}
        for j in range(D, 0, -1):
            E = A @ E
            E[:, j] += H
            for i, d in enumerate(steps):
                if d == j - 1:
                    E[i] = 0.0
        pred = E[:nch].copy()
        pred[:, 0] = 0.0
    taps = np.zeros((nch, length))
    taps[:, : D + 1] += pred
    if smith:
        for i, d in enumerate(steps):
            taps[i, d: d + D + 1] -= pred[i]
    return taps


@functools.lru_cache(maxsize=512)
def _cached_corner(A_bytes: bytes, H_bytes: bytes, n: int, steps: tuple, smith: bool,
                   length: int) -> np.ndarray:
    A = np.frombuffer(A_bytes).reshape(n, n)
    return _corner_filter(A, np.frombuffer(H_bytes), steps, smith, length)


def interpolated_filter(A: np.ndarray, H: np.ndarray, whole, frac, groups, free, smith: bool,
                        dt: float):
    """The disturbance filter at fractional delays, and its exact delay derivatives.

    Tensor-product cubic interpolation (:func:`bikeopt.loop.interpolation.cubic_weights`)
    between the whole-step filters, one coordinate per delay group (channels that share a
    delay move together): exact at whole steps, continuously differentiable in the delays,
    twice differentiable between grid points (docs/structure.md). The whole-step filters are
    cached: they depend on the whole steps, not on the fractions.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    H : ndarray, shape (n,)
    whole : sequence of int
        Whole steps per channel.
    frac : sequence of float
        Fraction of a step per channel, in [0, 1) (equal within a group).
    groups : sequence of tuple of int
        The interpolation coordinates: channels sharing one delay.
    free : sequence of int
        Indices into ``groups`` whose derivatives are wanted.
    smith : bool
        True for VDROP, False for the DOP.
    dt : float
        Step [s].

    Returns
    -------
    taps : ndarray, shape (n_channels, L)
        As :func:`disturbance_filter`.
    d1 : dict of int -> ndarray, shape (n_channels, L)
        ``d taps / d delay_g`` [1/s] for ``g`` in ``free``.
    d2 : dict of (int, int) -> ndarray, shape (n_channels, L)
        ``d2 taps / d delay_g d delay_h`` [1/s^2], ``g <= h`` in ``free``.
    """
    from bikeopt.loop.interpolation import cubic_weights

    free = sorted(set(free))
    cw = [cubic_weights(whole[g[0]], frac[g[0]], dt) for g in groups]
    top = max(max(whole[i] for i in range(len(whole))),
              *(int(c[0][-1]) for c in cw)) if cw else max(whole)
    length = 2 * top + 1
    A = np.ascontiguousarray(A, dtype=float)
    H = np.ascontiguousarray(H, dtype=float)
    key = (A.tobytes(), H.tobytes(), A.shape[0])
    shape = [len(c[0]) for c in cw]
    corners = np.array(np.unravel_index(np.arange(int(np.prod(shape))), shape)).T
    steps = list(whole)
    stack = []
    for corner in corners:
        for g, j in zip(groups, corner, strict=True):
            for i in g:
                steps[i] = int(cw[groups.index(g)][0][j])
        stack.append(_cached_corner(*key, tuple(steps), smith, length))
    stack = np.stack(stack)

    def weights(*ders):
        # ders: group index -> derivative order (0 when absent)
        out = np.ones(len(corners))
        for g, c in enumerate(cw):
            order = ders.count(g)
            out *= c[1 + order][corners[:, g]]
        return out

    taps = np.einsum("s,sil->il", weights(), stack)
    d1 = {g: np.einsum("s,sil->il", weights(g), stack) for g in free}
    d2 = {(g, h): np.einsum("s,sil->il", weights(g, h), stack)
          for g in free for h in free if g <= h}
    return taps, d1, d2


def predict_literal(A_m, B_m, steps, y_hist, a_hist, tdot_est):
    """One literal evaluation of the predictor, exactly as written in docs/conventions.md.

    Parameters
    ----------
    A_m : ndarray, shape (n, n)
    B_m : ndarray, shape (n,)
    steps : sequence of int
        Channel delays in steps; channel ``i`` is state ``i``; state ``n - 1`` is unsensed.
    y_hist : callable
        ``y_hist(i, lag)`` returns ``y_{i, k-lag}``.
    a_hist : callable
        ``a_hist(lag)`` returns ``a_{k-lag}``.
    tdot_est : float
        Internal-model estimate of the unsensed state at ``k - D``.

    Returns
    -------
    ndarray, shape (n_channels,)
        The prediction ``p_k``.
    """
    steps = list(steps)
    nch, D = len(steps), max(steps)
    xi = np.zeros(A_m.shape[0])
    for i in range(nch):
        xi[i] = y_hist(i, D)
    xi[nch:] = tdot_est
    for j in range(D, 0, -1):
        xi = A_m @ xi + B_m * a_hist(j)
        for i, d in enumerate(steps):
            if d == j - 1:
                xi[i] = y_hist(i, d)
    return xi[:nch].copy()
