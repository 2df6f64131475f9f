"""The chapter-2 report: a table and sentences in the style of thesis section 2.4, and JSON."""

from __future__ import annotations

import numpy as np

from bikeopt.nonparametric.haptics import OFF, ON, HapticsAnalysis
from bikeopt.nonparametric.results import strict_json
from bikeopt.nonparametric.stats import Sample


def _sample(values) -> Sample | None:
    a = np.asarray(list(values), dtype=float)
    if a.size == 0:
        return None
    return Sample(n=int(a.size), mean=float(a.mean()),
                  sd=float(a.std(ddof=1)) if a.size > 1 else float("nan"))


def _ms(c):
    return [1e3 * d for d in c.delay.values()]


def table(analysis: HapticsAnalysis) -> str:
    """Markdown table of the chapter-2 results, one row per speed.

    Parameters
    ----------
    analysis : HapticsAnalysis
        The haptics analysis (:mod:`bikeopt.nonparametric.haptics`).

    Returns
    -------
    str
        The table: per speed the PSC_x mean (SD) of each condition [Hz] with their t-test,
        the VAF of the roll FIR prediction [%] and the relative steer delay [ms] with its
        t-test; "n/a" where there is nothing to test.
    """
    head = ("| speed [m/s] | PSC_x on [Hz] | PSC_x off [Hz] | PSC_x t-test | VAF_phi [%] "
            "| delay [ms] | delay t-test |")
    rows = [head, "|" + " --- |" * 7]
    for c in analysis.speeds:
        cells = [f"{c.speed:g}"]
        for cond in (ON, OFF):
            s = _sample(p.x for p in c.psc[cond].values())
            cells.append(_describe(s))
        cells.append(c.psc_test.describe() if c.psc_test else "n/a")
        cells.append(_describe(_sample(c.vaf_phi.values()), 1))
        cells.append(_describe(_sample(_ms(c)), 2))
        cells.append(c.delay_test.describe() if c.delay_test else "n/a")
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def _describe(s: Sample | None, digits: int = 2) -> str:
    if s is None:
        return "n/a"
    return f"{s.describe(digits)} (n = {s.n})"


def sentences(analysis: HapticsAnalysis) -> list[str]:
    """One sentence per speed and test, worded like section 2.4.

    Parameters
    ----------
    analysis : HapticsAnalysis
        The haptics analysis (:mod:`bikeopt.nonparametric.haptics`).

    Returns
    -------
    list of str
        For each speed, the PSC_x t-test and the delay t-test, each with its verdict at the
        5 % level.
    """
    out = []
    for c in analysis.speeds:
        t = c.psc_test
        if t is not None:
            verdict = "a" if t.significant() else "no"
            on, off = t.samples
            out.append(f"{c.speed:g} m/s: {verdict} significant difference in PSC_x for "
                       f"haptics on ({on.describe()}) and haptics off ({off.describe()}); "
                       f"{t.describe()}.")
        t = c.delay_test
        if t is not None:
            verdict = "significantly" if t.significant() else "not significantly"
            out.append(f"{c.speed:g} m/s: the relative steer delay ({t.samples[0].describe()} "
                       f"ms) differs {verdict} from zero; {t.describe()}.")
    return out


def _test_json(t):
    if t is None:
        return None
    return {"kind": t.kind, "t": t.t, "dof": t.dof, "p": t.p,
            "samples": [{"n": s.n, "mean": s.mean, "sd": s.sd} for s in t.samples]}


def to_json(analysis: HapticsAnalysis) -> dict:
    """Every number of the analysis as plain JSON types (NaN as null).

    Parameters
    ----------
    analysis : HapticsAnalysis
        The haptics analysis (:mod:`bikeopt.nonparametric.haptics`).

    Returns
    -------
    dict
        Per speed the PSC per condition and rider [Hz], the VAFs [%], the delays [ms] and
        the t-tests, plus the definitions used (PSC signal, VAF form, delay sign).
    """
    speeds = []
    for c in analysis.speeds:
        speeds.append({
            "speed": c.speed,
            "psc": {cond: {rider: {"x": p.x, "y": p.y} for rider, p in c.psc[cond].items()}
                    for cond in c.psc},
            "psc_x_ttest": _test_json(c.psc_test),
            "vaf_phi_percent": dict(c.vaf_phi),
            "delay_ms": {rider: 1e3 * d for rider, d in c.delay.items()},
            "delay_ttest": _test_json(c.delay_test),
            "unpaired_riders": list(c.unpaired),
        })
    return strict_json({"psc_signal": analysis.psc_signal, "vaf_form": "variance (eq. 2.8)",
                        "delay_sign": "negative: the haptics-on steer IRF lags haptics off",
                        "excluded_runs": list(analysis.excluded), "speeds": speeds})

