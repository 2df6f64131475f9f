"""What an experiment can determine: eigen-analysis of the effective information (issue 15, 3).

Given the effective information ``I`` of the problem's estimator at a point ``theta``
(:mod:`bikeopt.estimation.information`: white noise or the HAC form for coloured closed-loop
noise), the analysis works in *scaled* coordinates ``u_i = theta_i / s_i`` so that gains of
different units compare: ``s_i = |theta_i|`` by default (relative units: an eigenvalue ``lam``
means a combination known to a relative standard deviation ``1 / sqrt(lam)``), or given
scales.

- Eigenvalues ``lam_1 <= ... <= lam_p`` of ``S I S`` (``S = diag(s)``) and their unit
  eigenvectors (loadings per gain); the standard deviation of the combination ``v' u`` is
  ``1 / sqrt(lam)``.
- Rank: eigenvalues of the unit-diagonal scaling of ``I`` above ``rank_rtol`` times the
  largest (default 1e-10, far below any practical limit: it flags directions ten orders of
  magnitude less informed than the best); condition number ``lam_p / lam_1`` of the scaled
  information.
- Covariance ``C = I^-1``, the pseudo-inverse when ``I`` is singular (eigenvalues at rounding
  level, :data:`~bikeopt.estimation.combinations.SINGULAR_RTOL`, such as two exactly collinear
  output sensitivities), with infinite standard deviations for the gains that load on the null
  space; predicted standard deviations and the correlation matrix.
- Criterion: a gain is *determined* when its predicted scaled standard deviation
  ``sqrt(C_ii) / s_i`` is at most ``threshold`` (default 0.1: a relative standard deviation of
  10 %, a 95 % interval within about +-20 % of the value).
- Combinations. The weak directions are the eigenvectors whose ``1 / sqrt(lam)`` exceeds the
  threshold; the gains that load on them (squared loading on the weak subspace at least
  ``loading``, default 0.1) and the gains not determined form the *weak group* ``P``. The
  marginal information of ``P``
  (the Schur complement ``I_PP - I_PO I_OO^+ I_OP``: the other gains estimated too) is
  eigen-decomposed in scaled units; its directions with standard deviation within the
  threshold are the combinations of ``P`` the experiment does determine (the well-determined
  complement of the trade-offs), each given in the gains' own units
  (``a' theta``, the coefficient of its largest loading 1), with its standard deviation and
  interval ``a' theta +- z sd`` (scaled loadings below :data:`PRUNE` of the largest dropped,
  and the combination kept only if what remains is still within the threshold).
  :func:`~bikeopt.estimation.combinations.combination` evaluates any other linear combination.

The interval is centred on ``theta``: at an estimate it is the Wald interval; at the truth or
at published values (before fitting) it is the interval an estimate would have around them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.combinations import (
    SINGULAR_RTOL,
    Combination,
    clean,
    combination,
    estimable,
    evaluate,
    pseudo_covariance,
    scales,
)
from bikeopt.estimation.robust import normal_critical_value

__all__ = ["PRUNE", "Combination", "Identifiability", "analyze", "best_combination", "combination"]


PRUNE = 0.1
"""Scaled loadings below this fraction of a combination's largest are dropped from it."""


