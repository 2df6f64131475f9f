"""Gray-box figures: parametric against non-parametric signals (Figs. 3.9-3.14), gains against
speed with error bars (Figs. 3.18, 4.8), VAF box plots (Fig. 4.7)."""

from __future__ import annotations

from collections import Counter, defaultdict

import matplotlib.pyplot as plt
import numpy as np

_LABEL = {"delta": "steer [rad]", "phi": "roll [rad]", "psi": "heading [rad]",
          "T_delta": "steer torque [N m]"}


def fit_signals(run, out, names, dt, title="", seconds=10.0, measured=None):
    """Parametric (model), fitted and measured signals of one run.

    Parameters
    ----------
    run : FitRun
        The run (:class:`bikeopt.estimation.cost.FitRun`): its perturbation ``w`` and its
        ``targets`` (the fitted signals) by channel.
    out : ndarray, shape (N, n_outputs)
        Model outputs of the run, columns in the order of ``names``.
    names : sequence of str
        Output names of the closed loop; of them ``delta, phi, psi, T_delta`` are drawn.
    dt : float
        Sample interval [s].
    title : str
        Figure title.
    seconds : float
        Length drawn from the start of the run [s].
    measured : dict, optional
        Measured signals by channel, shape (N,), drawn in grey.

    Returns
    -------
    matplotlib.figure.Figure
    """
    measured = measured or {}
    channels = [c for c in ("delta", "phi", "psi", "T_delta") if c in names]
    n = min(len(run.w), int(seconds / dt))
    t = dt * np.arange(n)
    fig, axes = plt.subplots(len(channels) + 1, 1, sharex=True,
                             figsize=(7, 1.7 * (len(channels) + 1)))
    axes[0].plot(t, run.w[:n], color="gray")
    axes[0].set_ylabel("w", fontsize=8)
    for ax, c in zip(axes[1:], channels, strict=True):
        if c in measured:
            ax.plot(t, measured[c][:n], color="0.7", lw=1, label="measured")
        if c in run.targets:
            ax.plot(t, run.targets[c][:n], "b", lw=1.5, label="non-parametric")
        ax.plot(t, out[:n, names.index(c)], "r--", lw=1.2, label="parametric")
        ax.set_ylabel(_LABEL[c], fontsize=8)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    return fig


