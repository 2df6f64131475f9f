"""Fractional delays between grid steps: cubic (Catmull-Rom) interpolation and its derivatives.

A delay ``d = (m + f) dt`` reads a signal between its samples ``m`` and ``m + 1`` steps back with
the four-point Catmull-Rom weights on lags ``m - 1, ..., m + 2`` (docs/structure.md). The
interpolant equals the samples at whole steps and its slope is continuous across them, so a cost
is once continuously differentiable in the delays (linear interpolation leaves kinks at every
grid point, where Newton steps stall) and twice differentiable between grid points. At ``m = 0``
the missing sample one step ahead is extrapolated linearly, ``y_{k+1} = 2 y_k - y_{k-1}``, which
keeps the slope continuous at ``d = dt``.
"""

from __future__ import annotations

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.model.structure import MODALITIES

_W = np.array([[0.0, -0.5, 1.0, -0.5], [1.0, 0.0, -2.5, 1.5], [0.0, 0.5, 2.0, -1.5],
               [0.0, 0.0, -0.5, 0.5]])
"""Row j: coefficients of ``1, f, f^2, f^3`` of the weight of lag ``m - 1 + j``."""


def cubic_weights(m: int, f: float, dt: float):
    """Lags and weights of the delayed sample, and the weights' delay derivatives.

    Parameters
    ----------
    m : int
        Whole steps of the delay (>= 0).
    f : float
        Fraction of a step, in [0, 1).
    dt : float
        Step [s].

    Returns
    -------
    lags : ndarray of int, shape (k,)
        Distinct lags (steps back), ``k`` 3 or 4.
    w, dw, d2w : ndarray, shape (k,)
        Weights [-], their derivatives with respect to the delay [1/s] and second
        derivatives [1/s^2]: the delayed signal is ``sum_j w_j y_{k - lags_j}``.
    """
    powers = np.array([1.0, f, f * f, f ** 3])
    slope = np.array([0.0, 1.0, 2.0 * f, 3.0 * f * f]) / dt
    curve = np.array([0.0, 0.0, 2.0, 6.0 * f]) / dt ** 2
    w, dw, d2w = _W @ powers, _W @ slope, _W @ curve
    lags = np.arange(m - 1, m + 3)
    if m == 0:  # y_{k+1} = 2 y_k - y_{k-1}
        w, dw, d2w = (np.array([v[1] + 2 * v[0], v[2] - v[0], v[3]]) for v in (w, dw, d2w))
        lags = lags[1:]
    return lags, w, dw, d2w


def delay_coordinates(rider, windows: dict, moving, given=None) -> tuple:
    """Delay groups of the channels whose delay is fractional or free.

    Given groups are used as they are; by default the channels of a sensory modality
    (:data:`~bikeopt.model.structure.MODALITIES`) with equal delays share one, and any other
    such channel has its own.

    Parameters
    ----------
    rider : RiderModel
    windows : dict of str -> float
        Channels whose delay is a parameter.
    moving : set of int
        Channels (indices) that are free or fractional.
    given : sequence of tuple of str, optional
        Groups to use.

    Returns
    -------
    tuple of tuple of str
    """
    names = [rider.channels[i] for i in sorted(moving)]
    delays = rider.delays.as_dict()
    if given is not None:
        groups = tuple(tuple(g) for g in given)
        for g in groups:
            if len({delays[c] for c in g}) > 1 or len({c in windows for c in g}) > 1:
                raise BikeoptInputError("delay_groups", g, "channels with one delay, all "
                                        "free or all fixed")
        covered = {c for g in groups for c in g}
        return groups + tuple((c,) for c in names if c not in covered)
    out = []
    for chans in MODALITIES.values():
        mine = [c for c in chans if c in names]
        while mine:
            first = mine[0]
            same = tuple(c for c in mine if delays[c] == delays[first]
                         and (c in windows) == (first in windows))
            out.append(same)
            mine = [c for c in mine if c not in same]
    covered = {c for g in out for c in g}
    return tuple(out) + tuple((c,) for c in names if c not in covered)
