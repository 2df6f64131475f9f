"""Forward sensitivities of the loop with respect to the gains, as CasADi step maps.

The loop is linear in its state for fixed gains, so the first and second derivatives of the state
with respect to the gains obey linear recursions of the same shape as the loop itself. They are
derived symbolically from the step map by forward directional derivatives (``casadi.jtimes``):

- ``S_i' = f_z S_i + f_{K_i}``,
- ``S_ij' = f_z S_ij + f_{zK_j} S_i + f_{zK_i} S_j + f_{K_i K_j}`` (``f_zz = 0``),

and the same for the outputs. One augmented map propagates the state, ``n_g`` first-order and
``n_g (n_g + 1) / 2`` second-order sensitivities, so a run returns the outputs, their exact
Jacobian and their exact second derivatives with respect to every gain.
"""

from __future__ import annotations

import functools
import hashlib

import casadi as ca
import numpy as np

from bikeopt.loop.compile import LoopRunner
from bikeopt.loop.layout import Layout
from bikeopt.loop.stepmap import step_map


def layout_key(layout: Layout) -> str:
    """A short name for a layout that is the same in every process (unlike ``hash``).

    Parameters
    ----------
    layout : Layout
        The loop's layout.

    Returns
    -------
    str
        The first 10 hexadecimal digits of the SHA-1 of :attr:`Layout.key`.
    """
    return hashlib.sha1(layout.key.encode()).hexdigest()[:10]


def pairs(n: int) -> list[tuple[int, int]]:
    """Index pairs ``(i, j)``, ``i <= j``, in the order of the second-order blocks.

    Parameters
    ----------
    n : int
        Number of gains.

    Returns
    -------
    list of (int, int)
        ``n (n + 1) / 2`` pairs, row by row: ``(0, 0), (0, 1), ..., (1, 1), ...``.
    """
    return [(i, j) for i in range(n) for j in range(i, n)]


@functools.lru_cache(maxsize=64)
def augmented_map(layout: Layout, order: int) -> ca.Function:
    """Step map of the state and its sensitivities up to ``order`` (0, 1 or 2).

    The augmented state is ``[z, S_0, ..., S_{g-1}, S_00, S_01, ...]`` and the augmented output
    ``[out, dout/dK_0, ..., d2out/dK_0dK_0, ...]``, each block of the length of ``z`` or ``out``.

    Parameters
    ----------
    layout : Layout
        The loop's layout.
    order : {0, 1, 2}
        Highest derivative order; 0 is the step map itself.

    Returns
    -------
    casadi.Function
        ``(z, u, K, P) -> (z_next, out)`` on the augmented state and output.
    """
    f = step_map(layout)
    if order == 0:
        return f
    nz, ng = layout.n_state, layout.n_gains
    z, u = ca.SX.sym("z", nz), ca.SX.sym("u", layout.n_inputs)
    K, P = ca.SX.sym("K", ng), ca.SX.sym("P", layout.n_params)
    S = [ca.SX.sym(f"S{i}", nz) for i in range(ng)]
    zn, out = f(z, u, K, P)
    eye = ca.SX.eye(ng)
    zK = ca.vertcat(z, K)
    dz = [ca.jtimes(zn, zK, ca.vertcat(S[i], eye[:, i])) for i in range(ng)]
    do = [ca.jtimes(out, zK, ca.vertcat(S[i], eye[:, i])) for i in range(ng)]
    states, outs, syms = [zn] + dz, [out] + do, [z] + S
    if order == 2:
        for i, j in pairs(ng):
            Sij = ca.SX.sym(f"S{i}_{j}", nz)
            syms.append(Sij)
            arg = ca.vertcat(z, K, S[i])
            seed = ca.vertcat(S[j], eye[:, j], Sij)
            states.append(ca.jtimes(dz[i], arg, seed))
            outs.append(ca.jtimes(do[i], arg, seed))
    name = f"sens{order}_{layout_key(layout)}"
    return ca.Function(name, [ca.vertcat(*syms), u, K, P],
                       [ca.vertcat(*states), ca.vertcat(*outs)], ["z", "u", "K", "P"],
                       ["z_next", "out"])