def gains_vs_speed(results, title=""):
    """Each gain against speed per condition, with its 95 % interval as the error bar.

    Where a fit has a bias-corrected estimate the bar is drawn around it (the interval's
    centre) and the uncorrected estimate is a hollow marker. The quantities the data determine
    beside the gains (``FitResult.quantities``: the normalized gains ``K_i/(1+K_Tdelta)`` and
    the filter combinations of a rider with torque feedback, the problem's own) get panels of
    their own after the gains, titled with what they are.

    Parameters
    ----------
    results : sequence of FitResult
        Fits of one model (:class:`bikeopt.estimation.result.FitResult`); their problem's
        ``condition`` and ``speed`` place them, ``interval_95`` gives the error bars.
    title : str
        Figure title (the estimator and interval method are added).

    Returns
    -------
    matplotlib.figure.Figure
    """
    by = defaultdict(list)
    for r in results:
        by[r.problem.condition].append(r)
    gains = list(dict.fromkeys(g for r in results for g in r.estimates))
    named = list(dict.fromkeys(q for r in results for q, d in (r.quantities or {}).items()
                               if isinstance(d, dict) and d.get("kind") not in (None, "eigen")))
    n_gains = len(gains)
    gains = gains + named
    cols = min(3, len(gains))
    rows = -(-len(gains) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.8 * rows), squeeze=False)
    for ax, g in zip(axes.flat, gains, strict=False):
        quantity = gains.index(g) >= n_gains
        for cond, rs in by.items():
            rs = sorted((r for r in rs if g in (r.quantities if quantity else r.estimates)),
                        key=lambda r: r.problem.speed)
            if not rs:
                continue
            speeds = [r.problem.speed for r in rs]
            if quantity:
                ds = [r.quantities[g] for r in rs]
                centre = np.array([_num(d.get("value")) for d in ds])
                lo, hi = (np.array([_num(b) for b in col]) for col in
                          zip(*[d.get("interval") or (None, None) for d in ds], strict=True))
                ax.errorbar(speeds, centre, yerr=np.clip(np.nan_to_num(
                    [centre - lo, hi - centre], posinf=0.0, neginf=0.0), 0.0, None),
                    marker="s", capsize=3, label=cond)
                continue
            # The interval sits around the corrected estimate where the estimator has one; the
            # uncorrected estimate is drawn hollow beside it.
            centre = np.array([(r.estimate_corrected or r.estimates)[g] for r in rs])
            lo = np.array([r.interval_95.get(g, [np.nan, np.nan])[0] for r in rs])
            hi = np.array([r.interval_95.get(g, [np.nan, np.nan])[1] for r in rs])
            bar = ax.errorbar(speeds, centre, yerr=np.clip(np.nan_to_num(
                [centre - lo, hi - centre]), 0.0, None), marker="o", capsize=3, label=cond)
            if any(r.estimate_corrected for r in rs):
                ax.plot(speeds, [r.estimates[g] for r in rs], "o", mfc="none",
                        color=bar[0].get_color(), label=f"{cond}, uncorrected")
        ax.set_title(f"{g} (determined by the data)" if gains.index(g) >= n_gains else g,
                     fontsize=9)
        ax.set_xlabel("speed [m/s]", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(gains):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    # A correction that did not converge leaves some fits with the uncorrected method: say how many.
    counts = Counter(r.interval_method for r in results)
    methods = "; ".join(m if len(counts) == 1 else f"{m} ({n} of {len(results)} fits)"
                        for m, n in counts.most_common())
    estimators = ", ".join(sorted({r.estimator for r in results}))
    fig.suptitle(f"{title}\n{estimators} estimator, 95 % intervals: {methods}".strip(),
                 fontsize=10)
    fig.tight_layout()
    return fig


def _num(v) -> float:
    """A JSON number, None as NaN."""
    return float("nan") if v is None else float(v)


def vaf_boxplot(results, channels=("delta", "phi")):
    """VAF of the fits against speed (Fig. 4.7).

    Parameters
    ----------
    results : sequence of FitResult
        Fits (:class:`bikeopt.estimation.result.FitResult`) with their ``vaf`` [%] per
        channel; non-finite VAFs are left out.
    channels : sequence of str
        Channels, one panel each.

    Returns
    -------
    matplotlib.figure.Figure
    """
    speeds = sorted({r.problem.speed for r in results})
    fig, axes = plt.subplots(1, len(channels), figsize=(5 * len(channels), 3.5), squeeze=False)
    for ax, c in zip(axes.flat, channels, strict=True):
        data = [[r.vaf[c] for r in results if r.problem.speed == v
                 and np.isfinite(r.vaf.get(c, np.nan))] for v in speeds]
        ax.boxplot(data, tick_labels=[f"{v:g}" for v in speeds])
        ax.set_xlabel("speed [m/s]")
        ax.set_ylabel(f"VAF {c} [%]")
        ax.grid(alpha=0.3)
    return fig


def delay_profiles(curves, title=""):
    """Profile likelihoods of delays: the deviance against each delay, with its 95 % level.

    Parameters
    ----------
    curves : sequence of dict
        Per delay: ``name``, ``values`` [s], ``deviance`` [-] (``n_eff (p(v) - V_hat) /
        V_hat``), ``estimate`` [s], optionally ``truth`` [s] and ``interval`` ``(lo, hi)``.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(3.2 * len(curves), 3.0), constrained_layout=True)
    axes = fig.subplots(1, len(curves), squeeze=False)[0]
    for ax, c in zip(axes, curves, strict=True):
        ms = 1000.0 * np.asarray(c["values"])
        ax.plot(ms, c["deviance"], ".-", color="C0", label="profile")
        ax.axhline(3.84, color="C3", ls="--", lw=0.8, label="95 % (chi2, 1 dof)")
        ax.axvline(1000.0 * c["estimate"], color="C0", lw=0.8, label="estimate")
        if c.get("truth") is not None:
            ax.axvline(1000.0 * c["truth"], color="k", ls=":", lw=1.0, label="truth")
        ax.set_xlabel(f"{c['name']} [ms]")
        ax.set_ylim(bottom=-0.2, top=max(10.0, min(40.0, np.nanmax(c["deviance"]))))
        ax.set_title(c.get("label", c["name"]), fontsize=9)
    axes[0].set_ylabel("deviance n_eff (V - V_hat) / V_hat")
    axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
