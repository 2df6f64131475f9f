"""What a finished batch writes beside its fits: tables per model and summary figures.

The tables and summary figures of a folder are those of its last batch: files of their
naming patterns (:data:`PATTERNS`) that the batch did not write (an earlier run's estimator
suffix, a model no longer fitted, figures of a run with figures that this one skips) are
removed, so no table or figure shows fits that are no longer there; but only those bikeopt wrote
and nobody changed since (:meth:`bikeopt.batch.folder.OutputFolder.remove`): a file of the
user's own named like them stays.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from bikeopt.batch.folder import OutputFolder
from bikeopt.batch.mark import check
from bikeopt.estimation.estimable import Quantity, label
from bikeopt.estimation.tables import table_texts
from bikeopt.plots import render
from bikeopt.plots.estimation import gains_vs_speed, vaf_boxplot

PATTERNS = ("table_*.csv", "table_*.md", "figures/gains_vs_speed_*.png",
            "figures/vaf_boxplot*.png")
"""The files :func:`write_outputs` owns in an output folder (glob patterns, relative to it)."""


def write_outputs(results, out, figures: bool = True, log=sys.stderr) -> list[Path]:
    """Tables like Tables 3.2-3.4 / 4.1, gains against speed, VAF box plots, per estimator.

    Parameters
    ----------
    results : sequence of FitResult
        Finished fits of one batch (any models, conditions and speeds).
    out : str or Path
        Output folder, bikeopt's own (:class:`~bikeopt.batch.folder.OutputFolder`):
        ``table_<model>.csv`` / ``.md`` (``table_<model>__<estimator>`` when the fits have
        several estimators) and ``figures/`` go there.
    figures : bool
        Also draw ``figures/gains_vs_speed_<model>[__<estimator>].png`` (and
        ``vaf_boxplot[__<estimator>].png`` for the cocontraction model) from the fits with a
        converged start.
    log : file
        Where a figure that cannot be drawn, and a file of the user's at one of these names,
        are reported.

    Returns
    -------
    list of Path
        The files written. Files of :data:`PATTERNS` in ``out`` that are not among them
        (written by an earlier batch) are removed.
    """
    paths = []
    estimators = sorted({r.estimator for r in results})
    check(out, "batch", patterns=PATTERNS)  # a link at one of their names: before drawing
    with OutputFolder(out, "batch", log=log).open() as folder:
        for model in sorted({r.problem.model for r in results}):
            for est in estimators:
                group = [r for r in results if r.problem.model == model and r.estimator == est]
                if not group:
                    continue
                # One table and figure per estimator; the name gains the estimator only when a
                # batch has several.
                suffix = f"__{est}" if len(estimators) > 1 else ""
                name = model.replace("-", "_") + suffix
                csv, md = table_texts(group)
                paths += [folder.write(f"table_{name}.csv", csv.encode()),
                          folder.write(f"table_{name}.md", md.encode())]
                group = [r for r in group if r.succeeded]  # no estimates, nothing to plot
                if figures and group:
                    paths += _figure(folder, lambda g=group, m=model: gains_vs_speed(
                                         g, f"{m}: gains against speed"),
                                     f"figures/gains_vs_speed_{name}.png", log)
                    if model == "cocontraction":
                        paths += _figure(folder, lambda g=group: vaf_boxplot(g),
                                         f"figures/vaf_boxplot{suffix}.png", log)
        remove_stale(folder, paths)
    return paths


def remove_stale(folder: OutputFolder, written) -> list[Path]:
    """Remove the files of :data:`PATTERNS` in ``folder`` that are not in ``written``.

    Only files bikeopt wrote there, unchanged since, are removed; every other file stays.

    Parameters
    ----------
    folder : OutputFolder
        The output folder, open.
    written : sequence of Path
        What this batch wrote there.

    Returns
    -------
    list of Path
        The files removed.
    """
    keep = {folder.relative(os.path.abspath(p)) for p in written}
    removed = []
    for pattern in PATTERNS:
        for path in sorted(folder.root.glob(pattern)):
            rel = folder.relative(path.relative_to(folder.root))
            if rel not in keep and folder.remove(rel):
                removed.append(path)
    return removed


def _figure(folder: OutputFolder, draw, rel: str, log) -> list[Path]:
    """Draw and write one summary figure; a broken figure is reported, the fits are kept."""
    try:
        return [folder.write(rel, render(draw()))]
    except Exception as exc:  # figures come last: never lose a finished batch to one
        print(f"bikeopt: figure {Path(rel).name} not drawn ({type(exc).__name__}: {exc})",
              file=log)
        return []


def fit_lines(results) -> list[str]:
    """Per fit: cost, estimator, starts at the best cost, each parameter with its interval.

    Where the estimator has a bias correction, the corrected estimate (the interval's centre)
    is printed beside the estimate. Then what the fit holds fixed or within a stated range, the
    quantities the data determine (:mod:`bikeopt.estimation.estimable`) and the model checks.

    Parameters
    ----------
    results : sequence of FitResult
        Finished fits.

    Returns
    -------
    list of str
        Printable lines.
    """
    lines = []
    for r in results:
        corrected = r.estimate_corrected or {}
        undetermined = set(unidentified(r))
        lines.append(f"  {r.problem.name} ({r.estimator} estimator): V_N={r.cost:.4g}, "
                     f"{r.n_at_best}/{len(r.starts)} starts at best; 95 % intervals: "
                     f"{r.interval_method}")
        if corrected:
            lines.append(f"    {'gain':<12} {'estimate':>10}  {'corrected':>10}  95 % interval")
        for g, v in r.estimates.items():
            lo, hi = r.interval_95.get(g, (float("nan"), float("nan")))
            unit = r.units.get(g, "")
            note = " (estimate at a bound)" if g in r.at_bound else ""
            if g in undetermined:
                note += " (not determined: the interval is the bounds)"
            middle = f"  {corrected[g]:>10.4g}" if g in corrected else ""
            lines.append(f"    {g:<12} {v:>10.4g}{middle}  [{lo:.4g}, {hi:.4g}] {unit}{note}")
        lines += ["    " + line for line in held_lines(r.problem)]
        lines += ["    " + line for line in noise_lines(r)]
        lines += ["    " + line for line in quantity_lines(r.quantities)]
        checks = r.diagnostics.get("model_checks")
        if isinstance(checks, dict) and checks.get("verdict"):
            lines.append(f"    model check: {checks['verdict']}")
    return lines


def unidentified(result) -> list[str]:
    """Parameters whose reported interval is their bounds (not determined by the data).

    Parameters
    ----------
    result : FitResult

    Returns
    -------
    list of str
    """
    for record in result.uncertainty.values():
        names = (record.get("details") or {}).get("unidentified")
        if names:
            return list(names)
    return []


def held_lines(problem) -> list[str]:
    """What a problem holds fixed (delays, filter) and what within a stated range, in one line.

    Parameters
    ----------
    problem : IdentificationProblem

    Returns
    -------
    list of str
    """
    rider = problem.rider
    freed = {c for p in rider.structure if p.kind == "delay" for c in p.channels}
    held = {c for p in rider.held for c in p.channels}
    nm_free = {p.name for p in rider.structure if p.kind == "neuromuscular"}
    nm_held = {p.name: p for p in rider.held if p.kind == "neuromuscular"}
    delays = rider.delays.as_dict()
    fixed = [f"{c} {1e3 * d:g} ms" for c, d in delays.items() if c not in freed | held]
    ranged = [f"{p.name} {1e3 * delays[p.channels[0]]:g} ms (true value in "
              f"{1e3 * p.lower:g}-{1e3 * p.upper:g} ms)" for p in rider.held
              if p.kind == "delay"]
    nm = {"omega_c": problem.neuromuscular.omega_c, "zeta": problem.neuromuscular.zeta,
          **{k: p.value for k, p in nm_held.items()}}

    def text(name, v):
        return (f"omega_c {v:.4g} rad/s ({v / (2 * math.pi):.3g} Hz)" if name == "omega_c"
                else f"zeta {v:.3g}")

    for name, v in nm.items():
        if name in nm_held:
            p = nm_held[name]
            ranged.append(f"{text(name, v)} (true value in {p.lower:.4g}-{p.upper:.4g}"
                          f" {p.unit})")
        elif name not in nm_free:
            fixed.append(text(name, v))
    out = []
    if fixed:
        out.append("held fixed: " + ", ".join(fixed))
    if ranged:
        out.append("held within a stated range (carried by the intervals): " + ", ".join(ranged))
    return out


def noise_lines(result) -> list[str]:
    """The remnant of the noise model where it is not white, and the residuals' prewhitening.

    Each where the fit's settings ask for it.

    Parameters
    ----------
    result : FitResult

    Returns
    -------
    list of str
    """
    details = (result.uncertainty.get("parametric") or {}).get("details") or {}
    corner = details.get("remnant_corner")
    out = []
    if corner:
        out.append(f"noise model: remnant low-passed at {corner:.3g} Hz, "
                   f"{details['remnant_std']:.3g} N m (both fitted to the residuals)")
    whitening = result.diagnostics.get("prewhitening")
    if whitening and whitening.get("applied"):
        out.append(f"residuals prewhitened: AR({whitening['order']}) filter of each channel's "
                   f"output-error residual ({', '.join(whitening['channels'])}); output-error "
                   f"V_N {whitening['output_error']['cost']:.4g}, refitted in "
                   f"{whitening['iterations']} IPOPT iterations")
    elif whitening:
        out.append(f"residuals not prewhitened ({whitening.get('reason')}): the output-error "
                   "fit stands")
    return out


def quantity_lines(quantities: dict) -> list[str]:
    """The quantities the data determine, one per line; eigen-combinations summarised.

    Parameters
    ----------
    quantities : dict
        :attr:`FitResult.quantities`.

    Returns
    -------
    list of str
    """
    if not quantities or "error" in quantities:
        return [f"quantities: {quantities['error']}"] if quantities else []
    qs = [Quantity.from_dict(k, v) for k, v in quantities.items()]
    named = [q for q in qs if q.kind != "eigen"]
    eigen = [q for q in qs if q.kind == "eigen"]
    out = []
    if named:
        out.append("what the data determine (95 % intervals):")
        out += ["  " + label(q) for q in named]
    if eigen:
        det = [q.name for q in eigen if q.determined]
        weak = [q for q in eigen if not q.determined]
        out.append(f"eigen-combinations of the scaled parameters: {len(det)} of {len(eigen)} "
                   "determined" + (f"; not determined: {', '.join(q.name for q in weak)}"
                                   if weak else "") + " (fit JSON, quantities)")
    return out
