"""Linear combinations of gains and their predicted uncertainty, from an information matrix.

``C = I^-1`` is formed in the unit-diagonal scaling of ``I`` (the best-conditioned diagonal
scaling to within a factor ``p``, van der Sluis 1969), as a pseudo-inverse when ``I`` is
singular (:data:`SINGULAR_RTOL`); a combination ``a' theta`` then has the standard deviation
``sqrt(a' C a)`` if ``a`` is orthogonal to the null space (it is *estimable*) and an infinite one
otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.result import clean
from bikeopt.estimation.robust import normal_critical_value


@dataclass(frozen=True)
class Combination:
    """A linear combination ``a' theta`` of gains with its predicted uncertainty.

    Attributes
    ----------
    coefficients : tuple of (str, float)
        ``(gain, a_i)`` [units of the combination per gain unit].
    value : float
        ``a' theta``.
    std : float
        Predicted standard deviation (inf when the combination is not estimable).
    lower, upper : float
        ``value -+ z std``.
    relative_std : float
        ``std / |value|``.
    scaled_std : float
        Standard deviation of the combination in scaled coordinates, ``std / |a * s|``
        (``s`` the analysis's scales): the number the criterion compares with the threshold,
        as ``std_i / s_i`` for a single gain.
    """

    coefficients: tuple
    value: float
    std: float
    lower: float
    upper: float
    relative_std: float
    scaled_std: float

    @property
    def label(self) -> str:
        """The combination as text, e.g. ``K_delta + 0.98 K_int_delta`` (|a_i| >= 1e-3)."""
        parts = []
        for g, a in self.coefficients:
            if abs(a) < 1e-3:
                continue
            mag = "" if abs(abs(a) - 1) < 5e-4 else f"{abs(a):.3g} "
            sign = "-" if a < 0 else "+"
            parts.append(f"{sign} {mag}{g}" if parts else f"{'-' if a < 0 else ''}{mag}{g}")
        return " ".join(parts)

    def to_dict(self) -> dict:
        """JSON-ready (infinities as None)."""
        return clean({"label": self.label, "coefficients": dict(self.coefficients),
                       "value": self.value, "std": self.std, "interval": [self.lower,
                                                                          self.upper],
                       "relative_std": self.relative_std, "scaled_std": self.scaled_std})


ESTIMABLE_RTOL = 1e-4
"""A combination whose coefficient vector has more than this share on a null direction (both
normalised in the unit-diagonal coordinates, :class:`NullSpace`) is not estimable: infinite
standard deviation. A computed null vector carries the information's own error divided by the
spectral gap in every component (seen: 1e-6 for the delays, which are orthogonal to the exact
trade-off of the neuromuscular filter and the torque feedback in
``problems/vdrop_structure_lateral.py``); a real trade-off loads at 0.01 and more."""

SINGULAR_RTOL = 1e-13
"""Eigenvalues of the unit-diagonal information below this fraction of the largest are zero
(a few hundred times the rounding error of a p x p eigen-decomposition): their directions are
the null space, not identifiable at all. The rank an analysis reports uses its own, larger
tolerance."""


def pseudo_covariance(info, rtol: float = SINGULAR_RTOL):
    """The (pseudo-)inverse of an information matrix, its null space and its eigenvalues.

    Parameters
    ----------
    info : array_like, shape (p, p)
        Symmetric positive semi-definite.
    rtol : float
        Eigenvalues of the unit-diagonal scaling of ``info`` at or below ``rtol`` times the
        largest span the null space.

    Returns
    -------
    C : ndarray, shape (p, p)
        ``info^-1``, or the pseudo-inverse on the identified subspace.
    null : NullSpace
        The null space (empty when ``info`` is regular).
    eigenvalues : ndarray, shape (p,)
        Of the unit-diagonal scaling, ascending (for the rank at another tolerance).
    """
    info = np.asarray(info, dtype=float)
    d = np.sqrt(np.abs(np.diag(info)))
    d[d == 0] = 1.0
    lam, V = np.linalg.eigh(info / np.outer(d, d))
    keep = lam > rtol * lam.max() if lam.max() > 0 else np.zeros(lam.size, bool)
    inv = (V[:, keep] / lam[keep]) @ V[:, keep].T
    return inv / np.outer(d, d), NullSpace(V[:, ~keep], d), lam


@dataclass(frozen=True, eq=False)
class NullSpace:
    """The null space of an information matrix, kept in its equilibrated coordinates.

    In ``theta~ = D theta`` (``D = diag(sqrt(I_ii))``) the information has a unit diagonal and
    a null vector ``u`` of it is the null vector ``D^-1 u`` of ``I``. Orthogonality is tested
    there: in the gains' own units a parameter the data do not inform at all (a tiny ``I_ii``)
    would dominate every normalised null vector and hide the others' loadings on it.

    Attributes
    ----------
    unit : ndarray, shape (p, k)
        Unit-norm null vectors of the unit-diagonal information.
    d : ndarray, shape (p,)
        ``sqrt(I_ii)`` (1 where zero) [1 / gain unit].
    """

    unit: np.ndarray
    d: np.ndarray

    @property
    def size(self) -> int:
        """Number of entries of :attr:`unit` (0: no null space)."""
        return int(self.unit.size)


def scales(names, theta, scale=None) -> np.ndarray:
    """The scales ``s_i`` of the scaled coordinates ``theta_i / s_i``.

    Parameters
    ----------
    names : sequence of str
    theta : array_like, shape (p,)
    scale : "relative", dict or array_like, optional
        ``|theta_i|`` (``relative``, the default; 1 where ``theta_i = 0``), or one scale per gain
        [gain units].

    Returns
    -------
    ndarray, shape (p,)
    """
    theta = np.asarray(theta, dtype=float)
    if scale is None or (isinstance(scale, str) and scale == "relative"):
        s = np.abs(theta)
        return np.where(s > 0, s, 1.0)
    if isinstance(scale, dict):
        if sorted(scale) != sorted(names):
            raise BikeoptInputError("scale", sorted(scale), f"a scale for each of {list(names)}")
        s = np.array([float(scale[g]) for g in names])
    elif isinstance(scale, str):
        raise BikeoptInputError("scale", scale, "'relative', a dict or one scale per gain")
    else:
        s = np.asarray(scale, dtype=float)
    if s.shape != (len(names),) or not np.all(np.isfinite(s) & (s > 0)):
        raise BikeoptInputError("scale", scale, f"'relative' or {len(names)} finite scales > 0")
    return s


def estimable(a, null: NullSpace, rtol: float | None = None) -> bool:
    """Whether ``a' theta`` is orthogonal to the null space (:data:`ESTIMABLE_RTOL`).

    ``a' theta = (D^-1 a)' theta~``: the test is ``|u' D^-1 a| <= rtol |D^-1 a|`` for every
    null vector ``u`` of the unit-diagonal information (:class:`NullSpace`).

    Parameters
    ----------
    a : array_like, shape (p,)
    null : NullSpace
        From :func:`pseudo_covariance`.
    rtol : float, optional
        Another tolerance than :data:`ESTIMABLE_RTOL`.

    Returns
    -------
    bool
    """
    if not null.size:
        return True
    a = np.asarray(a, dtype=float) / null.d
    tol = ESTIMABLE_RTOL if rtol is None else rtol
    return bool(np.abs(a @ null.unit).max() <= tol * np.linalg.norm(a))


def combination(names, theta, information, coefficients, level: float = 0.95,
                scale=None) -> Combination:
    """The predicted uncertainty of ``a' theta``.

    Parameters
    ----------
    names : sequence of str
        Gains, the rows of ``information``.
    theta : array_like, shape (p,)
    information : array_like, shape (p, p)
    coefficients : dict of str -> float
        ``a_i`` per gain (others 0).
    level : float
        Coverage of the interval.
    scale : "relative", dict or array_like, optional
        Scales of :attr:`Combination.scaled_std` (as :func:`analyze`).

    Returns
    -------
    Combination
    """
    names = tuple(names)
    bad = [g for g in coefficients if g not in names]
    if bad:
        raise BikeoptInputError("combination", bad[0], f"one of {list(names)}")
    a = np.array([float(coefficients.get(g, 0.0)) for g in names])
    if not np.any(a):
        raise BikeoptInputError("combination", dict(coefficients),
                                "at least one non-zero coefficient")
    theta = np.asarray(theta, dtype=float)
    C, null, _ = pseudo_covariance(information)
    return evaluate(names, theta, C, null, a, normal_critical_value(level),
                    scales(names, theta, scale))


def evaluate(names, theta, C, null, a, z: float, s) -> Combination:
    """:class:`Combination` of coefficients ``a`` from a covariance already formed.

    Parameters
    ----------
    names : sequence of str
    theta : ndarray, shape (p,)
    C : ndarray, shape (p, p)
        From :func:`pseudo_covariance`.
    null : NullSpace
        From :func:`pseudo_covariance`.
    a : ndarray, shape (p,)
    z : float
        Critical value of the interval.
    s : ndarray, shape (p,)
        Scales (:func:`scales`).

    Returns
    -------
    Combination
    """
    value = float(a @ theta)
    std = float(np.sqrt(max(a @ C @ a, 0.0))) if estimable(a, null) else float("inf")
    rel = std / abs(value) if value != 0 else float("inf")
    return Combination(coefficients=tuple(zip(names, map(float, a), strict=True)), value=value,
                       std=std, lower=value - z * std, upper=value + z * std, relative_std=rel,
                       scaled_std=std / float(np.linalg.norm(a * s)))
