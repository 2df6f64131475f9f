"""IPOPT through ``casadi.nlpsol`` on a cost given as numeric value, gradient and Hessian.

The gray-box cost is evaluated by bikeopt's compiled loop maps (not by a CasADi expression), so
it enters ``nlpsol`` as a :class:`casadi.Callback` whose Jacobian is a gradient callback whose
Jacobian is the exact Hessian. IPOPT then runs with ``hessian_approximation = exact``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class _Base(ca.Callback):
    def __init__(self, name, n, fn):
        ca.Callback.__init__(self)
        self.n, self.fn = n, fn
        self.construct(name, {"enable_fd": False})


class _Hessian(_Base):
    """Inputs ``(x, f, g)``; outputs ``(dg/dx, dg/df)``."""

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        return [ca.Sparsity.dense(self.n, 1), ca.Sparsity.dense(1, 1),
                ca.Sparsity.dense(1, self.n)][i]

    def get_sparsity_out(self, i):
        return [ca.Sparsity.dense(self.n, self.n), ca.Sparsity.dense(self.n, 1)][i]

    def eval(self, arg):
        return [self.fn(np.asarray(arg[0]).ravel()), np.zeros((self.n, 1))]


class _Gradient(_Base):
    """Inputs ``(x, f)``; output ``df/dx`` (1 x n)."""

    def __init__(self, name, n, fn, hess):
        self._hess_fn = hess
        super().__init__(name, n, fn)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return [ca.Sparsity.dense(self.n, 1), ca.Sparsity.dense(1, 1)][i]

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self.n)

    def eval(self, arg):
        return [self.fn(np.asarray(arg[0]).ravel()).reshape(1, -1)]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._hess = _Hessian(name, self.n, self._hess_fn)
        return self._hess


class Objective(_Base):
    """A scalar cost ``f(x)`` with exact gradient and Hessian for ``nlpsol``.

    Parameters
    ----------
    n : int
        Number of decision variables.
    value, gradient, hessian : callable
        ``value(x) -> float``, ``gradient(x) -> (n,)``, ``hessian(x) -> (n, n)``, each of a
        float array ``x`` of shape (n,); ``value`` may return NaN (IPOPT then shortens its
        step).
    name : str
        Name of the CasADi function (and of its gradient and Hessian callbacks).
    """

    def __init__(self, n, value, gradient, hessian, name="gray_box_cost"):
        self._grad_fn, self._hess_fn = gradient, hessian
        super().__init__(name, n, value)

    def get_n_in(self):
        """CasADi callback: one input, ``x``."""
        return 1

    def get_n_out(self):
        """CasADi callback: one output, ``f``."""
        return 1

    def get_sparsity_in(self, i):
        """CasADi callback: ``x`` is a dense (n, 1) column.

        Parameters
        ----------
        i : int
            Index of the input ``x`` (0, the only one).

        Returns
        -------
        casadi.Sparsity
        """
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        """CasADi callback: ``f`` is a dense scalar.

        Parameters
        ----------
        i : int
            Index of the output ``f`` (0, the only one).

        Returns
        -------
        casadi.Sparsity
        """
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg):
        """CasADi callback: the cost at ``x``.

        Parameters
        ----------
        arg : list of casadi.DM
            ``[x]``, shape (n, 1).

        Returns
        -------
        list of float
            ``[value(x)]``.
        """
        return [self.fn(np.asarray(arg[0]).ravel())]

    def has_jacobian(self):
        """CasADi callback: the Jacobian (the gradient) is supplied, not finite differences."""
        return True

    def get_jacobian(self, name, inames, onames, opts):
        """CasADi callback: the gradient as a callback whose own Jacobian is the Hessian.

        Parameters
        ----------
        name : str
            Name CasADi gives the Jacobian function.
        inames, onames : list of str
            Its input and output names (CasADi's; not needed here).
        opts : dict
            Its options (not needed here).

        Returns
        -------
        casadi.Callback
            Inputs ``(x, f)``, output ``df/dx`` of shape (1, n). It is kept on ``self`` so
            that Python does not collect it while CasADi uses it.
        """
        self._grad = _Gradient(name, self.n, self._grad_fn, self._hess_fn)
        return self._grad


def solve(objective: Objective, x0, lower, upper, options: dict | None = None):
    """Minimize with IPOPT from ``x0`` within bounds (``options`` override the defaults).

    Parameters
    ----------
    objective : Objective
        The cost and its exact derivatives.
    x0 : array_like, shape (n,)
        Start.
    lower, upper : array_like, shape (n,)
        Bounds on ``x`` (``-inf`` / ``inf``: none).
    options : dict, optional
        ``nlpsol`` options (``ipopt.*`` for IPOPT itself) that replace the defaults: exact
        Hessian, ``tol`` 1e-12, ``acceptable_tol`` 1e-9, ``max_iter`` 200, ``mu_init`` 1e-3,
        no output.

    Returns
    -------
    x : ndarray, shape (n,)
        The last iterate (also when IPOPT did not succeed).
    stats : dict
        ``success``, ``return_status``, ``iter_count`` and ``f``, the cost at ``x``.
    """
    x = ca.MX.sym("x", objective.n)
    # V_N is about 1e-5 to 1e-3, so IPOPT's default barrier of 0.1 outweighs it and the first
    # iterations only centre the gains between their bounds; 1e-3 keeps some centring, which
    # found lower optima than no centring at all (docs/decisions.md).
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "show_eval_warnings": False,
            "ipopt.hessian_approximation": "exact", "ipopt.tol": 1e-12,
            "ipopt.acceptable_tol": 1e-9, "ipopt.max_iter": 200, "ipopt.mu_init": 1e-3}
    opts.update(options or {})
    solver = ca.nlpsol("gray_box", "ipopt", {"x": x, "f": objective(x)}, opts)
    res = solver(x0=np.asarray(x0, dtype=float), lbx=np.asarray(lower, dtype=float),
                 ubx=np.asarray(upper, dtype=float))
    stats = solver.stats()
    return np.asarray(res["x"]).ravel(), {
        "success": bool(stats.get("success", False)),
        "return_status": str(stats.get("return_status", "unknown")),
        "iter_count": int(stats.get("iter_count", -1)),
        "f": float(res["f"]),
    }
