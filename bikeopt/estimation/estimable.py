"""What the data determine: named functions of the parameters, with estimates and intervals.

A fit's parameters need not be determined one by one. With torque feedback and a perfect
internal model, feedback of the perfectly predicted torque around the neuromuscular filter
gives the outputs

    T'' + 2 zeta omega_c T' + omega_c^2 (1 + K_Tdelta) T = -omega_c^2 sum_i K_i s_i,

so they depend on ``omega_c^2 (1 + K_Tdelta)``, ``zeta omega_c`` and ``omega_c^2 K_i`` only: the
filter, ``K_Tdelta`` and every gain slide along an exact one-parameter family
(docs/structure.md), while the *normalized gains* ``K_i / (1 + K_Tdelta)`` and the two filter
combinations stay put. Those are the quantities a fit reports for such a rider
(:func:`structure_quantities`), whether the filter was fitted or held: with the filter held
at the thesis's values the raw gains inherit its error, the normalized ones much less
(issue 23).

Where no structure is known, the exact Hessian at the estimate says what is determined: its
eigen-directions in the identifiability analysis's scaled coordinates ``theta_i / s_i``
(:meth:`GrayBoxCost.scales`) are combinations ``E_k``, each with its predicted standard
deviation; the null space and the weak directions are named too, as not determined
(:func:`eigen_quantities`).

Intervals (:func:`quantity_intervals`): a quantity ``g(theta, h)`` of the free parameters
``theta`` and the held ones ``h`` has the noise variance ``J V J'`` with ``J = dg/dtheta`` (exact,
from CasADi) and ``V = H^+ S H^+ / N^2`` the noise-model covariance of
:mod:`bikeopt.estimation.parametric` formed with the pseudo-inverse of the Hessian on its
identified subspace: finite for a ``g`` orthogonal to the null space, which a quantity that
the family leaves unchanged is, and infinite otherwise (:func:`combinations.estimable`). A
held parameter's range moves ``g`` by ``(J A + dg/dh) (U - h0)`` (``A`` the estimate's
sensitivity, :mod:`bikeopt.estimation.held`), carried as the parameters' intervals carry it.
A quantity is *determined* when its interval's half-width over 1.96 is at most
:data:`DETERMINED_RTOL` of its value (the identifiability analysis's criterion).

The problem can name more quantities (``IdentificationProblem.quantities``): expressions in
the parameter names with ``+ - * / **``, ``sqrt``, ``exp``, ``log`` and ``pi``
(:func:`bikeopt.estimation.expressions.parse_expression`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from bikeopt.estimation.combinations import estimable, pseudo_covariance
from bikeopt.estimation.expressions import parse_expression, symbols_of
from bikeopt.estimation.held import quantiles, sample_quantiles
from bikeopt.estimation.result import clean
from bikeopt.estimation.robust import normal_critical_value

DETERMINED_RTOL = 0.1
"""A quantity is determined when its standard deviation is at most this share of ``|value|``
(the identifiability analysis's threshold on a parameter's scaled standard deviation)."""

LEVEL = 0.95

NULL_RTOL = 1e-9
"""Eigenvalues of the equilibrated score covariance below this fraction of the largest span the
null space of the quantities' covariance (:func:`noise_covariance`): a standard deviation of at
least 3e4 times the best-determined direction's, in equilibrated units. The same tolerance
drops the projected Hessian's null directions from its pseudo-inverse."""

STRUCTURE_RTOL = 1e-2
"""A structure quantity may load this much on the null space and still be estimable: the
continuous-time invariants (``K_i/(1+K_Tdelta)``, ...) are those of the discrete loop's family
to the ZOH's order, about 1e-3 in their gradients; along the family over 1.7-2.7 Hz they change
by about 1e-4 of their value (``tests/test_estimable.py``), far below their noise. A raw gain
loads at order 1."""

INTRINSIC_PREFIX = "K_int_"
"""Gains that act beside the neuromuscular filter (cocontraction), not through it."""


