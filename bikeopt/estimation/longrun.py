"""Long-run covariance of per-sample scores: HAC kernels, automatic bandwidths, FFT sums.

For scores ``g_t`` (one row per sample, ``p`` columns) from one or more independent runs the
kernel estimate of the long-run covariance is

``Omega = 1/N sum_runs sum_{t, s in run} k(|t - s| / S) g_t g_s'``,

``N`` the number of samples over all runs and ``S`` the bandwidth (Andrews 1991's ``S_T``).
Products of samples of different runs never enter: runs are independent experiments.
``S = 0`` keeps lag 0 only (the white, heteroskedasticity-robust estimate).

Kernels (Andrews 1991, eq. 2.7), ``x = j / S``:

- ``bartlett``: ``1 - |x|`` for ``|x| <= 1`` (Newey & West 1987; their lag truncation ``L`` is
  ``S = L + 1``: lags ``0..L`` have weights ``1 - j / (L + 1)``);
- ``parzen``: ``1 - 6x^2 + 6|x|^3`` for ``|x| <= 1/2``, ``2 (1 - |x|)^3`` for ``1/2 <= |x| <= 1``;
- ``qs`` (quadratic spectral): ``25 / (12 pi^2 x^2) (sin(6 pi x / 5) / (6 pi x / 5) -
  cos(6 pi x / 5))``; every lag has weight, so it is always summed by FFT.

All three give a positive semi-definite ``Omega``.

Automatic bandwidths, computed on the scores divided by their standard deviations (so that the
rule does not depend on the parameters' units; Andrews's weights ``w_a = 1`` then apply to
standardized components):

- ``andrews``: Andrews (1991), Econometrica 59(3) 817-858, eq. 6.2 and 6.4, the AR(1) plug-in.
  Fit ``g_at = rho_a g_a,t-1 + e_at`` per component (pooled over runs, innovation variance
  ``sigma_a^2``) and form

  ``alpha(1) = sum 4 rho^2 sigma^4 / ((1 - rho)^6 (1 + rho)^2) / sum sigma^4 / (1 - rho)^4``,
  ``alpha(2) = sum 4 rho^2 sigma^4 / (1 - rho)^8 / sum sigma^4 / (1 - rho)^4``;

  ``S = 1.1447 (alpha(1) N)^(1/3)`` (Bartlett), ``2.6614 (alpha(2) N)^(1/5)`` (Parzen),
  ``1.3221 (alpha(2) N)^(1/5)`` (QS).
- ``newey-west``: Newey & West (1994), Rev. Econ. Stud. 61(4) 631-653, section 3: with
  ``f_t = sum_a g_at`` (standardized), ``sigma_j = 1/N sum f_t f_t-j`` for ``j <= n``,
  ``n = floor(4 (N/100)^(2/9))`` (Bartlett), ``4 (N/100)^(4/25)`` (Parzen), ``4 (N/100)^(2/25)``
  (QS); ``s0 = sigma_0 + 2 sum sigma_j``, ``sq = 2 sum j^q sigma_j`` (``q = 1`` Bartlett,
  ``q = 2`` Parzen and QS); ``S = c (N (sq / s0)^2)^(1/(2q + 1))`` with ``c`` as above.

``N`` in the rules is the total number of samples (the estimate pools all runs); ``rho`` is kept
within +-0.999 so that a near unit-root score still gives a finite bandwidth, and the bandwidth
is capped at the longest run (no longer lag exists).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import fftconvolve

from bikeopt.errors import BikeoptInputError

KERNELS = ("bartlett", "parzen", "qs")
RULES = ("andrews", "newey-west")
RHO_MAX = 0.999
_Q = {"bartlett": 1, "parzen": 2, "qs": 2}
_C = {"bartlett": 1.1447, "parzen": 2.6614, "qs": 1.3221}
_NW_POWER = {"bartlett": 2 / 9, "parzen": 4 / 25, "qs": 2 / 25}
DIRECT_MAX_LAG = 32
"""Above this many lags the kernel sum is done by FFT (docs/uncertainty.md has timings)."""


def check_kernel(kernel: str) -> str:
    """The kernel name, checked against :data:`KERNELS`.

    Parameters
    ----------
    kernel : str
        A kernel name.

    Returns
    -------
    str
        ``kernel`` itself.

    Raises
    ------
    BikeoptInputError
        If it is not one of :data:`KERNELS`.
    """
    if kernel not in KERNELS:
        raise BikeoptInputError("kernel", kernel, f"one of {KERNELS}")
    return kernel


def kernel(name: str, x) -> np.ndarray:
    """Kernel ``k(x)`` of Andrews (1991), ``k(0) = 1``.

    Parameters
    ----------
    name : {"bartlett", "parzen", "qs"}
    x : array_like
        Lag over bandwidth [-].

    Returns
    -------
    ndarray
        ``k(x)``, the shape of ``x``; even in ``x``.
    """
    check_kernel(name)
    a = np.abs(np.asarray(x, dtype=float))
    if name == "bartlett":
        return np.where(a <= 1.0, 1.0 - a, 0.0)
    if name == "parzen":
        return np.where(a <= 0.5, 1.0 - 6.0 * a**2 + 6.0 * a**3,
                        np.where(a <= 1.0, 2.0 * (1.0 - a) ** 3, 0.0))
    z = 6.0 * np.pi * a / 5.0
    with np.errstate(divide="ignore", invalid="ignore"):
        k = 25.0 / (12.0 * np.pi**2 * a**2) * (np.sin(z) / z - np.cos(z))
    # Series near 0 (k = 1 - 18 pi^2 x^2 / 125 + ...) where the closed form cancels badly.
    small = a < 1e-3
    return np.where(small, 1.0 - 18.0 * np.pi**2 * a**2 / 125.0, k)


def kernel_weights(name: str, bandwidth: float, max_lag: int) -> np.ndarray:
    """Weights ``k(j / S)`` for lags ``j = 0..max_lag``; ``S = 0`` gives ``[1, 0, ...]``.

    Parameters
    ----------
    name : {"bartlett", "parzen", "qs"}
        Kernel.
    bandwidth : float
        ``S >= 0`` [samples].
    max_lag : int
        Largest lag [samples].

    Returns
    -------
    ndarray, shape (max_lag + 1,)
    """
    j = np.arange(max_lag + 1, dtype=float)
    if bandwidth == 0.0:
        return (j == 0).astype(float)
    return kernel(name, j / bandwidth)


def as_runs(scores, field: str = "scores") -> list[np.ndarray]:
    """Scores as a list of finite 2-D float arrays with the same number of columns.

    Parameters
    ----------
    scores : array_like or sequence of array_like
        One array of shape (N, p) or (N,), or a list of them (one per independent run).
    field : str
        Name of the input in error messages.

    Returns
    -------
    list of ndarray, shape (N_run, p) each
        A 1-D array becomes one column.

    Raises
    ------
    BikeoptInputError
        For an empty list, a run with fewer than 2 samples or non-finite entries, or runs with
        different numbers of columns.
    """
    runs = [scores] if isinstance(scores, np.ndarray) else list(scores)
    if not runs:
        raise BikeoptInputError(field, scores, "an (N, p) array or a non-empty list of them")
    out = []
    for i, g in enumerate(runs):
        g = np.asarray(g, dtype=float)
        if g.ndim == 1:
            g = g[:, None]
        if g.ndim != 2 or g.shape[0] < 2:
            raise BikeoptInputError(f"{field}[{i}]", f"shape {g.shape}",
                                    "an (N, p) array with N >= 2")
        if not np.all(np.isfinite(g)):
            raise BikeoptInputError(f"{field}[{i}]", "non-finite entries", "finite scores")
        out.append(g)
    if len({g.shape[1] for g in out}) != 1:
        raise BikeoptInputError(field, [g.shape for g in out], "the same p columns in every run")
    return out


def max_lag_for(name: str, bandwidth: float, run_length: int) -> int:
    """Largest lag with non-zero weight inside a run of ``run_length`` samples.

    Parameters
    ----------
    name : {"bartlett", "parzen", "qs"}
        Kernel.
    bandwidth : float
        ``S >= 0`` [samples].
    run_length : int
        Samples in the run.

    Returns
    -------
    int
        0 for ``S = 0``; ``run_length - 1`` for QS (every lag has weight); otherwise
        ``ceil(S) - 1`` (Bartlett and Parzen vanish from ``|j| >= S``), at most
        ``run_length - 1``.
    """
    if bandwidth == 0.0:
        return 0
    if name == "qs":
        return run_length - 1
    return int(min(run_length - 1, np.ceil(bandwidth) - 1))


def long_run_covariance(scores, kernel_name: str, bandwidth: float, method: str = "auto"
                        ) -> np.ndarray:
    """Kernel estimate of the long-run covariance ``Omega`` of the scores (module docstring).

    Parameters
    ----------
    scores : ndarray, shape (N, p), or list of them (one per independent run)
    kernel_name : {"bartlett", "parzen", "qs"}
    bandwidth : float
        ``S >= 0`` [samples].
    method : {"auto", "direct", "fft"}
        ``direct`` sums lag products, ``fft`` convolves each run with the kernel
        (``Omega = 1/N sum_runs G' (K G)``, ``K_ts = k(|t - s| / S)``); ``auto`` takes the FFT
        above :data:`DIRECT_MAX_LAG` lags. Both give the same number to rounding.

    Returns
    -------
    ndarray, shape (p, p)
        Units of the scores squared.
    """
    check_kernel(kernel_name)
    runs = as_runs(scores)
    if not (np.isfinite(bandwidth) and bandwidth >= 0):
        raise BikeoptInputError("bandwidth", bandwidth, "a finite bandwidth >= 0 [samples]")
    if method not in ("auto", "direct", "fft"):
        raise BikeoptInputError("method", method, "'auto', 'direct' or 'fft'")
    p = runs[0].shape[1]
    total = np.zeros((p, p))
    n = 0
    for g in runs:
        n += g.shape[0]
        L = max_lag_for(kernel_name, bandwidth, g.shape[0])
        w = kernel_weights(kernel_name, bandwidth, L)
        use_fft = method == "fft" or (method == "auto" and L > DIRECT_MAX_LAG)
        if L == 0:
            total += g.T @ g
        elif use_fft:
            kv = np.concatenate([w[::-1], w[1:]])
            total += g.T @ fftconvolve(g, kv[:, None], mode="same", axes=0)
        else:
            acc = g.T @ g
            for j in range(1, L + 1):
                s = g[j:].T @ g[:-j]
                acc += w[j] * (s + s.T)
            total += acc
    omega = total / n
    return 0.5 * (omega + omega.T)


def _standardized(runs):
    sd = np.sqrt(sum(np.sum(g * g, axis=0) for g in runs) / sum(g.shape[0] for g in runs))
    keep = sd > 0
    return [g[:, keep] / sd[keep] for g in runs]


def _lag_products(runs, j):
    """``sum over runs sum_t x_t x_t-j`` per column (within runs only)."""
    return sum(np.sum(x[j:] * x[:x.shape[0] - j], axis=0) for x in runs if x.shape[0] > j)


def andrews_alpha(scores) -> tuple[float, float]:
    """``(alpha(1), alpha(2))`` of Andrews (1991, eq. 6.4) on standardized scores.

    Parameters
    ----------
    scores : ndarray, shape (N, p), or list of them (one per independent run)
        Per-sample scores; each column is divided by its root mean square first, and a
        column that is zero throughout is dropped.

    Returns
    -------
    alpha1, alpha2 : float
        The AR(1) plug-in constants (module docstring); ``(0, 0)`` if every column is zero.
    """
    runs = _standardized(as_runs(scores))
    if runs[0].shape[1] == 0:
        return 0.0, 0.0
    num = _lag_products(runs, 1)
    den = sum(np.sum(x[:-1] ** 2, axis=0) for x in runs)
    rho = np.clip(num / den, -RHO_MAX, RHO_MAX)
    resid = sum(np.sum((x[1:] - rho * x[:-1]) ** 2, axis=0) for x in runs)
    s4 = (resid / sum(x.shape[0] - 1 for x in runs)) ** 2
    base = np.sum(s4 / (1.0 - rho) ** 4)
    a1 = np.sum(4.0 * rho**2 * s4 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2)) / base
    a2 = np.sum(4.0 * rho**2 * s4 / (1.0 - rho) ** 8) / base
    return float(a1), float(a2)


def select_bandwidth(scores, kernel_name: str = "qs", rule: str = "andrews") -> float:
    """Data-driven bandwidth ``S`` [samples] by Andrews (1991) or Newey & West (1994).

    Parameters
    ----------
    scores : ndarray, shape (N, p), or list of them (one per run)
    kernel_name : {"bartlett", "parzen", "qs"}
    rule : {"andrews", "newey-west"}
        Formulas in the module docstring.

    Returns
    -------
    float
        Bandwidth, at most the longest run's length.
    """
    check_kernel(kernel_name)
    runs = as_runs(scores)
    n = sum(g.shape[0] for g in runs)
    q = _Q[kernel_name]
    if rule == "andrews":
        alpha = andrews_alpha(runs)[q - 1]
        s = _C[kernel_name] * (alpha * n) ** (1.0 / (2 * q + 1))
    elif rule == "newey-west":
        std = _standardized(runs)
        f = [x.sum(axis=1) for x in std]
        m = int(np.floor(4.0 * (n / 100.0) ** _NW_POWER[kernel_name]))
        sig = np.array([_lag_products([x[:, None] for x in f], j)[0] / n for j in range(m + 1)])
        j = np.arange(1, m + 1)
        s0 = sig[0] + 2.0 * np.sum(sig[1:])
        sq = 2.0 * np.sum(j**q * sig[1:])
        gamma = _C[kernel_name] * ((sq / s0) ** 2) ** (1.0 / (2 * q + 1)) if s0 > 0 else 0.0
        s = gamma * n ** (1.0 / (2 * q + 1))
    else:
        raise BikeoptInputError("bandwidth rule", rule, f"one of {RULES} or a number >= 0")
    return float(min(s, max(g.shape[0] for g in runs)))
