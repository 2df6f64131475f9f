"""Exact derivatives of the plant's zero-order hold with respect to the neuromuscular filter.

``omega_c`` and ``zeta`` enter the combined bicycle + neuromuscular plant's continuous matrices;
its discrete ``A``, ``B`` are the blocks of ``expm([[A, B], [0, 0]] dt)``. Their first and second
derivatives come from one block-triangular matrix exponential (Najfeld & Havel 1995), exact to
rounding: :func:`taylor_expm`, :func:`neuromuscular_derivatives`.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from bikeopt.model.plant import continuous_plant


def taylor_expm(M: np.ndarray, E: list, E2: dict) -> tuple[list, dict]:
    """First and second derivatives of ``expm(M(theta))`` from one matrix exponential.

    ``E[p] = dM/dtheta_p``, ``E2[p, q] = d2M/dtheta_p dtheta_q`` (missing: zero). The
    exponential of ``X = M + sum_p E_p t_p + 1/2 sum_pq E2_pq t_p t_q`` in the algebra of
    polynomials in ``t`` truncated after degree 2 is a block-triangular matrix exponential
    (Najfeld & Havel 1995); its coefficient of ``t_p t_q`` is the second derivative (halved
    on the diagonal) and that of ``t_p`` the first.

    Parameters
    ----------
    M : ndarray, shape (n, n)
    E : list of ndarray, shape (n, n)
    E2 : dict of (int, int) -> ndarray, shape (n, n)

    Returns
    -------
    d1 : list of ndarray, shape (n, n)
        ``d expm(M) / d theta_p``.
    d2 : dict of (int, int) -> ndarray, shape (n, n)
        ``d2 expm(M) / d theta_p d theta_q``, both orders of ``p, q``.
    """
    n, P = M.shape[0], len(E)
    monos = [()] + [(p,) for p in range(P)] + [(p, q) for p in range(P) for q in range(p, P)]
    index = {m: i for i, m in enumerate(monos)}
    terms = [((), M)] + [((p,), E[p]) for p in range(P)]
    terms += [((p, q), D) for (p, q), D in E2.items() if p <= q]
    big = np.zeros((len(monos) * n, len(monos) * n))
    for m_in in monos:
        for m_x, X in terms:
            prod = tuple(sorted(m_in + m_x))
            if prod in index:
                scale = 0.5 if (len(m_x) == 2 and m_x[0] == m_x[1]) else 1.0
                r, c = index[prod], index[m_in]
                big[r * n:(r + 1) * n, c * n:(c + 1) * n] += scale * X
    col = expm(big)[:, :n]

    def coef(m):
        i = index[m]
        return col[i * n:(i + 1) * n]

    d1 = [coef((p,)) for p in range(P)]
    d2 = {}
    for p in range(P):
        for q in range(p, P):
            d2[p, q] = d2[q, p] = coef((p, q)) * (2.0 if p == q else 1.0)
    return d1, d2


def neuromuscular_derivatives(loop, names) -> dict:
    """First and second derivatives of a loop's discrete plant by the filter's parameters.

    Parameters
    ----------
    loop : ClosedLoop
        Its bicycle, speed, filter and step.
    names : sequence of {"omega_c", "zeta"}

    Returns
    -------
    dict
        ``names``; ``d1``: per name ``(dA, dB)`` with ``dB`` the column of ``a``; ``d2``: per
        index pair ``(d2A, d2B)``.
    """
    names = list(names)
    A, B, _, _, _ = continuous_plant(loop.bicycle, loop.speed, loop.neuromuscular)
    n, dt = A.shape[0], loop.dt
    w, z = loop.neuromuscular.omega_c, loop.neuromuscular.zeta
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A * dt, B[:, 0] * dt

    def dM(dA22, db):
        D = np.zeros_like(M)
        D[n - 2:n, n - 2:n] = np.asarray(dA22) * dt
        D[n - 2:n, n] = np.asarray(db) * dt
        return D

    first = {"omega_c": dM([[0, 0], [-2 * w, -2 * z]], [0, 2 * w]),
             "zeta": dM([[0, 0], [0, -2 * w]], [0, 0])}
    second = {("omega_c", "omega_c"): dM([[0, 0], [-2, 0]], [0, 2]),
              ("omega_c", "zeta"): dM([[0, 0], [0, -2]], [0, 0]),
              ("zeta", "omega_c"): dM([[0, 0], [0, -2]], [0, 0])}
    E = [first[nm] for nm in names]
    E2 = {(i, j): second[a, b] for i, a in enumerate(names) for j, b in enumerate(names)
          if (a, b) in second}
    d1, d2 = taylor_expm(M, E, E2)
    split = [(D[:n, :n], D[:n, n]) for D in d1]
    split2 = {k: (D[:n, :n], D[:n, n]) for k, D in d2.items()}
    return {"names": names, "d1": split, "d2": split2}