@dataclass(frozen=True)
class Quantity:
    """A named function of a fit's parameters with its estimate and 95 % interval.

    Attributes
    ----------
    name : str
        ``K_phi/(1+K_Tdelta)``, ``omega_c^2(1+K_Tdelta)``, ``E1``, or a problem's own name.
    expression : str
        The function, in the parameters' names (an eigen-combination's loadings).
    unit : str
        Its unit (``-`` when it has none or it is a combination of scaled parameters).
    kind : {"structure", "eigen", "problem"}
        Known from the model's structure, an eigen-direction of the Hessian, or asked for by
        the problem.
    value : float
        At the estimate (and the held parameters at their held values).
    std : float
        Standard deviation: noise, and the held parameters' ranges where there are any
        (inf: not estimable, the quantity moves along a null direction).
    lower, upper : float
        Its 95 % interval (the noise-only Wald interval where no range is held; the range's
        quantiles otherwise; infinite when not estimable).
    std_noise : float
        The noise's share of :attr:`std`.
    determined : bool
        ``std <= DETERMINED_RTOL |value|`` (eigen-combinations: in their scaled units).
    """

    name: str
    expression: str
    unit: str
    kind: str
    value: float
    std: float
    lower: float
    upper: float
    std_noise: float
    determined: bool

    def to_dict(self) -> dict:
        """JSON-ready (infinities as None)."""
        return clean({"expression": self.expression, "unit": self.unit, "kind": self.kind,
                      "value": self.value, "std": self.std, "interval": [self.lower,
                                                                         self.upper],
                      "std_noise": self.std_noise, "determined": self.determined})

    @classmethod
    def from_dict(cls, name: str, data: dict) -> Quantity:
        """The inverse of :meth:`to_dict`.

        Parameters
        ----------
        name : str
        data : dict

        Returns
        -------
        Quantity
        """
        def num(v, missing=float("nan")):
            return missing if v is None else float(v)
        lo, hi = data.get("interval") or (None, None)
        return cls(name=name, expression=data["expression"], unit=data.get("unit", "-"),
                   kind=data.get("kind", "structure"), value=num(data.get("value")),
                   std=num(data.get("std"), float("inf")), lower=num(lo, -float("inf")),
                   upper=num(hi, float("inf")), std_noise=num(data.get("std_noise"),
                                                              float("inf")),
                   determined=bool(data.get("determined")))


def structure_quantities(names, units: dict) -> list[tuple[str, str, str]]:
    """The quantities the torque-feedback family leaves unchanged, for these parameters.

    Parameters
    ----------
    names : collection of str
        Every parameter the quantities may use (free, held and fixed), e.g. the gains with
        ``omega_c`` and ``zeta``.
    units : dict of str -> str
        Units of the gains.

    Returns
    -------
    list of (name, expression, unit)
        Empty when ``K_Tdelta`` is not among ``names``: without torque feedback there is no
        family and the gains are the quantities. Intrinsic gains (``K_int_*``) act beside the
        filter and are not normalized.
    """
    names = set(names)
    if "K_Tdelta" not in names:
        return []
    out = [(f"{g}/(1+K_Tdelta)", f"{g} / (1 + K_Tdelta)", units.get(g, "-"))
           for g in sorted(names, key=_gain_order)
           if g.startswith("K_") and g != "K_Tdelta" and not g.startswith(INTRINSIC_PREFIX)]
    if "omega_c" in names:
        out.append(("omega_c^2(1+K_Tdelta)", "omega_c**2 * (1 + K_Tdelta)", "rad^2/s^2"))
        if "zeta" in names:
            out.append(("zeta*omega_c", "zeta * omega_c", "rad/s"))
    return out


_ORDER = ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_psi")


def _gain_order(g: str):
    return (_ORDER.index(g) if g in _ORDER else len(_ORDER), g)


