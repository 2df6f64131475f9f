"""Exact derivatives of the loop with respect to gains, sensory delays and neuromuscular parameters.

For fixed parameters the loop is linear in its state, and a change of any parameter acts on it as
an injected input (docs/structure.md):

- a reflexive gain ``K_i`` injects ``-s_i`` where the remnant enters (``a = -K s + r``), an
  intrinsic gain ``-delta'`` or ``-delta`` where ``T_int`` does;
- the delay of a channel on an interpolated delay line (``s_i = sum_j c_j(d) y_{k-l_j}``, the
  cubic weights of :mod:`bikeopt.loop.interpolation`) injects ``-K_i sum_j c_j'(d) y_{k-l_j}``
  at the remnant;
- a delay compensated by a perfect-model predictor moves its error filter
  (``s_i = y_i - E_i(d)``, :func:`~bikeopt.loop.predictor.interpolated_filter`), so it injects
  ``sum_i K_i dE_i/dd`` at the remnant, a filter of the known disturbance;
- ``omega_c`` and ``zeta`` change the exact ZOH of the combined plant: they inject
  ``dA/dtheta x_k + dB/dtheta a_k`` into the plant state (:attr:`Layout.state_inputs`), with
  ``dA``, ``dB`` from one block-triangular matrix exponential (Najfeld & Havel 1995).

Writing ``iota_p`` for the injection of parameter ``p`` (a linear map of the trajectory plus, for
a predictor's delay, a filter of ``w``), ``L`` for the loop's response and ``mu`` for the adjoint
of a cost ``C(out)`` at the injection sites:

- ``dout/dtheta_p = L iota_p`` (one loop run per parameter), ``dC/dtheta_p = sum_k mu_k iota_p``;
- ``d2C/dtheta_p dtheta_q = sum_k J_p' diag(c_k) J_q + sum_k mu_k (iota_p[J_q] + iota_q[J_p]
  + d iota_p / d theta_q)``, the last term the explicit cross derivative at a fixed trajectory.

With gains only this is :meth:`~bikeopt.loop.derivatives.DerivativeRoutes.cost_hessian`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from bikeopt.errors import BikeoptInputError
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.loop.interpolation import cubic_weights
from bikeopt.loop.zohderivatives import neuromuscular_derivatives

KINDS = ("gain", "delay", "neuromuscular")


@dataclass(frozen=True)
class LoopParameter:
    """One parameter the derivatives are taken with respect to.

    Attributes
    ----------
    name : str
        e.g. ``K_phi``, ``tau_visual``, ``omega_c``.
    kind : {"gain", "delay", "neuromuscular"}
    target : tuple of str
        The gain's name; the channels whose common delay it is; ``("omega_c",)`` or
        ``("zeta",)``.
    """

    name: str
    kind: str
    target: tuple

    def __post_init__(self):
        if self.kind not in KINDS:
            raise BikeoptInputError(f"kind of {self.name}", self.kind, f"one of {KINDS}")


def _shift(x: np.ndarray, lag: int) -> np.ndarray:
    """``x_{k-lag}`` along axis 0, zero before the start (the loop starts at rest)."""
    if lag == 0:
        return x
    out = np.zeros_like(x)
    out[lag:] = x[:-lag]
    return out


def _state_injection(x, a, dA, dB) -> np.ndarray:
    """``dA x_k + dB a_k`` per step, shape (N, n); einsum, not BLAS (threads stall here)."""
    return np.einsum("ij,kj->ki", dA, x) + a[:, None] * dB[None, :]


def _correlation(mu: np.ndarray, w: np.ndarray, length: int) -> np.ndarray:
    """``c_l = sum_k mu_k w_{k-l}``, ``l = 0..length-1``: ``sum_k mu_k (t * w)_k = t . c``."""
    from scipy.fft import irfft, next_fast_len, rfft

    n = next_fast_len(mu.size + length, real=True)
    return irfft(rfft(mu, n) * np.conj(rfft(w, n)), n)[:length]


def _filter(taps: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``sum_l taps[l] w_{k-l}``, shape (N,)."""
    return lfilter(taps, [1.0], w)


