"""Output error prewhitened per channel: each residual weighted by the inverse of its own colour.

Output error (thesis eq. 3.12) weights every sample of a channel alike. A rider's residuals
are not white: the remnant is low-passed by the loop and by the rider, and each channel sees
it through its own closed-loop response, so most of their power sits below a few hertz. A
least-squares fit that weights them alike lets those slow, correlated residuals decide the
estimate, and spends little weight on the frequencies where they are small and the data
informative. The remedy of prediction-error identification with a fixed noise model (Ljung,
*System Identification: Theory for the User*, 2nd ed., 1999: a prediction-error method with
the noise model held fixed is output error on data prefiltered by the noise model's inverse)
is to filter every residual by the inverse of its own spectrum before squaring it.

Here the filters come from the data, in three steps:

1. the ordinary output-error fit gives ``theta_OE`` and its residuals ``e_c`` per run and
   fitted channel ``c``;
2. an autoregressive model of order ``n`` is fitted to each ``e_c / scale_c`` (Yule-Walker:
   the biased autocovariance and the Toeplitz normal equations),
   ``e_t + a_1 e_(t-1) + ... + a_n e_(t-n) = eps_t``; its FIR
   ``A_c = [1, a_1, ..., a_n] / sigma_eps`` whitens the residual and scales it to unit
   innovation variance, so each channel is weighted by its own residual level, not by the
   fixed scale of eq. 3.12;
3. the cost ``V_N = 1/N sum_runs sum_c (A_c r_c)' (A_c r_c)`` is minimised by IPOPT from
   ``theta_OE`` with exact derivatives (:class:`bikeopt.estimation.cost.GrayBoxCost`
   with filters), and every analysis of the fit (Hessian, noise-model covariance, held ranges,
   identifiability, quantities) is of this cost.

The filters are fixed in stage 3, so the estimator is a weighted least-squares one: it is
consistent whatever the filters (they only reweight frequencies), and its noise-model
covariance is the sandwich of the raw residuals' model with the scores ``(A'A J)' e``
(:meth:`GrayBoxCost.score_sensitivities`). It does not trust the noise model with the
weighting: the efficient weighting, the inverse of the residuals' cross-spectral matrix
across channels, would (one remnant seen by four channels makes that matrix nearly singular),
and Gauss-Newton steps on it from the output-error estimate left the normalized gains a
median 4.5 (up to 18) standard deviations from the truth on the realistic riders, 5.7 (up to
37) on riders that are the model but for a low-passed remnant
(``benchmarks/study_efficient_weighting.py``, docs/realistic.md).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_toeplitz

from bikeopt.errors import BikeoptInputError

MAX_ORDER = 200
"""Largest autoregressive order accepted (1 s at the loop's 5 ms)."""


def ar_whitening_filter(e, order: int) -> np.ndarray | None:
    """The FIR ``[1, a_1, ..., a_n] / sigma_eps`` of a Yule-Walker AR(``order``) model of ``e``.

    Parameters
    ----------
    e : array_like, shape (N,)
        A residual sequence (any unit).
    order : int
        ``n`` >= 1, less than ``N / 2``.

    Returns
    -------
    ndarray, shape (order + 1,) or None
        In the inverse of ``e``'s unit; None when ``e`` is identically zero (nothing to
        whiten: a noise-free channel).
    """
    x = np.asarray(e, dtype=float)
    if not 1 <= order < x.size // 2:
        raise BikeoptInputError("prewhitening order", order,
                                f"an integer from 1 to {x.size // 2 - 1} for {x.size} samples")
    n = x.size
    # The biased autocovariance keeps the Toeplitz matrix positive definite, so the AR
    # model is stable and its innovation variance positive.
    size = 1 << int(np.ceil(np.log2(2 * n)))
    X = np.fft.rfft(x, size)
    r = np.fft.irfft(X * np.conj(X), size)[: order + 1] / n
    if not r[0] > 0.0:
        return None
    a = solve_toeplitz(r[:order], -r[1: order + 1])
    innovation = r[0] + float(a @ r[1: order + 1])
    if not innovation > 1e-14 * r[0]:
        raise BikeoptInputError("prewhitening order", order,
                                "an order the residual does not fit exactly (its AR model "
                                "predicts it without error)")
    return np.concatenate([[1.0], a]) / np.sqrt(innovation)


def whitening_filters(cost, theta, order: int) -> dict:
    """Per run and fitted term, the whitening filter of the residual at ``theta``.

    Parameters
    ----------
    cost : GrayBoxCost
        Without filters (the output-error cost).
    theta : array_like, shape (p,)
        The output-error estimate.
    order : int
        Autoregressive order of every filter.

    Returns
    -------
    dict of str -> tuple of (ndarray or None)
        Run id -> per term of ``cost.terms``, the filter (None for effort terms and zero
        weights): :meth:`GrayBoxCost.with_filters`'s argument.
    """
    if cost.filters:
        raise BikeoptInputError("cost", "prewhitened", "an output-error cost without filters")
    names = cost.loop_at(theta).output_names
    filters = {}
    for run, out in zip(cost.runs, cost.outputs(theta), strict=True):
        per_term = []
        for t in cost.terms:
            if t.kind != "fit" or t.weight <= 0:
                per_term.append(None)
                continue
            e = (out[:, names.index(t.channel)] - run.targets[t.channel]) / t.scale
            per_term.append(ar_whitening_filter(e, order))
        filters[run.run_id] = tuple(per_term)
    return filters


def prewhitened(cost, theta, order: int):
    """``cost`` with every fitted residual whitened by its AR filter at ``theta``.

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like, shape (p,)
    order : int

    Returns
    -------
    GrayBoxCost
        Of the same class; its value at ``theta`` is about the number of fitted channels.
    """
    return cost.with_filters(whitening_filters(cost, theta, order))


def record(cost, order: int, output_error, refined) -> dict:
    """What the prewhitening stage did, JSON-ready.

    Parameters
    ----------
    cost : GrayBoxCost
        The prewhitened cost.
    order : int
    output_error : StartRecord
        The output-error fit's best start.
    refined : StartRecord
        The prewhitened solve from it.

    Returns
    -------
    dict
    """
    channels = [t.channel for t in cost.terms if t.kind == "fit" and t.weight > 0]
    return {"order": int(order), "channels": channels,
            "output_error": {"cost": float(output_error.cost),
                             "estimate": dict(zip(cost.free, map(float, output_error.x),
                                                  strict=True))},
            "status": refined.status, "reason": refined.reason,
            "iterations": int(refined.iterations), "cost": float(refined.cost)}