@dataclass(frozen=True)
class FitPoint:
    """Everything the quantities of one fit need, at its estimate.

    Attributes
    ----------
    free : tuple of str
        Free parameters (the estimate's order).
    theta : ndarray, shape (p,)
        The estimate.
    values : dict of str -> float
        Every parameter's value: free, held (at their held values) and fixed (gains and the
        neuromuscular filter where not free).
    cov : ndarray, shape (p, p)
        Noise covariance of the free parameters, finite on the identified subspace; a gain at
        a bound is treated as free (its local curvature, the data's pull).
    null : NullSpace
        Of the score covariance (:func:`noise_covariance`).
    held : tuple of (name, value, lower, upper)
        Held parameters and their stated ranges.
    sensitivity : ndarray, shape (p, k)
        ``d theta_hat / d h`` for the held parameters (zeros when none).
    scales : ndarray, shape (p,)
        The identifiability analysis's scales.
    hessian : ndarray, shape (p, p)
    draws : tuple of ndarray or None
        ``(h, moves)`` of :func:`bikeopt.estimation.held.with_held`: held values, shape (n, k),
        and the estimate re-optimised over them, as moves, shape (n, p). None: linear in
        :attr:`sensitivity`.
    """

    free: tuple
    theta: np.ndarray
    values: dict
    cov: np.ndarray
    null: object
    held: tuple
    sensitivity: np.ndarray
    scales: np.ndarray
    hessian: np.ndarray
    draws: tuple | None = None


def noise_covariance(hessian, score_cov, n_samples: int):
    """The noise covariance of the estimate on its identified subspace, and the null space.

    The null space is that of the score covariance ``S``: the scores vanish along a direction
    the outputs do not depend on, exactly (to rounding) even where the exact Hessian does not,
    whose residual curvature along an exact family is noise (at one fit's estimate its
    smallest equilibrated eigenvalue was 8e-7 along the torque-feedback family). On the
    complement ``P`` of that null space, ``V = (P H P)^+ S (P H P)^+ / N^2``: any generalized
    inverse gives an estimable function the same variance.

    Parameters
    ----------
    hessian : ndarray, shape (p, p)
        Exact Hessian of ``V_N``.
    score_cov : ndarray, shape (p, p)
        ``Var(sum_t g_t)`` under the noise model (:func:`parametric.score_covariance`).
    n_samples : int
        ``N``.

    Returns
    -------
    cov : ndarray, shape (p, p)
        Every parameter free, a gain at its bound too (its local curvature, the data's pull).
    null : NullSpace
    """
    S = np.asarray(score_cov, dtype=float)
    _, null, _ = pseudo_covariance(S, NULL_RTOL)
    d = null.d
    U = null.unit
    P = np.eye(U.shape[0]) - U @ U.T
    Hs = P @ (np.asarray(hessian, dtype=float) / np.outer(d, d)) @ P
    lam, V = np.linalg.eigh(0.5 * (Hs + Hs.T))
    keep = np.abs(lam) > NULL_RTOL * np.abs(lam).max()
    Hp = (V[:, keep] / lam[keep]) @ V[:, keep].T
    c = Hp @ (S / np.outer(d, d)) @ Hp / float(n_samples) ** 2 / np.outer(d, d)
    return 0.5 * (c + c.T), null


