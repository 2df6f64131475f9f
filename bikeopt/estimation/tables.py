"""Tables shaped like thesis Tables 3.2-3.4, D.1 and 4.1, as CSV and Markdown."""

from __future__ import annotations

import math
from collections import defaultdict

from bikeopt.io import atomic_write_text


def _fmt(v, scale=1.0, digits=2):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v * scale:.{digits}f}"


def gain_table(results) -> tuple[list[str], list[list[str]]]:
    """Rows ``speed, gain`` (then VAFs); per condition its value, 95 % interval and CV (1e-4).

    Parameters
    ----------
    results : sequence of FitResult
        Fits of one model (several conditions and speeds).
    """
    by = defaultdict(dict)
    conditions, gains = [], []
    for r in results:
        cond, speed = r.problem.condition or r.problem.name, r.problem.speed
        by[speed][cond] = r
        if cond not in conditions:
            conditions.append(cond)
        for g in list(r.estimates) + list(r.fixed):
            if g not in gains:
                gains.append(g)
    header = ["speed [m/s]", "row"]
    for c in conditions:
        header += [f"{c} value", f"{c} 95 % lower", f"{c} 95 % upper", f"{c} CV (1e-4)"]
    rows = []
    for speed in sorted(by):
        for g in gains:
            row = [f"{speed:g}", g]
            for c in conditions:
                r = by[speed].get(c)
                if r is None or g not in r.estimates:
                    row += ["-", "-", "-", "-"]
                else:
                    lo, hi = r.interval_95.get(g, (None, None))
                    row += [_fmt(r.estimates[g]), _fmt(lo), _fmt(hi),
                            _fmt(r.cv_thesis.get(g), 1e4)]
            rows.append(row)
        for ch in ("phi", "delta", "psi"):
            row = [f"{speed:g}", f"VAF_{ch} [%]"]
            for c in conditions:
                r = by[speed].get(c)
                row += [_fmt(r.vaf.get(ch)) if r else "-", "", "", ""]
            rows.append(row)
    return header, rows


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
    header, rows = gain_table(results)
    csv = "\n".join(",".join(r) for r in [header] + rows) + "\n"
    conditions = {r.problem.condition: r.problem.description for r in results}
    legend = "; ".join(f"{k}: {v}" for k, v in conditions.items() if k)
    estimators = sorted({r.estimator for r in results})
    methods = ", ".join(sorted({r.interval_method for r in results}))
    md = [f"Estimator: {', '.join(estimators)}. Conditions: {legend}. 95 % intervals: "
          f"{methods} (docs/uncertainty.md). CV by eq. 3.14-3.16 in units of 1e-4 (the thesis's "
          "form, for comparison). VAF energy form (eq. 3.13) against the fitted data.", "",
          "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    return [atomic_write_text(f"{stem}.csv", csv), atomic_write_text(f"{stem}.md",
                                                                       "\n".join(md) + "\n")]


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
