"""Markdown of the reproduction report: our numbers beside the thesis's, and why they differ.

Each ``*_section`` returns the Markdown lines of one section, the last one empty. Arguments:
``p`` the reproduction's ``Plan``; ``found`` problem file stem -> ``[(task, FitResult)]`` of its
valid stored fits (:func:`.reproduction.collect`); ``part`` a ``Part``; ``rows`` its ``found``
entry; ``truths`` per row the generating rider's gains (None without a ``truth.json``).
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from bikeopt.thesis import published as thesis
from bikeopt.thesis.conditions import DESCRIPTIONS
from bikeopt.thesis.recovery import recovery_section
from bikeopt.thesis.why import WHY


def fmt(v, scale=1.0, digits=2) -> str:
    """A table cell: ``v * scale`` with ``digits`` decimals; ``-`` for None, NaN or infinities.

    Parameters
    ----------
    v : float or None
    scale : float
        Factor applied first (1e4: a CV in units of 1e-4).
    digits : int
    """
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v * scale:.{digits}f}"


def _rel(a, b):
    """``|a - b| / |b|`` or None."""
    if a is None or b is None or not math.isfinite(a) or not math.isfinite(b) or b == 0:
        return None
    return abs(a - b) / abs(b)


def _median_pct(values) -> str:
    values = [v for v in values if v is not None]
    return f"{100 * float(np.median(values)):.0f} %" if values else "-"


def _by_speed(rows) -> dict:
    return {r.problem.speed: (r, truth) for r, truth in rows}


def lateral_section(part, table, rows, truths) -> list[str]:
    """Tables 3.2-3.4: one sub-table per model condition.

    Parameters
    ----------
    part : Part
    table : dict
        The published table, ``condition -> speed -> {"value", "cv", "vaf"}``.
    rows : list of (Task, FitResult)
    truths : list of (dict or None)
    """
    lines = [f"## Table {part.table}: {part.title}", ""]
    paired = defaultdict(list)
    for (_, r), truth in zip(rows, truths, strict=True):
        paired[r.problem.condition].append((r, truth))
    for cond in thesis.MODEL_CONDITIONS:
        ours = _by_speed(paired.get(cond, []))
        with_truth = cond == "haptics-on" and part.stem == "vdrop_lateral"
        lines += [f"### {DESCRIPTIONS[cond]}", ""]
        lines += _gain_rows(table[cond], ours, with_truth)
        lines += _differences(table[cond], ours, with_truth)
    return lines


def d1_section(part, rows, truths) -> list[str]:
    """Table D.1 (VDROP without steer-rate feedback) beside the thesis's.

    Parameters
    ----------
    part : Part
    rows : list of (Task, FitResult)
    truths : list of (dict or None)
    """
    lines = [f"## Table {part.table}: {part.title}", "", "Haptics on, with T_delta feedback, "
             "K_deltadot fixed at 0.", ""]
    ours = _by_speed([(r, t) for (_, r), t in zip(rows, truths, strict=True)])
    lines += _gain_rows(thesis.TABLE_D_1, ours, True)
    lines += _differences(thesis.TABLE_D_1, ours, True)
    return lines + [WHY["d1"], ""]


def _gain_rows(published: dict, ours: dict, with_truth: bool) -> list[str]:
    head = ["v [m/s]", "", "thesis", "ours", "ours corrected", "our 95 % interval"] + (
        ["truth"] if with_truth else [])
    head += ["thesis CV (1e-4)", "our CV (1e-4)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for speed in sorted(published):
        pub = published[speed]
        r, truth = ours.get(speed, (None, None))
        for g in thesis.LATERAL_GAINS:
            mine = None if r is None else (r.estimates.get(g, r.fixed.get(g)))
            fixed = None if r is None else (r.estimate_corrected or {}).get(g)
            cells = [f"{speed:g}", g, fmt(pub["value"][g]), fmt(mine),
                     "" if fixed is None else fmt(fixed), _interval(r, g)]
            if with_truth:
                cells.append(fmt(None if truth is None else truth.get(g)))
            cells += [fmt(pub["cv"][g]), fmt(None if r is None else r.cv_thesis.get(g), 1e4)]
            lines.append("| " + " | ".join(cells) + " |")
        for ch in thesis.VAF_CHANNELS:
            cells = [f"{speed:g}", f"VAF_{ch} [%]", fmt(pub["vaf"][ch]),
                     fmt(None if r is None else r.vaf.get(ch))]
            cells += [""] * (len(head) - len(cells))
            lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


def _interval(r, g) -> str:
    pair = None if r is None else r.interval_95.get(g)
    return "" if pair is None else f"[{fmt(pair[0])}, {fmt(pair[1])}]"


def _differences(published: dict, ours: dict, with_truth: bool) -> list[str]:
    gains, truth_gap, spread, vaf, cv = [], [], [], defaultdict(list), []
    for speed, pub in published.items():
        if speed not in ours:
            continue
        r, truth = ours[speed]
        for g in thesis.LATERAL_GAINS:
            if g in r.estimates:
                gains.append(_rel(r.estimates[g], pub["value"][g]))
                ours_cv = r.cv_thesis.get(g)
                if pub["cv"][g] and ours_cv is not None and math.isfinite(ours_cv):
                    cv.append(1e4 * ours_cv / pub["cv"][g])
                if with_truth and truth:
                    truth_gap.append(_rel(r.estimates[g], truth.get(g)))
                    spread.append(_rel(truth.get(g), pub["value"][g]))
        for ch in thesis.VAF_CHANNELS:
            if pub["vaf"][ch] is not None and math.isfinite(r.vaf.get(ch, math.nan)):
                vaf[ch].append(r.vaf[ch] - pub["vaf"][ch])
    if not gains:
        return ["Not fitted yet.", ""]
    text = [f"Median relative difference of the gains from the thesis: {_median_pct(gains)}."]
    if truth_gap:
        text.append(f"From the generating rider's gains: {_median_pct(truth_gap)} (the "
                    f"generating rider itself differs from the thesis by "
                    f"{_median_pct(spread)}).")
    if vaf:
        text.append("Mean VAF difference, ours minus thesis: " + ", ".join(
            f"{ch} {np.mean(v):+.1f}" for ch, v in vaf.items()) + " percentage points.")
    if cv:
        text.append(f"Our CVs are {np.median(cv):.3g} times the thesis's (median ratio).")
    return [" ".join(text), ""]


def table_3_1_section(rows_3_1) -> list[str]:
    """Table 3.1 (VDROP validation VAFs) beside the thesis's, rows paired by speed order.

    Parameters
    ----------
    rows_3_1 : list of dict
        Per speed ``speed`` [m/s], ``vaf`` [%] and ``data`` (:func:`.reproduction.table_3_1`).
    """
    lines = ["## Table 3.1: VDROP validation", "",
             "Training estimates (Table 3.4, haptics on with T_delta feedback) simulated "
             "against the non-parametric outputs of the validation subset's median rider; no "
             "fitting. VAF energy form (eq. 3.13) [%].", ""]
    head = ["thesis v", "VAF_phi", "VAF_delta", "VAF_psi", "our v", "VAF_phi", "VAF_delta",
            "VAF_psi", "validation rider"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    ours = sorted(rows_3_1, key=lambda r: r["speed"])
    for k, (v, pub) in enumerate(sorted(thesis.TABLE_3_1.items())):
        cells = [f"{v:g}"] + [fmt(pub[c]) for c in thesis.VAF_CHANNELS]
        if k < len(ours):
            o = ours[k]
            cells += [f"{o['speed']:g}"] + [fmt(o["vaf"][c]) for c in thesis.VAF_CHANNELS]
            cells.append(str(o["data"].get("rider", "")))
        else:
            cells += ["-"] * 5
        lines.append("| " + " | ".join(cells) + " |")
    if ours:
        d = {c: np.mean([o["vaf"][c] - pub[c] for o, pub in
                         zip(ours, [thesis.TABLE_3_1[v] for v in sorted(thesis.TABLE_3_1)],
                             strict=False)]) for c in thesis.VAF_CHANNELS}
        lines += ["", "Mean VAF difference, ours minus thesis: " + ", ".join(
            f"{c} {v:+.1f}" for c, v in d.items()) + " percentage points."]
    return lines + ["", WHY["validation"], ""]


def table_4_1_section(part, rows, truths) -> list[str]:
    """Table 4.1: mean (sd) of the gains over the riders fitted per speed (converged fits).

    Parameters
    ----------
    part : Part
    rows : list of (Task, FitResult)
    truths : list of (dict or None)
    """
    lines = [f"## Table {part.table}: {part.title}", "",
             "Mean (standard deviation, n - 1) of the gains over the riders fitted at each "
             "speed; truth: the same over the gains that generated the fitted runs.", ""]
    head = ["v [m/s]", "gain", "thesis", "ours", "truth", "riders fitted"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    by_speed = defaultdict(list)
    for (_, r), truth in zip(rows, truths, strict=True):
        if r.succeeded:
            by_speed[r.problem.speed].append((r, truth))
    gaps = []
    for speed, published in sorted(thesis.TABLE_4_1.items()):
        group = by_speed.get(speed, [])
        for g, (mean, sd) in zip(thesis.STEERING_GAINS, published, strict=True):
            est = [r.estimates[g] for r, _ in group if g in r.estimates]
            tru = [t[g] for _, t in group if t and g in t]
            cells = [f"{speed:g}", g, f"{mean:.2f} ({sd:.2f})", _mean_sd(est), _mean_sd(tru),
                     str(len(est))]
            lines.append("| " + " | ".join(cells) + " |")
            if est and tru:
                gaps.append(_rel(float(np.mean(est)), float(np.mean(tru))))
    lines += ["", f"Median relative difference of our mean gains from the truth's: "
              f"{_median_pct(gaps)}." if gaps else "Not fitted yet.", ""]
    # Reflexive and intrinsic stiffness act on the same steer angle (one delayed and filtered):
    # their sum is better determined than either.
    pairs = [(r.estimates[a] + r.estimates[b], t[a] + t[b], r.estimates[a], t[a])
             for group in by_speed.values() for r, t in group
             for a, b in (("K_delta", "K_int_delta"),) if t and a in r.estimates]
    if pairs:
        lines += [f"Per fit, the total steer stiffness `K_delta + K_int_delta` differs from the "
                  f"truth by {_median_pct([_rel(x, y) for x, y, _, _ in pairs])} (median), "
                  f"the reflexive `K_delta` alone by "
                  f"{_median_pct([_rel(x, y) for _, _, x, y in pairs])}: the two stiffnesses "
                  "act on the same steer angle (the reflexive one 25 ms later, through the "
                  "neuromuscular filter) and trade off against each other.", ""]
    return lines + [WHY["steering"], ""]


def _mean_sd(values) -> str:
    if not values:
        return "-"
    sd = float(np.std(values, ddof=1)) if len(values) > 1 else float("nan")
    return f"{float(np.mean(values)):.2f} ({fmt(sd)})"


def status_section(p, found) -> list[str]:
    """Fits stored and tasks planned per part, and the fits still missing.

    Parameters
    ----------
    p : Plan
    found : dict
    """
    lines = ["## Status", "", "| table | problem file | fits stored | tasks |", "|---|---|---|---|"]
    missing = []
    for part in p.parts:
        tasks = p.tasks_of(part)
        done = {t.task_id for t, _ in found.get(part.stem, [])}
        lines.append(f"| {part.table} | `problems/{part.stem}.py` | {len(done)} | {len(tasks)} |")
        missing += [f"{part.stem}/{t.task_id}" for t in tasks if t.task_id not in done]
    if missing:
        lines += ["", f"{len(missing)} fits are not stored yet (rerun `bikeopt reproduce` to "
                  "finish): " + ", ".join(missing[:12]) + (" ..." if len(missing) > 12 else "")]
    return lines + [""]


def data_section(generators) -> list[str]:
    """The synthetic datasets behind the fits and their generator settings.

    Parameters
    ----------
    generators : dict
        Dataset name -> settings (:func:`.reproduction.generator_settings`).
    """
    lines = ["## Data", ""]
    for name, s in sorted(generators.items()):
        lines.append(f"- `{name}`: {s.get('riders')} synthetic {s.get('kind')} riders, "
                     f"speeds {s.get('speeds')} m/s, conditions {s.get('conditions')}, "
                     f"{s.get('duration')} s per run at {s.get('sample_rate')} Hz, spread "
                     f"{s.get('spread')}, remnant {s.get('remnant_std')} N m, seed "
                     f"{s.get('seed')} (`bikeopt.data.synthetic`).")
    return lines + [""]


def figures_section(p, found) -> list[str]:
    """Links to each part's summary figures and its per-fit figures; the thesis estimator's shown.

    Parameters
    ----------
    p : Plan
    found : dict
        Unused (the figures are found in each part's ``figures/`` folder).
    """
    lines = ["## Figures", ""]
    for part in p.parts:
        folder = p.folder(part) / "figures"
        if not folder.is_dir():
            continue
        pngs = sorted(folder.glob("*.png"))
        summary = [f for f in pngs if not f.name.startswith("fit_")]
        fits = [f for f in pngs if f.name.startswith("fit_")]
        links = [f"[{f.stem}]({Path(part.stem) / 'figures' / f.name})" for f in summary]
        lines.append(f"- Table {part.table}: " + ", ".join(links)
                     + (f"; per-fit figures ({len(fits)}) in `{part.stem}/figures/`" if fits
                        else ""))
        # The tables above are the thesis estimator's, so its figure is the one shown.
        shown = [f for f in summary if "__thesis" in f.stem or "__" not in f.stem]
        for f in (shown or summary)[:1]:
            lines += ["", f"![{f.stem}]({Path(part.stem) / 'figures' / f.name})", ""]
    return lines + [""]


def render(p, found, truths, rows_3_1, generators, summary=None, extra=()) -> str:
    """The whole report as Markdown text, ending with a newline.

    Parameters
    ----------
    p : Plan
    found : dict
    truths : dict
        Stem -> the ``truths`` of that part's ``found`` entry.
    rows_3_1 : list of dict
        As for :func:`table_3_1_section`.
    generators : dict
        As for :func:`data_section`.
    summary : BatchSummary, optional
        The batch just run, if any (its first line is quoted).
    extra : sequence of str
        Further Markdown lines, before the explanations (e.g. the identifiability section).
    """
    versions = {}
    for rows in found.values():
        for _, r in rows[:1]:
            versions = r.provenance.get("versions", {})
    lines = ["# Reproduction of the thesis's tables on bikeopt's built-in data", "",
             "Generated by `bikeopt reproduce` from the fits stored beside this file (one "
             "folder per problem file of `problems/`, as written by `bikeopt run`); rerun it to "
             "finish or refresh. Versions: " + ", ".join(f"{k} {v}" for k, v in
                                                          versions.items()) + ".", ""]
    if summary is not None:
        lines += ["Last run: " + summary.lines()[0].removeprefix("batch: ") + ".", ""]
    lines += status_section(p, found) + data_section(generators)
    parts = {part.stem: part for part in p.parts}
    tables = {"zero_delay_lateral": thesis.TABLE_3_2, "variable_delay_lateral": thesis.TABLE_3_3,
              "vdrop_lateral": thesis.TABLE_3_4}
    if "vdrop_lateral" in parts:
        lines += table_3_1_section(rows_3_1)
    # The thesis's tables are compared with the problem files' own estimator only; the other
    # estimators' fits go to the recovery section.
    own = {stem: [(row, tr) for row, tr in zip(rows, truths.get(stem, []), strict=True)
                  if row[0].task_id in p.tables] for stem, rows in found.items()}
    for stem, part in parts.items():
        rows = [row for row, _ in own.get(stem, [])]
        tr = [t for _, t in own.get(stem, [])]
        if stem in tables:
            lines += lateral_section(part, tables[stem], rows, tr)
        elif stem == "vdrop_no_steer_rate":
            lines += d1_section(part, rows, tr)
        elif stem == "cocontraction_steering":
            lines += table_4_1_section(part, rows, tr)
    lines += recovery_section(p, found, truths)
    lines += list(extra)
    lines += ["## Where and why the numbers differ", ""]
    lines += [f"- {WHY[k]}" for k in ("data", "nonparametric", "structure", "conditions",
                                      "optimizer", "cv")]
    lines += [""] + figures_section(p, found)
    return "\n".join(lines).rstrip() + "\n"
