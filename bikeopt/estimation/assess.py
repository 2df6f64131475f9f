"""Identifiability of a problem at a point: noise model, analysis and profiles, by name.

:func:`assess` runs :mod:`bikeopt.estimation.information` and
:func:`bikeopt.estimation.identifiability.analyze` on a built cost; :func:`assess_problem` does
it for an :class:`~bikeopt.estimation.problem.IdentificationProblem` at its published values or
at given gains, before any fit. :func:`expected_cost` is the cost on the model's own noise-free
outputs at a point (its exact minimum is that point), whose profiles, calibrated to the
predicted covariance, show the shape of the identifiability before any data are fitted
(:func:`profile_curves`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.cost import FitRun, GrayBoxCost
from bikeopt.estimation.identifiability import Identifiability, analyze
from bikeopt.estimation.information import (
    hac_information,
    remnant_noise,
    residual_std,
    sensitivities,
    white_information,
)
from bikeopt.estimation.profile import profile_intervals
from bikeopt.estimation.robust import normal_critical_value

NOISE_FORMS = ("white", "hac")


def assess(cost: GrayBoxCost, theta, noise: str = "white", sigma=None, realization=None,
           kernel: str = "qs", bandwidth="andrews", **options) -> Identifiability:
    """The identifiability of ``cost``'s free gains at ``theta``.

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like or dict
        Free gains (``cost.free`` order, or by name).
    noise : {"white", "hac"}
        Noise model (:mod:`bikeopt.estimation.information`).
    sigma : float or dict, optional
        White form: noise standard deviation per fitted channel [channel units]; default the
        residuals' RMS at ``theta`` (:func:`residual_std`).
    realization : sequence of ndarray, shape (c, N_i), optional
        HAC form: the noise realization (:func:`remnant_noise`); default the residuals at
        ``theta``.
    kernel : str
        HAC kernel.
    bandwidth : str or float
        HAC bandwidth rule or value [samples].
    **options
        Passed to :func:`analyze` (``scale``, ``threshold``, ``rank_rtol``, ``loading``,
        ``level``).

    Returns
    -------
    Identifiability
    """
    if noise not in NOISE_FORMS:
        raise BikeoptInputError("noise", noise, f"one of {NOISE_FORMS}")
    theta = _as_vector(cost.free, theta)
    sens = sensitivities(cost, theta)
    if noise == "white":
        given = sigma is not None
        sigma = residual_std(sens) if sigma is None else sigma
        if not given and not all(v > 0 for v in sigma.values()):
            raise BikeoptInputError("noise std", sigma, "residuals > 0 at the point (the data "
                                    "equal the model there): give the noise std")
        info, fisher = white_information(sens, sigma)
        if isinstance(sigma, (int, float)):
            sigma = {c: float(sigma) for c in sens.channels}
        desc = {"form": "white", "std": {c: float(v) for c, v in sigma.items()},
                "std_source": "given" if given else "residual RMS at the point"}
    else:
        if realization is None and not any(np.any(r != 0) for r in sens.residuals):
            raise BikeoptInputError("noise", "hac", "residuals at the point (the data equal the "
                                    "model there): give a realization or a white noise std")
        hac = hac_information(sens, realization, kernel, bandwidth)
        info, fisher = hac.information, None
        desc = {"form": "hac", "kernel": hac.kernel, "bandwidth_rule": hac.rule,
                "bandwidth": hac.bandwidth, "n_samples": sens.n_samples,
                "n_effective": hac.n_effective,
                "realization": "given" if realization is not None else "residuals at the point"}
    desc["channels"] = list(sens.channels)
    options.setdefault("scale", cost.scales(theta))
    return analyze(cost.free, theta, info, noise=desc, fisher=fisher, **options)


def matched_remnant(cost: GrayBoxCost, theta, seed: int = 0) -> tuple[float, list]:
    """A remnant realization whose output RMS matches the residuals' at ``theta``.

    The loop's response to a white unit remnant gives the colour of closed-loop noise; its
    level ``r`` [N m] is the least-squares match, weighted by the cost's ``q_c``, of its RMS per
    fitted channel ``rho_c`` to the residuals' RMS ``sigma_c``: ``r = sum q rho sigma / sum q
    rho^2``. It is the default noise of ``bikeopt identifiability`` (the residuals themselves
    are smooth misfit, not noise, at a point far from the optimum or on non-parametric
    targets).

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like or dict
    seed : int

    Returns
    -------
    remnant_std : float
        [N m].
    realization : list of ndarray, shape (c, N_i)
    """
    theta = _as_vector(cost.free, theta)
    sens = sensitivities(cost, theta)
    sigma = np.array(list(residual_std(sens).values()))
    unit = remnant_noise(cost, theta, 1.0, seed)
    rho = np.sqrt(sum(np.sum(e * e, axis=1) for e in unit) / sens.n_samples)
    r = float(np.sum(sens.q * rho * sigma) / np.sum(sens.q * rho**2))
    if not r > 0:
        raise BikeoptInputError("noise", "matched remnant", "residuals > 0 at the point: give "
                                "the remnant std or a white noise std")
    return r, [r * e for e in unit]


def _as_vector(names, theta) -> np.ndarray:
    if isinstance(theta, dict):
        missing = [g for g in names if g not in theta]
        extra = [g for g in theta if g not in names]
        if missing or extra:
            raise BikeoptInputError("gains", sorted(theta), f"a value for each free gain "
                                    f"{list(names)}" + (f" (unknown: {extra})" if extra else ""))
        theta = [theta[g] for g in names]
    out = np.asarray(theta, dtype=float)
    if out.shape != (len(names),) or not np.all(np.isfinite(out)):
        raise BikeoptInputError("gains", theta, f"{len(names)} finite values for "
                                f"{', '.join(names)}")
    return out


def problem_point(problem, at: dict | None = None) -> dict:
    """The point to analyse: ``at`` over the published gains and the problem's structure.

    Parameters
    ----------
    problem : IdentificationProblem
    at : dict of str -> float, optional
        Values of some or all free parameters.

    Returns
    -------
    dict of str -> float
        Every free gain, then every delay and neuromuscular parameter the rider model frees
        (at the problem's values unless given).
    """
    free = problem.rider.parameter_names
    point = {g: v for g, v in problem.published if g in free}
    delays = problem.rider.delays.as_dict()
    for p in problem.rider.structure:  # delays and filter at the problem's values
        point[p.name] = (delays[p.channels[0]] if p.kind == "delay"
                         else getattr(problem.neuromuscular, p.name))
    for g, v in (at or {}).items():
        if g not in free:
            raise BikeoptInputError("--at", g, f"a free parameter of {problem.name}: "
                                    f"{list(free)}")
        point[g] = float(v)
    missing = [g for g in free if g not in point]
    if missing:
        raise BikeoptInputError("gains", sorted(point), f"values for {missing} (the problem "
                                "publishes none: give them with --at G=V)", problem.name)
    return {g: point[g] for g in free}


def assess_problem(problem, at: dict | None = None, products=None, **kwargs
                   ) -> tuple[Identifiability, GrayBoxCost]:
    """:func:`assess` for a problem at its published values (or ``at``), before fitting.

    Parameters
    ----------
    problem : IdentificationProblem
    at : dict, optional
        Gains overriding the published values (:func:`problem_point`).
    products : DataProducts, optional
    **kwargs
        Passed to :func:`assess`.

    Returns
    -------
    Identifiability
    GrayBoxCost
        The problem's cost on its data.
    """
    point = problem_point(problem, at)
    cost, _ = problem.build(products)
    return assess(cost, point, **kwargs), cost


def expected_cost(cost: GrayBoxCost, theta) -> GrayBoxCost:
    """``cost``'s fit terms on the model's own noise-free outputs at ``theta``.

    Its minimum is ``theta`` with ``V_N = 0``; with noise ``e`` of the analysed form the
    expected cost is this one plus a constant, so its profiles show the identifiability's shape.

    Parameters
    ----------
    cost : GrayBoxCost
    theta : array_like or dict

    Returns
    -------
    GrayBoxCost
    """
    theta = _as_vector(cost.free, theta)
    outs = cost.outputs(theta)
    names = cost.loop.output_names
    terms = tuple(t for t in cost.terms if t.kind == "fit" and t.weight > 0)
    runs = [FitRun(r.run_id, r.w, {t.channel: out[:, names.index(t.channel)].copy()
                                   for t in terms})
            for r, out in zip(cost.runs, outs, strict=True)]
    return cost.with_runs(runs, terms)


@dataclass(frozen=True, eq=False)
class ProfileCurve:
    """A profile of one gain, ready to plot.

    Attributes
    ----------
    gain : str
    estimate : float
    values : ndarray, shape (k,)
        Gain values [gain unit].
    rise : ndarray, shape (k,)
        ``p(v) - V_hat`` in units of the calibrated threshold (1 at the interval's ends).
    lower, upper : float
        Profile interval (NaN where the search failed, a bound where it reached one).
    wald : tuple of float
        ``estimate -+ z std`` of the same covariance.
    failures : tuple of str
    names : tuple of str
        All free gains (the columns of ``thetas``).
    thetas : ndarray, shape (k, p)
        The minimizing gains at each value: how the other gains compensate.
    """

    gain: str
    estimate: float
    values: np.ndarray
    rise: np.ndarray
    lower: float
    upper: float
    wald: tuple
    failures: tuple
    names: tuple = ()
    thetas: np.ndarray | None = None

    def to_dict(self) -> dict:
        """JSON-ready (NaN as None)."""
        def f(v):
            return float(v) if np.isfinite(v) else None
        return {"gain": self.gain, "estimate": self.estimate,
                "values": [f(v) for v in self.values], "rise": [f(v) for v in self.rise],
                "interval": [f(self.lower), f(self.upper)], "wald": [f(v) for v in self.wald],
                "failures": list(self.failures),
                "along": ({} if self.thetas is None else
                          {g: [f(v) for v in self.thetas[:, j]]
                           for j, g in enumerate(self.names)})}


def profile_curves(cost, theta, result: Identifiability, gains=None, lower=None, upper=None,
                   step: float = 0.5, max_steps: int = 12) -> tuple[ProfileCurve, ...]:
    """Profiles of ``gains`` of ``cost`` at its minimum ``theta``, calibrated to ``result``.

    The threshold of each profile is set so that, for a quadratic cost, its interval is the
    Wald interval of ``result``'s covariance (:mod:`bikeopt.estimation.profile`). Gains with an
    infinite predicted standard deviation cannot be calibrated and are skipped.

    Parameters
    ----------
    cost : GrayBoxCost or object
        ``value``, ``gradient``, ``hessian`` over the free gains; ``theta`` its minimum (the
        fitted cost at an estimate, or :func:`expected_cost`).
    theta : array_like, shape (p,)
    result : Identifiability
        At ``theta``: its covariance calibrates the threshold.
    gains : sequence of str, optional
        Default all with a finite standard deviation.
    lower, upper : array_like, shape (p,), optional
        Bounds of the profile (default the bounds of every parameter, ``cost.bounds_of``).
    step : float
        Bracketing step [standard deviations].
    max_steps : int
        Steps per side.

    Returns
    -------
    tuple of ProfileCurve
    """
    names = result.names
    theta = _as_vector(names, theta)
    gains = [g for g in names if np.isfinite(result.std[g])] if gains is None else list(gains)
    bad = [g for g in gains if g not in names]
    if bad:
        raise BikeoptInputError("profile gains", bad[0], f"one of {list(names)}")
    if lower is None or upper is None:
        pairs = [cost.bounds_of(g) for g in names]
        lower = np.array([b[0] for b in pairs]) if lower is None else lower
        upper = np.array([b[1] for b in pairs]) if upper is None else upper
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    idx = [names.index(g) for g in gains if np.isfinite(result.std[g])]
    if not idx:
        return ()
    z = normal_critical_value(result.level)
    C = result.covariance
    H = np.asarray(cost.hessian(theta), dtype=float)
    profs = profile_intervals(cost, np.clip(theta, lo, hi), lo, hi, C, indices=idx, z=z,
                              hessian=H, step=step, max_steps=max_steps)
    v_hat = float(cost.value(theta))
    out = []
    for pr in profs:
        g = names[pr.index]
        sd = result.std[g]
        out.append(ProfileCurve(gain=g, estimate=pr.estimate, values=pr.values,
                                rise=(pr.costs - v_hat) / pr.delta, lower=pr.lower,
                                upper=pr.upper, wald=(pr.estimate - z * sd,
                                                      pr.estimate + z * sd),
                                failures=pr.failures, names=tuple(names), thetas=pr.thetas))
    return tuple(out)


__all__ = ["NOISE_FORMS", "ProfileCurve", "assess", "assess_problem", "expected_cost",
           "matched_remnant", "problem_point", "profile_curves", "remnant_noise"]
