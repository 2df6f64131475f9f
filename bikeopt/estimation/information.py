"""Information matrices of a gray-box estimator from the exact output Jacobian (issue 15, 3).

The estimator is the problem's own: ``theta_hat = argmin V_N``, ``V_N = 1/N sum_t sum_c
q_c r_ct^2`` over the *fitted* channels ``c`` (cost terms of kind ``fit`` with a weight > 0),
``q_c = w_c / s_c^2``, ``r_ct = yhat_ct(theta) - y_ct``. Effort terms are penalties, not data:
they carry no information about the rider and are left out (they would add curvature that
makes every gain look determined).

Noise model. The targets are ``y_ct = yhat_ct(theta_0) + e_ct``. To first order the estimate's
error is ``theta_hat - theta_0 = -H^-1 grad V_N``, with the expected (Gauss-Newton) Hessian
``H = 2/N sum_c q_c J_c' J_c`` (``J_c = d yhat_c / d theta``, shape (N, p)) and the score
``grad V_N = 1/N sum_t g_t``, ``g_t = 2 sum_c q_c e_ct J_ct``. Its covariance is
``C = H^-1 (Omega / N) H^-1`` with ``Omega`` the long-run covariance of ``g_t``, so the
*effective information* of the estimator is

``I = C^-1 = N H Omega^+ H``

(``^+`` the pseudo-inverse: a direction the outputs do not depend on is a null direction of
``H`` and ``Omega`` alike and stays one of ``I``). Two forms of ``Omega``:

- ``white``: ``e_ct`` independent over samples and channels with variance ``sigma_c^2``;
  ``Omega = 4/N sum_c q_c^2 sigma_c^2 J_c' J_c``. When the weights match the noise
  (``q_c`` proportional to ``1 / sigma_c^2``) ``I`` is the Fisher information
  ``F = sum_c J_c' J_c / sigma_c^2`` of Gaussian noise; otherwise ``I <= F`` and ``F^-1`` is the
  Cramer-Rao bound an estimator reweighted to the noise would reach. Both are returned.
- ``hac``: ``Omega`` the kernel estimate of :func:`bikeopt.estimation.longrun
  .long_run_covariance` (QS kernel, Andrews bandwidth by default) of the scores of a noise
  realization: the data's residuals at ``theta``, or a simulated one (:func:`remnant_noise`,
  the loop's response to a white remnant). Closed-loop noise is coloured over hundreds of
  samples (docs/uncertainty.md); the white form then counts every sample as independent and
  overstates the information by the factor ``N / N_eff``, which this form does not. The scores
  are centred on their mean (``grad V_N``, zero at an interior optimum) so that at a point that
  is not the optimum the systematic misfit does not count as noise. No ``m / (m - p)``
  correction is applied (an expectation at a given point, not an estimate after a fit; it would
  change ``I`` by ``p / m``, 3e-4 for 7 gains on one 60 s run).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.cost import GrayBoxCost
from bikeopt.estimation.longrun import (
    RULES,
    as_runs,
    check_kernel,
    long_run_covariance,
    select_bandwidth,
)


@dataclass(frozen=True, eq=False)
class Sensitivities:
    """Residuals and exact output Jacobians of the fitted channels at one parameter point.

    Attributes
    ----------
    names : tuple of str
        Free gains, the columns of the Jacobians.
    channels : tuple of str
        Fitted channels (one per fit term of weight > 0, in the cost's order).
    q : ndarray, shape (c,)
        ``w_c / s_c^2`` [1 / channel unit^2].
    residuals : tuple of ndarray, shape (c, N_i)
        ``yhat - y`` per run [channel units].
    jacobians : tuple of ndarray, shape (c, N_i, p)
        ``d yhat / d theta`` per run [channel units per gain unit].
    theta : ndarray, shape (p,)
        The point.
    """

    names: tuple
    channels: tuple
    q: np.ndarray
    residuals: tuple
    jacobians: tuple
    theta: np.ndarray

    @property
    def n_samples(self) -> int:
        """``N``: samples over all runs (per channel)."""
        return sum(r.shape[1] for r in self.residuals)

    def gram(self) -> np.ndarray:
        """``sum_c q_c J_c' J_c``, shape (p, p) (``N H / 2``)."""
        p = len(self.names)
        out = np.zeros((p, p))
        for J in self.jacobians:
            for k, qc in enumerate(self.q):
                out += qc * J[k].T @ J[k]
        return 0.5 * (out + out.T)


def sensitivities(cost: GrayBoxCost, theta) -> Sensitivities:
    """Residuals and exact Jacobians of ``cost``'s fitted channels at ``theta``.

    From :meth:`GrayBoxCost.jacobian` (one loop run per free gain), unweighted per channel.

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like, shape (p,)
        Free gains, in ``cost.free`` order.

    Returns
    -------
    Sensitivities
    """
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (len(cost.free),) or not np.all(np.isfinite(theta)):
        raise BikeoptInputError("theta", theta, f"{len(cost.free)} finite values for "
                                f"{', '.join(cost.free)}")
    fitted = [k for k, t in enumerate(cost.terms) if t.kind == "fit" and t.weight > 0]
    if not np.isfinite(cost.value(theta)):
        raise BikeoptInputError("theta", dict(zip(cost.free, theta.tolist(), strict=True)),
                                "gains at which the closed loop stays bounded (it diverges)")
    e, J = cost.jacobian(theta)
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(J))):
        raise BikeoptInputError("theta", dict(zip(cost.free, theta.tolist(), strict=True)),
                                "gains at which the closed loop stays bounded")
    n_terms = len(cost.terms)
    res, jac, start = [], [], 0
    for run in cost.runs:
        n = run.w.size
        ek = e[start:start + n_terms * n].reshape(n_terms, n)
        Jk = J[start:start + n_terms * n].reshape(n_terms, n, -1)
        # cost.jacobian scales each term by sqrt(w) / s; undo it for the fitted ones.
        f = np.array([np.sqrt(cost.terms[k].weight) / cost.terms[k].scale for k in fitted])
        res.append(ek[fitted] / f[:, None])
        jac.append(Jk[fitted] / f[:, None, None])
        start += n_terms * n
    q = np.array([cost.terms[k].weight / cost.terms[k].scale**2 for k in fitted])
    return Sensitivities(names=tuple(cost.free),
                         channels=tuple(cost.terms[k].channel for k in fitted), q=q,
                         residuals=tuple(res), jacobians=tuple(jac), theta=theta)


