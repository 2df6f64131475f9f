"""The cocontraction model's identifiability, as a section of the reproduction report.

Steering pulses excite the reflexive stiffness ``K_delta`` (delayed 25 ms, through the 2.17 Hz
neuromuscular filter) and the intrinsic ``K_int_delta`` (direct) on the same steer angle, so the
data determine their sum far better than either (docs/identifiability.md). For every fit this
module evaluates the information the *measured* steering signals of its runs carry about the
rider: the problem as the ``oe-measured`` estimator, at the generating gains when known (else
at the estimate), with the HAC form on the residuals there (at the truth they are the noise
realization itself: the remnant's loop response and the sensor noise).
:func:`identifiability_section` turns these analyses and the fits' errors into Markdown.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from bikeopt.estimation.assess import assess
from bikeopt.estimation.combinations import combination

STIFFNESS = {"K_delta": 1.0, "K_int_delta": 1.0}
"""Total steer stiffness ``K_delta + K_int_delta`` [N m/rad]: the two act as one at low
frequency (the neuromuscular filter's static gain is 1)."""


def lag(problem) -> float:
    """``T1 = tau_delta + 2 zeta / omega_c`` [s]: the reflexive path's first-order lag.

    ``e^{-s tau} omega^2 / (s^2 + 2 zeta omega s + omega^2) = 1 - T1 s + O(s^2)``, so a
    reflexive stiffness ``K_delta`` also acts as a damping ``-T1 K_delta``.

    Parameters
    ----------
    problem : IdentificationProblem
        A cocontraction problem.

    Returns
    -------
    float
    """
    nm = problem.neuromuscular
    return problem.rider.delays.as_dict()["delta"] + 2.0 * nm.zeta / nm.omega_c


def damping(problem) -> dict:
    """Low-frequency steer damping ``K_deltadot + K_int_deltadot - T1 K_delta`` [N m s/rad].

    Parameters
    ----------
    problem : IdentificationProblem

    Returns
    -------
    dict of str -> float
        Coefficients per gain.
    """
    return {"K_deltadot": 1.0, "K_int_deltadot": 1.0, "K_delta": -lag(problem)}


def steering_analysis(result, truth: dict | None = None):
    """The HAC identifiability of a cocontraction fit's measured runs (module docstring).

    Parameters
    ----------
    result : FitResult
        A fit of a cocontraction problem on a dataset (any estimator).
    truth : dict, optional
        The generating gains (synthetic data).

    Returns
    -------
    Identifiability
    """
    problem = result.problem.with_estimator("oe-measured")
    cost, _ = problem.build()
    point = truth if truth else result.estimates
    theta = [float(point[g]) for g in cost.free]
    return assess(cost, theta, "hac")


def _fmt(v, digits=2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _median(values) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(values)) if values else float("nan")


def identifiability_section(rows, truths, analyses=None) -> list[str]:
    """Markdown lines: what steering pulses determine, and how the fits' errors compare.

    Parameters
    ----------
    rows : sequence of FitResult or of (task, FitResult)
        Cocontraction fits (any estimators).
    truths : sequence of dict or None
        Generating gains per fit (same order), None where unknown.
    analyses : sequence of Identifiability, optional
        :func:`steering_analysis` of each fit (computed when not given).

    Returns
    -------
    list of str
    """
    fits = [r[1] if isinstance(r, tuple) else r for r in rows]
    truths = list(truths)
    keep = [k for k, r in enumerate(fits) if r.succeeded]
    if analyses is None:
        analyses = [steering_analysis(fits[k], truths[k]) if k in keep else None
                    for k in range(len(fits))]
    lines = ["## Cocontraction: what steering pulses can identify", "",
             "Information of each fit's measured steering signals (output error, HAC long-run "
             "covariance of the scores, at the generating gains where known; "
             "docs/identifiability.md). Medians over the riders; sd = predicted standard "
             "deviation, S = K_delta + K_int_delta, D = K_deltadot + K_int_deltadot - T1 "
             "K_delta with T1 = tau_delta + 2 zeta / omega_c.", ""]
    head = ["v [m/s]", "sd K_delta", "sd K_int_delta", "corr", "sd S", "sd S / S", "sd D",
            "K_delta determined", "S determined", "weak direction dK_int_delta / dK_delta"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    # The analysis depends on the runs and the point, not on the estimator: count each run once.
    by_speed, seen = defaultdict(list), set()
    for k in keep:
        key = (fits[k].problem.speed, tuple(fits[k].diagnostics.get("data", {}).get("runs", ())),
               tuple(sorted(analyses[k].point.items())))
        if key not in seen:
            seen.add(key)
            by_speed[fits[k].problem.speed].append(k)
    for speed, ks in sorted(by_speed.items()):
        stats = [_stats(fits[k], analyses[k]) for k in ks]
        n = len(stats)
        cells = [f"{speed:g}", _fmt(_median(s["sd_Kd"] for s in stats)),
                 _fmt(_median(s["sd_Kid"] for s in stats)),
                 _fmt(_median(s["corr"] for s in stats), 3),
                 _fmt(_median(s["S"].std for s in stats)),
                 _fmt(_median(s["S"].relative_std for s in stats), 3),
                 _fmt(_median(s["D"].std for s in stats)),
                 f"{sum(s['Kd_ok'] for s in stats)} of {n}",
                 f"{sum(s['S'].relative_std <= s['threshold'] for s in stats)} of {n}",
                 _fmt(_median(s["ratio"] for s in stats))]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", *_errors(fits, truths, analyses, keep, by_speed), ""]
    return lines


def _stats(result, analysis) -> dict:
    names = analysis.names
    i, j = names.index("K_delta"), names.index("K_int_delta")
    theta = np.array([analysis.point[g] for g in names])
    d = analysis.eigenvectors[:, 0] * theta
    S = combination(names, theta, analysis.information, STIFFNESS, analysis.level)
    D = combination(names, theta, analysis.information, damping(result.problem),
                    analysis.level)
    return {"sd_Kd": analysis.std["K_delta"], "sd_Kid": analysis.std["K_int_delta"],
            "corr": float(analysis.correlation[i, j]), "S": S, "D": D,
            "Kd_ok": "K_delta" in analysis.determined, "threshold": analysis.threshold,
            "ratio": float(d[j] / d[i]) if d[i] != 0 else float("nan")}


def _errors(fits, truths, analyses, keep, by_speed) -> list[str]:
    """Per estimator: median |error| of K_delta, K_int_delta and S, how many are within 1.96
    predicted sd, and whether the errors lie along the weak direction."""
    groups = defaultdict(list)
    for k in keep:
        if truths[k]:
            groups[fits[k].problem.estimator].append(k)
    if not groups:
        return ["No generating gains are known for these fits: no recovery to report."]
    out = []
    for est, ks in sorted(groups.items()):
        err = {"K_delta": [], "K_int_delta": [], "S": [], "ratio": []}
        within = {"K_delta": 0, "S": 0}
        at_zero = 0
        for k in ks:
            r, t, a = fits[k], truths[k], analyses[k]
            e_kd = r.estimates["K_delta"] - t["K_delta"]
            e_kid = r.estimates["K_int_delta"] - t["K_int_delta"]
            err["K_delta"].append(abs(e_kd))
            err["K_int_delta"].append(abs(e_kid))
            err["S"].append(abs(e_kd + e_kid))
            err["ratio"].append(e_kid / e_kd if e_kd != 0 else float("nan"))
            within["K_delta"] += abs(e_kd) <= 1.96 * a.std["K_delta"]
            within["S"] += abs(e_kd + e_kid) <= 1.96 * _stats(r, a)["S"].std
            at_zero += "K_int_delta" in r.at_bound
        n = len(ks)
        out.append(f"- `{est}` ({n} fits): median |error| K_delta "
                   f"{_fmt(_median(err['K_delta']))}, K_int_delta "
                   f"{_fmt(_median(err['K_int_delta']))}, S {_fmt(_median(err['S']))} N m/rad; "
                   f"within 1.96 predicted sd: K_delta {within['K_delta']} of {n}, S "
                   f"{within['S']} of {n}; median error ratio dK_int_delta / dK_delta "
                   f"{_fmt(_median(err['ratio']))}; K_int_delta at its bound in {at_zero}.")
    stats = [_stats(fits[k], analyses[k]) for ks in by_speed.values() for k in ks]
    out += ["", f"Steering pulses determine the total steer stiffness S (median predicted "
            f"relative sd {100 * _median(s['S'].relative_std for s in stats):.0f} %) but not "
            f"its reflexive and intrinsic parts (K_delta determined in "
            f"{sum(s['Kd_ok'] for s in stats)} of {len(stats)} fits): along the weakest "
            f"direction K_int_delta changes by {_fmt(_median(s['ratio'] for s in stats))} "
            "N m/rad per N m/rad of K_delta and the outputs barely change. An estimator that "
            "adds a penalty (the thesis's effort term) is free to move along it; errors with a "
            "ratio near that value are this trade-off."]
    return out
