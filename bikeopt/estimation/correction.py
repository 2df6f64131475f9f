"""Bias correction by indirect inference: invert the estimator's noise-free map.

An estimator is biased when, even on data without noise, it does not return the gains that made
the data: the torque-effort term of eq. 3.12 pulls the gains toward small steer torques (-100 to
+52 % on exact data, docs/estimators.md), and the non-parametric step (3.08 s IRFs, 10 Hz
low-pass) distorts the targets (0.1-5 %). Both are deterministic functions of the gains. Let
``g(theta)`` be the estimate the fit would return on the pipeline replayed without noise from
gains ``theta`` (:class:`bikeopt.estimation.replay.Replay`). The corrected estimate solves
``g(theta*) = theta_hat`` by the iteration ``theta_{k+1} = theta_k + D^-1 (theta_hat -
g(theta_k))``, ``theta_0 = theta_hat``, ``D = dg/dtheta`` at every iterate (with ``D = I`` one
step is the classical bootstrap bias correction; iterating inverts the bias map when the bias
depends on the gains). A gain whose step leaves its bound is held there and its equation dropped
(an active set), so that the other gains still solve theirs. Near the solution ``theta_hat -
theta* ~ D (theta - theta*)``, so the corrected covariance is ``D^-1 C D^-T`` (``C`` the
estimate's). Each ``g`` is a few exact Newton steps from ``theta_hat`` on the replayed cost
(:meth:`Replay.newton`); ``D`` comes from the implicit function theorem.

A gain the estimator puts at a bound is not thereby known: the effort term pushes the roll gain
of VDROP at 2.8 m/s to its -250 bound from a rider whose gain is -226. For such a gain the
statistic matched is the cost's gradient at the bound (the data's pull beyond it) instead of the
estimate, which identifies the gain as long as the gradient moves with it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bikeopt.errors import BikeoptInputError

NORMAL_95 = 1.959963984540054
"""Two-sided 95 % normal quantile: the largest mismatch, in standard deviations, of the
statistic of a gain held at a bound for the correction still to count."""


@dataclass(frozen=True)
class BiasCorrection:
    """A corrected estimate.

    Attributes
    ----------
    names : tuple of str
    estimate : ndarray, shape (p,)
        ``theta*`` (clipped to the bounds).
    bias : ndarray, shape (p,)
        ``g(theta*) - theta*``: the estimator's bias at the corrected gains (for a gain at a
        bound, the bound minus the corrected gain).
    jacobian : ndarray, shape (p, p)
        ``D = ds/dtheta`` at ``theta*`` (rows of bound gains: their gradient).
    cov : ndarray, shape (p, p)
        ``D^-1 C_s D^-T``, ``C_s`` the statistic's covariance.
    iterations : int
    converged : bool
        The last step moved every gain by less than the tolerance, the gains held at a bound
        (``pinned``) excluded from the equations it solved.
    pinned : tuple of str
        Gains whose corrected value is held at a bound because the iteration pushed them
        beyond it; their statistic is not matched (the data want them outside the bounds).
    history : tuple of tuple
        ``theta_k`` of every iteration.
    failures : tuple of str
        Refits that did not converge (their point was skipped).
    """

    names: tuple
    estimate: np.ndarray
    bias: np.ndarray
    jacobian: np.ndarray
    cov: np.ndarray
    iterations: int
    converged: bool
    history: tuple = ()
    failures: tuple = field(default=())
    pinned: tuple = ()

    def to_dict(self) -> dict:
        """JSON-ready summary by gain."""
        return {"method": "indirect inference (noise-free replay of the pipeline)",
                "estimate": dict(zip(self.names, map(float, self.estimate), strict=True)),
                "bias": dict(zip(self.names, map(float, self.bias), strict=True)),
                "iterations": self.iterations, "converged": self.converged,
                "applied": self.converged, "failures": list(self.failures),
                "pinned": list(self.pinned)}


def correct(replay, theta_hat, lower, upper, at_bound=None, hessian=None, gradient=None,
            cov_free=None, iterations: int = 12, rtol: float = 1e-4) -> BiasCorrection:
    """Correct ``theta_hat`` for the bias of the estimator ``replay`` replays.

    The statistic matched is ``s = (theta_F, lambda_B)``: the free gains' estimates and, for the
    gains ``B`` at a bound, the cost's gradient there (the pull of the data beyond the bound).
    A gain at its bound carries no estimate, but its gradient moves smoothly with the gains
    that made the data, so the corrected gain can leave the bound (where a bound hid the bias).
    The iteration is ``theta_{k+1} = theta_k + D^-1 (s_hat - s(theta_k))`` with ``D = ds/dtheta``
    from the implicit function theorem at every iterate; a step into an unstable loop is halved.

    Parameters
    ----------
    replay : Replay
        The fit's pipeline.
    theta_hat : array_like, shape (p,)
        The estimate.
    lower, upper : array_like, shape (p,)
        Bounds of the gains (the corrected estimate stays inside).
    at_bound : array_like of bool, shape (p,), optional
        Gains at a bound.
    hessian : ndarray, shape (p, p), optional
        Exact Hessian of the fitted ``V_N`` at ``theta_hat``; needed with ``cov_free``.
    gradient : ndarray, shape (p,), optional
        Gradient of the fitted ``V_N`` at ``theta_hat`` (the ``lambda_B`` of the data); without
        it the gains at a bound keep their estimate.
    cov_free : ndarray, shape (p, p), optional
        ``H^-1 Var(grad V_N) H^-1`` with every gain free (the interval method's); the
        corrected covariance is ``D^-1 A Var(grad V_N) A' D^-T`` with ``A = ds/d(grad V_N)``.
    iterations : int
        Steps at most.
    rtol : float
        Stop when a step moves every gain by less than ``rtol * max(|theta|, 1)``.

    Returns
    -------
    BiasCorrection
    """
    theta_hat = np.asarray(theta_hat, dtype=float)
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if iterations < 1:
        raise BikeoptInputError("iterations", iterations, "at least 1")
    p = theta_hat.size
    bound = np.zeros(p, bool) if at_bound is None else np.asarray(at_bound, dtype=bool)
    matched = bound & (gradient is not None)  # bound gains whose gradient is matched
    kept = bound & ~matched
    failures = []

    def statistic(theta):
        """``(s(theta), replayed cost, image)``: the replay's estimate with its bound gains'
        gradient in their place; Nones (and the reason in ``failures``) when it fails."""
        at = np.round(theta, 6).tolist()
        try:
            # An unstable trial loop overflows; that is reported below, not warned about.
            with np.errstate(all="ignore"):
                records = replay.records(theta)
                if not all(np.all(np.isfinite(v)) for rec in records for v in rec.values()):
                    failures.append(f"the loop diverges at {at}")
                    return None, None, None
                x, cost = replay.newton(records, theta_hat, bound, bounded=False)
        except (BikeoptInputError, np.linalg.LinAlgError, FloatingPointError) as exc:
            failures.append(f"replay at {at}: {type(exc).__name__}: {exc}")
            return None, None, None
        if x is None:
            failures.append(f"replay at {at} did not converge")
            return None, cost, None
        return np.where(matched, cost.gradient(x), x), cost, x

    s_hat = np.where(matched, gradient if gradient is not None else 0.0, theta_hat)
    scale = np.maximum(np.abs(theta_hat), 1.0)
    theta, history, converged = theta_hat.copy(), [tuple(theta_hat)], False
    s, cost, image = statistic(theta)
    pinned = np.zeros(p, bool)
    for _ in range(iterations if s is not None else 0):
        # Newton's D at every iterate (a chord on the first one converged only linearly where
        # the effort bias changes with the gains; Broyden's secant updates were thrown off by
        # small steps). D leaves out the FIR step's own part, so steering fits, where that part
        # is large, converge linearly (about 10 steps).
        D = _jacobian(cost, image, theta, bound)
        delta, pinned = _active_step(D, s_hat - s, theta, lower, upper, matched, kept)
        for _ in range(6):
            new = np.where(kept, theta_hat, np.clip(theta + delta, lower, upper))
            trial = statistic(new)
            if trial[0] is not None:
                break
            delta = delta / 2.0  # a step into an unstable loop is shortened
        else:
            break
        moved = np.max(np.abs(new - theta) / scale)
        theta, (s, cost, image) = new, trial
        history.append(tuple(theta))
        if moved < rtol:
            converged = True
            break
    bias = (image - theta) if image is not None else np.full(p, np.nan)
    D = _jacobian(cost, image, theta, bound) if image is not None else np.full((p, p), np.nan)
    cov_star = np.full((p, p), np.nan)
    use = ~kept & np.all(np.isfinite(D), axis=1)
    names = tuple(replay.problem.rider.free_gains)
    C = None
    if cov_free is not None and hessian is not None and np.all(np.isfinite(cov_free)):
        H = np.asarray(hessian, dtype=float)
        V = H @ np.asarray(cov_free, dtype=float) @ H  # Var(grad V_N)
        A = _statistic_map(H, bound, matched)
        C = A @ V @ A.T
    if converged and pinned.any():
        # A gain held at a bound is a correction only if the data are consistent with it
        # there: its statistic's mismatch within the noise. Otherwise no gains inside the
        # bounds reproduce the estimate (a structure that cannot, e.g. Table D.1's).
        off = np.abs(s_hat - s) / np.sqrt(np.diag(C)) if C is not None else np.full(p, np.inf)
        wrong = [i for i in np.flatnonzero(pinned) if not off[i] <= NORMAL_95]
        if wrong:
            converged = False
            failures += [f"{names[i]} held at its bound, where its statistic is {off[i]:.3g} "
                         f"standard deviations from the data's" for i in wrong]
    if C is not None and use.any():
        idx = np.ix_(use, use)
        try:
            Di = np.linalg.inv(D[idx])
            cov_star[idx] = Di @ C[idx] @ Di.T
        except np.linalg.LinAlgError:
            failures.append("ds/dtheta is singular: no corrected covariance")
    return BiasCorrection(names=names, estimate=theta,
                          bias=bias, jacobian=D, cov=cov_star, iterations=len(history) - 1,
                          converged=converged, history=tuple(history),
                          failures=tuple(failures),
                          pinned=tuple(n for n, q in zip(names, pinned, strict=True) if q))


def _active_step(D, r, theta, lower, upper, matched, kept):
    """Newton step ``D^-1 r`` with the gains at a bound that it pushes outward held there.

    Returns ``(delta, pinned)``. A held gain's equation is dropped and the others are solved
    without it; otherwise a clipped gain's zero step would look like convergence while the
    other gains' steps still assumed it moved.
    """
    pinned = np.zeros(theta.size, bool)
    for _ in range(theta.size):
        delta = _step_matrix(D, matched, kept | pinned) @ r
        out = ~kept & ~pinned & (((theta <= lower) & (delta < 0)) | ((theta >= upper)
                                                                     & (delta > 0)))
        if not out.any():
            return delta, pinned
        pinned |= out
    return delta, pinned


def _step_matrix(D, matched, kept) -> np.ndarray:
    """``D^-1`` over the gains that move (the kept ones get no step)."""
    p = D.shape[0]
    move = ~kept
    step = np.zeros((p, p))
    if not move.any():
        return step
    sub = D[np.ix_(move, move)]
    if not np.all(np.isfinite(sub)) or np.linalg.cond(sub) > 1e12:
        # No usable derivative: the plain fixed point for the free gains, none for the others.
        step[np.ix_(move & ~matched, move & ~matched)] = np.eye(int(np.sum(move & ~matched)))
        return step
    step[np.ix_(move, move)] = np.linalg.inv(sub)
    return step


def _statistic_map(H, bound, matched) -> np.ndarray:
    """``A = ds/d(grad V_N)`` to first order: ``theta_F ~ -H_FF^-1 g_F`` and
    ``lambda_B ~ g_B - H_BF H_FF^-1 g_F`` (``g`` the gradient at the true gains)."""
    p = H.shape[0]
    F = ~bound
    A = np.zeros((p, p))
    if F.any():
        HFi = np.linalg.inv(H[np.ix_(F, F)])
        A[np.ix_(F, F)] = -HFi
        if matched.any():
            A[np.ix_(matched, F)] = -H[np.ix_(matched, F)] @ HFi
    A[matched, matched] = 1.0
    return A


def _jacobian(cost, phi, theta, bound=None) -> np.ndarray:
    """``ds/dtheta`` by the implicit function theorem, the targets taken as model outputs.

    ``g(theta) = argmin_phi V(phi; t(theta))`` over the free gains ``F`` (the bound ones ``B``
    held) with fit terms ``w (yhat(phi) - t)^2 / s^2``; ``X = (2/N) sum_c (w_c / s_c^2)
    J_c(phi)' dt_c/dtheta`` and ``dt/dtheta = J(theta)`` (the model's own outputs), so
    ``dg_F/dtheta = H_FF^-1 X_F`` and the bound gains' gradient moves by
    ``dlambda_B/dtheta = H_BF dg_F/dtheta - X_B``. The non-parametric step's own distortion of
    the targets is left out of the derivative (it moves the targets by a few percent; its
    derivative changes ``D`` by as much).
    """
    H = cost.hessian(phi)
    p = H.shape[0]
    B = np.zeros(p, bool) if bound is None else np.asarray(bound, dtype=bool)
    F = ~B
    fit_terms = [k for k, t in enumerate(cost.terms) if t.kind == "fit"]
    cross = np.zeros_like(H)
    K_phi, K_theta = cost.full_gains(phi), cost.full_gains(theta)
    cols = [cost._col[k] for k in fit_terms]
    for i, out_phi in enumerate(cost.outputs(phi)):
        out_theta = cost.loop.run(cost._inputs[i], K_theta)
        J_phi = cost.loop.gain_sensitivities(out_phi, K_phi, cols)[:, :, cost._idx]
        J_theta = cost.loop.gain_sensitivities(out_theta, K_theta, cols)[:, :, cost._idx]
        for n, k in enumerate(fit_terms):
            t = cost.terms[k]
            cross += (2.0 * t.weight / t.scale**2 / cost.n_samples
                      * J_phi[:, n, :].T @ J_theta[:, n, :])
    D = np.zeros((p, p))
    if F.any():
        D[F] = np.linalg.solve(H[np.ix_(F, F)], cross[F])
    if B.any():
        D[B] = H[np.ix_(B, F)] @ D[F] - cross[B]
    return D