def residual_std(sens: Sensitivities) -> dict:
    """Root mean square residual per fitted channel [channel units].

    The default noise level of the white form: at the estimate it is the noise standard
    deviation; at another point (published values, before fitting) it also contains the misfit
    and overstates the noise.

    Parameters
    ----------
    sens : Sensitivities

    Returns
    -------
    dict of str -> float
    """
    sq = sum(np.sum(r * r, axis=1) for r in sens.residuals)
    return dict(zip(sens.channels, map(float, np.sqrt(sq / sens.n_samples)), strict=True))


def _check_sigma(sens: Sensitivities, sigma) -> np.ndarray:
    if isinstance(sigma, (int, float)) and not isinstance(sigma, bool):
        sigma = {c: float(sigma) for c in sens.channels}
    if not isinstance(sigma, dict) or sorted(sigma) != sorted(sens.channels):
        raise BikeoptInputError("noise std", sigma, f"a standard deviation for each fitted "
                                f"channel {list(sens.channels)} (or one for all)")
    out = np.array([float(sigma[c]) for c in sens.channels])
    if not np.all(np.isfinite(out) & (out > 0)):
        raise BikeoptInputError("noise std", sigma, "finite standard deviations > 0 "
                                "[channel units]")
    return out


def effective_information(H: np.ndarray, omega: np.ndarray, n: int) -> np.ndarray:
    """``N H Omega^+ H``: the inverse of the sandwich ``H^-1 (Omega / N) H^-1``.

    Parameters
    ----------
    H : ndarray, shape (p, p)
        Expected Hessian of ``V_N``.
    omega : ndarray, shape (p, p)
        Long-run covariance of the per-sample scores.
    n : int
        ``N``.

    Returns
    -------
    ndarray, shape (p, p)
    """
    # Scale to unit diagonal first: gains of very different units would otherwise make the
    # pseudo-inverse's cut-off drop real directions.
    d = np.sqrt(np.abs(np.diag(omega)))
    d[d == 0] = 1.0
    om = omega / np.outer(d, d)
    Hs = H / d[:, None]
    out = n * Hs.T @ np.linalg.pinv(om, rcond=1e-13, hermitian=True) @ Hs
    return 0.5 * (out + out.T)


def white_information(sens: Sensitivities, sigma) -> tuple[np.ndarray, np.ndarray]:
    """Effective and Fisher information under white noise (module docstring).

    Parameters
    ----------
    sens : Sensitivities
    sigma : float or dict of str -> float
        Noise standard deviation per fitted channel [channel units] (one number: all).

    Returns
    -------
    information : ndarray, shape (p, p)
        ``N H Omega^+ H`` of the problem's weighted estimator [1 / gain units^2].
    fisher : ndarray, shape (p, p)
        ``sum_c J_c' J_c / sigma_c^2``.
    """
    s = _check_sigma(sens, sigma)
    p = len(sens.names)
    H, om, F = np.zeros((p, p)), np.zeros((p, p)), np.zeros((p, p))
    for J in sens.jacobians:
        for k, qc in enumerate(sens.q):
            G = J[k].T @ J[k]
            H += qc * G
            om += qc**2 * s[k] ** 2 * G
            F += G / s[k] ** 2
    n = sens.n_samples
    H, om = 2.0 * H / n, 4.0 * om / n
    return effective_information(H, om, n), 0.5 * (F + F.T)