@dataclass(frozen=True, eq=False)
class Identifiability:
    """The identifiability of the free gains of a problem at one point.

    Attributes
    ----------
    names : tuple of str
        Free gains.
    point : dict of str -> float
        The point analysed [gain units].
    scale : dict of str -> float
        ``s_i`` of the scaled coordinates [gain units].
    noise : dict
        The noise model (``form``: ``white`` or ``hac``, and its parameters).
    information : ndarray, shape (p, p)
        Effective information [1 / (gain unit_i gain unit_j)].
    eigenvalues : ndarray, shape (p,)
        Of the scaled information, ascending.
    eigenvectors : ndarray, shape (p, p)
        Column ``k`` belongs to ``eigenvalues[k]``; rows follow :attr:`names`; sign fixed so the
        largest loading is positive.
    rank : int
    rank_rtol : float
    condition : float
        ``lam_max / lam_min`` (inf when singular).
    std : dict of str -> float
        Predicted standard deviations [gain units] (inf: not identifiable).
    correlation : ndarray, shape (p, p)
        From the covariance (NaN for non-identifiable gains).
    threshold : float
        Largest scaled standard deviation of a determined gain or combination.
    determined : tuple of str
    undetermined : tuple of str
    weak_group : tuple of str
        Gains loading on the weak directions.
    combinations : tuple of Combination
        Determined combinations of the weak group, best determined first.
    level : float
        Coverage of the intervals.
    fisher : ndarray, shape (p, p), or None
        White noise only: ``sum_c J_c' J_c / sigma_c^2`` (its inverse is the Cramer-Rao bound).
    """

    names: tuple
    point: dict
    scale: dict
    noise: dict
    information: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    rank: int
    rank_rtol: float
    condition: float
    std: dict
    correlation: np.ndarray
    threshold: float
    determined: tuple
    undetermined: tuple
    weak_group: tuple
    combinations: tuple
    level: float
    fisher: np.ndarray | None = None

    @property
    def covariance(self) -> np.ndarray:
        """``I^-1`` (pseudo-inverse on the identified subspace when the rank is short)."""
        return pseudo_covariance(self.information)[0]

    @property
    def relative_std(self) -> dict:
        """``std_i / s_i``: the criterion's number per gain."""
        return {g: self.std[g] / self.scale[g] for g in self.names}

    def direction_std(self) -> np.ndarray:
        """``1 / sqrt(lam_k)`` of every eigen-direction, shape (p,).

        Infinite where ``lam`` is zero at
        :data:`~bikeopt.estimation.combinations.SINGULAR_RTOL`.
        """
        lam = self.eigenvalues
        ok = lam > SINGULAR_RTOL * lam.max() if lam.max() > 0 else np.zeros(lam.size, bool)
        out = np.full(lam.size, np.inf)
        out[ok] = 1.0 / np.sqrt(lam[ok])
        return out

    def to_dict(self) -> dict:
        """Everything by gain name, JSON-ready (infinities and NaN as None)."""
        sd = self.direction_std()
        dirs = [{"eigenvalue": float(lam), "std_scaled": float(s),
                 "loadings": dict(zip(self.names, map(float, self.eigenvectors[:, k]),
                                      strict=True))}
                for k, (lam, s) in enumerate(zip(self.eigenvalues, sd, strict=True))]
        corr = {a: dict(zip(self.names, map(float, self.correlation[i]), strict=True))
                for i, a in enumerate(self.names)}
        return clean({
            "gains": list(self.names), "point": dict(self.point), "scale": dict(self.scale),
            "noise": dict(self.noise), "rank": self.rank, "rank_rtol": self.rank_rtol,
            "condition": self.condition, "directions": dirs, "std": dict(self.std),
            "relative_std": self.relative_std, "correlation": corr,
            "threshold": self.threshold, "determined": list(self.determined),
            "undetermined": list(self.undetermined), "weak_group": list(self.weak_group),
            "combinations": [c.to_dict() for c in self.combinations], "level": self.level})

    def lines(self) -> list[str]:
        """A plain-text summary (``bikeopt identifiability`` prints it)."""
        names, sd = self.names, self.direction_std()
        w = max(len(g) for g in names)
        out = [f"noise: {_describe_noise(self.noise)}",
               f"rank {self.rank} of {len(names)} (rtol {self.rank_rtol:g}), condition "
               f"{self.condition:.3g} (scaled information)",
               "eigen-directions (scaled units; std = 1/sqrt(eigenvalue)):"]
        for k in range(len(names)):
            v = self.eigenvectors[:, k]
            top = np.argsort(-np.abs(v))[:3]
            desc = ", ".join(f"{v[i]:+.2f} {names[i]}" for i in top if abs(v[i]) >= 0.05)
            out.append(f"  {k + 1}: eigenvalue {self.eigenvalues[k]:.3g}, std {sd[k]:.3g}: "
                       f"{desc}")
        out.append(f"gains (determined: scaled std <= {self.threshold:g}):")
        rel = self.relative_std
        for g in names:
            flag = "determined" if g in self.determined else "NOT determined"
            out.append(f"  {g:<{w}} {self.point[g]:>11.4g}  std {self.std[g]:.3g} "
                       f"(scaled {rel[g]:.3g})  {flag}")
        big = [(names[i], names[j], self.correlation[i, j]) for i in range(len(names))
               for j in range(i + 1, len(names)) if abs(self.correlation[i, j]) >= 0.9]
        if big:
            out.append("correlations |r| >= 0.9: " + ", ".join(
                f"{a}/{b} {r:+.3f}" for a, b, r in sorted(big, key=lambda t: -abs(t[2]))))
        for c in self.combinations:
            out.append(f"determined combination: {c.label} = {c.value:.4g} +- {c.std:.3g} "
                       f"(scaled {c.scaled_std:.3g}, relative {c.relative_std:.3g}), "
                       f"{100 * self.level:g} % [{c.lower:.4g}, {c.upper:.4g}]")
        return out