def quantity_intervals(point: FitPoint, specs, kind: str, level: float = LEVEL,
                       seed: int = 0) -> dict:
    """Estimates and intervals of named quantities at a fit's estimate (module docstring).

    Parameters
    ----------
    point : FitPoint
    specs : sequence of (name, expression, unit)
    kind : str
        :attr:`Quantity.kind` of these.
    level : float
    seed : int
        Seed of the quadrature over held ranges.

    Returns
    -------
    dict of str -> Quantity
    """
    z = normal_critical_value(level)
    symbols = symbols_of(point.values)
    free = [symbols[n] for n in point.free]
    held = [symbols[h[0]] for h in point.held]
    x = ca.vertcat(*free, *held) if held else ca.vertcat(*free)
    others = [n for n in point.values if n not in point.free
              and n not in {h[0] for h in point.held}]
    values_x = np.array([point.values[n] for n in point.free]
                        + [h[1] for h in point.held])
    values_o = [point.values[n] for n in others]
    out = {}
    for name, text, unit in specs:
        expr = parse_expression(text, symbols)
        expr = ca.SX(expr) if not isinstance(expr, ca.SX) else expr
        o = [symbols[n] for n in others]
        f = ca.Function("q", [x, ca.vertcat(*o) if o else ca.SX(0, 1)],
                        [expr, ca.jacobian(expr, x)])
        v, grad = f(values_x, values_o if o else np.zeros((0, 1)))
        value = float(v)
        grad = np.asarray(grad, dtype=float).ravel()
        J, Jh = grad[: len(point.free)], grad[len(point.free):]
        if np.isfinite(value) and not np.any(grad):
            continue  # a function of fixed parameters only: known by assumption, not data
        if not np.isfinite(value) or not np.all(np.isfinite(grad)):
            out[name] = Quantity(name, text, unit, kind, value, float("nan"), float("nan"),
                                 float("nan"), float("nan"), False)
            continue
        if not estimable(J, point.null, STRUCTURE_RTOL if kind == "structure" else None):
            inf = float("inf")
            out[name] = Quantity(name, text, unit, kind, value, inf, -inf, inf, inf, False)
            continue
        std_noise = float(np.sqrt(max(J @ point.cov @ J, 0.0)))
        lower, upper, std = value - z * std_noise, value + z * std_noise, std_noise
        if point.held and point.draws is not None:
            # Exact in g: g at every draw of the re-optimised estimate and the held values.
            h, moves = point.draws
            xs = np.hstack([values_x[: len(point.free)] + moves, h]).T
            fm = f.map(xs.shape[1])
            b = np.asarray(fm(xs, np.tile(np.reshape(values_o, (-1, 1)), xs.shape[1])
                              if o else np.zeros((0, xs.shape[1])))[0]).ravel() - value
            q_lo, q_hi = sample_quantiles(b, std_noise, level)
            lower, upper = value + q_lo, value + q_hi
            std = float(np.sqrt(std_noise**2 + np.var(b)))
        elif point.held:
            a = J @ point.sensitivity + Jh
            lo = np.array([h[2] - h[1] for h in point.held])
            hi = np.array([h[3] - h[1] for h in point.held])
            q_lo, q_hi = quantiles(a, lo, hi, std_noise, level, seed)
            lower, upper = value + q_lo, value + q_hi
            var_u = (hi - lo) ** 2 / 12.0
            std = float(np.sqrt(std_noise**2 + np.sum(a**2 * var_u)))
        determined = bool(std <= DETERMINED_RTOL * abs(value))
        out[name] = Quantity(name, text, unit, kind, value, std, float(lower), float(upper),
                             std_noise, determined)
    return out


def eigen_quantities(point: FitPoint, level: float = LEVEL, seed: int = 0) -> dict:
    """The principal directions of the estimate's uncertainty, as named combinations.

    In the identifiability analysis's scaled coordinates ``x_i = theta_i / s_i`` (``s``:
    ``|theta_i|``, 25 ms for a delay) the noise covariance's eigenvectors are combinations
    ``sum_i v_i theta_i / s_i`` whose standard deviations compare with
    :data:`DETERMINED_RTOL` directly: determined when at most 0.1, as a parameter of the
    analysis. ``E1`` is the best determined; the weak directions follow, and the null space
    (directions the outputs do not depend on) comes last, not estimable.

    Parameters
    ----------
    point : FitPoint
    level : float
    seed : int

    Returns
    -------
    dict of str -> Quantity
    """
    s = point.scales
    null = point.null.unit / point.null.d[:, None] * s[:, None]  # null vectors in x
    if null.size:
        null, _ = np.linalg.qr(null)
    P = np.eye(s.size) - (null @ null.T if null.size else 0.0)
    Vx = P @ (point.cov / np.outer(s, s)) @ P
    lam, V = np.linalg.eigh(0.5 * (Vx + Vx.T))
    rank = s.size - (null.shape[1] if null.size else 0)
    directions = [V[:, j] for j in np.argsort(lam)[::-1][:rank][::-1]]
    directions += [null[:, j] for j in range(null.shape[1] if null.size else 0)]
    specs = []
    for k, v in enumerate(directions):
        v = v * (1.0 if v[np.argmax(np.abs(v))] > 0 else -1.0)
        terms = [f"{c / si:+.6g}*{n}" for c, si, n in zip(v, s, point.free, strict=True)
                 if abs(c) >= 1e-3]
        specs.append((f"E{k + 1}", " ".join(terms) if terms else "0", "-"))
    out = quantity_intervals(point, specs, "eigen", level, seed)
    # Scaled units: "determined" is the analysis's criterion on the direction's own sd.
    return {k: _eigen_determined(q) for k, q in out.items()}