class LoopDerivatives:
    """Injections, sensitivities, gradient and Hessian of a loop at its parameter values.

    Parameters
    ----------
    loop : ClosedLoop
        Built at the parameter values (delays in the rider model, the neuromuscular filter),
        with ``windows`` for every channel whose delay is a parameter and ``state_inputs`` when
        a neuromuscular parameter is one.
    parameters : sequence of LoopParameter
        The parameters, in the order of the derivatives.
    """

    def __init__(self, loop: ClosedLoop, parameters):
        self.loop, self.params = loop, tuple(parameters)
        lay = loop.layout
        self.cols = lay.injection_columns
        self.n_out = len(loop.output_names)
        nch = lay.n_channels
        self.s_col = [self.n_out - nch + i for i in range(nch)]
        self.gain_index = {g: i for i, g in enumerate(loop.rider.gain_names)}
        self.channel_index = {c: i for i, c in enumerate(loop.rider.channels)}
        for p in self.params:
            if p.kind == "delay":
                missing = [c for c in p.target if self.channel_index[c] not in loop.free_channels]
                if missing:
                    raise BikeoptInputError(f"delay parameter {p.name}", missing,
                                            "channels the loop was built with windows for")
            if p.kind == "neuromuscular" and not lay.state_inputs:
                raise BikeoptInputError(f"parameter {p.name}", "a loop without state inputs",
                                        "a loop built with state_inputs=True")
        names = tuple(p.target[0] for p in self.params if p.kind == "neuromuscular")
        cache = loop.__dict__.setdefault("_neuromuscular_derivatives", {})
        if names not in cache:  # one block exponential per loop, whatever the passes
            cache[names] = neuromuscular_derivatives(loop, names) if names else None
        self._nm = cache[names]

    # -- the plant ------------------------------------------------------------------------------
    def plant_states(self, traj: np.ndarray, injection: np.ndarray | None = None) -> np.ndarray:
        """The plant state along a trajectory of outputs (nominal or a sensitivity).

        The outputs hold every plant state but the last, ``T'``; it follows from the
        neuromuscular block, which nothing but ``a`` (and a state injection) drives.

        Parameters
        ----------
        traj : ndarray, shape (N, n_outputs)
        injection : ndarray, shape (N, n_injection_columns), optional
            The injection the trajectory was driven by (its state columns enter ``T'``).

        Returns
        -------
        ndarray, shape (N, n)
        """
        lay, loop = self.loop.layout, self.loop
        n, nch = lay.n, lay.n_channels
        x = np.empty((traj.shape[0], n))
        if lay.intrinsic:
            x[:, : nch - 1] = traj[:, : nch - 1]
            x[:, nch - 1] = traj[:, loop.output_names.index("T_ref")]
        else:
            x[:, :nch] = traj[:, :nch]
        A, B = loop.plant.A, loop.plant.B
        drive = A[n - 1, n - 2] * x[:, n - 2] + B[n - 1, 0] * traj[:, nch]
        if injection is not None and lay.state_inputs:
            drive = drive + injection[:, -1]
        x[:, n - 1] = lfilter([0.0, 1.0], [1.0, -A[n - 1, n - 1]], drive)
        return x

    # -- injections ---------------------------------------------------------------------------
    def _delay_slope(self, traj: np.ndarray, channel: int, order: int = 1) -> np.ndarray:
        """``d s_i / d d_i`` (or the second derivative) on an interpolated delay line."""
        loop = self.loop
        lags, *weights = cubic_weights(loop.steps[channel], loop.fractions[channel], loop.dt)
        y = traj[:, channel]
        return sum(c * _shift(y, int(lag)) for lag, c in zip(lags, weights[order], strict=True))

    def _predictor_taps(self, channels, others=None):
        """Tap derivatives of the predictor error by a group's delay (and another's)."""
        d1, d2, groups = self.loop.tap_derivatives
        g = groups.index(tuple(self.channel_index[c] for c in channels))
        if others is None:
            return d1[g]
        h = groups.index(tuple(self.channel_index[c] for c in others))
        return d2[min(g, h), max(g, h)]

    def injection(self, p: LoopParameter, traj: np.ndarray, K: np.ndarray, w=None,
                  own: np.ndarray | None = None) -> np.ndarray:
        """``iota_p`` on a trajectory, at the injection columns of the layout.

        Parameters
        ----------
        p : LoopParameter
        traj : ndarray, shape (N, n_outputs)
            The nominal outputs, or a sensitivity (then ``w`` is None and the part of
            ``iota_p`` that is a filter of the disturbance is left out: it is not linear in the
            trajectory).
        K : ndarray, shape (n_gains,)
        w : ndarray, shape (N,), optional
            The disturbance of a nominal trajectory.
        own : ndarray, optional
            The injection that drove ``traj`` (for the plant state's ``T'``).

        Returns
        -------
        ndarray, shape (N, n_injection_columns)
        """
        N = traj.shape[0]
        out = np.zeros((N, len(self.cols)))
        if p.kind == "gain":
            i = self.gain_index[p.target[0]]
            nch = self.loop.layout.n_channels
            if i < nch:
                out[:, 0] = -traj[:, self.s_col[i]]
            else:
                out[:, 1] = -traj[:, 1 if i == nch else 3]
        elif p.kind == "delay" and self.loop.layout.form == "general":
            for c in p.target:
                i = self.channel_index[c]
                out[:, 0] -= K[i] * self._delay_slope(traj, i)
        elif p.kind == "delay" and w is not None:
            nch = self.loop.layout.n_channels
            taps = K[:nch] @ self._predictor_taps(p.target)
            out[:, 0] = _filter(taps, w)
        elif p.kind == "neuromuscular":
            k = self._nm["names"].index(p.target[0])
            dA, dB = self._nm["d1"][k]
            x = self.plant_states(traj, own)
            n = self.loop.layout.n
            out[:, -n:] = _state_injection(x, traj[:, self.loop.layout.n_channels], dA, dB)
        return out

    def pairing(self, ctx: dict, traj: np.ndarray, K: np.ndarray,
                own: np.ndarray | None = None) -> np.ndarray:
        """``sum_k mu_k iota_p[traj]`` for every parameter, the part linear in the trajectory.

        The same numbers as pairing :meth:`injection` (without ``w``) with ``mu``, without
        forming the injections: the Hessian needs one such vector per sensitivity.

        Parameters
        ----------
        ctx : dict
            :meth:`_context` of the adjoint at the injection columns.
        traj : ndarray, shape (N, n_outputs)
        K : ndarray, shape (n_gains,)
        own : ndarray, optional
            The injection that drove ``traj``.

        Returns
        -------
        ndarray, shape (n_params,)
        """
        lay = self.loop.layout
        nch = lay.n_channels
        out = np.zeros(len(self.params))
        mu_r, mu_q = ctx["mu_r"], ctx["mu_q"]
        x = None
        for k, p in enumerate(self.params):
            if p.kind == "gain":
                i = self.gain_index[p.target[0]]
                col = self.s_col[i] if i < nch else (1 if i == nch else 3)
                out[k] = -np.einsum("k,k->", mu_r if i < nch else mu_q, traj[:, col])
            elif p.kind == "delay" and lay.form == "general":
                out[k] = -sum(K[self.channel_index[c]] * np.einsum(
                    "k,k->", mu_r, self._delay_slope(traj, self.channel_index[c]))
                    for c in p.target)
            elif p.kind == "neuromuscular":
                if x is None:
                    x = self.plant_states(traj, own)
                MA, mB = ctx["nm"][self._nm["names"].index(p.target[0])]
                out[k] = np.einsum("kj,kj->", MA, x) + np.einsum("k,k->", mB, traj[:, nch])
        return out

    def explicit(self, p: LoopParameter, q: LoopParameter, traj, K, ctx) -> float:
        """``sum_k mu_k d iota_p / d theta_q`` at a fixed nominal trajectory.

        Parameters
        ----------
        p, q : LoopParameter
        traj : ndarray, shape (N, n_outputs)
            Nominal outputs.
        K : ndarray, shape (n_gains,)
        ctx : dict
            From :meth:`_context`: the adjoint, its cross-correlation with ``w`` (a filter of
            the disturbance pairs with ``mu`` as a dot product with it) and the plant states.

        Returns
        -------
        float
        """
        kinds = {p.kind, q.kind}
        lay = self.loop.layout
        mu_r = ctx["mu_r"]
        if kinds == {"gain", "delay"}:
            g, d = (p, q) if p.kind == "gain" else (q, p)
            i = self.gain_index[g.target[0]]
            if i >= lay.n_channels:
                return 0.0
            if lay.form == "general":
                if self.loop.rider.channels[i] not in d.target:
                    return 0.0
                return -float(np.einsum("k,k->", mu_r, self._delay_slope(traj, i)))
            return float(self._predictor_taps(d.target)[i] @ ctx["corr"])
        if kinds == {"delay"} and lay.form == "delay-free":
            taps = self._predictor_taps(p.target, others=q.target)
            return float((K[: lay.n_channels] @ taps) @ ctx["corr"])
        if kinds == {"delay"} and p.name == q.name:
            return -sum(K[self.channel_index[c]] * float(np.einsum(
                "k,k->", mu_r, self._delay_slope(traj, self.channel_index[c], order=2)))
                for c in p.target)
        if kinds == {"neuromuscular"}:
            names = self._nm["names"]
            dA, dB = self._nm["d2"][names.index(p.target[0]), names.index(q.target[0])]
            return float(np.einsum("ki,ki->", ctx["mu_x"],
                                   _state_injection(ctx["x"], traj[:, lay.n_channels], dA, dB)))
        return 0.0

    def _context(self, mu, traj, w) -> dict:
        """What the pairings with the adjoint share: contiguous columns, correlations, states."""
        lay = self.loop.layout
        ctx = {"mu_r": np.ascontiguousarray(mu[:, 0]),
               "mu_q": np.ascontiguousarray(mu[:, 1]) if lay.intrinsic else None}
        if self.loop.tap_derivatives is not None and w is not None:
            length = next(iter(self.loop.tap_derivatives[0].values())).shape[1] \
                if self.loop.tap_derivatives[0] else 0
            ctx["corr"] = _correlation(ctx["mu_r"], w, length)
        if self._nm is not None:
            mux = np.ascontiguousarray(mu[:, -lay.n:])
            ctx["mu_x"] = mux
            ctx["x"] = self.plant_states(traj)
            # sum_k mu_k (dA x_k + dB a_k) = sum_k (dA' mu_k) x_k + (dB' mu_k) a_k
            ctx["nm"] = [(np.einsum("ki,ij->kj", mux, dA), np.einsum("ki,i->k", mux, dB))
                         for dA, dB in self._nm["d1"]]
        return ctx

    # -- runs ---------------------------------------------------------------------------------
    def sensitivity(self, iota: np.ndarray, K: np.ndarray) -> np.ndarray:
        """``d out / d theta_p``: the loop from rest driven by the injection ``iota`` alone.

        Parameters
        ----------
        iota : ndarray, shape (N, n_injection_columns)
        K : ndarray, shape (n_gains,)

        Returns
        -------
        ndarray, shape (N, n_outputs)
        """
        U = np.zeros((iota.shape[0], self.loop.layout.n_inputs))
        U[:, self.cols] = iota
        return self.loop.run(U, K)

    def derivatives(self, out, w, K, output_gradient, output_curvature=None):
        """Gradient, and with ``output_curvature`` the exact Hessian, of a cost on the outputs.

        Parameters
        ----------
        out : ndarray, shape (N, n_outputs)
            Nominal outputs of the run at ``K``.
        w : ndarray, shape (N,)
            The run's disturbance.
        K : ndarray, shape (n_gains,)
        output_gradient : ndarray, shape (N, n_outputs)
            ``dC/dout``.
        output_curvature : ndarray, shape (N, n_outputs), optional
            ``d2C/dout2`` (diagonal).

        Returns
        -------
        gradient : ndarray, shape (n_params,)
        hessian : ndarray, shape (n_params, n_params) or None
        sensitivities : list of ndarray, shape (N, n_outputs), or None
        """
        mu = self.loop.injection_gradient(output_gradient, K)
        iotas = [self.injection(p, out, K, w) for p in self.params]
        grad = np.array([float(np.einsum("kc,kc->", mu, i)) for i in iotas])
        if output_curvature is None:
            return grad, None, None
        J = [self.sensitivity(i, K) for i in iotas]
        curved = [int(c) for c in np.flatnonzero(np.any(output_curvature != 0.0, axis=0))]
        n = len(self.params)
        Jc = np.stack([j[:, curved] for j in J])
        W = (Jc * output_curvature[None, :, curved]).reshape(n, -1)
        H = np.einsum("ia,ja->ij", W, Jc.reshape(n, -1))
        ctx = self._context(mu, out, w)
        # lin[p, q] = sum_k mu_k iota_p[J_q]
        lin = np.column_stack([self.pairing(ctx, J[b], K, iotas[b]) for b in range(n)])
        H = H + lin + lin.T
        for a in range(n):
            for b in range(a, n):
                v = self.explicit(self.params[a], self.params[b], out, K, ctx)
                H[a, b] += v
                if a != b:
                    H[b, a] += v
        return grad, H, J
