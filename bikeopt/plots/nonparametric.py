"""Figures of the non-parametric identification (thesis Fig. 2.3-2.5, 4.3, 4.4)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import cm
from matplotlib.colors import Normalize

from bikeopt.data.format import UNITS, W_UNITS

ON, OFF = "haptics-on", "haptics-off"
COLORS = {ON: "tab:blue", OFF: "tab:red"}
LABELS = {"delta": r"steer $\delta$", "phi": r"roll $\phi$", "psi": r"heading $\psi$",
          "T_delta": r"steer torque $T_\delta$", "phidot": r"roll rate $\dot\phi$",
          "deltadot": r"steer rate $\dot\delta$"}



def _label_cell(ax, i, j, speed, output, kind, n_rows):
    """Zero line and labels of cell (row i = output, column j = speed) of an IRF grid."""
    ax.axhline(0, color="k", lw=0.4)
    if i == 0:
        ax.set_title(f"{speed:g} m/s")
    if j == 0:
        ax.set_ylabel(f"{LABELS.get(output, output)}\n[{irf_unit(output, kind)}]")
    if i == n_rows - 1:
        ax.set_xlabel("lag [s]")

def irf_unit(output: str, kind: str = "lateral") -> str:
    """Unit of an IRF from ``w`` to ``output``: output unit per (w unit x s).

    Parameters
    ----------
    output : str
        A signal of :data:`bikeopt.data.format.UNITS`.
    kind : {"lateral", "steering"}
        Perturbation kind, which sets the unit of ``w``.

    Returns
    -------
    str
        E.g. ``"rad/(N s)"``.
    """
    return f"{UNITS[output]}/({W_UNITS[kind]} s)"


def _grid(n_rows, n_cols, width=3.2, height=2.4):
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(width * n_cols, height * n_rows),
                             squeeze=False, sharex=True)
    return fig, axes


def mean_irfs(mean, lags, speeds, outputs=("delta", "phi"), conditions=(ON, OFF),
              kind: str = "lateral"):
    """Mean rider IRF with a one-standard-deviation band per condition (Fig. 2.4).

    Parameters
    ----------
    mean : MeanRider
        Keys ``(condition, speed, output)`` (as :class:`HapticsAnalysis.mean`).
    lags : ndarray (T,)
        [s].
    speeds : sequence of float
    outputs, conditions : sequence of str
    kind : str
        Dataset kind (for units).
    """
    fig, axes = _grid(len(outputs), len(speeds))
    for i, o in enumerate(outputs):
        for j, v in enumerate(speeds):
            ax = axes[i, j]
            for c in conditions:
                if (c, v, o) not in mean.mean:
                    continue
                m, s = mean.mean[c, v, o], mean.std[c, v, o]
                ax.plot(lags, m, color=COLORS.get(c), lw=1.2,
                        label=f"{c} (n = {mean.count[c, v, o]})")
                ax.fill_between(lags, m - s, m + s, color=COLORS.get(c), alpha=0.25, lw=0)
            _label_cell(ax, i, j, v, o, kind, len(outputs))
            ax.legend(fontsize=6, loc="upper right")
    fig.suptitle("Mean rider impulse responses, shaded: one standard deviation")
    fig.tight_layout()
    return fig


def psc_scatter(analysis):
    """``PSC_x`` against ``PSC_y`` of every rider, per condition and speed (Fig. 2.3).

    Parameters
    ----------
    analysis : HapticsAnalysis
    """
    fig, ax = plt.subplots(figsize=(6, 4.5))
    markers = "osD^v<>p*h"
    for k, c in enumerate(analysis.speeds):
        for cond in (ON, OFF):
            pts = np.array([[p.x, p.y] for p in c.psc.get(cond, {}).values()]).reshape(-1, 2)
            ax.scatter(pts[:, 0], pts[:, 1], color=COLORS[cond], marker=markers[k % 10],
                       s=18, alpha=0.8, label=f"{cond}, {c.speed:g} m/s")
    ax.set_xlabel(r"PSC$_x$ [Hz]")
    ax.set_ylabel(r"PSC$_y$ [rad$^2$/Hz]")
    ax.set_title(f"Power spectral centroid of the steer angle below 5 Hz ({analysis.psc_signal})")
    ax.legend(fontsize=6, ncol=2)
    return fig


def haptics_boxplots(analysis):
    """Box plots of ``VAF_phi`` (a) and of the relative steer delay (b) per speed (Fig. 2.5).

    Parameters
    ----------
    analysis : HapticsAnalysis
    """
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    labels = [f"{c.speed:g}" for c in analysis.speeds]
    ticks = np.arange(1, len(labels) + 1)
    a.boxplot([list(c.vaf_phi.values()) for c in analysis.speeds])
    a.set_xticks(ticks, labels)
    a.set_xlabel("speed [m/s]")
    a.set_ylabel(r"VAF$_\phi$ between off and on roll IRFs [%]")
    a.set_title("(a) roll response similarity (eq. 2.8)")
    b.boxplot([[1e3 * d for d in c.delay.values()] for c in analysis.speeds])
    b.set_xticks(ticks, labels)
    b.axhline(0, color="k", lw=0.5)
    b.set_xlabel("speed [m/s]")
    b.set_ylabel("relative steer delay [ms]")
    b.set_title("(b) negative: haptics-on response delayed")
    fig.tight_layout()
    return fig


def rider_irfs(group, lags, outputs=("phi", "delta"), kind: str = "lateral"):
    """Every rider's IRF, coloured by its VAF against the mean rider: redder is closer (Fig. 4.4).

    Parameters
    ----------
    group : RiderGroup
    lags : ndarray (T,)
        [s].
    outputs : sequence of str
    kind : str
        Dataset kind (for units).
    """
    fig, axes = _grid(len(outputs), len(group.speeds))
    cmap = plt.get_cmap("coolwarm")
    for i, o in enumerate(outputs):
        for j, v in enumerate(group.speeds):
            ax = axes[i, j]
            vafs = {r: group.median.vafs[r][v, o] for r in group.riders
                    if (v, o) in group.riders[r]}
            if vafs:
                lo, hi = min(vafs.values()), max(vafs.values())
                norm = Normalize(lo, hi if hi > lo else lo + 1.0)
                for r in sorted(vafs, key=vafs.get):  # closest drawn last, on top
                    ax.plot(lags, group.riders[r][v, o], color=cmap(norm(vafs[r])), lw=0.8)
                ax.plot(lags, group.mean.mean[v, o], color="k", lw=1.4, ls="--", label="mean")
                fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax,
                             label="VAF vs mean [%]", fraction=0.05)
                ax.legend(fontsize=6, loc="upper right")
            _label_cell(ax, i, j, v, o, kind, len(outputs))
    fig.suptitle(f"Rider IRFs, {group.subset} / {group.condition} "
                 f"(median rider {group.median.rider})")
    fig.tight_layout()
    return fig


def fir_vaf_boxplot(firset, outputs=("delta", "phi")):
    """Box plot of the FIR-fit VAF against speed, one box per output and speed (Fig. 4.3).

    Parameters
    ----------
    firset : FirSet
        All runs are shown, the excluded ones too (the threshold is drawn).
    outputs : sequence of str
    """
    speeds = sorted({r.speed for r in firset.runs})
    fig, ax = plt.subplots(figsize=(1.2 + 1.3 * len(speeds) * len(outputs) / 2, 4))
    width = 0.8 / len(outputs)
    for k, o in enumerate(outputs):
        data = [[r.fit_vaf[o] for r in firset.runs if r.speed == v] for v in speeds]
        pos = np.arange(len(speeds)) + (k - (len(outputs) - 1) / 2) * width
        box = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True,
                         manage_ticks=False)
        color = plt.get_cmap("tab10")(k)
        for patch in box["boxes"]:
            patch.set_facecolor(color)
            patch.set_alpha(0.5)
        ax.plot([], [], color=color, lw=6, alpha=0.5, label=LABELS.get(o, o))
    ax.axhline(firset.settings.vaf_threshold, color="k", ls=":", lw=1,
               label=f"exclusion threshold {firset.settings.vaf_threshold:g} %")
    ax.set_xticks(np.arange(len(speeds)), [f"{v:g}" for v in speeds])
    ax.set_xlabel("speed [m/s]")
    ax.set_ylabel(f"FIR fit VAF [%] ({firset.settings.vaf_form} form)")
    ax.set_title("Measured outputs against the FIR model outputs")
    ax.legend(fontsize=7)
    return fig
