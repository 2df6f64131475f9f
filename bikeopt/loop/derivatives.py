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

from bikeopt.loop.compile import LoopRunner
from bikeopt.loop.stepmap import Structure, step_map


def structure_key(structure: Structure) -> str:
    """A short name for a structure that is the same in every process (unlike ``hash``)."""
    return hashlib.sha1(repr(structure).encode()).hexdigest()[:10]


def pairs(n: int) -> list[tuple[int, int]]:
    """Index pairs ``(i, j)``, ``i <= j``, in the order of the second-order blocks."""
    return [(i, j) for i in range(n) for j in range(i, n)]


@functools.lru_cache(maxsize=64)
def augmented_map(structure: Structure, order: int) -> ca.Function:
    """Step map of the state and its sensitivities up to ``order`` (0, 1 or 2).

    The augmented state is ``[z, S_0, ..., S_{g-1}, S_00, S_01, ...]`` and the augmented output
    ``[out, dout/dK_0, ..., d2out/dK_0dK_0, ...]``, each block of the length of ``z`` or ``out``.
    """
    f = step_map(structure)
    if order == 0:
        return f
    nz, ng = structure.n_state, structure.n_gains
    z, u = ca.SX.sym("z", nz), ca.SX.sym("u", structure.n_inputs)
    K, P = ca.SX.sym("K", ng), ca.SX.sym("P", structure.n_params)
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
    name = f"sens{order}_{structure_key(structure)}"
    return ca.Function(name, [ca.vertcat(*syms), u, K, P],
                       [ca.vertcat(*states), ca.vertcat(*outs)], ["z", "u", "K", "P"],
                       ["z_next", "out"])


@functools.lru_cache(maxsize=64)
def runner(structure: Structure, order: int) -> LoopRunner:
    """A (compiled when possible) whole-run evaluator of :func:`augmented_map`, cached."""
    f = augmented_map(structure, order)
    if order == 0:
        f = ca.Function(f"step_{structure_key(structure)}", f.sx_in(), f.call(f.sx_in()),
                        f.name_in(), f.name_out())
    return LoopRunner(f)



@functools.lru_cache(maxsize=64)
def adjoint_runner(structure: Structure) -> LoopRunner:
    """The transposed loop, run backwards, for the gradient of any cost on the outputs.

    For fixed gains the loop is linear, so its adjoint does not depend on the trajectory: with
    ``g_k`` the derivative of the cost with respect to ``out_k``, the adjoint state obeys
    ``lambda_k = f_z' lambda_{k+1} + h_z' g_k`` and the derivative of the cost with respect to
    the injections ``[r_k(, q_k)]`` is ``f_v' lambda_{k+1} + h_v' g_k``. A gain multiplies a
    signal of the nominal run where the injection enters (``a = -K s + r``,
    ``T_int = -K_int x + q``), so ``dJ/dK_i = -sum_k s_{i,k} dJ/dr_k``.
    The map is run over reversed steps with per-step input ``g_k``.
    """
    f = step_map(structure)
    nz, nu, no = structure.n_state, structure.n_inputs, structure.n_outputs
    n_inj = 2 if structure.intrinsic else 1
    z, u = ca.SX.sym("z", nz), ca.SX.sym("u", nu)
    K, P = ca.SX.sym("K", structure.n_gains), ca.SX.sym("P", structure.n_params)
    lam, g = ca.SX.sym("lam", nz), ca.SX.sym("g", no)
    zn, out = f(z, u, K, P)
    scalar = ca.dot(lam, zn) + ca.dot(g, out)
    d_z = ca.gradient(scalar, z)
    d_v = ca.gradient(scalar, u)[1: 1 + n_inj]
    # Linear loop: the derivatives hold no z or u; substituting zeros makes that explicit.
    d_z, d_v = ca.substitute([d_z, d_v], [z, u], [ca.SX.zeros(nz), ca.SX.zeros(nu)])
    fn = ca.Function(f"adj_{structure_key(structure)}", [lam, g, K, P], [d_z, d_v],
                     ["z", "u", "K", "P"], ["z_next", "out"])
    return LoopRunner(fn)
