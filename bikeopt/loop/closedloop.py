"""The rider-bicycle closed loop: simulation, derivatives and stability.

:class:`ClosedLoop` ties a bicycle at a speed, the neuromuscular filter and a rider model into
the discrete loop of docs/conventions.md (``dt = 5`` ms, everything at rest at ``k = 0``,
``y_k = C x_k``, ``a_k`` from information available at step ``k``,
``x_{k+1} = A x_k + B a_k + H w_k``). It chooses the form of the step map
(:mod:`bikeopt.loop.stepmap`): the 7-state delay-free form whenever it is exact (zero delay, or a
predictor with a perfect internal model), the general form with delay lines otherwise.

A remnant ``r_k`` [N m] may be added to the neural command: ``a_k = -K s_k + r_k``. It is part of
the motor command, so the efference copy that drives the internal model includes it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from bikeopt.errors import BikeoptInputError, require_positive
from bikeopt.loop.derivatives import DerivativeRoutes, pairs, runner
from bikeopt.loop.interpolation import cubic_weights, delay_coordinates
from bikeopt.loop.layout import Layout
from bikeopt.loop.predictor import disturbance_filter, interpolated_filter, segments
from bikeopt.loop.stepmap import step_map
from bikeopt.model.bicycle import BicycleModel
from bikeopt.model.delays import CHANNEL_UNITS
from bikeopt.model.neuromuscular import NeuromuscularParameters, schwab2013
from bikeopt.model.plant import discrete_plant
from bikeopt.model.ridermodel import RiderModel


@dataclass(frozen=True, eq=False)
class Simulation:
    """A simulated run.

    Attributes
    ----------
    time : ndarray, shape (N,)
        ``t_k = k dt`` [s].
    w : ndarray, shape (N,)
        Disturbance [N or N m].
    signals : dict of str -> ndarray, shape (N,)
        Outputs by name (see :attr:`ClosedLoop.output_names`).
    gains : dict
        The gains used.
    """

    time: np.ndarray
    w: np.ndarray
    signals: dict
    gains: dict

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


@functools.lru_cache(maxsize=32)
def _columns(layout: Layout) -> ca.Function:
    """The step map evaluated on many (z, u) columns at once, built once per layout."""
    return step_map(layout).map(layout.n_state + layout.n_inputs)


class ClosedLoop(DerivativeRoutes):
    """A rider model closing the loop around a bicycle at one speed.

    Parameters
    ----------
    bicycle : BicycleModel
        The plant (for example ``steer_by_wire("off")`` for the haptics-off condition).
    speed : float
        Forward speed [m/s].
    rider : RiderModel
        The rider; its ``internal_model`` (None: perfect) is used by predictors.
    neuromuscular : NeuromuscularParameters, optional
        Default :func:`bikeopt.model.neuromuscular.schwab2013`.
    dt : float
        Time step [s], default 0.005.
    windows : dict of str -> float, optional
        Channels whose delay may change (fitted delays) -> the longest delay their delay line
        must hold [s]. A delay that is not a whole number of steps is interpolated between its
        neighbouring samples (docs/structure.md); such channels get an interpolated delay line
        (general form) or interpolation corners of the predictor error (delay-free form).
    state_inputs : bool
        Add an injection input into every plant state (derivatives with respect to the
        neuromuscular parameters, :mod:`bikeopt.loop.extended`).
    delay_groups : sequence of tuple of str, optional
        Channels whose delays move together, the coordinates of a predictor's interpolated
        error filter (default: the sensory modalities,
        :func:`~bikeopt.loop.interpolation.delay_coordinates`).
    """

    def __init__(self, bicycle: BicycleModel, speed: float, rider: RiderModel,
                 neuromuscular: NeuromuscularParameters | None = None, dt: float = 0.005,
                 windows: dict | None = None, state_inputs: bool = False,
                 delay_groups=None):
        require_positive("dt", dt)
        self.bicycle, self.speed, self.rider, self.dt = bicycle, float(speed), rider, float(dt)
        self.neuromuscular = neuromuscular or schwab2013()
        if rider.intrinsic == bicycle.has_heading:
            expected = ("the steering-perturbation bicycle (no heading)" if rider.intrinsic
                        else "a bicycle with heading (lateral problem)")
            raise BikeoptInputError("bicycle", bicycle.name, f"{expected} for the {rider.kind} "
                                    "model")
        self.plant = discrete_plant(bicycle, speed, self.neuromuscular, dt)
        steps, frac = rider.delays.split(dt)
        perfect = rider.internal_model is None or rider.internal_model == bicycle
        delay_free = rider.kind == "zero-delay" or (rider.predictor is not None and perfect)
        nch = len(rider.channels)
        self.windows = dict(windows or {})
        for c, upper in self.windows.items():
            if c not in rider.channels:
                raise BikeoptInputError("windows", c, f"channels of {rider.channels}")
            require_positive(f"longest delay of {c}", upper)
        self.free_channels = tuple(rider.channels.index(c) for c in self.windows)
        moving = set(self.free_channels) | {i for i, f in enumerate(frac) if f > 0}
        if moving and rider.kind != "zero-delay" and not delay_free and rider.predictor:
            raise BikeoptInputError("delays", rider.delays.as_dict(), "whole steps of "
                                    f"{dt} s, fixed, for a {rider.kind} model with an imperfect "
                                    "internal model (fractional and fitted delays need the "
                                    "delay lines or a perfect internal model)")
        self.delay_groups = delay_coordinates(rider, self.windows, moving, delay_groups)
        lengths = ()
        if moving and not delay_free:
            span = {i: max(steps[i] + 2, math.ceil(self.windows.get(c, 0.0) / dt - 1e-9) + 2)
                    for i, c in enumerate(rider.channels)}
            lengths = tuple(span[i] if i in moving else 0 for i in range(nch))
        self.layout = Layout(
            form="delay-free" if delay_free else "general", n=self.plant.A.shape[0],
            n_channels=nch, steps=tuple(0 for _ in steps) if delay_free else steps,
            predictor=None if delay_free else rider.predictor, intrinsic=rider.intrinsic,
            windows=lengths, state_inputs=bool(state_inputs))
        self.steps, self.fractions = steps, frac
        p = self.plant
        blocks = {"A": p.A, "B": p.B, "H": p.H}
        for i, L in enumerate(lengths):
            if L:
                W = np.zeros(L + 1)
                lags, weights, _, _ = cubic_weights(steps[i], frac[i], dt)
                W[lags] = weights
                blocks[f"W{i}"] = W
        self.disturbance_taps = None
        self.tap_derivatives = None
        self._tap_spectra = {}
        if delay_free and rider.predictor and moving:
            # The error never leaves the bicycle's states (the filter is upstream of them and
            # exactly known), so the filter's block is dropped: the cached corners then serve
            # every neuromuscular filter.
            bike = p.A.copy()
            bike[-2:, :] = 0.0
            bike[:, -2:] = 0.0
            groups = [tuple(rider.channels.index(c) for c in g) for g in self.delay_groups]
            free = [k for k, g in enumerate(self.delay_groups) if g[0] in self.windows]
            taps, d1, d2 = interpolated_filter(bike, p.H, steps, frac, groups, free,
                                               smith=rider.predictor == "vdrop", dt=dt)
            self.disturbance_taps, self.tap_derivatives = taps, (d1, d2, groups)
        elif delay_free and rider.predictor:
            self.disturbance_taps = disturbance_filter(p.A, p.H, steps,
                                                       smith=rider.predictor == "vdrop")
        if not delay_free and rider.predictor:
            internal = (p if perfect else
                        discrete_plant(rider.internal_model, speed, self.neuromuscular, dt))
            for k, seg in enumerate(segments(internal.A, internal.B[:, 0], steps)):
                blocks[f"Phi{k}"], blocks[f"G{k}"] = seg.Phi, seg.G
            blocks["A_nm"], blocks["B_nm"] = internal.A[-2:, -2:], internal.B[-2:, 0]
        self.P = self.layout.pack(blocks)

    @property
    def output_names(self) -> tuple:
        """Names of the simulated signals, in the order of the step map's outputs."""
        extra = ("T_ref", "T_int") if self.rider.intrinsic else ()
        fed_back = tuple(f"s_{c}" for c in self.rider.channels)
        return tuple(self.rider.channels) + ("a",) + extra + fed_back

    @property
    def output_units(self) -> tuple:
        """Units of :attr:`output_names`."""
        units = {**CHANNEL_UNITS, "a": "N m", "T_ref": "N m", "T_int": "N m"}
        units.update({f"s_{c}": u for c, u in CHANNEL_UNITS.items()})
        return tuple(units[n] for n in self.output_names)

    def step_function(self) -> ca.Function:
        """The CasADi step map ``(z, u, K, P) -> (z_next, out)`` of this loop's layout."""
        return step_map(self.layout)

    def inputs(self, w, remnant=None) -> np.ndarray:
        """Per-step inputs of the step map, one row per step (see :attr:`Layout.n_inputs`).

        Parameters
        ----------
        w : array_like, shape (N,)
            Disturbance per step: lateral force [N] or steer torque [N m].
        remnant : array_like, shape (N,), optional
            Added to the neural command [N m] (default zero).

        Returns
        -------
        ndarray, shape (N, n_inputs)
            Columns ``w``, ``remnant``, the intrinsic-torque injection ``q`` (cocontraction,
            zero here), then in the delay-free form the predictor errors ``E`` (one per
            channel) filtered from ``w`` (zero for the zero-delay model).
        """
        w = np.asarray(w, dtype=float)
        if w.ndim != 1 or w.size == 0:
            raise BikeoptInputError("w", f"array of shape {w.shape}", "a non-empty 1-D array")
        if not np.all(np.isfinite(w)):
            bad = int(np.flatnonzero(~np.isfinite(w))[0])
            raise BikeoptInputError(f"w[{bad}]", w[bad], "finite disturbance values")
        r = np.zeros_like(w) if remnant is None else np.asarray(remnant, dtype=float)
        if r.shape != w.shape:
            raise BikeoptInputError("remnant", f"array of shape {r.shape}",
                                    f"the shape of w, {w.shape}")
        U = np.zeros((w.size, self.layout.n_inputs))
        U[:, 0], U[:, 1] = w, r
        if self.disturbance_taps is not None:
            U[:, self.layout.e_offset: self.layout.v_offset] = self._disturbance_error(w).T
        return U

    def _disturbance_error(self, w: np.ndarray, taps=None) -> np.ndarray:
        """``E[i, k] = sum_l taps[i, l] w[k - l]`` by FFT, tap spectra cached per length."""
        from scipy.fft import irfft, next_fast_len, rfft

        own = taps is None
        taps = self.disturbance_taps if own else taps
        n = next_fast_len(w.size + taps.shape[1], real=True)
        if not own:
            return irfft(rfft(taps, n, axis=1) * rfft(w, n), n, axis=1)[:, : w.size]
        if n not in self._tap_spectra:
            self._tap_spectra[n] = rfft(taps, n, axis=1)
        return irfft(self._tap_spectra[n] * rfft(w, n), n, axis=1)[:, : w.size]

    def simulate(self, w, gains, remnant=None) -> Simulation:
        """Simulate from rest with disturbance ``w`` (one value per step) and ``gains``.

        Parameters
        ----------
        w : array_like, shape (N,)
            Disturbance per step: lateral force [N] or steer torque [N m].
        gains : dict or sequence
            Gains by name or in canonical order (see :meth:`RiderModel.gain_vector`).
        remnant : array_like, shape (N,), optional
            Added to the neural command [N m].

        Returns
        -------
        Simulation
            Every signal of :attr:`output_names` at the N steps.
        """
        K = self.rider.gain_vector(gains)
        U = self.inputs(w, remnant)
        out = self.run(U, K, order=0)
        signals = {name: out[:, i] for i, name in enumerate(self.output_names)}
        return Simulation(time=self.dt * np.arange(U.shape[0]), w=U[:, 0], signals=signals,
                          gains=self.rider.gain_dict(K))

    def run(self, U: np.ndarray, K: np.ndarray, order: int = 0) -> np.ndarray:
        """Run the (augmented) step map from rest over inputs ``U`` (N, n_inputs).

        Parameters
        ----------
        U : ndarray, shape (N, n_inputs)
            From :meth:`inputs`.
        K : ndarray, shape (n_gains,)
            All gains in canonical order.
        order : {0, 1, 2}
            0: outputs only; 1: plus first derivatives; 2: plus second derivatives.

        Returns
        -------
        ndarray, shape (N, n_outputs * n_blocks)
            Blocks of ``n_outputs`` columns: outputs, ``d out / d K_i`` for every gain, then
            ``d2 out / dK_i dK_j`` for ``i <= j`` (see :func:`bikeopt.loop.derivatives.pairs`).
        """
        run = runner(self.layout, order)
        _, out = run(np.zeros(run.nz), U, K, self.P)
        return out

    def derivatives(self, w, gains, remnant=None, order: int = 1):
        """Outputs and their exact derivatives with respect to every gain.

        Parameters
        ----------
        w : array_like, shape (N,)
            Disturbance per step: lateral force [N] or steer torque [N m].
        gains : dict or sequence
            Gains by name or in canonical order (see :meth:`RiderModel.gain_vector`).
        remnant : array_like, shape (N,), optional
            Added to the neural command [N m].
        order : {1, 2}
            Highest derivative order.

        Returns
        -------
        out : ndarray, shape (N, n_outputs)
        jac : ndarray, shape (N, n_outputs, n_gains)
        hess : ndarray, shape (N, n_outputs, n_gains, n_gains)
            Only when ``order == 2``.
        """
        K = self.rider.gain_vector(gains)
        raw = self.run(self.inputs(w, remnant), K, order)
        no, ng = len(self.output_names), len(K)
        N = raw.shape[0]
        out = raw[:, :no]
        jac = raw[:, no: no * (1 + ng)].reshape(N, ng, no).transpose(0, 2, 1)
        if order < 2:
            return out, jac
        flat = raw[:, no * (1 + ng):].reshape(N, -1, no)
        hess = np.empty((N, no, ng, ng))
        for c, (i, j) in enumerate(pairs(ng)):
            hess[:, :, i, j] = hess[:, :, j, i] = flat[:, c]
        return out, jac, hess

    def matrices(self, gains):
        """Dense closed-loop matrices of the step map at ``gains``.

        Parameters
        ----------
        gains : dict or sequence
            Gains by name or in canonical order (see :meth:`RiderModel.gain_vector`).

        Returns
        -------
        A_cl : ndarray, shape (n_state, n_state)
        B_cl : ndarray, shape (n_state, n_inputs)
        C_cl : ndarray, shape (n_outputs, n_state)
        D_cl : ndarray, shape (n_outputs, n_inputs)
            ``z_{k+1} = A_cl z_k + B_cl u_k``, ``out_k = C_cl z_k + D_cl u_k``.
        """
        K = self.rider.gain_vector(gains)
        nz, nu = self.layout.n_state, self.layout.n_inputs
        # The map is linear in (z, u): its columns are its responses to unit vectors.
        seeds = np.eye(nz + nu)
        zn, out = _columns(self.layout)(seeds[:nz], seeds[nz:], K, self.P)
        zn, out = np.asarray(zn), np.asarray(out)
        return zn[:, :nz], zn[:, nz:], out[:, :nz], out[:, nz:]

    def spectral_radius(self, gains) -> float:
        """Largest eigenvalue magnitude of the closed-loop map (< 1: stable).

        Parameters
        ----------
        gains : dict or sequence
            Gains by name or in canonical order (see :meth:`RiderModel.gain_vector`).

        Returns
        -------
        float
            ``max |eig(A_cl)|`` [-] (ARPACK for more than 64 states, dense otherwise).
        """
        A_cl = self.matrices(gains)[0]
        if A_cl.shape[0] > 64:
            # The delay lines make A_cl sparse; ARPACK finds the largest eigenvalues in a
            # fraction of the time of a dense solve (0.1 s against 2.6-5 s for 434 states here).
            import scipy.sparse as sp
            from scipy.sparse.linalg import ArpackNoConvergence, eigs

            try:
                ev = eigs(sp.csr_matrix(A_cl), k=8, which="LM", tol=1e-13,
                          return_eigenvectors=False)
                return float(np.max(np.abs(ev)))
            except ArpackNoConvergence:
                pass
        return float(np.max(np.abs(np.linalg.eigvals(A_cl))))

    def is_stable(self, gains) -> bool:
        """Whether the closed loop is asymptotically stable at ``gains`` (spectral radius < 1).

        Parameters
        ----------
        gains : dict or sequence
            Gains by name or in canonical order (see :meth:`RiderModel.gain_vector`).

        Returns
        -------
        bool
        """
        return self.spectral_radius(gains) < 1.0
