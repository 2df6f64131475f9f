"""The recovery section of the reproduction report: each estimator against the generating gains.

The built-in data are synthetic, so every fit has a truth: the gains of the rider that generated
the fitted runs (``truth.json``). For every problem file, model condition and speed this section
sets each estimator's error beside the others (issue 13): the thesis's effort-regularised cost
(eq. 3.12 / 4.1), output error on the non-parametric outputs, output error on the measured
signals. Each cell is the relative error of the point estimate, then of the bias-corrected
estimate where the estimator has one, then how many of the fits' 95 % intervals hold the truth.

Only the VDROP fits in the haptics-on condition (and the cocontraction fits) fit the model that
generated the data; the other rows show what a different structure or condition makes of that
rider, so their "errors" are not failures of the estimator.
"""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np

from bikeopt.portable import resolve_path
from bikeopt.thesis.conditions import DESCRIPTIONS

ORDER = ("thesis", "oe-nonparametric", "oe-measured")
GENERATING = {"vdrop_lateral": ("haptics-on",), "cocontraction_steering": None}
"""Problem file stem -> model conditions whose model generated the data (None: all)."""


def _truth_file(result) -> dict:
    """``truth.json`` of the dataset a result was fitted to ({} if it has none)."""
    path = resolve_path(result.diagnostics.get("data", {}).get("path"))
    file = path / "truth.json" if path else None
    return json.loads(file.read_text()) if file is not None and file.is_file() else {}


def truth_of(result) -> dict | None:
    """The gains that generated the fitted run (synthetic data), or None.

    Parameters
    ----------
    result : FitResult

    Returns
    -------
    dict or None
    """
    runs = result.diagnostics.get("data", {}).get("runs") or []
    truth = _truth_file(result)
    if not runs or runs[0] not in truth.get("runs", {}):
        return None
    return dict(truth["runs"][runs[0]]["gains"])


def generator_settings(found: dict) -> dict:
    """Generator settings of the datasets behind the stored fits, by dataset name.

    Parameters
    ----------
    found : dict
        From :func:`collect`.

    Returns
    -------
    dict
    """
    settings = {}
    for rows in found.values():
        for _, r in rows[:1]:
            truth = _truth_file(r)
            if truth:
                settings[r.problem.data.dataset] = truth.get("generator", {}).get("settings", {})
    return settings


def _error(value, truth) -> float:
    return 100.0 * (value - truth) / abs(truth) if truth else np.nan


def recovery_rows(rows, truths) -> dict:
    """Errors against the truth, grouped by model condition, speed and estimator.

    Parameters
    ----------
    rows : list of (Task, FitResult)
        One problem file's stored fits, every estimator.
    truths : list of (dict or None)
        Per row the generating rider's gains.

    Returns
    -------
    dict
        ``(condition, speed, estimator) -> {gain: {"error", "corrected", "covered"}}``: lists over
        the fits of that group (riders), errors in percent of the truth, ``covered`` booleans.
        Fits without a truth, unconverged fits and gains the generating rider does not have
        are left out.
    """
    out = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for (_, r), truth in zip(rows, truths, strict=True):
        if not truth or not r.succeeded:
            continue
        key = (r.problem.condition, r.problem.speed, r.problem.estimator)
        for g, value in r.estimates.items():
            if g not in truth or not truth[g]:
                continue
            cell = out[key][g]
            cell["error"].append(_error(value, truth[g]))
            corrected = (r.estimate_corrected or {}).get(g)
            cell["corrected"].append(np.nan if corrected is None
                                     else _error(corrected, truth[g]))
            lo, hi = (r.interval_95 or {}).get(g, (np.nan, np.nan))
            cell["covered"].append(bool(lo <= truth[g] <= hi))
    return out


def _cell(c: dict) -> str:
    err = np.array(c["error"], dtype=float)
    cor = np.array(c["corrected"], dtype=float)
    # One rider: its signed error; several: the median of the absolute errors.
    agg = (lambda a: f"{a[0]:+.1f}") if len(err) == 1 else (
        lambda a: f"{np.nanmedian(np.abs(a)):.1f}")
    text = agg(err)
    if np.isfinite(cor).any():
        text += f" → {agg(cor)}"
    return f"{text} ({sum(c['covered'])}/{len(c['covered'])})"


