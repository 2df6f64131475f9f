"""Profile-cost intervals of single parameters, calibrated to a given covariance.

For parameter ``i`` the profile is ``p(v) = min V_N(theta)`` over the other parameters within
their bounds, with ``theta_i = v`` (warm-started IPOPT solves through
:mod:`bikeopt.estimation.ipopt`). The interval is ``{v : p(v) - V_hat <= Delta}``.

Calibration. For an exactly quadratic ``V_N = V_hat + 1/2 d' H d`` the profile is
``p(v) - V_hat = (v - theta_i)^2 / (2 [H^-1]_ii)``, so

``Delta = z^2 cov_ii / (2 [H^-1]_ii)``

makes the interval the Wald interval ``theta_i +- z sqrt(cov_ii)`` of a given covariance
(white, thesis eq. 3.14 or HAC sandwich). The profile then follows the true shape of the cost
(asymmetry, bounds) while its width is set by an honest variance. ``H`` is the Hessian of
``V_N`` at the estimate reduced to the parameters not at a bound (``i`` always kept), as the
covariances are formed. Limits: the calibration is exact only to second order at the estimate;
far from it the profile's shape is that of the cost, whose scale need not match the sampling
distribution of the estimate (it does for a Gaussian likelihood with known noise, not in
general); and for the thesis form ``cov = V_N H^-1``, ``Delta = z^2 V_N / 2`` for every
parameter, just as the white form gives ``Delta = z^2 V_N / (m - p)``.

Bounds. When the profile stays below ``Delta`` up to a parameter's own bound, that end of the
interval is the bound and the result flags it (``lower_at_bound``, ``upper_at_bound``). A
parameter at its bound has no finite ``cov_ii`` in :mod:`bikeopt.estimation.uncertainty`;
pass ``delta`` (or a covariance formed with the parameter kept) to profile it.

Crossings are bracketed by steps of ``step sqrt(cov_ii)`` and located by Brent's method. An
inner solve that fails is retried once from the estimate; if it fails again that end is NaN
and the failure is recorded: nothing raises out of :func:`profile_intervals`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.combinations import pseudo_covariance
from bikeopt.estimation.ipopt import Objective, solve
from bikeopt.estimation.uncertainty import at_bounds

SINGULAR_RCOND = 1e-10
"""Singular values of the equilibrated Hessian below this fraction of the largest are zero."""

INNER_OPTIONS = {"ipopt.mu_init": 1e-6}
"""Inner solves start next to their solution: a small initial barrier keeps them there."""


@dataclass(frozen=True, eq=False)
class ProfileInterval:
    """Profile interval of one parameter.

    Attributes
    ----------
    index : int
    estimate : float
    lower, upper : float
        Ends of ``{v : p(v) - V_hat <= delta}`` (NaN where the search failed).
    lower_at_bound, upper_at_bound : bool
        The profile stayed below ``delta`` up to the parameter's bound, which is then the end.
    delta : float
        Calibrated threshold on ``p(v) - V_hat`` [cost units].
    unit : float
        Step unit ``sqrt(cov_ii)``, or ``sqrt(2 delta [H^-1]_ii) / z`` when ``delta`` is given
        and ``cov_ii`` is not finite [parameter units].
    values, costs : ndarray, shape (k,)
        Evaluated ``v`` (sorted, the estimate included) and ``p(v)`` (NaN where failed).
    converged : ndarray of bool, shape (k,)
    thetas : ndarray, shape (k, p)
        Minimizing full parameter vectors.
    failures : tuple of str
    better_optimum : bool
        Some ``p(v)`` fell below ``V_hat``: the estimate was not the minimum.
    """

    index: int
    estimate: float
    lower: float
    upper: float
    lower_at_bound: bool
    upper_at_bound: bool
    delta: float
    unit: float
    values: np.ndarray
    costs: np.ndarray
    converged: np.ndarray
    thetas: np.ndarray
    failures: tuple
    better_optimum: bool


class _InnerFailure(Exception):
    pass


class _Profile:
    """``p(v)`` of one parameter with warm starts and a record of every point."""

    def __init__(self, objective, theta_hat, lower, upper, index, options):
        self.f, self.theta, self.i = objective, theta_hat, index
        self.others = np.flatnonzero(np.arange(theta_hat.size) != index)
        self.lo, self.hi = lower[self.others], upper[self.others]
        self.options = {**getattr(objective, "ipopt_defaults", {}), **INNER_OPTIONS,
                        **(options or {})}
        scale = getattr(objective, "variable_scale", None)
        # A structural cost's variables differ by orders of magnitude (seconds, N m/rad):
        # IPOPT sees them scaled, as in the fit (bikeopt.estimation.multistart.run_start).
        self.scale = (np.ones(self.others.size) if scale is None
                      else np.asarray(scale, dtype=float)[self.others])
        self.points, self.failures, self.errors, self.cache = [], [], [], {}

    def _full(self, v, x):
        th = self.theta.copy()
        th[self.i], th[self.others] = v, x
        return th

    def _guarded(self, fn, v, shape):
        """``fn`` on the full vector; an exception becomes NaN (IPOPT then shortens its step,
        as for a diverged loop) and its message is kept for the failure record."""
        def call(x):
            try:
                return fn(self._full(v, x))
            except Exception as exc:  # recorded, never raised out of the profile
                self.errors.append(f"{type(exc).__name__}: {exc}")
                return np.full(shape, np.nan) if shape else float("nan")
        return call

    def _solve(self, v, x0):
        self.errors = []
        k = self.others
        if k.size == 0:
            val = float(self._guarded(self.f.value, v, ())(x0))
            return val, x0, bool(np.isfinite(val)), "; ".join(self.errors) or "non-finite cost"
        sc = self.scale
        value = self._guarded(self.f.value, v, ())
        grad = self._guarded(lambda th: np.asarray(self.f.gradient(th), dtype=float)[k], v,
                             (k.size,))
        hess = self._guarded(lambda th: np.asarray(self.f.hessian(th), dtype=float)[
            np.ix_(k, k)], v, (k.size, k.size))
        obj = Objective(k.size, lambda u: value(u * sc), lambda u: grad(u * sc) * sc,
                        lambda u: hess(u * sc) * np.outer(sc, sc), name="profile_cost")
        u, st = solve(obj, np.clip(x0, self.lo, self.hi) / sc, self.lo / sc, self.hi / sc,
                      self.options)
        x = u * sc
        ok = st["success"] and np.isfinite(st["f"])
        msg = st["return_status"] + "".join(f" ({e})" for e in dict.fromkeys(self.errors))
        return st["f"], x, ok, msg

    def __call__(self, v, x0):
        """``(p(v), minimizing others)``; raises :class:`_InnerFailure` after a failed retry."""
        if v in self.cache:  # brentq evaluates its bracket's ends again
            return self.cache[v]
        msgs = []
        for start in (x0, self.theta[self.others]):
            try:
                val, x, ok, msg = self._solve(v, start)
            except Exception as exc:  # a failed inner solve is recorded, never raised
                ok, msg = False, f"{type(exc).__name__}: {exc}"
            if ok:
                self.points.append((v, val, True, self._full(v, x)))
                self.cache[v] = (val, x)
                return val, x
            msgs.append(msg)
        self.points.append((v, np.nan, False, self._full(v, x0)))
        text = f"inner solve failed at v = {v:.6g}: {'; '.join(msgs)}"
        self.failures.append(text)
        raise _InnerFailure(text)


def _side(prof, direction, v_hat, delta, unit, step, max_steps, bound, xtol):
    """End of the interval on one side: ``(end, at_bound)``; NaN if the search failed."""
    t0 = prof.theta[prof.i]
    prev_v, prev_x = t0, prof.theta[prof.others]
    try:
        for k in range(1, max_steps + 1):
            v = t0 + direction * k * step * unit
            hit = direction * (v - bound) >= 0
            v = bound if hit else v
            val, x = prof(v, prev_x)
            if val - v_hat >= delta:
                warm = {"x": x}

                def g(u, warm=warm):
                    c, xx = prof(u, warm["x"])
                    warm["x"] = xx
                    return c - v_hat - delta

                a, b = sorted((prev_v, v))
                try:
                    return brentq(g, a, b, xtol=xtol), False
                except (ValueError, RuntimeError) as exc:  # no sign change on re-solving
                    prof.failures.append(f"root finding in [{a:.6g}, {b:.6g}]: {exc}")
                    return float("nan"), False
            if hit:
                return float(bound), True
            prev_v, prev_x = v, x
    except _InnerFailure:
        return float("nan"), False
    prof.failures.append(f"profile below delta after {max_steps} steps of {step} std "
                         f"({'up' if direction > 0 else 'down'})")
    return float("nan"), False


def _calibration(theta, lower, upper, index, cov, hessian, z, delta):
    """``(delta, unit, message)``; a message instead of raising when it cannot be formed."""
    bound = at_bounds(theta, lower, upper)
    bound[index] = False
    free = np.flatnonzero(~bound)
    H = np.asarray(hessian, dtype=float)[np.ix_(free, free)]
    hinv = _inverse_diagonal(H, list(free).index(index))
    cii = float(cov[index, index])
    if delta is None:
        if not (np.isfinite(cii) and cii > 0):
            return np.nan, np.nan, f"cov[{index},{index}] = {cii}: pass delta to profile it"
        if not (np.isfinite(hinv) and hinv > 0):
            return np.nan, np.nan, f"[H^-1]_ii = {hinv}: Hessian not positive definite"
        return z**2 * cii / (2.0 * hinv), np.sqrt(cii), None
    if np.isfinite(cii) and cii > 0:
        return float(delta), np.sqrt(cii), None
    if np.isfinite(hinv) and hinv > 0:
        return float(delta), np.sqrt(2.0 * delta * hinv) / z, None
    return float(delta), np.nan, "no step unit: neither cov_ii nor [H^-1]_ii is positive"


def _inverse_diagonal(H, k: int, rcond: float = SINGULAR_RCOND) -> float:
    """``[H^-1]_kk``; for a singular ``H`` (an exact trade-off), that of a generalized inverse
    ``G`` (:func:`~bikeopt.estimation.combinations.pseudo_covariance`): a parameter off the
    null space has ``p(v) - V_hat = (v - theta_k)^2 / (2 e_k' G e_k)`` for any ``G``."""
    d = np.sqrt(np.abs(np.diag(H)))
    d[d == 0] = 1.0
    Hs = H / np.outer(d, d)
    if not np.all(np.isfinite(Hs)):
        return float("nan")
    if np.linalg.cond(Hs) < 1.0 / rcond:
        return float(np.linalg.inv(H)[k, k])
    return float(pseudo_covariance(H, rcond)[0][k, k])


def _check(theta_hat, lower, upper, cov):
    theta = np.asarray(theta_hat, dtype=float)
    p = theta.size
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if lo.shape != (p,) or hi.shape != (p,) or np.any(lo > hi):
        raise BikeoptInputError("lower, upper", (lo.shape, hi.shape),
                                f"bound arrays of shape ({p},) with lower <= upper")
    if np.any(theta < lo) or np.any(theta > hi):
        raise BikeoptInputError("theta_hat", theta, "a point within the bounds")
    C = np.asarray(cov, dtype=float)
    if C.shape != (p, p):
        raise BikeoptInputError("cov", f"shape {C.shape}", f"a {p}x{p} covariance")
    return theta, lo, hi, C


def profile_interval(objective, theta_hat, lower, upper, index: int, cov, z: float = 1.959964,
                     hessian=None, delta: float | None = None, step: float = 0.5,
                     max_steps: int = 40, ipopt_options: dict | None = None
                     ) -> ProfileInterval:
    """Profile interval of parameter ``index`` (module docstring for the calibration).

    Parameters
    ----------
    objective : object
        ``value(theta) -> float``, ``gradient(theta) -> (p,)``, ``hessian(theta) -> (p, p)``
        over the full parameter vector (for instance a ``GrayBoxCost``).
    theta_hat : array_like, shape (p,)
        The estimate (a minimum of ``objective`` within the bounds).
    lower, upper : array_like, shape (p,)
        Bounds of every parameter.
    index : int
    cov : array_like, shape (p, p)
        Covariance whose Wald interval calibrates ``delta`` (white, thesis or sandwich).
    z : float
        Critical value (1.96 for 95 %; a fixed-b value from
        :meth:`bikeopt.estimation.robust.HACCovariance.critical_value` also fits).
    hessian : array_like, shape (p, p), optional
        Hessian of the objective at ``theta_hat`` (computed when not given).
    delta : float, optional
        Threshold on ``p(v) - V_hat`` instead of the calibration.
    step : float
        Bracketing step [units of ``sqrt(cov_ii)``].
    max_steps : int
        Steps per side before giving up (that end is then NaN).
    ipopt_options : dict, optional
        Overrides for the inner solves.

    Returns
    -------
    ProfileInterval
    """
    theta, lo, hi, C = _check(theta_hat, lower, upper, cov)
    if not 0 <= int(index) < theta.size:
        raise BikeoptInputError("index", index, f"a parameter index in [0, {theta.size})")
    if not (step > 0 and max_steps >= 1):
        raise BikeoptInputError("step, max_steps", (step, max_steps), "step > 0, max_steps >= 1")
    i = int(index)
    H = objective.hessian(theta) if hessian is None else hessian
    d, unit, msg = _calibration(theta, lo, hi, i, C, H, z, delta)
    v_hat = float(objective.value(theta))
    prof = _Profile(objective, theta, lo, hi, i, ipopt_options)
    prof.points.append((theta[i], v_hat, True, theta.copy()))
    prof.cache[float(theta[i])] = (v_hat, theta[prof.others])
    ends = [(np.nan, False), (np.nan, False)]
    if msg is not None:
        prof.failures.append(msg)
    else:
        xtol = 1e-10 * unit
        ends = [_side(prof, s, v_hat, d, unit, step, max_steps, b, xtol)
                for s, b in ((-1, lo[i]), (1, hi[i]))]
    pts = sorted(prof.points, key=lambda q: q[0])
    costs = np.array([q[1] for q in pts])
    tol = 1e-12 * max(1.0, abs(v_hat))
    return ProfileInterval(index=i, estimate=float(theta[i]), lower=float(ends[0][0]),
                           upper=float(ends[1][0]), lower_at_bound=ends[0][1],
                           upper_at_bound=ends[1][1], delta=float(d), unit=float(unit),
                           values=np.array([q[0] for q in pts]), costs=costs,
                           converged=np.array([q[2] for q in pts]),
                           thetas=np.array([q[3] for q in pts]), failures=tuple(prof.failures),
                           better_optimum=bool(np.nanmin(costs) < v_hat - tol))


def profile_intervals(objective, theta_hat, lower, upper, cov, indices=None, **kwargs
                      ) -> tuple[ProfileInterval, ...]:
    """:func:`profile_interval` for several parameters (all by default), in order.

    Inner-solve failures are recorded in each result; only bad input raises (checked before
    any solve). The Hessian at ``theta_hat`` is computed once and shared.

    Parameters
    ----------
    objective : object
        ``value``, ``gradient`` and ``hessian`` of the full parameter vector (for instance a
        ``GrayBoxCost``).
    theta_hat : array_like, shape (p,)
        The estimate (a minimum of ``objective`` within the bounds).
    lower, upper : array_like, shape (p,)
        Bounds of every parameter.
    cov : array_like, shape (p, p)
        Covariance whose Wald intervals calibrate the thresholds.
    indices : sequence of int, optional
        Parameters to profile (default: all, in order).
    **kwargs
        The other options of :func:`profile_interval` (``z``, ``hessian``, ``delta``,
        ``step``, ``max_steps``, ``ipopt_options``).

    Returns
    -------
    tuple of ProfileInterval
        One per index, in the order of ``indices``.
    """
    theta, lo, hi, C = _check(theta_hat, lower, upper, cov)
    idx = range(theta.size) if indices is None else [int(i) for i in indices]
    if "hessian" not in kwargs or kwargs["hessian"] is None:
        kwargs["hessian"] = objective.hessian(theta)
    return tuple(profile_interval(objective, theta, lo, hi, i, C, **kwargs) for i in idx)


def profile_values(objective, theta_hat, lower, upper, index: int, values,
                   ipopt_options=None) -> tuple[np.ndarray, np.ndarray]:
    """``p(v)`` at given values of one parameter, the others re-optimised.

    The values are swept outward from the estimate on each side, each solve warm-started at
    the previous point's minimiser (a profile likelihood's curve, for plots).

    Parameters
    ----------
    objective : object
        ``value``, ``gradient`` and ``hessian`` of the full parameter vector.
    theta_hat : array_like, shape (p,)
        The estimate.
    lower, upper : array_like, shape (p,)
        Bounds of every parameter.
    index : int
        The profiled parameter.
    values : array_like, shape (k,)
        Where to evaluate, within its bounds.
    ipopt_options : dict, optional

    Returns
    -------
    values : ndarray, shape (k,)
        Sorted.
    costs : ndarray, shape (k,)
        ``p(v)``; NaN where the inner solve failed twice.
    """
    theta, lo, hi = (np.asarray(a, dtype=float) for a in (theta_hat, lower, upper))
    values = np.sort(np.asarray(values, dtype=float))
    prof = _Profile(objective, theta, lo, hi, int(index), ipopt_options)
    costs = np.full(values.size, np.nan)
    centre = theta[int(index)]
    for mask, outward in ((values >= centre, 1), (values < centre, -1)):
        order = np.flatnonzero(mask)[::outward]
        x = theta[prof.others]
        for j in order:
            try:
                costs[j], x = prof(float(values[j]), x)
            except _InnerFailure:
                x = theta[prof.others]
    return values, costs
