"""Model-check figure: each channel's residual cross-correlation with the past perturbation."""

from __future__ import annotations

import os

import matplotlib.pyplot as plt
import numpy as np

from bikeopt.plots import save

_LABEL = {"delta": "steer", "phi": "roll", "psi": "heading", "T_delta": "steer torque"}


def plot_model_checks(checks, path: str | os.PathLike | None = None,
                      title: str | None = None):
    """One panel per channel: the cross-correlation against lag with its band under H0.

    Each panel draws ``rho_j`` (the residuals' normalised correlation with the perturbation's
    lag block ``j``) against the block's centre lag, and shades the pointwise ``1 - level``
    band that ``rho_j`` stays in when the residuals are independent of the perturbation; its
    title has the channel's statistic and p-value. The figure's title is the verdict
    (Bonferroni over the channels).

    Parameters
    ----------
    checks : ModelChecks
        The checks of one fit (:class:`bikeopt.estimation.modelchecks.ModelChecks`).
    path : str or os.PathLike, optional
        Where to save the figure (:func:`bikeopt.plots.save`: the suffix gives the format;
        the figure is closed after saving, and can still be inspected or saved again).
    title : str, optional
        First line of the figure title (e.g. the model and the run); the verdict follows.

    Returns
    -------
    matplotlib.figure.Figure
    """
    tests = checks.cross_correlation
    fig, axes = plt.subplots(len(tests), 1, sharex=True, squeeze=False,
                             figsize=(7, 1.9 * len(tests) + 0.9))
    for ax, (channel, test) in zip(axes[:, 0], tests.items(), strict=True):
        lags = np.asarray(test.lags)
        rho = np.asarray(test.rho)
        band = np.asarray(test.band)
        outside = np.abs(rho) > band
        ax.fill_between(lags, -band, band, color="tab:blue", alpha=0.2, lw=0,
                        label=f"{100 * (1 - test.level):g} % band, residuals independent of w")
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.plot(lags, rho, "-o", color="k", lw=1.0, ms=3, label="cross-correlation")
        if outside.any():
            ax.plot(lags[outside], rho[outside], "o", color="tab:red", ms=4,
                    label="outside the band")
        name = _LABEL.get(channel, channel)
        mark = " (rejected)" if channel in checks.rejected_channels else ""
        ax.set_title(f"{name} ({channel}): S = {test.statistic:.1f}, dof {test.dof}, "
                     f"p = {test.p_value:.2g}{mark}", fontsize=9)
        ax.set_ylabel("correlation [-]", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", framealpha=0.8)
    axes[-1, 0].set_xlabel("lag of the perturbation w [s]")
    heading = checks.verdict if title is None else f"{title}\n{checks.verdict}"
    fig.suptitle(heading, fontsize=9)
    fig.tight_layout()
    if path is not None:
        save(fig, path)
    return fig
