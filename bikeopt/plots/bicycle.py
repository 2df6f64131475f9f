"""Root-locus figure of the bicycle (thesis Fig. 3.3)."""

from __future__ import annotations

import matplotlib.pyplot as plt

from bikeopt.model.eigen import EigenAnalysis


def root_locus(analysis: EigenAnalysis, ax=None):
    """Real (blue) and imaginary (red) parts of the eigenvalues against speed, stable range marked.

    Parameters
    ----------
    analysis : EigenAnalysis
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Figure
    """
    if ax is None:
        fig, ax = plt.subplots(figsize=(7, 4.5))
    else:
        fig = ax.figure
    v = analysis.speeds
    ev = analysis.eigenvalues
    ax.plot(v, ev.real, "b.", ms=1.5)
    ax.plot(v, ev.imag, "r.", ms=1.5)
    ax.plot([], [], "b.", label="real part")
    ax.plot([], [], "r.", label="imaginary part")
    for lo, hi in analysis.stable_ranges:
        ax.axvspan(lo, hi, color="m", alpha=0.08)
        for s in (lo, hi):
            ax.axvline(s, color="m", lw=1)
        ax.text((lo + hi) / 2, 0.95, f"stable\n{lo:.2f}-{hi:.2f} m/s", color="m", ha="center",
                va="top", transform=ax.get_xaxis_transform(), fontsize=8)
    ax.axhline(0, color="k", lw=0.5)
    lim = max(10.0, float(abs(ev.imag).max()) * 1.1)
    ax.set_ylim(-lim, lim)
    ax.set_xlim(v[0], v[-1])
    ax.set_xlabel("forward speed v [m/s]")
    ax.set_ylabel("eigenvalue [1/s]")
    ax.set_title(f"Eigenvalues of {analysis.bicycle}")
    ax.legend(loc="lower left", fontsize=8)
    return fig
