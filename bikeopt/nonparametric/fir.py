"""Causal FIR least squares without forming the convolution matrix (thesis eq. 2.3-2.6).

The FIR model of a run is ``y(t) = sum_{tau=0}^{T-1} h(tau) w(t - tau) dt + v(t)``, in matrix form
``y = dt W h + v`` with ``W`` the N x T causal convolution matrix of eq. 2.5 (zero initial
conditions: ``w(t < 0) = 0``, and no samples after the end). The least-squares IRF solves the
normal equations ``G h = W^T y / dt`` with ``G = W^T W``.

``G`` is only nearly Toeplitz. With ``r_d = sum_k w(k) w(k + d)`` the autocorrelation and
``z_k = w(N - 1 - k)`` the time-reversed end of the record,

    G = Toeplitz(r) - L(u) L(u)^T,        u = [0, z_0, ..., z_{T-2}],

where ``L(u)`` is the lower-triangular Toeplitz matrix with first column ``u``: the second term
removes the products the autocorrelation counts past the end of the record (``G_{i+1,j+1} =
G_{i,j} - w(N-1-i) w(N-1-j)``). Plain Levinson on ``r`` is therefore not the exact solution.

Two exact solvers, neither of which forms ``W``:

``"pcg"`` (default)
    Conjugate gradients on the normal equations. ``G v`` costs six FFTs of length about 2T
    (both terms above are Toeplitz products). The preconditioner is ``Toeplitz(r)^-1``, applied
    through the Gohberg-Semencul formula ``T^-1 = (L(x) L(x)^T - L(y) L(y)^T) / x_0`` (``x =
    T^-1 e_0`` from one Levinson solve, ``y = [0, x_{T-1}, ..., x_1]``), again by FFTs. The
    preconditioned matrix ``I - T^-1 L L^T`` has its spectrum in ``(0, 1]``, clustered at 1 for a
    record much longer than ``T``, so a handful of iterations reaches machine precision.
``"cholesky"``
    ``G`` built exactly in O(T^2) from ``r`` and ``z`` (cumulative sums along its diagonals),
    then a Cholesky solve, O(T^3). Used as the fall-back when conjugate gradients stalls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.lib.stride_tricks import sliding_window_view
from scipy.fft import irfft, next_fast_len, rfft
from scipy.signal import oaconvolve

from bikeopt.errors import BikeoptInputError

METHODS = ("pcg", "cholesky")
DEFAULT_LENGTH = 3.08
"""IRF length T of the thesis [s] (2.3.4: the oscillations have died out by then)."""


@dataclass(frozen=True)
class FirSolution:
    """Least-squares FIR taps and how they were found.

    Attributes
    ----------
    irf : ndarray, shape (T,) or (T, m)
        Impulse response ``h(tau)`` at lags ``tau = 0, dt, ..., (T-1) dt``, in units of
        ``y`` per (``w`` unit x s); one column per output when ``y`` had several.
    method : str
        Solver that produced ``irf``: ``"pcg"`` or ``"cholesky"``.
    iterations : int
        Conjugate-gradient iterations (0 for the Cholesky solve).
    relative_residual : float
        Largest ``||W^T y - W^T W h|| / ||W^T y||`` over the outputs.
    """

    irf: np.ndarray
    method: str
    iterations: int
    relative_residual: float


def n_taps(length: float, sample_rate: float) -> int:
    """Number of FIR taps ``round(length * sample_rate)`` (3.08 s: 3,080 at 1 kHz, 616 at 200 Hz).

    Parameters
    ----------
    length : float
        IRF length [s], > 0.
    sample_rate : float
        Samples per second [Hz], > 0.
    """
    for name, value in (("length", length), ("sample_rate", sample_rate)):
        if not (np.isfinite(value) and value > 0):
            raise BikeoptInputError(name, value, "a finite number > 0", "FIR")
    taps = int(round(length * sample_rate))
    if taps < 1:
        raise BikeoptInputError("length", length, f"at least one sample at {sample_rate} Hz",
                                "FIR")
    return taps


def fir_lstsq(w, y, taps: int, dt: float = 1.0, *, method: str = "pcg", tol: float = 1e-12,
              maxiter: int = 100) -> FirSolution:
    """Exact least-squares causal FIR ``h`` of ``y = dt W(w) h`` (eq. 2.6), without forming ``W``.

    Parameters
    ----------
    w : array_like, shape (N,)
        Input (the perturbation) sampled every ``dt``.
    y : array_like, shape (N,) or (N, m)
        Output(s), same samples as ``w``.
    taps : int
        Number of taps T, 1 <= T <= N.
    dt : float
        Sample interval [s] multiplying the convolution sum (eq. 2.3); ``dt = 1`` gives plain
        discrete Markov parameters.
    method : {"pcg", "cholesky"}
        Solver (see the module notes). ``"pcg"`` falls back to ``"cholesky"`` if it has not
        reached ``tol`` after ``maxiter`` iterations.
    tol : float
        Relative normal-equation residual at which conjugate gradients stops.
    maxiter : int
        Conjugate-gradient iteration limit.

    Returns
    -------
    FirSolution
    """
    w, y2, single, taps = _check(w, y, taps, dt, method)
    problem = _NormalEquations(w, y2.T, taps)
    if method == "pcg":
        h, iterations, ok = problem.pcg(tol, maxiter)
        if not ok:
            h, iterations, method = problem.cholesky(), 0, "cholesky"
    else:
        h, iterations = problem.cholesky(), 0
    if not np.all(np.isfinite(h)):
        raise BikeoptInputError("w", "a perturbation", "one that excites all T lags (the "
                                "normal equations are singular)", "FIR")
    residual = float(np.max(problem.relative_residual(h)))
    h = h.T / dt
    return FirSolution(irf=h[:, 0] if single else h, method=method, iterations=iterations,
                       relative_residual=residual)


def fir_predict(irf, w, dt: float = 1.0) -> np.ndarray:
    """The FIR model output ``yhat(t) = sum_tau h(tau) w(t - tau) dt``, zero initial conditions.

    Parameters
    ----------
    irf : array_like, shape (T,) or (T, m)
    w : array_like, shape (N,)
    dt : float
        Sample interval [s].

    Returns
    -------
    ndarray, shape (N,) or (N, m)
    """
    irf = np.asarray(irf, dtype=float)
    w = np.asarray(w, dtype=float)
    if w.ndim != 1:
        raise BikeoptInputError("w", w.shape, "a 1-D array", "FIR prediction")
    if irf.ndim not in (1, 2) or irf.shape[0] < 1:
        raise BikeoptInputError("irf", irf.shape, "shape (T,) or (T, m) with T >= 1",
                                "FIR prediction")
    kernel = irf if irf.ndim == 1 else irf.T
    out = oaconvolve(np.broadcast_to(w, kernel.shape[:-1] + w.shape), kernel, axes=-1)
    out = out[..., : w.shape[0]] * dt
    return out if irf.ndim == 1 else out.T


def _check(w, y, taps, dt, method):
    if method not in METHODS:
        raise BikeoptInputError("method", method, f"one of {list(METHODS)}", "FIR")
    w = np.asarray(w, dtype=float)
    y = np.asarray(y, dtype=float)
    if w.ndim != 1 or w.shape[0] < 1:
        raise BikeoptInputError("w", w.shape, "a non-empty 1-D array", "FIR")
    single = y.ndim == 1
    y2 = y[:, None] if single else y
    if y2.ndim != 2 or y2.shape[0] != w.shape[0]:
        raise BikeoptInputError("y", y.shape, f"shape ({w.shape[0]},) or ({w.shape[0]}, m) "
                                "like w", "FIR")
    for name, a in (("w", w), ("y", y2)):
        if not np.all(np.isfinite(a)):
            raise BikeoptInputError(name, "non-finite samples", "finite values", "FIR")
    if not (isinstance(taps, (int, np.integer)) and 1 <= taps <= w.shape[0]):
        raise BikeoptInputError("taps", taps, f"an integer in [1, {w.shape[0]}] (the number of "
                                "samples)", "FIR")
    if not (np.isfinite(dt) and dt > 0):
        raise BikeoptInputError("dt", dt, "a finite sample interval > 0", "FIR")
    nonzero = np.flatnonzero(w)
    if nonzero.size == 0:
        raise BikeoptInputError("w", "all zeros", "a perturbation that is not identically zero",
                                "FIR")
    # Column j of W is w delayed by j samples: the last column is non-zero (and then W has full
    # rank, its rows from the first non-zero sample on forming a triangular block) exactly when
    # w has a non-zero sample at or before index N - T.
    if nonzero[0] > w.shape[0] - taps:
        raise BikeoptInputError("w", f"first non-zero sample at index {nonzero[0]}",
                                f"one that excites all T = {taps} lags (a non-zero sample at or "
                                f"before index N - T = {w.shape[0] - taps})", "FIR")
    return w, y2, single, int(taps)


def _rowdot(a, b):
    return np.einsum("ij,ij->i", a, b)


class _NormalEquations:
    """``G h = b`` for outputs ``y`` (m, N); all products by FFT, nothing of size N x T."""

    def __init__(self, w: np.ndarray, y: np.ndarray, taps: int):
        n_full = next_fast_len(w.shape[0] + taps)
        spectra = rfft(np.vstack((w, y)), n_full, axis=-1)
        # Row 0: the autocorrelation r_d; rows 1..: b = W^T y, both for lags d = 0..T-1.
        corr = irfft(np.conj(spectra[0]) * spectra, n_full, axis=-1)[:, :taps]
        self.T = taps
        self.r, self.b = corr[0], corr[1:]
        self.z = w[::-1][:taps]  # z_k = w(N-1-k): the samples the autocorrelation overcounts
        self.m = m = next_fast_len(2 * taps)
        # Circulant embedding of Toeplitz(r): its first column is [r_0..r_{T-1}, 0.., r_{T-1}..r_1].
        c = np.zeros(m)
        c[:taps] = self.r
        c[m - taps + 1:] = self.r[:0:-1]
        self.cf = rfft(c)
        self.uf = rfft(np.concatenate(([0.0], self.z[:-1])), m)

    def _fft(self, x):
        return rfft(x, self.m, axis=-1)

    def _ifft(self, x):
        return irfft(x, self.m, axis=-1)[..., : self.T]

    def gram(self, h):
        """``G h = Toeplitz(r) h - L(u) (L(u)^T h)`` for each row of h (four FFTs)."""
        hf = self._fft(h)
        a = self._ifft(np.conj(self.uf) * hf)  # L(u)^T h: a correlation, clean as m >= 2T
        return self._ifft(self.cf * hf - self.uf * self._fft(a))

    def relative_residual(self, h):
        norm_b = np.linalg.norm(self.b, axis=-1)
        return np.linalg.norm(self.b - self.gram(h), axis=-1) / np.where(norm_b > 0, norm_b, 1)

    def _toeplitz_inverse(self):
        """Gohberg-Semencul factors of Toeplitz(r)^-1 (None if Levinson meets a singular minor)."""
        e0 = np.zeros(self.T)
        e0[0] = 1.0
        try:
            x = scipy.linalg.solve_toeplitz(self.r, e0, check_finite=False)
        except np.linalg.LinAlgError:
            return None
        if not (np.all(np.isfinite(x)) and x[0] > 0):
            return None
        y = np.concatenate(([0.0], x[:0:-1]))
        return rfft(x, self.m), rfft(y, self.m), x[0]

    def pcg(self, tol: float, maxiter: int):
        """Preconditioned conjugate gradients, one independent recursion per output row."""
        factors = self._toeplitz_inverse()
        if factors is None:
            return None, 0, False
        xf, yf, x0 = factors

        factors_t = np.conj(np.stack((xf, yf)))[:, None, :]

        def precondition(v):
            # (L(x) L(x)^T v - L(y) L(y)^T v) / x0, both correlations and products batched.
            ac = self._fft(self._ifft(factors_t * self._fft(v)[None]))
            return self._ifft(xf * ac[0] - yf * ac[1]) / x0

        b = self.b
        norm_b = np.linalg.norm(b, axis=-1)
        target = tol * np.where(norm_b > 0, norm_b, 1.0)
        h = precondition(b)
        res = b - self.gram(h)
        zr = precondition(res)
        p = zr.copy()
        rz = _rowdot(res, zr)
        for iteration in range(maxiter + 1):
            active = np.linalg.norm(res, axis=-1) > target
            if not np.any(active):
                return h, iteration, True
            if iteration == maxiter:
                break
            gp = self.gram(p)
            pgp = _rowdot(p, gp)
            if np.any(pgp[active] <= 0) or np.any(rz[active] <= 0):
                break  # lost positive definiteness in floating point: let Cholesky decide
            # Converged rows are frozen (alpha = 0) so their recursion cannot drift.
            alpha = np.where(active, rz / np.where(active, pgp, 1.0), 0.0)
            h = h + alpha[:, None] * p
            res = res - alpha[:, None] * gp
            zr = precondition(res)
            rz_new = _rowdot(res, zr)
            beta = np.where(active, rz_new / np.where(active, rz, 1.0), 0.0)
            p = zr + beta[:, None] * p
            rz = rz_new
        return h, maxiter, False

    def gram_matrix(self):
        """``G`` exactly, O(T^2): ``G_{i,i+d} = r_d - sum_{k<i} z_k z_{k+d}`` (upper triangle)."""
        T = self.T
        zp = np.concatenate((self.z, np.zeros(T)))
        products = self.z[:, None] * sliding_window_view(zp, T)[:T]  # [k, d] = z_k z_{k+d}
        # Row i of ``diag`` holds G_{i, i+d} for d = 0..T-1; it is written into a buffer with row
        # stride T + 1, so entry (i, d) lands on G[i, i + d]. Entries with i + d >= T spill into
        # the strict lower triangle, which the upper-triangular Cholesky never reads.
        buffer = np.empty(T * (T + 1))
        diag = buffer.reshape(T, T + 1)[:, :T]
        diag[0] = self.r
        np.cumsum(products[:-1], axis=0, out=diag[1:])
        np.subtract(self.r, diag[1:], out=diag[1:])
        return buffer[: T * T].reshape(T, T)

    def cholesky(self):
        try:
            factor = scipy.linalg.cho_factor(self.gram_matrix(), lower=False, overwrite_a=True,
                                             check_finite=False)
        except np.linalg.LinAlgError:
            raise BikeoptInputError("w", "a perturbation", "one that excites all T lags (W^T W "
                                    "is not positive definite)", "FIR") from None
        return scipy.linalg.cho_solve(factor, self.b.T, check_finite=False).T
