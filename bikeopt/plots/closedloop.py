"""Closed-loop figures: signals of a run, model comparison (Figs. 3.15-3.16), prediction quality
(Fig. 3.17) and the intrinsic/reflexive torque decomposition (Fig. 4.9)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

_LABELS = {"w": "w [N]", "phidot": "roll rate [rad/s]", "deltadot": "steer rate [rad/s]",
           "phi": "roll [rad]", "delta": "steer [rad]", "psi": "heading [rad]",
           "T_delta": "steer torque [N m]", "a": "neural command [N m]"}


def signals_figure(sim, names=("w", "phi", "delta", "psi", "T_delta"), title=""):
    """Stacked time histories of a :class:`~bikeopt.loop.closedloop.Simulation`.

    Parameters
    ----------
    sim : Simulation
        A closed-loop simulation.
    names : sequence of str
        Signals to draw, one panel each (``"w"`` and those of ``sim.signals``; others are
        left out).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = [n for n in names if n == "w" or n in sim.signals]
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(7, 1.6 * len(names)))
    for ax, name in zip(np.atleast_1d(axes), names, strict=True):
        ax.plot(sim.time, sim.w if name == "w" else sim[name], lw=1)
        ax.set_ylabel(_LABELS.get(name, name), fontsize=8)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def model_comparison(time, runs: dict, names=("delta", "phi", "T_delta"), title=""):
    """Signals of several models after the same perturbation (thesis Figs. 3.15-3.16).

    Parameters
    ----------
    time : ndarray, shape (N,)
        Sample times [s] of the simulations.
    runs : dict of label -> Simulation
        One simulation per model, all of N samples.
    names : sequence of str
        Signals to draw, one panel each.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(7, 2 * len(names)))
    for label, sim in runs.items():
        for ax, name in zip(axes, names, strict=True):
            ax.plot(time, sim[name], lw=1.2, label=label)
    for ax, name in zip(axes, names, strict=True):
        ax.set_ylabel(_LABELS[name], fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def prediction_figure(time, cases: dict, channel: int = 0, label="roll rate [rad/s]"):
    """True against predicted signal for each predictor and internal model (thesis Fig. 3.17a).

    Parameters
    ----------
    time : ndarray, shape (N,)
        Sample times [s].
    cases : dict of title -> dict with ``true`` (N,) and one (N,) array per predictor label
        One panel per case.
    channel : int
        Not used: the series of ``cases`` are drawn as given.
    label : str
        Label of the y axis (the signal and its unit).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = plt.subplots(1, len(cases), sharey=True, figsize=(5 * len(cases), 3.2))
    for ax, (title, series) in zip(np.atleast_1d(axes), cases.items(), strict=True):
        ax.plot(time, series["true"], "k", lw=2, label="true")
        for name, values in series.items():
            if name != "true":
                ax.plot(time, values, lw=1, label=name)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel(label)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    return fig


def torque_decomposition(sim, title=""):
    """Total, reflexive and intrinsic steer torque of the cocontraction model (Fig. 4.9).

    Parameters
    ----------
    sim : Simulation
        A simulation of the cocontraction model (signals ``T_delta``, ``T_ref``, ``T_int``).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(sim.time, sim.w, "--", color="gold", label="perturbation w [N m]")
    ax.plot(sim.time, sim["T_delta"], "k", lw=1.5, label="total T_delta")
    ax.plot(sim.time, sim["T_ref"], color="tab:blue", label="reflexive T_ref")
    ax.plot(sim.time, sim["T_int"], color="tab:orange", label="intrinsic T_int")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("torque [N m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title)
    return fig