@functools.lru_cache(maxsize=64)
def runner(layout: Layout, order: int) -> LoopRunner:
    """A (compiled when possible) whole-run evaluator of :func:`augmented_map`, cached.

    Parameters
    ----------
    layout : Layout
        The loop's layout.
    order : {0, 1, 2}
        Highest derivative order.

    Returns
    -------
    LoopRunner
    """
    f = augmented_map(layout, order)
    if order == 0:
        f = ca.Function(f"step_{layout_key(layout)}", f.sx_in(), f.call(f.sx_in()),
                        f.name_in(), f.name_out())
    return LoopRunner(f)



@functools.lru_cache(maxsize=64)
def adjoint_runner(layout: Layout) -> LoopRunner:
    """The transposed loop, run backwards, for the gradient of any cost on the outputs.

    For fixed gains the loop is linear, so its adjoint does not depend on the trajectory: with
    ``g_k`` the derivative of the cost with respect to ``out_k``, the adjoint state obeys
    ``lambda_k = f_z' lambda_{k+1} + h_z' g_k`` and the derivative of the cost with respect to
    the injections ``[r_k(, q_k)]`` is ``f_v' lambda_{k+1} + h_v' g_k``. A gain multiplies a
    signal of the nominal run where the injection enters (``a = -K s + r``,
    ``T_int = -K_int x + q``), so ``dJ/dK_i = -sum_k s_{i,k} dJ/dr_k``.
    The map is run over reversed steps with per-step input ``g_k``.

    Parameters
    ----------
    layout : Layout
        The loop's layout.

    Returns
    -------
    LoopRunner
        ``(lambda, g, K, P) -> (lambda_prev, dJ/d u_c)`` per (reversed) step, for the input
        columns ``c`` of :attr:`Layout.injection_columns` (``r``, ``q``, the state inputs).
    """
    f = step_map(layout)
    nz, nu, no = layout.n_state, layout.n_inputs, layout.n_outputs
    cols = layout.injection_columns
    z, u = ca.SX.sym("z", nz), ca.SX.sym("u", nu)
    K, P = ca.SX.sym("K", layout.n_gains), ca.SX.sym("P", layout.n_params)
    lam, g = ca.SX.sym("lam", nz), ca.SX.sym("g", no)
    zn, out = f(z, u, K, P)
    scalar = ca.dot(lam, zn) + ca.dot(g, out)
    d_z = ca.gradient(scalar, z)
    d_u = ca.gradient(scalar, u)
    d_v = ca.vertcat(*[d_u[c] for c in cols])
    # Linear loop: the derivatives hold no z or u; substituting zeros makes that explicit.
    d_z, d_v = ca.substitute([d_z, d_v], [z, u], [ca.SX.zeros(nz), ca.SX.zeros(nu)])
    fn = ca.Function(f"adj_{layout_key(layout)}", [lam, g, K, P], [d_z, d_v],
                     ["z", "u", "K", "P"], ["z_next", "out"])
    return LoopRunner(fn)


class DerivativeRoutes:
    """The derivative routes of :class:`~bikeopt.loop.closedloop.ClosedLoop` that fits use.

    A gain ``K_i`` multiplies a fed-back signal where the remnant (or, for the intrinsic gains,
    the injection ``q``) enters, so every derivative with respect to the gains reduces to runs
    of the same loop with an injected input: the adjoint gradient (one backward pass),
    injection sensitivities (one run per gain) and the exact cost Hessian built from both.
    A mixin: it uses the loop's ``layout``, ``rider``, ``output_names``, ``P``, ``run`` and
    ``inputs``.
    """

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
        n_out, nch = len(self.output_names), self.layout.n_channels
        sites = [(0, n_out - nch + i) for i in range(nch)]
        if self.rider.intrinsic:
            sites += [(1, 1), (1, 3)]
        return sites

    def injection_gradient(self, output_gradient, K) -> np.ndarray:
        """Derivative of a cost with respect to the injections ``r_k`` (and ``q_k``).

        One backward pass of the transposed loop (:func:`bikeopt.loop.derivatives.adjoint_runner`).

        Parameters
        ----------
        output_gradient : ndarray, shape (N, n_outputs)
            Derivative of the cost with respect to every output at every step.
        K : ndarray, shape (n_gains,)
            All gains in canonical order.

        Returns
        -------
        ndarray, shape (N, 1 or 2)
            ``dJ/dr_k`` (and ``dJ/dq_k`` for the cocontraction model) at every step.
        """
        back = adjoint_runner(self.layout)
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
        U = np.zeros((N, self.layout.n_inputs))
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
        K : ndarray, shape (n_gains,)
            All gains in canonical order.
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