@dataclass(frozen=True)
class HACInformation:
    """The HAC form's effective information and how its long-run covariance was formed.

    Attributes
    ----------
    information : ndarray, shape (p, p)
    bandwidth : float
        [samples].
    kernel : str
    rule : str
        ``andrews``, ``newey-west`` or ``given``.
    n_effective : float
        ``N p / tr(Omega_0^+ Omega)`` (docs/uncertainty.md): samples the information is worth.
    """

    information: np.ndarray
    bandwidth: float
    kernel: str
    rule: str
    n_effective: float


def hac_information(sens: Sensitivities, noise=None, kernel: str = "qs",
                    bandwidth="andrews") -> HACInformation:
    """Effective information from the long-run covariance of a noise realization's scores.

    Parameters
    ----------
    sens : Sensitivities
    noise : sequence of ndarray, shape (c, N_i), optional
        Output noise per run and fitted channel [channel units]; default the residuals at the
        point (``-residuals``; the sign does not matter).
    kernel : {"bartlett", "parzen", "qs"}
    bandwidth : {"andrews", "newey-west"} or float
        Rule or ``S >= 0`` [samples].

    Returns
    -------
    HACInformation
    """
    check_kernel(kernel)
    noise = sens.residuals if noise is None else tuple(np.asarray(e, dtype=float)
                                                       for e in noise)
    shapes = [r.shape for r in sens.residuals]
    if len(noise) != len(shapes) or any(e.shape != s for e, s in zip(noise, shapes, strict=False)):
        raise BikeoptInputError("noise", [getattr(e, "shape", None) for e in noise],
                                f"one array per run of shapes {shapes} (channels "
                                f"{list(sens.channels)} x samples)")
    scores = [2.0 * np.einsum("c,cn,cnp->np", sens.q, e, J)
              for e, J in zip(noise, sens.jacobians, strict=True)]
    mean = np.vstack(scores).mean(axis=0)
    scores = as_runs([g - mean for g in scores], "noise scores")
    if isinstance(bandwidth, str):
        if bandwidth not in RULES:
            raise BikeoptInputError("bandwidth", bandwidth, f"one of {RULES} or a number >= 0")
        S, rule = select_bandwidth(scores, kernel, bandwidth), bandwidth
    else:
        S, rule = float(bandwidth), "given"
    omega = long_run_covariance(scores, kernel, S)
    om0 = long_run_covariance(scores, kernel, 0.0)
    n = sens.n_samples
    H = 2.0 * sens.gram() / n
    p = len(sens.names)
    n_eff = float(n * p / np.trace(np.linalg.pinv(om0, hermitian=True) @ omega))
    return HACInformation(information=effective_information(H, omega, n), bandwidth=float(S),
                          kernel=kernel, rule=rule, n_effective=n_eff)


def remnant_noise(cost: GrayBoxCost, theta, remnant_std: float, seed: int = 0,
                  sensor_std=None) -> list[np.ndarray]:
    """A closed-loop noise realization: the fitted outputs' response to a white remnant.

    The remnant (added to the neural command, as the synthetic generator does) enters through
    the loop, so its output response is coloured like the real residuals; white sensor noise
    may be added per channel.

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like, shape (p,)
        Free gains of the loop that filters the remnant.
    remnant_std : float
        [N m] per 5 ms step.
    seed : int
    sensor_std : dict of str -> float, optional
        White noise per fitted channel [channel units].

    Returns
    -------
    list of ndarray, shape (c, N_i)
        One array per run, rows in the fitted channels' order.
    """
    if not (np.isfinite(remnant_std) and remnant_std >= 0):
        raise BikeoptInputError("remnant_std", remnant_std, "a standard deviation >= 0 [N m]")
    K = cost.full_gains(np.asarray(theta, dtype=float))
    fitted = [t.channel for t in cost.terms if t.kind == "fit" and t.weight > 0]
    sensor = dict(sensor_std or {})
    rng = np.random.default_rng(seed)
    out = []
    for run in cost.runs:
        n = run.w.size
        sim = cost.loop.simulate(np.zeros(n), K, remnant=remnant_std * rng.standard_normal(n))
        e = np.array([sim[c] for c in fitted])
        for k, c in enumerate(fitted):
            if sensor.get(c, 0.0) > 0:
                e[k] += sensor[c] * rng.standard_normal(n)
        out.append(e)
    return out
