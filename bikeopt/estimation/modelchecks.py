"""Residual tests of a fitted model (Ljung, *System Identification*, 2nd ed., 1999, sec. 16.6).

An output-error model simulated from rest with the recorded perturbation ``w`` leaves residuals
``e`` that are the rider's remnant and the sensor noise, coloured by the closed loop: not
white, but independent of ``w`` if the model's dynamics are right. A wrong model leaves part of
the response to ``w`` in ``e``, so the test that matters is the cross-correlation test
(:func:`cross_correlation_test`); the whiteness test (:func:`whiteness_test`) only applies to a
model with a noise model, whose prediction errors should be white. :func:`check_model` runs the
cross-correlation test on every channel of a fit and :class:`ModelChecks` gives the verdict.

**Cross-correlation test.** For one channel over the runs ``r`` (each from rest, independent
of the others) the regressors are block sums of the lagged perturbation,

``phi_j(t) = sum_{tau = j b}^{(j + 1) b - 1} wt(t - tau)``,  ``j = 0 .. M - 1``,

``b = round(block / dt)`` samples, ``M = round(max_lag / block)`` blocks (30 by default: lags
0 to 3 s in blocks of 0.1 s), ``wt = w - mean(w)`` (the mean over all runs) and ``wt(t) = 0``
before the run's start (it starts from rest). The statistic is

``r = 1/N sum_runs sum_t e(t) phi(t)``,

``N`` the samples over all runs. The residuals enter without their run's mean (equivalently,
each ``phi_j`` is centred in every run): a constant offset of a run, a sensor bias, is not a
correlation with ``w``. With ``w`` fixed (the test conditions on it) and ``e`` stationary with
autocovariance ``R_e``, ``r`` has the exact covariance

``P = 1/N^2 sum_runs sum_k R_e(k) sum_t phi(t) phi(t - k)'``

(Ljung's ``P = sum_k R_e(k) R_phi(k)`` for coloured residuals; products of
samples of different runs never enter). Under H0 (``e`` independent of past and present
``w``) ``S = r' P^+ r`` is chi-square with ``rank P`` degrees of freedom.

**At an estimate.** The residuals of a fitted model are ``e = e_0 - J dtheta`` to first
order, ``e_0`` the noise, ``J`` the channel's output sensitivities to the free parameters and
``dtheta`` the estimate's error, itself a function of the noise. ``J`` is a filtered ``w``, so
``J dtheta`` correlates with ``w`` whatever the model. With one output, least squares leaves
the residuals orthogonal to ``J`` and the test only loses power; with several outputs fitted
jointly a channel's residuals are not orthogonal to its own ``J``: the other channels' noise
moves ``dtheta`` and so this channel's response to ``w``. Where the parameters are poorly
determined (the steering fits' stiffnesses, correlation -0.96) that made the test reject a
correctly specified model in more than half of the fits. Given the sensitivities
(``check_model(..., sensitivities=)``), the regressors are therefore projected off them,
``phi~ = phi - J (J'J)^+ J' phi`` over all runs (``J`` centred per run as ``phi``), so that
``phi~' e = phi~' e_0`` exactly to first order, and the residuals' autocovariance is taken
from ``e - J (J'J)^+ J' e`` (``e_0`` but for a ``p``-dimensional projection; ``J dtheta``,
slow and large where the parameters are poorly determined, would inflate it and make the
test conservative): the test asks whether the residuals hold a response to ``w`` that no
change of the fitted parameters could give, and is chi-square with ``rank P`` degrees of
freedom at the estimate too (``tests/test_model_checks.py``).

``R_e`` is estimated from the residuals, pooled over runs, with three choices that Monte
Carlo runs (two 60 s runs at 200 Hz, lateral pulses, residuals as in
``tests/test_model_checks.py``) showed to matter for closed-loop residuals, whose spectrum
has a narrow peak over a floor of sensor noise:

- the *unbiased* lag products (sum over pairs / number of pairs), not the biased ``1/N`` ones:
  the biased estimate carries a triangular window as long as the run, which spreads the
  peak's power into the frequencies where the residuals have almost none; ``P`` is then too
  large in those directions and the test too conservative (mean ``S / dof`` 0.87-0.89 instead
  of 1 for an oscillation with 0.15 damping at 0.5 Hz, 2 runs of 60 s);
- the Parzen window ``k(j / (L + 1))`` (:func:`bikeopt.estimation.longrun.kernel`), whose
  spectral window is positive and whose leakage falls as ``f^-4`` (Bartlett's: ``f^-2``, which
  gave a mean ``S / dof`` of 0.45-0.8 for the same residuals, with their exact
  autocovariance). The product of the unbiased estimate and the window need not be positive
  semi-definite: ``P`` is symmetrised and any negative eigenvalue set to zero (none was
  negative in the tests: the smallest eigenvalue was 4e-6 to 2e-2 of the largest);
- a long truncation lag ``L`` (:func:`residual_lag`): at least :data:`MIN_RESIDUAL_LAG` (10 s)
  and 3 times the longest regressor lag, or twice the lag after which the residuals'
  autocorrelation, extended beyond the data's noise by an autoregressive model (the
  maximum-entropy extension of the estimated autocovariance, order by AIC up to
  :data:`PILOT_ORDER_TIME`), stays below ``2 / sqrt(N)``; at most a quarter of the longest run.
  The first lag at which the sample autocorrelation falls below ``2 / sqrt(N)`` is its first
  zero crossing for oscillating residuals (0.5 s for a 0.5 Hz oscillation): that rule, doubled
  (``L`` = 1.1 s), gave a mean ``S / dof`` of 0.35-0.56 and no rejection in 150 replications
  at level 0.05 (biased estimate, Bartlett and Parzen windows).

**Limits.** ``P`` is estimated from the same residuals, so ``S`` has a somewhat heavier tail
than chi-square where the residuals' power sits in a narrow peak: for the oscillation of the
tests (0.5 Hz, damping 0.2, a white floor; 60 s + 40 s runs, 1000 replications) the rejection
rates at levels 0.005, 0.0167 and 0.05 were 0.013, 0.027 and 0.066, against 0.004, 0.019 and
0.056 with the exact ``P``; for white and low-passed residuals they were within the Monte
Carlo error of the levels or below them. Cost: 25-30 ms for one channel of two 60 s runs at
200 Hz; :func:`check_model` computes the regressors and their spectra once for all channels.

``max_residual_lag = 0`` gives the white-residual formula ``P = R_e(0) / N^2 sum_t phi phi'``,
which is far too optimistic for coloured residuals (it rejects nearly always under H0).

**Whiteness test.** Ljung's autocorrelation test with the small-sample weights of Ljung and
Box (1978, Biometrika 65(2) 297-303): ``Q = N (N + 2) sum_{k=1}^m rho_e(k)^2 / (N - k)``,
chi-square with ``m - n`` degrees of freedom (``n`` the noise model's parameters).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.fft as sfft
from scipy.signal import lfilter, lfiltic
from scipy.stats import chi2, norm

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.longrun import kernel

MIN_RESIDUAL_LAG = 10.0
"""Shortest default truncation lag of the residual autocovariance [s] (before the cap at a
quarter of the longest run). The Parzen window's weight is ``1 - 6 x^2`` near zero, so the lags
where the regressors correlate (up to ``max_lag`` and the pulses' length) need ``L`` several
times longer; 10 s (2000 samples at 200 Hz) kept the rejection rate within 0.04-0.07 at level
0.05 for white, low-passed (1 Hz) and oscillating (0.5 Hz, damping 0.15 and 0.3) residuals,
where 3 s gave 0.01-0.06 and a mean ``S / dof`` of 0.89-0.98."""

PILOT_ORDER_TIME = 1.0
"""Largest order of the autoregressive pilot that extends the residual autocorrelation, as a
time [s] (200 lags at 200 Hz)."""

RANK_RTOL = 1e-10
"""Eigenvalues of ``P`` below this fraction of the largest count as zero (the rank, the
pseudo-inverse)."""

DEFAULT_WHITENESS_LAGS = 25
"""Default number of lags of the whiteness test (that of MATLAB's ``resid``)."""


def _as_runs(x, field_name: str) -> list[np.ndarray]:
    """One finite 1-D float array per run (a single 1-D array is one run)."""
    if isinstance(x, np.ndarray) and x.ndim == 1:
        x = [x]
    elif isinstance(x, Sequence) and len(x) and np.ndim(x[0]) == 0:
        x = [x]
    if isinstance(x, (str, bytes)) or not isinstance(x, (Sequence, np.ndarray)) or not len(x):
        raise BikeoptInputError(field_name, type(x).__name__, "a sequence of 1-D arrays, one "
                                "per run")
    runs = []
    for i, run in enumerate(x):
        a = np.asarray(run, dtype=float)
        if a.ndim != 1 or a.size < 2:
            raise BikeoptInputError(f"{field_name}[{i}]", f"shape {a.shape}", "a 1-D array "
                                    "of at least 2 samples")
        if not np.all(np.isfinite(a)):
            raise BikeoptInputError(f"{field_name}[{i}]", "non-finite values", "finite values")
        runs.append(a)
    return runs


def _check_dt(dt) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise BikeoptInputError("dt", dt, "a positive sample interval [s]")
    return dt


def _check_level(level) -> float:
    level = float(level)
    if not (0.0 < level < 1.0):
        raise BikeoptInputError("level", level, "a significance level in (0, 1)")
    return level


def _floats(x) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(x, dtype=float).ravel())


def _test_record(test) -> dict:
    """The fields every residual test records (correlations per lag, statistic, verdict)."""
    return {"lags": list(test.lags), "rho": list(test.rho), "band": list(test.band),
            "statistic": test.statistic, "dof": test.dof, "p_value": test.p_value,
            "level": test.level, "rejected": test.rejected, "n_samples": test.n_samples}


def _test_fields(data: Mapping) -> dict:
    """The inverse of :func:`_test_record` as constructor keywords (``rejected`` derived)."""
    return {"lags": _floats(data["lags"]), "rho": _floats(data["rho"]),
            "band": _floats(data["band"]), "statistic": float(data["statistic"]),
            "dof": int(data["dof"]), "p_value": float(data["p_value"]),
            "level": float(data["level"]), "n_samples": int(data["n_samples"])}


def _lag_products(runs, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Sums of lag products over runs and their numbers of pairs, lags 0..max_lag."""
    sums = np.zeros(max_lag + 1)
    pairs = np.zeros(max_lag + 1)
    lags = np.arange(max_lag + 1)
    for e in runs:
        n = e.size
        nfft = sfft.next_fast_len(n + max_lag + 1, real=True)
        f = sfft.rfft(e, nfft)
        k = min(max_lag, n - 1)
        sums[:k + 1] += sfft.irfft(f.real**2 + f.imag**2, nfft)[:k + 1]
        pairs += np.maximum(n - lags, 0)
    return sums, pairs


def _levinson(r: np.ndarray, max_order: int) -> tuple[list[np.ndarray], np.ndarray]:
    """AR coefficients ``a`` (``e_t = sum_i a_i e_{t-i} + v_t``) and innovation variances for
    orders 0..max_order from autocovariances ``r`` (Levinson-Durbin)."""
    a = np.zeros(0)
    err = float(r[0])
    coefs, errs = [a], [err]
    for p in range(1, max_order + 1):
        if err <= 0.0:
            break
        k = (r[p] - a @ r[p - 1:0:-1]) / err
        if not abs(k) < 1.0:
            break
        a = np.concatenate((a - k * a[::-1], [k]))
        err *= 1.0 - k * k
        coefs.append(a)
        errs.append(err)
    return coefs, np.array(errs)


def residual_lag(residuals, dt: float, *, max_lag: float = 3.0) -> int:
    """Default truncation lag ``L`` of the residual autocovariance [samples].

    ``L = min(cap, max(floor, 2 tau))``: ``cap`` a quarter of the longest run; ``floor`` the
    larger of :data:`MIN_RESIDUAL_LAG` and ``3 max_lag``; ``tau`` the lag after which the
    residuals' autocorrelation, extended by an autoregressive pilot, stays below
    ``2 / sqrt(N)``. The pilot (Levinson-Durbin on the pooled biased autocovariance, order by
    AIC up to :data:`PILOT_ORDER_TIME`) is the maximum-entropy extension of the estimated
    autocovariance: it follows a decaying oscillation's envelope where the sample
    autocorrelation is lost in its own noise (whose standard deviation is well above
    ``1 / sqrt(N)`` for coloured residuals) and crosses zero every half period.

    Parameters
    ----------
    residuals : sequence of array_like, each shape (N_r,)
        Residuals of one channel, one array per run [the channel's unit].
    dt : float
        Sample interval [s].
    max_lag : float
        Longest lag of the regressors [s] (the floor is three times it).

    Returns
    -------
    int
        ``L`` [samples].
    """
    runs = [e - e.mean() for e in _as_runs(residuals, "residuals")]
    dt = _check_dt(dt)
    cap = max(1, max(e.size for e in runs) // 4)
    return _pilot_lag(_lag_products(runs, cap)[0], sum(e.size for e in runs), dt, max_lag)


def _pilot_lag(sums: np.ndarray, n: int, dt: float, max_lag: float) -> int:
    """:func:`residual_lag` from the lag-product sums up to the cap (``sums.size - 1``)."""
    cap = sums.size - 1
    floor = int(math.ceil(max(MIN_RESIDUAL_LAG, 3.0 * max_lag) / dt))
    if sums[0] <= 0.0:
        return min(cap, floor)
    r = sums / n
    order = max(1, min(cap, int(round(PILOT_ORDER_TIME / dt))))
    coefs, errs = _levinson(r, order)
    aic = n * np.log(np.maximum(errs, np.finfo(float).tiny)) + 2.0 * np.arange(errs.size)
    p = int(np.argmin(aic))
    rho = r[:p + 1] / r[0]
    if cap > p:  # beyond the pilot's order, its own autocorrelation (zero for order 0)
        tail = np.zeros(cap - p)
        if p > 0:
            a = np.concatenate(([1.0], -coefs[p]))
            tail = lfilter([1.0], a, tail, zi=lfiltic([1.0], a, y=rho[p:0:-1]))[0]
        rho = np.concatenate((rho, tail))
    above = np.flatnonzero(np.abs(rho) >= 2.0 / math.sqrt(n))
    tau = int(above[-1]) + 1 if above.size else 0
    return int(min(cap, max(floor, 2 * tau)))


@dataclass(frozen=True)
class _Regressors:
    """Block-summed lagged perturbation per run, centred per run."""

    phis: tuple          # per run, shape (M, N_r): one row per block
    n: int               # samples over all runs
    width: int           # samples per block
    lags: np.ndarray     # block centres [s]
    variance: np.ndarray  # 1/N sum phi_j^2, shape (M,)
    longest: int         # samples of the longest run
    parameters: int = 0  # parameter directions projected out (_projected)
    spectra: dict = field(default_factory=dict, compare=False)  # (run, nfft) -> (re, im)

    def spectrum(self, i: int, nfft: int) -> tuple[np.ndarray, np.ndarray]:
        key = (i, nfft)
        if key not in self.spectra:
            f = sfft.rfft(self.phis[i], nfft, axis=1)
            self.spectra[key] = (np.ascontiguousarray(f.real), np.ascontiguousarray(f.imag))
        return self.spectra[key]


def _regressors(w_runs, dt: float, max_lag: float, block: float) -> _Regressors:
    max_lag, block = float(max_lag), float(block)
    if not (math.isfinite(block) and block > 0):
        raise BikeoptInputError("block", block, "a positive block width [s]")
    width = int(round(block / dt))
    if width < 1:
        raise BikeoptInputError("block", block, f"at least the sample interval {dt} s")
    if not (math.isfinite(max_lag) and max_lag >= width * dt * (1 - 1e-9)):
        raise BikeoptInputError("max_lag", max_lag, f"at least one block ({width * dt:g} s)")
    m = max(1, int(round(max_lag / (width * dt))))
    span = m * width
    shortest = min(w.size for w in w_runs)
    if shortest <= span:
        raise BikeoptInputError("w", f"a run of {shortest} samples", f"runs longer than the "
                                f"lags tested ({span} samples, {span * dt:g} s)")
    n = sum(w.size for w in w_runs)
    mean = sum(float(w.sum()) for w in w_runs) / n
    phis = []
    for w in w_runs:
        # c[span + 1 + u] = sum_{s <= u} wt(s), zero for u < 0 (the run starts from rest):
        # phi_j(t) = sum of wt over s = t - (j + 1) b + 1 .. t - j b
        #          = c[span + 1 + t - j b] - c[span + 1 + t - (j + 1) b].
        c = np.concatenate((np.zeros(span + 1), np.cumsum(w - mean)))
        x = np.empty((m + 1, w.size))
        for j in range(m + 1):
            x[j] = c[span + 1 - j * width:span + 1 - j * width + w.size]
        phi = x[:-1] - x[1:]
        phis.append(phi - phi.mean(axis=1, keepdims=True))
    variance = sum(np.einsum("jt,jt->j", p, p) for p in phis) / n
    if not np.all(variance > 0):
        raise BikeoptInputError("w", "a perturbation without variation", "a perturbation "
                                "that varies (pulses)")
    lags = (np.arange(m) * width + (width - 1) / 2.0) * dt
    return _Regressors(phis=tuple(phis), n=n, width=width, lags=lags, variance=variance,
                      longest=max(w.size for w in w_runs))


def _projected(regs: _Regressors, sensitivities, residuals) -> tuple[_Regressors, list]:
    """Regressors and residuals projected off the span of ``J`` over all runs.

    Parameters
    ----------
    regs : _Regressors
    sensitivities : sequence of ndarray, each shape (N_r, p)
        The channel's output sensitivities per run.
    residuals : list of ndarray, each shape (N_r,)

    Returns
    -------
    _Regressors
    list of ndarray
        The residuals without their component in the span: ``e_0`` to first order, whose
        autocovariance ``P`` needs (the estimate's ``J dtheta`` would inflate it).
    """
    if len(sensitivities) != len(regs.phis):
        raise BikeoptInputError("sensitivities", f"{len(sensitivities)} runs",
                                f"as many runs as w ({len(regs.phis)})")
    J = []
    for i, (s, phi) in enumerate(zip(sensitivities, regs.phis, strict=True)):
        s = np.asarray(s, dtype=float)
        if s.ndim != 2 or s.shape[0] != phi.shape[1] or not np.all(np.isfinite(s)):
            raise BikeoptInputError(f"sensitivities[{i}]", f"shape {s.shape}",
                                    f"finite values of shape ({phi.shape[1]}, p)")
        J.append(s - s.mean(axis=0))
    stacked = np.vstack(J)
    scale = np.sqrt(np.sum(stacked**2, axis=0))
    scale[scale == 0] = 1.0
    # Orthonormal basis of span(J) (equilibrated columns, rank-revealing SVD): the null
    # directions of a structural fit's sensitivities leave its rank below p.
    u, sv, _ = np.linalg.svd(stacked / scale, full_matrices=False)
    basis = u[:, sv > RANK_RTOL ** 0.5 * sv[0]] if sv.size and sv[0] > 0 else u[:, :0]
    starts = np.cumsum([0] + [j.shape[0] for j in J])
    blocks = list(zip(starts[:-1], starts[1:], strict=True))
    coef = sum(phi @ basis[a:b] for phi, (a, b) in zip(regs.phis, blocks, strict=True))
    phis = tuple(phi - coef @ basis[a:b].T for phi, (a, b) in zip(regs.phis, blocks,
                                                                   strict=True))
    variance = sum(np.einsum("jt,jt->j", p, p) for p in phis) / regs.n
    along = sum(basis[a:b].T @ e for e, (a, b) in zip(residuals, blocks, strict=True))
    rest = [e - basis[a:b] @ along for e, (a, b) in zip(residuals, blocks, strict=True)]
    return (_Regressors(phis=phis, n=regs.n, width=regs.width, lags=regs.lags,
                        variance=variance, longest=regs.longest, parameters=basis.shape[1]),
            rest)


def _covariance(regs: _Regressors, kernel_values: np.ndarray) -> np.ndarray:
    """``P = 1/N^2 sum_runs sum_t sum_s phi(t) h(t - s) phi(s)'`` for an even ``h``,
    ``kernel_values = h(0..L)``; by FFT (Parseval: ``Re(A^H diag(H) A)``), symmetric."""
    lag = kernel_values.size - 1
    m = regs.variance.size
    p = np.zeros((m, m))
    for i, phi in enumerate(regs.phis):
        if lag == 0:
            p += kernel_values[0] * (phi @ phi.T)
            continue
        # One length per run for every lag up to a quarter of the longest run, so that the
        # regressors' spectra are computed once for all channels.
        nfft = sfft.next_fast_len(phi.shape[1] + max(lag, regs.longest // 4), real=True)
        circular = np.zeros(nfft)
        circular[:lag + 1] = kernel_values
        circular[nfft - lag:] = kernel_values[:0:-1]
        h = sfft.rfft(circular).real
        h[1:(nfft + 1) // 2] *= 2.0  # the negative frequencies
        re, im = regs.spectrum(i, nfft)
        p += ((re * h) @ re.T + (im * h) @ im.T) / nfft
    p /= regs.n**2
    return 0.5 * (p + p.T)


def _chi2_form(r: np.ndarray, p: np.ndarray) -> tuple[float, int, np.ndarray]:
    """``r' P^+ r``, the rank of ``P`` and ``P`` with negative eigenvalues set to zero."""
    lam, vec = np.linalg.eigh(p)
    lam = np.maximum(lam, 0.0)
    top = float(lam.max()) if lam.size else 0.0
    keep = lam > RANK_RTOL * top if top > 0 else np.zeros(lam.size, dtype=bool)
    s = float(np.sum((vec[:, keep].T @ r) ** 2 / lam[keep]))
    return s, int(keep.sum()), (vec * lam) @ vec.T


@dataclass(frozen=True)
class CrossCorrelationTest:
    """Cross-correlation test of one channel's residuals against the past perturbation.

    Attributes
    ----------
    lags : tuple of float
        Centres of the lag blocks [s], shape (M,).
    rho : tuple of float
        Normalised cross-correlation of the residuals with each block's regressor,
        ``r_j / sqrt(var(e) var(phi_j))`` [-], shape (M,).
    band : tuple of float
        Half-width of the pointwise ``1 - level`` band of ``rho`` under H0,
        ``z sqrt(P_jj / (var(e) var(phi_j)))``, ``z`` the normal quantile (1.96 at level 0.05)
        [-], shape (M,).
    statistic : float
        ``S = r' P^+ r`` [-].
    dof : int
        Degrees of freedom, the rank of ``P``.
    p_value : float
        ``P(chi2(dof) > S)``.
    level : float
        Significance level of the test.
    residual_lags : int
        Truncation lag ``L`` of the residual autocovariance [samples]; 0 is the white-residual
        formula.
    dt : float
        Sample interval [s].
    n_samples : int
        Samples over all runs.
    parameters : int
        Directions of the fitted parameters' sensitivities the regressors were projected off
        (0: none given; module docstring, "At an estimate").
    rejected : bool
        ``p_value < level``.
    """

    lags: tuple
    rho: tuple
    band: tuple
    statistic: float
    dof: int
    p_value: float
    level: float
    residual_lags: int
    dt: float
    n_samples: int
    parameters: int = 0

    @property
    def rejected(self) -> bool:
        """Whether H0 (residuals independent of the perturbation) is rejected at ``level``."""
        return self.p_value < self.level

    def to_dict(self) -> dict:
        """JSON-ready: lists, floats, ints and a bool (``rejected``)."""
        return {**_test_record(self), "residual_lags": self.residual_lags, "dt": self.dt,
                "parameters": self.parameters}

    @classmethod
    def from_dict(cls, data: Mapping) -> CrossCorrelationTest:
        """The inverse of :meth:`to_dict` (``rejected`` is recomputed).

        Parameters
        ----------
        data : mapping
            As written by :meth:`to_dict`.

        Returns
        -------
        CrossCorrelationTest
        """
        return cls(**_test_fields(data), residual_lags=int(data["residual_lags"]),
                   dt=float(data["dt"]), parameters=int(data.get("parameters", 0)))


def _cross_correlation(runs, regs: _Regressors, dt: float, level: float,
                       max_lag: float, max_residual_lag) -> CrossCorrelationTest:
    if len(runs) != len(regs.phis):
        raise BikeoptInputError("residuals", f"{len(runs)} runs", f"as many runs as w "
                                f"({len(regs.phis)})")
    for i, (e, phi) in enumerate(zip(runs, regs.phis, strict=True)):
        if e.size != phi.shape[1]:
            raise BikeoptInputError(f"residuals[{i}]", f"{e.size} samples",
                                    f"as many as w[{i}] ({phi.shape[1]})")
    runs = [e - e.mean() for e in runs]
    n = regs.n
    longest = max(e.size for e in runs)
    cap = max(1, longest // 4)
    if max_residual_lag is None:
        sums, pairs = _lag_products(runs, cap)
        lag = _pilot_lag(sums, n, dt, max_lag)
        sums, pairs = sums[:lag + 1], pairs[:lag + 1]
    else:
        lag = int(max_residual_lag)
        if lag != max_residual_lag or lag < 0:
            raise BikeoptInputError("max_residual_lag", max_residual_lag,
                                    "a whole number of samples >= 0, or None")
        lag = min(lag, longest - 1)
        sums, pairs = _lag_products(runs, lag)
    var_e = sums[0] / n
    m = regs.variance.size
    z = float(norm.isf(level / 2.0))
    if var_e <= 0.0:  # residuals exactly zero: nothing correlates
        zeros = (0.0,) * m
        return CrossCorrelationTest(lags=_floats(regs.lags), rho=zeros, band=zeros,
                                    statistic=0.0, dof=0, p_value=1.0, level=level,
                                    residual_lags=lag, dt=dt, n_samples=n,
                                    parameters=regs.parameters)
    r = sum(phi @ e for phi, e in zip(regs.phis, runs, strict=True)) / n
    # Unbiased lag products under a Parzen window (lag 0 is the biased variance, the same).
    h = sums / pairs * kernel("parzen", np.arange(lag + 1) / (lag + 1))
    s, dof, p = _chi2_form(r, _covariance(regs, h))
    scale = np.sqrt(var_e * regs.variance)
    return CrossCorrelationTest(
        lags=_floats(regs.lags), rho=_floats(r / scale),
        band=_floats(z * np.sqrt(np.maximum(np.diag(p), 0.0)) / scale),
        statistic=s, dof=dof, p_value=float(chi2.sf(s, dof)) if dof else 1.0, level=level,
        residual_lags=lag, dt=dt, n_samples=n, parameters=regs.parameters)


def cross_correlation_test(residuals, w, dt: float, *, max_lag: float = 3.0,
                           block: float = 0.1, level: float = 0.05,
                           max_residual_lag: int | None = None) -> CrossCorrelationTest:
    """Test whether one channel's residuals correlate with the past and present perturbation.

    H0: the residuals are independent of ``w`` (the model's response to ``w`` is right).
    The statistic ``S = r' P^+ r`` (module docstring) is chi-square under H0 with ``w`` fixed,
    for coloured residuals: their autocovariance enters ``P``.

    Parameters
    ----------
    residuals : sequence of array_like, each shape (N_r,)
        Residuals of one channel (measured minus simulated), one array per run [the channel's
        unit]; runs may differ in length. A single 1-D array is one run.
    w : sequence of array_like, each shape (N_r,)
        The perturbation of each run, the one the model was simulated with [N or N m].
    dt : float
        Sample interval [s].
    max_lag : float
        Longest lag tested [s]; lags ``0 .. M b - 1`` samples are covered.
    block : float
        Width of a lag block [s], rounded to whole samples ``b``; ``M = round(max_lag /
        (b dt))`` blocks.
    level : float
        Significance level; also sets the pointwise band (1.96 at 0.05).
    max_residual_lag : int, optional
        Truncation lag ``L`` of the residual autocovariance [samples]; default
        :func:`residual_lag`. 0 is the white-residual formula (for comparison only).

    Returns
    -------
    CrossCorrelationTest

    Raises
    ------
    BikeoptInputError
        On runs that do not match, non-finite values, a ``w`` without variation, runs not
        longer than the lags tested, or bad settings.
    """
    dt = _check_dt(dt)
    level = _check_level(level)
    regs = _regressors(_as_runs(w, "w"), dt, max_lag, block)
    return _cross_correlation(_as_runs(residuals, "residuals"), regs, dt, level, max_lag,
                              max_residual_lag)


@dataclass(frozen=True)
class WhitenessTest:
    """Ljung-Box test of one residual sequence's whiteness.

    Attributes
    ----------
    lags : tuple of float
        Lags tested [s], shape (m,).
    rho : tuple of float
        Autocorrelation of the residuals at those lags [-], shape (m,).
    band : tuple of float
        Half-width of the pointwise ``1 - level`` band of ``rho`` for white residuals [-],
        shape (m,).
    statistic : float
        Ljung-Box ``Q`` [-].
    dof : int
        Degrees of freedom, ``m - n_parameters``.
    p_value : float
        ``P(chi2(dof) > Q)``.
    level : float
        Significance level.
    n_samples : int
        Samples over all runs.
    rejected : bool
        ``p_value < level``.
    """

    lags: tuple
    rho: tuple
    band: tuple
    statistic: float
    dof: int
    p_value: float
    level: float
    n_samples: int

    @property
    def rejected(self) -> bool:
        """Whether whiteness is rejected at ``level``."""
        return self.p_value < self.level

    def to_dict(self) -> dict:
        """JSON-ready: lists, floats, ints and a bool (``rejected``)."""
        return _test_record(self)

    @classmethod
    def from_dict(cls, data: Mapping) -> WhitenessTest:
        """The inverse of :meth:`to_dict` (``rejected`` is recomputed).

        Parameters
        ----------
        data : mapping
            As written by :meth:`to_dict`.

        Returns
        -------
        WhitenessTest
        """
        return cls(**_test_fields(data))


def whiteness_test(residuals, dt: float, *, max_lag: float | None = None,
                   level: float = 0.05, n_parameters: int = 0) -> WhitenessTest:
    """Ljung-Box test that the residuals are white (for a model with a noise model).

    ``Q = N (N + 2) sum_{k=1}^m rho(k)^2 / (N - k)`` with ``rho`` the biased autocorrelation
    pooled over runs (each run's mean removed) and, over several runs, ``N - k`` the number of
    lag-``k`` pairs in all runs. Not applicable to output-error residuals, which are the
    remnant coloured by the loop.

    Parameters
    ----------
    residuals : sequence of array_like, each shape (N_r,)
        Residuals (prediction errors), one array per run; a single 1-D array is one run.
    dt : float
        Sample interval [s].
    max_lag : float, optional
        Longest lag tested [s]; default :data:`DEFAULT_WHITENESS_LAGS` samples.
    level : float
        Significance level; also sets the pointwise band.
    n_parameters : int
        Parameters of the noise model, subtracted from the degrees of freedom.

    Returns
    -------
    WhitenessTest

    Raises
    ------
    BikeoptInputError
        On non-finite values, too few samples or bad settings.
    """
    dt = _check_dt(dt)
    level = _check_level(level)
    runs = [e - e.mean() for e in _as_runs(residuals, "residuals")]
    m = DEFAULT_WHITENESS_LAGS if max_lag is None else int(round(float(max_lag) / dt))
    n = sum(e.size for e in runs)
    if not 1 <= m < max(e.size for e in runs):
        raise BikeoptInputError("max_lag", max_lag, "at least one sample and shorter than "
                                "the longest run")
    dof = m - int(n_parameters)
    if dof < 1 or n_parameters < 0:
        raise BikeoptInputError("n_parameters", n_parameters, f"between 0 and {m - 1} (the "
                                "lags tested less one)")
    sums, pairs = _lag_products(runs, m)
    z = float(norm.isf(level / 2.0))
    k = np.arange(1, m + 1)
    if sums[0] <= 0.0:
        rho = np.zeros(m)
        q = 0.0
    else:
        rho = sums[1:] / sums[0]
        q = float(n * (n + 2.0) * np.sum(rho**2 / pairs[1:]))
    return WhitenessTest(lags=_floats(k * dt), rho=_floats(rho),
                         band=_floats(z * np.sqrt(pairs[1:]) / n), statistic=q, dof=dof,
                         p_value=float(chi2.sf(q, dof)), level=level, n_samples=n)


def _p_text(p: float) -> str:
    return f"{p:.2g}"


@dataclass(frozen=True)
class ModelChecks:
    """Residual tests of one fit: per channel, and the verdict over all channels.

    The model is rejected if any channel's cross-correlation p-value is below
    ``level / n_channels`` (Bonferroni: the chance of a false rejection over all channels is
    at most ``level``).

    Attributes
    ----------
    cross_correlation : dict of str to CrossCorrelationTest
        Channel -> its cross-correlation test (at least one channel).
    whiteness : dict of str to WhitenessTest, optional
        Channel -> its whiteness test; None where it does not apply (output error).
    held_out_vaf : dict of str to float or None, optional
        Channel -> the VAF on held-out runs [%] (None where there is none).
    level : float
        Family-wise significance level of the verdict.
    threshold : float
        ``level / n_channels``, the level each channel's p-value is held to.
    rejected_channels : tuple of str
        Channels whose p-value is below :attr:`threshold`.
    rejected : bool
        Whether any channel is rejected.
    verdict : str
        One line: passed or rejected, and why.
    """

    cross_correlation: dict
    whiteness: dict | None = None
    held_out_vaf: dict | None = None
    level: float = 0.05

    def __post_init__(self):
        if not self.cross_correlation:
            raise BikeoptInputError("cross_correlation", self.cross_correlation,
                                    "at least one channel's test")
        _check_level(self.level)

    @property
    def threshold(self) -> float:
        """``level / n_channels`` (Bonferroni)."""
        return self.level / len(self.cross_correlation)

    @property
    def rejected_channels(self) -> tuple:
        """Channels whose residuals correlate with the perturbation at :attr:`threshold`."""
        return tuple(c for c, t in self.cross_correlation.items() if t.p_value < self.threshold)

    @property
    def rejected(self) -> bool:
        """Whether the model is rejected (any channel below :attr:`threshold`)."""
        return bool(self.rejected_channels)

    @property
    def verdict(self) -> str:
        """``passed: ...`` or ``rejected: ...`` with the p-values against the threshold."""
        limit = f"{self.threshold:.3g}"
        bad = self.rejected_channels
        if bad:
            ps = ", ".join(_p_text(self.cross_correlation[c].p_value) for c in bad)
            return (f"rejected: residuals of {', '.join(bad)} correlate with the past "
                    f"perturbation (p = {ps} < {limit})")
        smallest = min(t.p_value for t in self.cross_correlation.values())
        return ("passed: no channel's residuals correlate with the past perturbation "
                f"(smallest p = {_p_text(smallest)} >= {limit})")

    def to_dict(self) -> dict:
        """JSON-ready, with the verdict (``from_dict`` recomputes it)."""
        return {"level": self.level, "threshold": self.threshold, "rejected": self.rejected,
                "verdict": self.verdict,
                "cross_correlation": {c: t.to_dict() for c, t in self.cross_correlation.items()},
                "whiteness": (None if self.whiteness is None else
                              {c: t.to_dict() for c, t in self.whiteness.items()}),
                "held_out_vaf": (None if self.held_out_vaf is None else
                                 {c: None if v is None else float(v)
                                  for c, v in self.held_out_vaf.items()})}

    @classmethod
    def from_dict(cls, data: Mapping) -> ModelChecks:
        """The inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : mapping
            As written by :meth:`to_dict`.

        Returns
        -------
        ModelChecks
        """
        white = data.get("whiteness")
        vaf = data.get("held_out_vaf")
        return cls(cross_correlation={c: CrossCorrelationTest.from_dict(t)
                                      for c, t in data["cross_correlation"].items()},
                   whiteness=None if white is None else
                   {c: WhitenessTest.from_dict(t) for c, t in white.items()},
                   held_out_vaf=None if vaf is None else
                   {c: None if v is None else float(v) for c, v in vaf.items()},
                   level=float(data.get("level", 0.05)))

    def lines(self) -> list[str]:
        """Plain text for a console: one line per channel, then the verdict.

        Returns
        -------
        list of str
        """
        out = []
        vaf = self.held_out_vaf or {}
        for c, t in self.cross_correlation.items():
            text = (f"{c}: residuals x past w: S = {t.statistic:.1f}, dof {t.dof}, "
                    f"p = {_p_text(t.p_value)}")
            if self.whiteness and c in self.whiteness:
                wt = self.whiteness[c]
                text += f"; whiteness Q = {wt.statistic:.1f}, dof {wt.dof}, p = " \
                        f"{_p_text(wt.p_value)}"
            if vaf.get(c) is not None:
                text += f"; held-out VAF {vaf[c]:.1f} %"
            out.append(text)
        out.append(self.verdict)
        return out


def check_model(runs_residuals: Mapping, w, dt: float, *, level: float = 0.05,
                max_lag: float = 3.0, block: float = 0.1, whiteness: bool = False,
                held_out_vaf: Mapping | None = None,
                sensitivities: Mapping | None = None) -> ModelChecks:
    """Cross-correlation test of every channel's residuals, and the verdict.

    Each channel is tested at ``level`` (its figure band is the pointwise ``1 - level``
    band); the verdict holds every p-value to ``level / n_channels``.

    Parameters
    ----------
    runs_residuals : mapping of str to sequence of array_like
        Channel -> its residuals, one array per run, each shape (N_r,) [the channel's unit].
    w : sequence of array_like, each shape (N_r,)
        The perturbation of each run [N or N m].
    dt : float
        Sample interval [s].
    level : float
        Family-wise significance level.
    max_lag, block : float
        Longest lag tested and width of a lag block [s] (:func:`cross_correlation_test`).
    whiteness : bool
        Also run :func:`whiteness_test` per channel (only meaningful for a model with a noise
        model).
    held_out_vaf : mapping of str to float or None, optional
        Channel -> VAF on held-out runs [%], carried into the result.
    sensitivities : mapping of str to sequence of array_like, optional
        Channel -> per run its output sensitivities to the fitted parameters at the estimate,
        each shape (N_r, p) [channel unit per parameter unit]: the regressors are projected
        off them (module docstring, "At an estimate"). Without them the test is that of
        residuals of a known model.

    Returns
    -------
    ModelChecks
    """
    dt = _check_dt(dt)
    level = _check_level(level)
    if not runs_residuals:
        raise BikeoptInputError("runs_residuals", runs_residuals, "at least one channel")
    regs = _regressors(_as_runs(w, "w"), dt, max_lag, block)
    tests, white = {}, {}
    for channel, residuals in runs_residuals.items():
        runs = _as_runs(residuals, f"residuals of {channel}")
        own, tested = regs, runs
        if sensitivities is not None:
            if channel not in sensitivities:
                raise BikeoptInputError("sensitivities", sorted(sensitivities),
                                        f"an entry for every tested channel ({channel})")
            own, tested = _projected(regs, sensitivities[channel], runs)
        tests[channel] = _cross_correlation(tested, own, dt, level, max_lag, None)
        if whiteness:
            white[channel] = whiteness_test(runs, dt, level=level)
    return ModelChecks(cross_correlation=tests, whiteness=white if whiteness else None,
                       held_out_vaf=None if held_out_vaf is None else dict(held_out_vaf),
                       level=level)
