"""Tables shaped like thesis Tables 3.2-3.4, D.1 and 4.1, as CSV and Markdown."""

from __future__ import annotations

import math
from collections import defaultdict

from bikeopt.io import atomic_write_text


def _fmt(v, scale=1.0, digits=2):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v * scale:.{digits}f}"


def _rider(r) -> str:
    """The fitted rider's name ('' for the median rider or in-memory runs)."""
    rider = getattr(r.problem.data, "rider", "median")
    return "" if rider == "median" else rider


def gain_table(results) -> tuple[list[str], list[list[str]]]:
    """Rows ``speed[, rider], gain`` (then VAFs), columns per condition.

    Per condition: the value, the bias-corrected value where the estimator has one, the 95 %
    interval and the CV (1e-4).

    Parameters
    ----------
    results : sequence of FitResult
        Fits of one model and estimator (several conditions, speeds and riders).
    """
    by = defaultdict(dict)
    conditions, gains, quantities = [], [], []
    for r in results:
        cond = r.problem.condition or r.problem.name
        by[r.problem.speed, _rider(r)][cond] = r
        if cond not in conditions:
            conditions.append(cond)
        for g in list(r.estimates) + list(r.fixed):
            if g not in gains:
                gains.append(g)
        for q, d in (getattr(r, "quantities", None) or {}).items():
            if isinstance(d, dict) and d.get("kind") != "eigen" and q not in quantities:
                quantities.append(q)
    riders = any(rider for _, rider in by)
    corrected = any(r.estimate_corrected for r in results)
    header = ["speed [m/s]"] + (["rider"] if riders else []) + ["row"]
    for c in conditions:
        header += [f"{c} value"] + ([f"{c} corrected"] if corrected else []) + [
            f"{c} 95 % lower", f"{c} 95 % upper", f"{c} CV (1e-4)"]
    width = 5 if corrected else 4
    rows = []
    for speed, rider in sorted(by):
        lead = [f"{speed:g}"] + ([rider] if riders else [])
        for g in gains:
            # A delay is fitted in s; a table of delays in s with two decimals hides them.
            ms = any(getattr(r, "units", {}).get(g) == "s" for r in by[speed, rider].values())
            row = list(lead) + [f"{g} [ms]" if ms else g]
            k = (1e3, 1) if ms else (1.0, 2)
            for c in conditions:
                r = by[speed, rider].get(c)
                if r is None or g not in r.estimates:
                    row += ["-"] * width
                    continue
                lo, hi = r.interval_95.get(g, (None, None))
                row.append(_fmt(r.estimates[g], *k))
                if corrected:
                    row.append(_fmt((r.estimate_corrected or {}).get(g), *k))
                row += [_fmt(lo, *k), _fmt(hi, *k), _fmt(r.cv_thesis.get(g), 1e4)]
            rows.append(row)
        # What the data determine (estimable.py): value and interval, no thesis CV.
        for q in quantities:
            row = list(lead) + [q]
            for c in conditions:
                r = by[speed, rider].get(c)
                d = (getattr(r, "quantities", None) or {}).get(q) if r else None
                if not d:
                    row += ["-"] * width
                    continue
                lo, hi = d.get("interval") or (None, None)
                row += [_fmt(d.get("value"))] + (["-"] if corrected else []) + [
                    _fmt(lo), _fmt(hi), "" if d.get("determined") else "not determined"]
            rows.append(row)
        for ch in ("phi", "delta", "psi"):
            row = list(lead) + [f"VAF_{ch} [%]"]
            for c in conditions:
                r = by[speed, rider].get(c)
                row += [_fmt(r.vaf.get(ch)) if r else "-"] + [""] * (width - 1)
            rows.append(row)
    return header, rows


def table_texts(results) -> tuple[str, str]:
    """The CSV and Markdown texts of :func:`write_tables`.

    Parameters
    ----------
    results : sequence of FitResult
        Fits of one model.

    Returns
    -------
    csv : str
    md : str
    """
    header, rows = gain_table(results)
    csv = "\n".join(",".join(r) for r in [header] + rows) + "\n"
    conditions = {r.problem.condition: r.problem.description for r in results}
    legend = "; ".join(f"{k}: {v}" for k, v in conditions.items() if k)
    estimators = sorted({r.estimator for r in results})
    methods = ", ".join(sorted({r.interval_method for r in results}))
    md = [f"Estimator: {', '.join(estimators)}. Conditions: {legend}. 95 % intervals: "
          f"{methods} (docs/uncertainty.md). CV by eq. 3.14-3.16 in units of 1e-4 (the thesis's "
          "form, for comparison). VAF energy form (eq. 3.13) against the fitted data. Rows "
          "such as K_phi/(1+K_Tdelta): what the data determine beside the gains "
          "(docs/structure.md, 'What the data determine').", "",
          "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    return csv, "\n".join(md) + "\n"


def write_tables(results, stem) -> list:
    """Write ``stem.csv`` and ``stem.md``.

    Parameters
    ----------
    results : sequence of FitResult
        Fits of one model.
    stem : str or Path
        Path without suffix.

    Returns
    -------
    list of Path
    """
    csv, md = table_texts(results)
    return [atomic_write_text(f"{stem}.csv", csv), atomic_write_text(f"{stem}.md", md)]


def compare_published(result) -> list[str]:
    """Lines setting a fit's estimates beside the published ones of its problem.

    Parameters
    ----------
    result : FitResult

    Returns
    -------
    list of str
    """
    published = dict(result.problem.published)
    lines = [f"{result.problem.name} ({result.estimator}): V_N = {result.cost:.6g}",
             f"  {'gain':<16}{'estimate':>12}{'published':>12}{'difference':>12}"]
    for g, v in result.estimates.items():
        pub = published.get(g)
        diff = f"{100 * (v - pub) / abs(pub):+.1f} %" if pub else "-"
        lines.append(f"  {g:<16}{v:>12.4g}{_fmt(pub, digits=2):>12}{diff:>12}")
    return lines
