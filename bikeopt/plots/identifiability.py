"""Figures of an identifiability analysis: eigen-direction loadings and profile curves."""

from __future__ import annotations

import math

import numpy as np

from bikeopt.plots import plt


def identifiability_figure(result, curves=(), title: str = "", paths=()):
    """Eigen-direction bar chart beside the profiles of some gains.

    Parameters
    ----------
    result : Identifiability
    curves : sequence of ProfileCurve
        From :func:`bikeopt.estimation.assess.profile_curves` (may be empty).
    title : str
    paths : sequence of (str, str)
        ``(x gain, y gain)`` pairs: for the profile of the x gain, also draw the y gain along it
        (how the other gain compensates), on a second axis.

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = result.names
    p = len(names)
    n_prof = len(curves)
    cols = 1 + min(3, max(1, n_prof))
    rows = max(1, math.ceil(n_prof / 3)) if n_prof else 1
    fig = plt.figure(figsize=(4.2 * cols, 3.2 * rows + 0.4))
    grid = fig.add_gridspec(rows, cols)
    ax = fig.add_subplot(grid[:, 0])
    sd = result.direction_std()
    width = 0.8 / p
    colours = plt.get_cmap("tab10")
    for j, g in enumerate(names):
        ax.barh(np.arange(p) + (j - p / 2 + 0.5) * width, result.eigenvectors[j, :], width,
                color=colours(j % 10), label=g)
    ax.set_yticks(np.arange(p))
    ax.set_yticklabels([f"{k + 1}: sd {s:.2g}" for k, s in enumerate(sd)])
    ax.axvline(0.0, color="0.5", lw=0.6)
    ax.set_xlabel("loading (scaled units)")
    ax.set_ylabel("eigen-direction (weakest first)")
    ax.invert_yaxis()
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"rank {result.rank}/{p}, condition {result.condition:.2g}", fontsize=9)
    along = dict(paths)
    for k, c in enumerate(curves):
        axp = fig.add_subplot(grid[k // 3, 1 + k % 3])
        ok = np.isfinite(c.rise)
        axp.plot(c.values[ok], c.rise[ok], "o-", ms=3, color="C0", label="profile")
        axp.axhline(1.0, color="C3", lw=0.8, ls="--", label="threshold")
        for v in c.wald:
            axp.axvline(v, color="0.5", lw=0.8, ls=":")
        axp.set_xlabel(f"{c.gain}")
        axp.set_ylabel("rise / threshold")
        axp.set_title(f"{c.gain}: [{c.lower:.3g}, {c.upper:.3g}]", fontsize=9)
        other = along.get(c.gain)
        if other is not None and getattr(c, "thetas", None) is not None:
            j = names.index(other)
            ax2 = axp.twinx()
            ax2.plot(c.values[ok], c.thetas[ok, j], "s-", ms=2, color="C2", label=other)
            ax2.set_ylabel(other, color="C2")
        if k == 0:
            axp.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
