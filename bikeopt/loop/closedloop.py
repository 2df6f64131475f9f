"""The rider-bicycle closed loop: simulation, derivatives and stability.

:class:`ClosedLoop` ties a bicycle at a speed, the neuromuscular filter and a rider model into
the discrete loop of CONVENTIONS.md (``dt = 5`` ms, everything at rest at ``k = 0``,
``y_k = C x_k``, ``a_k`` from information available at step ``k``,
``x_{k+1} = A x_k + B a_k + H w_k``). It chooses the form of the step map
(:mod:`bikeopt.loop.stepmap`): the 7-state delay-free form whenever it is exact (zero delay, or a
predictor with a perfect internal model), the general form with delay lines otherwise.

A remnant ``r_k`` [N m] may be added to the neural command: ``a_k = -K s_k + r_k``. It is part of
the motor command, so the efference copy that drives the internal model includes it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from bikeopt.errors import BikeoptInputError, require_positive
from bikeopt.loop.derivatives import adjoint_runner, pairs, runner
from bikeopt.loop.predictor import disturbance_filter, segments
from bikeopt.loop.stepmap import Structure, step_map
from bikeopt.model.bicycle import BicycleModel
from bikeopt.model.neuromuscular import NeuromuscularParameters, schwab2013
from bikeopt.model.plant import discrete_plant
from bikeopt.model.riders import RiderModel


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
def _columns(structure: Structure) -> ca.Function:
    """The step map evaluated on many (z, u) columns at once, built once per structure."""
    return step_map(structure).map(structure.n_state + structure.n_inputs)


class ClosedLoop:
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
    """

    def __init__(self, bicycle: BicycleModel, speed: float, rider: RiderModel,
                 neuromuscular: NeuromuscularParameters | None = None, dt: float = 0.005):
        require_positive("dt", dt)
        self.bicycle, self.speed, self.rider, self.dt = bicycle, float(speed), rider, float(dt)
        self.neuromuscular = neuromuscular or schwab2013()
        if rider.intrinsic == bicycle.has_heading:
            expected = ("the steering-perturbation bicycle (no heading)" if rider.intrinsic
                        else "a bicycle with heading (lateral problem)")
            raise BikeoptInputError("bicycle", bicycle.name, f"{expected} for the {rider.kind} "
                                    "model")
        self.plant = discrete_plant(bicycle, speed, self.neuromuscular, dt)
        steps = rider.delays.steps(dt)
        perfect = rider.internal_model is None or rider.internal_model == bicycle
        delay_free = rider.kind == "zero-delay" or (rider.predictor is not None and perfect)
        nch = len(rider.channels)
        self.structure = Structure(
            form="delay-free" if delay_free else "general", n=self.plant.A.shape[0],
            n_channels=nch, steps=tuple(0 for _ in steps) if delay_free else steps,
            predictor=None if delay_free else rider.predictor, intrinsic=rider.intrinsic)
        self.steps = steps
        p = self.plant
        params = [p.A.ravel("F"), p.B.ravel("F"), p.H]
        self.disturbance_taps = None
        self._tap_spectra = {}
        if delay_free and rider.predictor:
            self.disturbance_taps = disturbance_filter(p.A, p.H, steps,
                                                       smith=rider.predictor == "vdrop")
        if not delay_free and rider.predictor:
            internal = (p if perfect else
                        discrete_plant(rider.internal_model, speed, self.neuromuscular, dt))
            for seg in segments(internal.A, internal.B[:, 0], steps):
                params += [seg.Phi.ravel("F"), seg.G.ravel("F")]
            params += [internal.A[-2:, -2:].ravel("F"), internal.B[-2:, 0]]
        self.P = np.concatenate(params)
        assert self.P.size == self.structure.n_params

    @property
    def output_names(self) -> tuple:
        """Names of the simulated signals, in the order of the step map's outputs."""
        extra = ("T_ref", "T_int") if self.rider.intrinsic else ()
        fed_back = tuple(f"s_{c}" for c in self.rider.channels)
        return tuple(self.rider.channels) + ("a",) + extra + fed_back

    @property
    def output_units(self) -> tuple:
        from bikeopt.model.delays import CHANNEL_UNITS

        units = {**CHANNEL_UNITS, "a": "N m", "T_ref": "N m", "T_int": "N m"}
        units.update({f"s_{c}": u for c, u in CHANNEL_UNITS.items()})
        return tuple(units[n] for n in self.output_names)

    def step_function(self) -> ca.Function:
        """The CasADi step map ``(z, u, K, P) -> (z_next, out)`` of this loop's structure."""
        return step_map(self.structure)

    def inputs(self, w, remnant=None) -> np.ndarray:
        """Per-step inputs of the step map, one row per step, shape (N, n_inputs)."""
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
        U = np.zeros((w.size, self.structure.n_inputs))
        U[:, 0], U[:, 1] = w, r
        if self.disturbance_taps is not None:
            U[:, self.structure.e_offset:] = self._disturbance_error(w).T
        return U

    def _disturbance_error(self, w: np.ndarray) -> np.ndarray:
        """``E[i, k] = sum_l taps[i, l] w[k - l]`` by FFT, tap spectra cached per length."""
        from scipy.fft import irfft, next_fast_len, rfft

        n = next_fast_len(w.size + self.disturbance_taps.shape[1], real=True)
        if n not in self._tap_spectra:
            self._tap_spectra[n] = rfft(self.disturbance_taps, n, axis=1)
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
        run = runner(self.structure, order)
        _, out = run(np.zeros(run.nz), U, K, self.P)
        return out

    def derivatives(self, w, gains, remnant=None, order: int = 1):
        """Outputs and their exact derivatives with respect to every gain.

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

    def gradient(self, w, gains, output_gradient, remnant=None, out=None, adjoint=None
                 ) -> np.ndarray:
        """Gradient with respect to every gain of a cost on the outputs, by the adjoint method.

        One backward pass of the transposed loop, whatever the number of gains (about the cost
        of one simulation).

        Parameters
        ----------
        w : array_like, shape (N,)
        gains : dict or sequence
        output_gradient : ndarray, shape (N, n_outputs)
            Derivative of the cost with respect to every output at every step (columns of
            :attr:`output_names`).
        remnant : array_like, shape (N,), optional
        out : ndarray, shape (N, n_outputs), optional
            The nominal outputs at ``gains`` if already simulated (saves a run).
        adjoint : ndarray, optional
            :meth:`injection_gradient` of ``output_gradient`` if already computed.

        Returns
        -------
        ndarray, shape (n_gains,)
        """
        K = self.rider.gain_vector(gains)
        if out is None:
            out = self.run(self.inputs(w, remnant), K)
        mu = self.injection_gradient(output_gradient, K) if adjoint is None else adjoint
        sites, cols = zip(*self._gain_sites(), strict=True)
        # Element-wise products, not BLAS dots: threaded BLAS stalls on strided columns.
        return -np.einsum("ki,ki->i", out[:, list(cols)], mu[:, list(sites)])

    def _gain_sites(self) -> list[tuple[int, int]]:
        """Per gain: (injection input, output column of the signal it multiplies).

        ``a = -K s + r``: reflexive gain ``i`` multiplies ``s_i`` where the remnant ``r``
        enters; ``T_int = -(K_int_deltadot delta' + K_int_delta delta) + q``.
        """
        n_out, nch = len(self.output_names), self.structure.n_channels
        sites = [(0, n_out - nch + i) for i in range(nch)]
        if self.rider.intrinsic:
            sites += [(1, 1), (1, 3)]
        return sites

    def injection_gradient(self, output_gradient, K) -> np.ndarray:
        """Derivative of a cost with respect to the injections ``r_k`` (and ``q_k``).

        One backward pass of the transposed loop (:func:`bikeopt.loop.derivatives.adjoint_runner`).

        Returns
        -------
        ndarray, shape (N, 1 or 2)
        """
        back = adjoint_runner(self.structure)
        _, mu = back(np.zeros(back.nz), np.ascontiguousarray(output_gradient[::-1]),
                     np.asarray(K, dtype=float), self.P)
        return mu[::-1]

    def gain_sensitivities(self, out, K, columns=None) -> np.ndarray:
        """``d out / d K_i`` for every gain, by running the loop once per gain.

        Changing a gain by ``dK_i`` injects ``-dK_i m_i`` (``m_i`` the signal it multiplies in
        the nominal run ``out``) where the remnant (or ``q``) enters, so each sensitivity is the
        response of the same loop, from rest with ``w = 0``, to that injection.

        Parameters
        ----------
        out : ndarray, shape (N, n_outputs)
            Nominal outputs at ``K``.
        K : ndarray, shape (n_gains,)
        columns : sequence of int, optional
            Output columns to keep (all by default).

        Returns
        -------
        ndarray, shape (N, n_outputs or len(columns), n_gains)
        """
        return self._sensitivities(out, K, columns)[0].transpose(1, 2, 0)

    def _sensitivities(self, out, K, *columns) -> list[np.ndarray]:
        """:meth:`gain_sensitivities` stored gain-major, one contiguous array per column set.

        Parameters
        ----------
        columns : sequence of int, or None for all
            One or more sets of output columns.

        Returns
        -------
        list of ndarray, shape (n_gains, N, len(set)) each
        """
        K = np.asarray(K, dtype=float)
        N = out.shape[0]
        keep = [slice(None) if c is None else list(c) for c in columns]
        sites = self._gain_sites()
        U = np.zeros((N, self.structure.n_inputs))
        J = [np.empty((len(sites), N, out.shape[1] if c is None else len(c))) for c in columns]
        for i, (site, col) in enumerate(sites):
            U[:, 1 + site] = -out[:, col]
            r = self.run(U, K)
            for Jset, k in zip(J, keep, strict=True):
                Jset[i] = r[:, k]
            U[:, 1 + site] = 0.0
        return J

    def cost_hessian(self, out, K, output_gradient, output_curvature, adjoint=None
                     ) -> np.ndarray:
        """Exact Hessian of a cost ``C(out)`` whose curvature is diagonal in the outputs.

        ``d2C/dK_i dK_j = sum_k J_i' diag(c_k) J_j + g_k' d2out/dK_i dK_j``; the second term
        is ``-sum_k mu_site(i) dm_i/dK_j + mu_site(j) dm_j/dK_i`` with ``mu`` from one adjoint
        pass: ``1 + n_gains`` loop runs in all.

        Parameters
        ----------
        out : ndarray, shape (N, n_outputs)
            Nominal outputs at ``K``.
        output_gradient : ndarray, shape (N, n_outputs)
            ``dC/dout``.
        output_curvature : ndarray, shape (N, n_outputs)
            ``d2C/dout2`` (diagonal).
        adjoint : ndarray, optional
            :meth:`injection_gradient` of ``output_gradient`` if already computed (the
            gradient at the same gains needs the same pass).

        Returns
        -------
        ndarray, shape (n_gains, n_gains)
        """
        sites = self._gain_sites()
        sidx, cidx = (list(v) for v in zip(*sites, strict=True))
        curved = [int(c) for c in np.flatnonzero(np.any(output_curvature != 0.0, axis=0))]
        # Only the outputs the cost curves in and the fed-back signals enter the Hessian;
        # products over every output took most of its time.
        Jc, Jm = self._sensitivities(out, K, curved, cidx)  # (n_gains, N, len(set))
        n = len(sites)
        W = (Jc * output_curvature[None, :, curved]).reshape(n, -1)
        H = np.einsum("ia,ja->ij", W, Jc.reshape(n, -1))
        mu = self.injection_gradient(output_gradient, K) if adjoint is None else adjoint
        # cross[i, j] = sum_k mu_site(i),k * d m_i / d K_j
        cross = np.einsum("ki,jki->ij", mu[:, sidx], Jm)
        return H - cross - cross.T

    def matrices(self, gains):
        """Dense closed-loop matrices of the step map at ``gains``.

        Returns
        -------
        A_cl : ndarray, shape (n_state, n_state)
        B_cl : ndarray, shape (n_state, n_inputs)
        C_cl : ndarray, shape (n_outputs, n_state)
        D_cl : ndarray, shape (n_outputs, n_inputs)
            ``z_{k+1} = A_cl z_k + B_cl u_k``, ``out_k = C_cl z_k + D_cl u_k``.
        """
        K = self.rider.gain_vector(gains)
        nz, nu = self.structure.n_state, self.structure.n_inputs
        # The map is linear in (z, u): its columns are its responses to unit vectors.
        seeds = np.eye(nz + nu)
        zn, out = _columns(self.structure)(seeds[:nz], seeds[nz:], K, self.P)
        zn, out = np.asarray(zn), np.asarray(out)
        return zn[:, :nz], zn[:, nz:], out[:, :nz], out[:, nz:]

    def spectral_radius(self, gains) -> float:
        """Largest eigenvalue magnitude of the closed-loop map (< 1: stable)."""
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
        return self.spectral_radius(gains) < 1.0