def summary_rows(groups: dict, conditions) -> list[str]:
    """Per estimator: median absolute error and coverage over the groups in ``conditions``.

    Parameters
    ----------
    groups : dict
        From :func:`recovery_rows`.
    conditions : tuple of str or None
        Model conditions to include (None: all).

    Returns
    -------
    list of str
        Markdown table rows.
    """
    lines = []
    for est in ORDER:
        err, cor, cov = [], [], []
        for (cond, _, e), gains in groups.items():
            if e != est or (conditions is not None and cond not in conditions):
                continue
            for c in gains.values():
                err += c["error"]
                cor += c["corrected"]
                cov += c["covered"]
        if not err:
            continue
        cor_text = (f"{np.nanmedian(np.abs(cor)):.1f} %" if np.isfinite(cor).any() else "-")
        lines.append(f"| {est} | {np.median(np.abs(err)):.1f} % | {cor_text} | "
                     f"{sum(cov)}/{len(cov)} ({100 * np.mean(cov):.0f} %) |")
    return lines


def recovery_section(p, found, truths) -> list[str]:
    """The report's recovery section (Markdown lines, the last one empty).

    Parameters
    ----------
    p : Plan
        The reproduction.
    found : dict
        Problem file stem -> ``[(Task, FitResult)]`` of every estimator.
    truths : dict
        Stem -> per row of ``found[stem]`` the generating rider's gains.

    Returns
    -------
    list of str
    """
    lines = ["## Recovery of the generating gains", "",
             "Each estimator against the gains of the synthetic rider that generated the fitted "
             "runs. A cell is the error of the estimate in percent of the true gain (signed for "
             "one rider, the median of the absolute errors over riders otherwise), then `→` the "
             "error of the bias-corrected estimate where the estimator has one, then how many "
             "of the 95 % intervals (`interval_95`, around the corrected estimate) hold the "
             "truth. Estimators: `thesis` (effort-regularised, eq. 3.12 / 4.1), "
             "`oe-nonparametric` (output error on the FIR outputs), `oe-measured` (output error "
             "on the measured signals); docs/estimators.md explains them.", ""]
    any_rows = False
    for part in p.parts:
        groups = recovery_rows(found.get(part.stem, []), truths.get(part.stem, []))
        if not groups:
            continue
        any_rows = True
        gains = list(dict.fromkeys(g for cells in groups.values() for g in cells))
        generating = GENERATING.get(part.stem, ())
        lines += [f"### Table {part.table}: {part.title}", ""]
        if generating is None:
            lines += ["The fitted model generated the data.", ""]
        elif generating:
            lines += [f"The fitted model generated the data in the {', '.join(generating)} "
                      "condition; the other rows are other structures.", ""]
        else:
            lines += ["The data were generated by the VDROP model: these fits are of another "
                      "structure, so their errors measure the structure, not the estimator.",
                      ""]
        lines += ["| condition | speed [m/s] | estimator | " + " | ".join(gains) + " |",
                  "|---|---|---|" + "---|" * len(gains)]
        for (cond, speed, est) in sorted(groups, key=lambda k: (
                k[0], k[1], ORDER.index(k[2]) if k[2] in ORDER else 9)):
            cells = groups[cond, speed, est]
            lines.append(f"| {DESCRIPTIONS.get(cond, cond)} | {speed:g} | {est} | "
                         + " | ".join(_cell(cells[g]) if g in cells else "-" for g in gains)
                         + " |")
        lines += ["", "| estimator | median abs. error | corrected | intervals holding the "
                  "truth |", "|---|---|---|---|"]
        lines += summary_rows(groups, generating if generating else None)
        lines += ["", "(Summary over " + ("the generating condition" if generating else
                                          "every row") + ".)", ""]
    if not any_rows:
        lines += ["No stored fit has a truth to compare with (real data, or no fits yet).", ""]
    return lines
