"""The gray-box cost of thesis eq. 3.12 / 4.1 with its exact gradient and Hessian.

``V_N(theta) = 1/N sum_runs sum_k sum_terms weight (yhat - y)^2 / scale^2`` for fit terms and
``weight yhat^2 / scale^2`` for an effort term (the simulated signal itself, no target), ``N``
the number of samples over all runs. Every run is simulated from rest with its own disturbance.

Derivatives, all exact:

- gradient: one adjoint (transposed-loop) pass per run, whatever the number of gains;
- Hessian: ``sum_k J_i' diag(c_k) J_j`` plus the second-order term from that same adjoint
  pass, with the output sensitivities ``J_i`` from one loop run per gain (a gain enters where
  the remnant does, so its sensitivity is the loop's response to an injection,
  :meth:`bikeopt.loop.closedloop.ClosedLoop.cost_hessian`).

A term may be prewhitened (:mod:`bikeopt.estimation.prewhiten`): its scaled residual passes
through a fixed FIR filter ``A`` of its run before it is squared, ``(A r)' (A r)``. The
output gradient is then ``A' A r`` (the filter's adjoint, a time-reversed pass) and the
Gauss-Newton part of the Hessian ``(A J)' (A J)``, no longer diagonal in time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.terms import CostTerm, effort_term, fit_term, without_effort
from bikeopt.loop.closedloop import ClosedLoop

__all__ = ["DIVERGED", "CostTerm", "FitRun", "GrayBoxCost", "effort_term", "fit_term",
           "without_effort"]

DIVERGED = 1e6
"""Outputs larger than this (rad, N m) mean the trial gains destabilised the loop."""


@dataclass(frozen=True, eq=False)
class FitRun:
    """The data of one run for the fit, on the loop's time grid.

    Attributes
    ----------
    run_id : str
    w : ndarray, shape (N,)
        Measured disturbance [N or N m].
    targets : dict of str -> ndarray, shape (N,)
        Non-parametric (or measured) outputs to fit, by channel.
    """

    run_id: str
    w: np.ndarray
    targets: dict


class GrayBoxCost:
    """``V_N`` over several runs as a function of the free gains.

    Parameters
    ----------
    loop : ClosedLoop
        The loop whose outputs are fitted.
    runs : sequence of FitRun
        The data; each run is simulated from rest with its own disturbance.
    terms : sequence of CostTerm
        The terms of ``V_N``; each channel must be an output of ``loop``.
    free : sequence of str
        Names of the free gains (the decision variables, in this order); the others keep the
        rider model's fixed values.
    """

    held: tuple = ()
    """Parameters held within a range (a structural cost's; none for gains)."""

    def __init__(self, loop: ClosedLoop, runs, terms, free):
        self.loop, self.runs, self.terms = loop, tuple(runs), tuple(terms)
        self.free = tuple(free)
        names = loop.output_names
        for t in self.terms:
            if t.channel not in names:
                raise BikeoptInputError("cost channel", t.channel, f"one of {names[:7]}")
            for r in self.runs:
                if t.kind == "fit" and t.channel not in r.targets:
                    raise BikeoptInputError(f"targets of run {r.run_id}", sorted(r.targets),
                                            f"a target for {t.channel}")
        self._col = [names.index(t.channel) for t in self.terms]
        self._idx = [loop.rider.gain_names.index(g) for g in self.free]
        self.n_samples = sum(r.w.size for r in self.runs)
        self._inputs = [loop.inputs(r.w) for r in self.runs]
        self.evaluations = {"value": 0, "gradient": 0, "hessian": 0}
        self.filters: dict = {}
        """Run id -> per term, the FIR prewhitening filter of its residual or None
        (:mod:`bikeopt.estimation.prewhiten`); empty: plain output error."""
        self._last = None
        self._last_gradient = None
        self._last_adjoint = None

    def full_gains(self, theta) -> np.ndarray:
        """All gains of the model with the free ones set to ``theta``.

        The rider model's fixed gains keep their values; a gain the rider leaves free but
        :attr:`free` does not list is 0.

        Parameters
        ----------
        theta : array_like, shape (p,)
            Free gains, in the order of :attr:`free` (units of
            :data:`bikeopt.model.ridermodel.GAIN_UNITS`).

        Returns
        -------
        ndarray, shape (n_gains,)
            In the canonical order of the rider model's ``gain_names``.
        """
        K = self.loop.rider.gain_vector({g: 0.0 for g in self.loop.rider.free_gains})
        K[self._idx] = theta
        return K

    def with_runs(self, runs, terms=None) -> GrayBoxCost:
        """The same cost on other runs (and terms).

        Parameters
        ----------
        runs : sequence of FitRun
        terms : sequence of CostTerm, optional
            Default this cost's.

        Returns
        -------
        GrayBoxCost
        """
        return self._carry(GrayBoxCost(self.loop, runs, self.terms if terms is None else terms,
                                       self.free))

    def _carry(self, other: GrayBoxCost) -> GrayBoxCost:
        """``other`` (a cost derived from this one) with this cost's filters of its runs."""
        ids = {r.run_id for r in other.runs}
        if len(other.terms) == len(self.terms):
            other.filters = {k: v for k, v in self.filters.items() if k in ids}
        return other

    def with_filters(self, filters: dict) -> GrayBoxCost:
        """The same cost with its residuals prewhitened (module docstring).

        Parameters
        ----------
        filters : dict of str -> tuple of (ndarray or None)
            Run id -> per term (in the order of :attr:`terms`), the FIR coefficients
            ``[1, a_1, ..., a_n]`` (already divided by the innovation's standard deviation) or
            None for a term left as it is.

        Returns
        -------
        GrayBoxCost
        """
        for r in self.runs:
            if len(filters.get(r.run_id, ())) != len(self.terms):
                raise BikeoptInputError(f"prewhitening filters of run {r.run_id}",
                                        len(filters.get(r.run_id, ())),
                                        f"one entry per cost term ({len(self.terms)})")
        other = self.with_runs(self.runs)
        other.filters = {k: tuple(None if a is None else np.asarray(a, dtype=float) for a in v)
                         for k, v in filters.items()}
        return other

    def _filter(self, run_index: int, term: int):
        """The FIR filter of a term's residual in a run, or None."""
        f = self.filters.get(self.runs[run_index].run_id)
        return None if f is None else f[term]

    def bounds_of(self, name: str) -> tuple[float, float]:
        """Bounds of a free parameter (here a gain), in its unit.

        Parameters
        ----------
        name : str
            One of :attr:`free`.

        Returns
        -------
        tuple of (float, float)
        """
        return self.loop.rider.bounds_of(name)

    def start_box_of(self, name: str) -> tuple[float, float]:
        """The box multistart points of a free parameter are drawn from.

        Parameters
        ----------
        name : str
            One of :attr:`free`.

        Returns
        -------
        tuple of (float, float)
        """
        return self.loop.rider.start_box_of(name)

    def is_stable(self, theta) -> bool:
        """Whether the closed loop at the free parameters ``theta`` is stable.

        Parameters
        ----------
        theta : array_like, shape (p,)

        Returns
        -------
        bool
        """
        return self.loop.is_stable(self.full_gains(theta))

    def units(self) -> dict:
        """Unit of every gain of the rider model."""
        return self.loop.rider.units()

    def scales(self, theta) -> np.ndarray:
        """Scales of the identifiability analysis: ``|theta|``, 1 where zero (relative units).

        Parameters
        ----------
        theta : array_like, shape (p,)

        Returns
        -------
        ndarray, shape (p,)
        """
        s = np.abs(np.asarray(theta, dtype=float))
        return np.where(s > 0, s, 1.0)

    def _residuals(self, run_index, out):
        """Per term: the scaled residual ``(yhat - y) / scale`` (effort: ``yhat / scale``)."""
        r = self.runs[run_index]
        res = []
        for k, (t, col) in enumerate(zip(self.terms, self._col, strict=True)):
            target = r.targets[t.channel] if t.kind == "fit" else 0.0
            e = (out[:, col] - target) / t.scale
            A = self._filter(run_index, k)
            res.append(e if A is None else signal.lfilter(A, [1.0], e))
        return res

    def _output_weights(self, run_index, out):
        """``(dV/dout, diagonal d2V/dout2)`` of one run: the adjoint's seed and curvature.

        A prewhitened term's curvature ``A'A`` is not diagonal: it is left out here and its
        Gauss-Newton part added by :meth:`_filtered_gauss_newton`."""
        d_out, curv = np.zeros_like(out), np.zeros_like(out)
        for k, (t, col, e) in enumerate(zip(self.terms, self._col,
                                            self._residuals(run_index, out), strict=True)):
            c = 2.0 * t.weight / t.scale**2 / self.n_samples
            A = self._filter(run_index, k)
            if A is None:
                d_out[:, col] += c * t.scale * e
                curv[:, col] += c
            else:
                d_out[:, col] += c * t.scale * _filter_adjoint(A, e)
        return d_out, curv

    def _filtered_gauss_newton(self, theta) -> np.ndarray:
        """``sum c (A J)' (A J)`` over the prewhitened terms (zeros when there are none)."""
        p = len(self.free)
        H = np.zeros((p, p))
        if not self.filters:
            return H
        for i, sens in enumerate(self.sensitivities(theta)):
            for k, t in enumerate(self.terms):
                A = self._filter(i, k)
                if A is not None:
                    AJ = signal.lfilter(A, [1.0], sens[:, k, :], axis=0)
                    H += 2.0 * t.weight / t.scale**2 / self.n_samples * (AJ.T @ AJ)
        return H

    def score_sensitivities(self, theta) -> list[np.ndarray]:
        """:meth:`sensitivities` with each prewhitened term's ``J`` replaced by ``A'A J``.

        The score of a prewhitened term is ``sum_t (A'A J)_t e_t`` in the raw residual ``e``,
        so a noise model of ``e`` gives its covariance from these
        (:func:`bikeopt.estimation.parametric.score_covariance`).

        Parameters
        ----------
        theta : array_like, shape (p,)

        Returns
        -------
        list of ndarray, shape (N, n_terms, p)
        """
        sens = self.sensitivities(theta)
        if not self.filters:
            return sens
        out = []
        for i, s in enumerate(sens):
            s = np.array(s, copy=True)
            for k in range(len(self.terms)):
                A = self._filter(i, k)
                if A is not None:
                    s[:, k, :] = _filter_adjoint(A, signal.lfilter(A, [1.0], s[:, k, :], axis=0))
            out.append(s)
        return out

    def _simulate(self, theta):
        key = tuple(np.asarray(theta, dtype=float))
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        K = self.full_gains(theta)
        outs = [self.loop.run(U, K) for U in self._inputs]
        self._last = (key, outs)
        return outs

    @staticmethod
    def _diverged(out) -> bool:
        states = out[:, :7]
        # max/min propagate NaN, so one comparison each also catches non-finite outputs.
        return not (states.max() <= DIVERGED and states.min() >= -DIVERGED)

    def value(self, theta) -> float:
        """``V_N(theta)``; NaN when the loop diverges (IPOPT then shortens its step).

        Parameters
        ----------
        theta : array_like, shape (p,)
            Free gains, in the order of :attr:`free` (units of
            :data:`bikeopt.model.ridermodel.GAIN_UNITS`).

        Returns
        -------
        float
            The cost [-]; NaN if an output of a run exceeds :data:`DIVERGED` or is not finite.
        """
        self.evaluations["value"] += 1
        total = 0.0
        for i, out in enumerate(self._simulate(theta)):
            if self._diverged(out):
                return float("nan")
            for t, e in zip(self.terms, self._residuals(i, out), strict=True):
                total += t.weight * float(np.sum(e * e))  # no BLAS: threads stall under load
        return total / self.n_samples

    def gradient(self, theta) -> np.ndarray:
        """Exact ``dV_N/dtheta`` by the adjoint method.

        The last gradient is reused: IPOPT asks for it again when it builds the Hessian of the
        Lagrangian.

        Parameters
        ----------
        theta : array_like, shape (p,)
            Free gains, in the order of :attr:`free` (units of
            :data:`bikeopt.model.ridermodel.GAIN_UNITS`).

        Returns
        -------
        ndarray, shape (p,)
            A new array (the cached one is copied); NaN everywhere when the loop diverges.
        """
        key = tuple(np.asarray(theta, dtype=float))
        if self._last_gradient is not None and self._last_gradient[0] == key:
            return self._last_gradient[1].copy()
        self.evaluations["gradient"] += 1
        grad = self._gradient(theta)
        self._last_gradient = (key, grad)
        return grad.copy()

    def _adjoint(self, theta):
        """Per run: ``(out, dV/dout, dV2/dout2, adjoint)`` at ``theta`` (None if diverged).

        The gradient and the Hessian at the same gains share this one backward pass (IPOPT
        asks for both at every iterate)."""
        key = tuple(np.asarray(theta, dtype=float))
        if self._last_adjoint is not None and self._last_adjoint[0] == key:
            return self._last_adjoint[1]
        K = self.full_gains(theta)
        parts = []
        for i, out in enumerate(self._simulate(theta)):
            if self._diverged(out):
                parts = None
                break
            d_out, curv = self._output_weights(i, out)
            parts.append((out, d_out, curv, self.loop.injection_gradient(d_out, K)))
        self._last_adjoint = (key, parts)
        return parts

    def _gradient(self, theta) -> np.ndarray:
        K = self.full_gains(theta)
        parts = self._adjoint(theta)
        if parts is None:
            return np.full(len(self.free), np.nan)
        grad = np.zeros(len(K))
        for run, (out, d_out, _, mu) in zip(self.runs, parts, strict=True):
            grad += self.loop.gradient(run.w, K, d_out, out=out, adjoint=mu)
        return grad[self._idx]

    def hessian(self, theta) -> np.ndarray:
        """Exact ``d2V_N/dtheta2``: one run per gain plus one adjoint pass per data run.

        Parameters
        ----------
        theta : array_like, shape (p,)
            Free gains, in the order of :attr:`free` (units of
            :data:`bikeopt.model.ridermodel.GAIN_UNITS`).

        Returns
        -------
        ndarray, shape (p, p)
            Symmetric; NaN everywhere when the loop diverges.
        """
        self.evaluations["hessian"] += 1
        K = self.full_gains(theta)
        parts = self._adjoint(theta)
        if parts is None:
            n = len(self.free)
            return np.full((n, n), np.nan)
        H = np.zeros((len(K), len(K)))
        for out, d_out, curv, mu in parts:
            H += self.loop.cost_hessian(out, K, d_out, curv, adjoint=mu)
        return H[np.ix_(self._idx, self._idx)] + self._filtered_gauss_newton(theta)

    def jacobian(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """Stacked weighted residuals ``r`` and their exact Jacobian, ``V_N = r'r / N``.

        Rows run over runs, then terms, then samples (the layout
        :func:`bikeopt.estimation.robust.scores_from_stacked` reads), from
        :meth:`sensitivities`.

        Parameters
        ----------
        theta : array_like, shape (p,)
            Free parameters, in the order of :attr:`free`.

        Returns
        -------
        r : ndarray, shape (n_terms * N,)
            ``sqrt(weight) (yhat - y) / scale`` (effort terms: ``sqrt(weight) yhat / scale``),
            through the term's filter where it is prewhitened.
        J : ndarray, shape (n_terms * N, p)
            ``dr / dtheta``.
        """
        rs, Js = [], []
        outs = self._simulate(theta)
        for i, (out, sens) in enumerate(zip(outs, self.sensitivities(theta), strict=True)):
            for k, (t, e) in enumerate(zip(self.terms, self._residuals(i, out), strict=True)):
                s = np.sqrt(t.weight)
                rs.append(s * e)
                A = self._filter(i, k)
                J = sens[:, k, :] if A is None else signal.lfilter(A, [1.0], sens[:, k, :],
                                                                   axis=0)
                Js.append(s * J / t.scale)
        return np.concatenate(rs), np.vstack(Js)

    def sensitivities(self, theta) -> list[np.ndarray]:
        """Exact ``d yhat / d theta`` of every term's channel, per run.

        One loop run per free parameter (:meth:`_compute_sensitivities`); the last point's are
        kept, since a fit's intervals, sandwich and identifiability record all ask at the
        estimate. Do not modify the arrays.

        Parameters
        ----------
        theta : array_like, shape (p,)

        Returns
        -------
        list of ndarray, shape (N, n_terms, p)
            [channel unit per parameter unit], terms in the order of :attr:`terms`.
        """
        key = tuple(np.asarray(theta, dtype=float))
        cached = getattr(self, "_last_sensitivities", None)
        if cached is None or cached[0] != key:
            self._last_sensitivities = cached = (key, self._compute_sensitivities(theta))
        return cached[1]

    def _compute_sensitivities(self, theta) -> list[np.ndarray]:
        """:meth:`sensitivities` without the cache: one loop run per free gain."""
        K = self.full_gains(theta)
        return [self.loop.gain_sensitivities(out, K, self._col)[:, :, self._idx]
                for out in self._simulate(theta)]

    def loop_at(self, theta) -> ClosedLoop:
        """The loop whose outputs the cost compares at ``theta`` (a gains-only cost has one).

        Parameters
        ----------
        theta : array_like, shape (p,)

        Returns
        -------
        ClosedLoop
        """
        return self.loop

    def outputs(self, theta) -> list[np.ndarray]:
        """Simulated outputs of every run at ``theta``.

        Parameters
        ----------
        theta : array_like, shape (p,)
            Free gains, in the order of :attr:`free` (units of
            :data:`bikeopt.model.ridermodel.GAIN_UNITS`).

        Returns
        -------
        list of ndarray, shape (N_run, n_outputs) each
            One per run, columns :attr:`ClosedLoop.output_names`; the cached arrays, not copies.
        """
        return self._simulate(theta)


def _filter_adjoint(A, x):
    """``A' x`` for the causal FIR ``A`` along axis 0: the filter run backwards in time."""
    return signal.lfilter(A, [1.0], x[::-1], axis=0)[::-1]
