"""Closed-loop figures of the thesis made with its own gains (Tables 3.2-3.4 and 4.1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.loop.reference import simulate_reference
from bikeopt.model import bicycle, riders
from bikeopt.plots import closedloop as plots
from bikeopt.plots import save

THESIS_GAINS_2_8 = {  # Tables 3.2, 3.3, 3.4 at 2.8 m/s, haptics on with T_delta feedback
    "zero-delay": [-77.17, 2.26, -164.88, 32.75, -63.22, 3.51],
    "variable-delay": [-68.53, 2.09, -146.29, 22.18, -40.34, 3.52],
    "vdrop": [-111.62, 1.80, -248.74, 45.60, -94.18, 4.66],
}
TABLE_4_1_MEAN_2_68 = [-55.10, 1.66, -89.90, 6.60, -0.99, 10.14, 25.89]


def lateral_pull(n: int, amplitude: float = 100.0, start: float = 0.5, duration: float = 0.2,
                 dt: float = 0.005) -> np.ndarray:
    """A single rectangular lateral pull of ``amplitude`` N, on the 5 ms grid.

    Parameters
    ----------
    n : int
        Number of samples.
    amplitude : float
        Force during the pull [N].
    start : float
        Onset [s].
    duration : float
        Length of the pull [s].
    dt : float
        Sample interval [s].

    Returns
    -------
    ndarray, shape (n,)
        The perturbation ``w`` [N].
    """
    t = dt * np.arange(n)
    return np.where((t >= start) & (t < start + duration), amplitude, 0.0)


def closedloop_figures(out) -> list[Path]:
    """Write Figs. 3.15-style, 3.17a-style and 4.9-style figures into ``out``.

    Parameters
    ----------
    out : str or Path
        Output folder.

    Returns
    -------
    list of Path
        ``models_after_first_pull.png``, ``prediction_roll_rate.png`` and
        ``torque_decomposition.png``.
    """
    out = Path(out)
    on = bicycle.steer_by_wire("on")
    n = 800
    w = lateral_pull(n)
    runs = {kind: ClosedLoop(on, 2.8, riders.model(kind)).simulate(w, gains)
            for kind, gains in THESIS_GAINS_2_8.items()}
    time = runs["vdrop"].time
    paths = [save(plots.model_comparison(time, runs, title="Three rider models, 2.8 m/s, "
                                         "haptics on (thesis gains)"),
                  out / "models_after_first_pull.png")]
    cases = {}
    for title, internal in (("perfect internal model", None),
                            ("imperfect internal model (haptics-off dynamics)",
                             bicycle.steer_by_wire("off"))):
        series = {}
        for kind in ("vdrop", "dop"):
            loop = ClosedLoop(on, 2.8, riders.model(kind).with_internal_model(internal))
            outs, _, sensed = simulate_reference(loop, w, THESIS_GAINS_2_8["zero-delay"],
                                                 predictions=True)
            series.setdefault("true", outs[:, 0])
            series[f"{kind.upper()} estimate"] = sensed[:, 0]
        cases[title] = series
    paths.append(save(plots.prediction_figure(time, cases), out / "prediction_roll_rate.png"))
    steer = bicycle.steering_perturbation()
    torque = np.where((time >= 0.5) & (time < 0.6), 10.0, 0.0)
    sim = ClosedLoop(steer, 2.68, riders.cocontraction()).simulate(torque, TABLE_4_1_MEAN_2_68)
    paths.append(save(plots.torque_decomposition(sim, "Cocontraction model, Table 4.1 means, "
                                                 "2.68 m/s"), out / "torque_decomposition.png"))
    return paths