def _describe_noise(noise: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in noise.items())


def analyze(names, theta, information, scale=None, threshold: float = 0.1,
            rank_rtol: float = 1e-10, loading: float = 0.1, level: float = 0.95,
            noise: dict | None = None, fisher=None) -> Identifiability:
    """Eigen-analysis, correlations, determined gains and combinations (module docstring).

    Parameters
    ----------
    names : sequence of str
        Free gains.
    theta : array_like, shape (p,)
        The point [gain units].
    information : array_like, shape (p, p)
        Effective information of the estimator at ``theta``.
    scale : "relative", dict or array_like, optional
        ``s_i``: ``|theta_i|`` (``relative``, the default; 1 where ``theta_i = 0``) or given
        [gain units].
    threshold : float
        Largest scaled standard deviation of a determined gain or combination.
    rank_rtol : float
        Relative eigenvalue tolerance of the rank.
    loading : float
        Smallest squared loading on the weak subspace that puts a gain in the weak group.
    level : float
        Coverage of the intervals.
    noise : dict, optional
        Description of the noise model (stored).
    fisher : array_like, shape (p, p), optional
        Stored as :attr:`Identifiability.fisher`.

    Returns
    -------
    Identifiability
    """
    names = tuple(names)
    p = len(names)
    theta = np.asarray(theta, dtype=float)
    info = np.asarray(information, dtype=float)
    if theta.shape != (p,) or info.shape != (p, p) or not np.all(np.isfinite(info)):
        raise BikeoptInputError("information", f"shape {info.shape} for {p} gains",
                                f"a finite {p}x{p} matrix and {p} values")
    if not 0 < threshold < np.inf:
        raise BikeoptInputError("threshold", threshold, "a scaled standard deviation > 0")
    if not 0 < rank_rtol < 1:
        raise BikeoptInputError("rank_rtol", rank_rtol, "a relative tolerance in (0, 1)")
    z = normal_critical_value(level)
    s = scales(names, theta, scale)
    scaled = s[:, None] * info * s[None, :]
    lam, V = np.linalg.eigh(0.5 * (scaled + scaled.T))
    V = V * np.where(V[np.argmax(np.abs(V), axis=0), np.arange(p)] < 0, -1.0, 1.0)
    C, null, lam_unit = pseudo_covariance(info)
    rank = int(np.sum(lam_unit > rank_rtol * lam_unit.max())) if lam_unit.max() > 0 else 0
    singular = lam[0] <= SINGULAR_RTOL * lam.max() if lam.max() > 0 else True
    condition = float("inf") if singular else float(lam.max() / lam[0])
    var = np.diag(C).copy()
    lost = np.array([not estimable(np.eye(p)[i], null) for i in range(p)])
    std = np.where(lost, np.inf, np.sqrt(np.maximum(var, 0.0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = C / np.sqrt(np.outer(var, var))
    corr[lost, :], corr[:, lost] = np.nan, np.nan
    rel = std / s
    determined = tuple(g for g, r in zip(names, rel, strict=True) if r <= threshold)
    with np.errstate(divide="ignore"):
        dsd = np.where(lam > SINGULAR_RTOL * max(lam.max(), 0.0),
                       1.0 / np.sqrt(np.maximum(lam, 1e-300)), np.inf)
    weak = dsd > threshold
    share = np.sum(V[:, weak] ** 2, axis=1)
    group = [i for i in range(p) if share[i] >= loading or not rel[i] <= threshold]
    combos = _group_combinations(names, theta, info, C, null, s, group, threshold, z)
    return Identifiability(
        names=names, point=dict(zip(names, map(float, theta), strict=True)),
        scale=dict(zip(names, map(float, s), strict=True)), noise=dict(noise or {}),
        information=info, eigenvalues=lam, eigenvectors=V, rank=rank, rank_rtol=rank_rtol,
        condition=condition, std=dict(zip(names, map(float, std), strict=True)),
        correlation=corr, threshold=float(threshold), determined=determined,
        undetermined=tuple(g for g in names if g not in determined),
        weak_group=tuple(names[i] for i in group), combinations=combos, level=float(level),
        fisher=None if fisher is None else np.asarray(fisher, dtype=float))


def _group_combinations(names, theta, info, C, null, s, group, threshold, z):
    """The determined combinations of the weak group (module docstring)."""
    if len(group) < 2:
        return ()
    P = np.array(group)
    O = np.array([i for i in range(len(names)) if i not in group], dtype=int)
    Ss = s[:, None] * info * s[None, :]
    M = Ss[np.ix_(P, P)]
    if O.size:
        M = M - Ss[np.ix_(P, O)] @ np.linalg.pinv(Ss[np.ix_(O, O)], rcond=SINGULAR_RTOL,
                                                  hermitian=True) @ Ss[np.ix_(O, P)]
    lam, W = np.linalg.eigh(0.5 * (M + M.T))
    out = []
    for k in np.argsort(-lam):
        if not lam[k] > 0 or 1.0 / np.sqrt(lam[k]) > threshold:
            continue
        c = W[:, k] / np.abs(W[:, k]).max()
        # Small loadings make the combination hard to read and barely change it: drop them
        # and evaluate the combination actually reported.
        c[np.abs(c) < PRUNE] = 0.0
        a = np.zeros(len(names))
        a[P] = c / s[P]
        a /= a[P[np.argmax(np.abs(c))]]
        comb = evaluate(names, theta, C, null, a, z, s)
        if comb.scaled_std <= threshold:
            out.append(comb)
    return tuple(out)


def best_combination(result: Identifiability, gains) -> Combination:
    """The best-determined linear combination of ``gains``, the other gains estimated too.

    The largest eigenvector of the marginal (Schur-complement) information of ``gains`` in the
    analysis's scaled units, in the gains' own units with the coefficient of its largest
    loading 1. For two gains that trade off it is the combination the trade-off leaves fixed.

    Parameters
    ----------
    result : Identifiability
    gains : sequence of str
        Two or more of ``result.names``.

    Returns
    -------
    Combination
    """
    names = result.names
    bad = [g for g in gains if g not in names]
    if bad or len(set(gains)) < 2:
        raise BikeoptInputError("gains", list(gains), f"two or more of {list(names)}")
    P = np.array([names.index(g) for g in dict.fromkeys(gains)])
    O = np.array([i for i in range(len(names)) if i not in P], dtype=int)
    theta = np.array([result.point[g] for g in names])
    s = np.array([result.scale[g] for g in names])
    Ss = s[:, None] * result.information * s[None, :]
    M = Ss[np.ix_(P, P)]
    if O.size:
        M = M - Ss[np.ix_(P, O)] @ np.linalg.pinv(Ss[np.ix_(O, O)], rcond=SINGULAR_RTOL,
                                                  hermitian=True) @ Ss[np.ix_(O, P)]
    lam, W = np.linalg.eigh(0.5 * (M + M.T))
    c = W[:, -1]
    a = np.zeros(len(names))
    a[P] = c / s[P]
    a /= a[P[np.argmax(np.abs(c))]]
    C, null, _ = pseudo_covariance(result.information)
    return evaluate(names, theta, C, null, a, normal_critical_value(result.level), s)