def _eigen_determined(q: Quantity) -> Quantity:
    return replace(q, determined=bool(q.std <= DETERMINED_RTOL))


def label(q: Quantity, digits: int = 4) -> str:
    """One console line: name, value, interval, unit and whether it is determined.

    Parameters
    ----------
    q : Quantity
    digits : int

    Returns
    -------
    str
    """
    if not math.isfinite(q.std):
        span = "not estimable (moves along a null direction)"
    else:
        span = f"[{q.lower:.{digits}g}, {q.upper:.{digits}g}] {q.unit}"
    flag = "" if q.determined else "  (not determined)"
    return f"{q.name:<24} {q.value:>10.{digits}g}  {span}{flag}"


def fit_point(cost, theta, hessian, score_cov, held_details=None,
              held_draws=None) -> FitPoint:
    """The :class:`FitPoint` of a fitted cost.

    Parameters
    ----------
    cost : GrayBoxCost
        Gains-only or structural.
    theta : ndarray, shape (p,)
        The estimate.
    hessian : ndarray, shape (p, p)
        Exact Hessian of ``V_N`` at ``theta``.
    score_cov : ndarray, shape (p, p)
        The noise model's score covariance (:attr:`Intervals.score_cov` of ``parametric``).
    held_details : dict, optional
        ``details["held"]`` of the intervals that carry held ranges
        (:func:`bikeopt.estimation.held.with_held`): values, ranges and sensitivities.
    held_draws : tuple of ndarray, optional
        :attr:`Intervals.held_draws` of those intervals.

    Returns
    -------
    FitPoint
    """
    free = tuple(cost.free)
    theta = np.asarray(theta, dtype=float)
    rider = cost.loop.rider
    nm = cost.loop_at(theta).neuromuscular
    values = {**{g: float(v) for g, v in rider.fixed_gains.items()},
              "omega_c": float(nm.omega_c), "zeta": float(nm.zeta),
              **dict(zip(free, map(float, theta), strict=True))}
    held, A = (), np.zeros((len(free), 0))
    if isinstance(held_details, dict) and held_details:
        held = tuple((name, float(d["value"]), float(d["range"][0]), float(d["range"][1]))
                     for name, d in held_details.items())
        A = np.array([[d["sensitivity"][g] for name, d in held_details.items()]
                      for g in free], dtype=float).reshape(len(free), len(held))
        A[~np.isfinite(A)] = 0.0  # rows of parameters on a null space; J is orthogonal to it
        values.update({h[0]: h[1] for h in held})
    # Every parameter free, a gain at its bound too (the all-free covariance, as the bias
    # correction's): a quantity of K_delta at 0 has an interval from the data's pull, not a
    # zero width.
    cov, null = noise_covariance(hessian, score_cov, cost.n_samples)
    return FitPoint(free=free, theta=theta, values=values, cov=cov, null=null, held=held,
                    sensitivity=A, scales=np.asarray(cost.scales(theta), dtype=float),
                    hessian=np.asarray(hessian, dtype=float),
                    draws=held_draws if held else None)


def fit_quantities(point: FitPoint, units: dict, extra=(), undetermined=(),
                   level: float = LEVEL) -> dict:
    """Every quantity a fit reports: the structure's, the problem's, and eigen-combinations.

    Parameters
    ----------
    point : FitPoint
    units : dict of str -> str
        Units of the parameters.
    extra : sequence of (name, expression, unit)
        The problem's own quantities (``IdentificationProblem.quantities``).
    undetermined : collection of str
        Parameters the identifiability analysis does not call determined: when there are any,
        the eigen-combinations say which functions of them are.
    level : float

    Returns
    -------
    dict of str -> Quantity
    """
    # A fixed K_Tdelta (no torque feedback) leaves no family: the gains are the quantities.
    known = structure_quantities(point.values, units) if "K_Tdelta" in point.free else []
    out = quantity_intervals(point, known, "structure", level)
    if extra:
        out.update(quantity_intervals(point, extra, "problem", level))
    if undetermined:
        out.update(eigen_quantities(point, level))
    return out
