"""Figures of the sensor processing (thesis Figs. B.1, B.3, B.4, C.2 and C.4).

The drawing functions take arrays; :func:`raw_folder_figures` computes everything for one ride
of a raw folder (:mod:`bikeopt.sensors.rawdir`) and writes all five figures.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.plots import save
from bikeopt.sensors import (
    fusion,
    magnetometer,
    orientation,
    pipeline,
    pseudoroll,
    rawdir,
    rawlog,
    torque,
)
from bikeopt.sensors.states import Settings, estimate_states
from bikeopt.sensors.synthdir import read_signal_table


def _truth_line(ax, time, truth, scale=1.0):
    if truth is not None:
        ax.plot(time, np.asarray(truth) * scale, color="0.55", lw=2.5, alpha=0.6,
                label="ground truth", zorder=0)


def roll_figure(time, pseudo_comparison: dict, estimates: dict, truth=None):
    """Fig. B.1: (a) Kalman roll with two pseudo-measurement sources; (b) fusion algorithms.

    Parameters
    ----------
    time : ndarray, shape (N,)
        [s].
    pseudo_comparison : dict of str -> ndarray, shape (N,)
        Roll [rad] from the same filter fed with different pseudo measurements.
    estimates : dict of str -> ndarray, shape (N,)
        Roll [rad] of the fusion algorithms (a name containing "offline" is drawn dotted black).
    truth : ndarray, shape (N,), optional
        Ground-truth roll [rad].

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    deg = 180.0 / math.pi
    for ax, curves, title in ((axes[0], pseudo_comparison, "(a) pseudo-absolute measurements"),
                              (axes[1], estimates, "(b) sensor fusion algorithms")):
        _truth_line(ax, time, truth, deg)
        for name, phi in curves.items():
            style = dict(color="k", ls=":", lw=1.2) if "offline" in name else dict(lw=1.0)
            ax.plot(time, np.asarray(phi) * deg, label=name, **style)
        ax.set_ylabel("roll angle [deg]")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[1].set_xlabel("time [s]")
    return fig


def heading_figure(time, magnetometer, integrated, fused, truth=None):
    """Fig. B.4: magnetometer heading, drifting Euler integration and their fusion.

    Parameters
    ----------
    time : ndarray, shape (N,)
        Sample times [s].
    magnetometer : ndarray, shape (N,)
        Tilt-compensated magnetometer heading (eq. B.20) [rad].
    integrated : ndarray, shape (N,)
        Heading by integrating eq. B.4 [rad].
    fused : ndarray, shape (N,)
        Heading of the complementary filter [rad].
    truth : ndarray, shape (N,), optional
        Ground-truth heading [rad].

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = plt.subplots(figsize=(8, 3.8))
    deg = 180.0 / math.pi
    _truth_line(ax, time, truth, deg)
    ax.plot(time, np.asarray(magnetometer) * deg, "r:", lw=0.8, label="magnetometer (B.20)")
    ax.plot(time, np.asarray(integrated) * deg, color="tab:orange", lw=1.0,
            label="Euler integration (B.4), drifting")
    ax.plot(time, np.asarray(fused) * deg, color="tab:blue", lw=1.2,
            label="complementary filter")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("heading [deg]")
    ax.legend(fontsize=7)
    return fig


def steer_figure(time, samples, derivatives, window=None):
    """Fig. C.2: steer angle samples and the spline's angle, rate and acceleration.

    Parameters
    ----------
    time, samples : ndarray, shape (N,)
        Sample times [s] and encoder readings [rad].
    derivatives : SplineDerivatives
        Spline angle, rate and acceleration at ``time``
        (:func:`bikeopt.sensors.torque.spline_derivatives`).
    window : (float, float), optional
        Time range shown [s].

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = np.asarray(time)
    keep = np.ones(t.size, bool) if window is None else (t >= window[0]) & (t <= window[1])
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    deg = 180.0 / math.pi
    axes[0].plot(t[keep], np.asarray(samples)[keep] * deg, ".", ms=1.5, color="0.5",
                 label="encoder samples")
    axes[0].plot(t[keep], derivatives.angle[keep] * deg, lw=1.0, label="cubic spline")
    axes[1].plot(t[keep], derivatives.rate[keep] * deg, lw=1.0)
    axes[2].plot(t[keep], derivatives.acceleration[keep] * deg, lw=1.0)
    for ax, label in zip(axes, ("steer angle [deg]", "steer rate [deg/s]",
                                "steer acceleration [deg/s^2]"), strict=True):
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7)
    axes[2].set_xlabel("time [s]")
    return fig


def hard_iron_figure(readings, fit):
    """Fig. B.3: magnetometer readings before and after the hard-iron correction.

    Both clouds are drawn in units of the fitted field strength (at most about 3000 points).

    Parameters
    ----------
    readings : array_like, shape (N, 3)
        Raw magnetometer readings of the calibration recording [uT].
    fit : HardIronFit
        The fitted offset and field strength (:func:`bikeopt.sensors.magnetometer.fit_hard_iron`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    m = np.asarray(readings, dtype=float)
    step = max(1, m.shape[0] // 3000)
    raw = m[::step] / fit.radius
    corrected = fit.corrected(m[::step]) / fit.radius
    fig = plt.figure(figsize=(6.5, 6))
    ax = fig.add_subplot(projection="3d")
    ax.scatter(*raw.T, s=2, color="tab:blue", label="raw")
    ax.scatter(*corrected.T, s=2, color="tab:red", label="hard-iron corrected")
    ax.set_xlabel("x [a.u.]")
    ax.set_ylabel("y [a.u.]")
    ax.set_zlabel("z [a.u.]")
    V = np.asarray(fit.offset)
    ax.set_title(f"V = ({V[0]:.2f}, {V[1]:.2f}, {V[2]:.2f}) uT, 1 a.u. = {fit.radius:.2f} uT",
                 fontsize=9)
    ax.legend(fontsize=7)
    return fig


def oscillation_figure(time, angle, inertia: float, damping: float, stiffness: float):
    """Fig. C.4: a spring-oscillation test against the fitted model.

    The model ``I theta'' + b theta' + k theta = 0`` is started from the measured angle at rest.

    Parameters
    ----------
    time : array_like, shape (N,)
        Sample times [s].
    angle : array_like, shape (N,)
        Measured handlebar angle [rad].
    inertia : float
        Fitted ``I_H`` [kg m^2].
    damping : float
        Fitted ``b_m`` [N m s/rad].
    stiffness : float
        Spring stiffness about the steer axis ``k = 2 K alpha^2`` [N m/rad].

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = np.asarray(time, dtype=float) - time[0]
    wn = math.sqrt(stiffness / inertia)
    zeta = damping / (2.0 * math.sqrt(stiffness * inertia))
    wd = wn * math.sqrt(max(1.0 - zeta**2, 1e-12))
    a0 = float(np.asarray(angle)[0])
    model = a0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    deg = 180.0 / math.pi
    ax.plot(t, np.asarray(angle) * deg, color="tab:blue", lw=1.0, label="measured")
    ax.plot(t, model * deg, "k:", lw=1.2,
            label=f"model: I_H = {inertia:.4f} kg m^2, b_m = {damping:.4f} N m s/rad")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("handlebar angle [deg]")
    ax.legend(fontsize=7)
    return fig


def raw_folder_figures(raw_dir, out_dir, run_id: str | None = None, settings=None) -> list:
    """Write the five sensor figures for one ride of a raw folder.

    Parameters
    ----------
    raw_dir : path-like
        Folder with ``raw.json``.
    out_dir : path-like
        Where the PNG files go (created).
    run_id : str, optional
        Ride to draw (default: the first).
    settings : bikeopt.sensors.states.Settings, optional
        State estimation settings (default ``Settings()``).

    Returns
    -------
    list of Path
        ``fig_b1_roll.png``, ``fig_b3_hard_iron.png`` (with a magnetometer calibration),
        ``fig_b4_heading.png`` (with magnetometer columns), ``fig_c2_steer.png``,
        ``fig_c4_oscillation.png`` (with oscillation tests).
    """
    settings = settings or Settings()
    manifest = rawdir.read_raw_manifest(raw_dir)
    calibration = pipeline.calibrate(manifest)
    entries = {r.run_id: r for r in manifest.runs}
    if run_id is not None and run_id not in entries:
        raise BikeoptInputError("--run", run_id, f"one of {sorted(entries)}", str(raw_dir))
    entry = entries[run_id] if run_id else manifest.runs[0]
    log = rawlog.load_raw_log(manifest.path(entry.file), "ride", manifest.sample_rate)
    out = Path(out_dir)
    dt = 1.0 / log.sample_rate
    quiet = entry.quiet or settings.default_quiet
    truth = _truth_for(manifest, entry, log.time)
    written = []

    def states(**changes):
        return estimate_states(log, calibration, replace(settings, **changes), quiet)

    kalman = states(roll="kalman")
    gyro = calibration.misalignment.to_bicycle(log.vectors(rawlog.GYROSCOPE)) - kalman.gyro_bias
    accel = calibration.misalignment.to_bicycle(log.vectors(rawlog.ACCELEROMETER))
    phi0 = float(pseudoroll.accelerometer_roll(accel[:max(int(quiet / dt), 100)]).mean())
    # Panel (a) as in the thesis: its Kalman tuning (B.11-B.12), two pseudo-measurement sources.
    thesis_kf = {source: fusion.kalman_roll(
        gyro, pseudoroll.PseudoRoll.build(gyro, log["velocity_ms"], accel, source), dt,
        phi0=phi0).phi for source in ("sanjurjo", "accelerometer")}
    t = log.time
    fig = roll_figure(
        t, {"Kalman (thesis tuning), Sanjurjo et al. (B.5-B.8)": thesis_kf["sanjurjo"],
            "Kalman (thesis tuning), accelerometer (A.3)": thesis_kf["accelerometer"]},
        {"complementary (B.9)": states(roll="complementary").signals["phi"],
         "Kalman (B.10)": kalman.signals["phi"],
         "offline, linear detrending": states(roll="linear").signals["phi"]},
        truth.get("phi"))
    written.append(save(fig, out / "fig_b1_roll.png"))
    if calibration.hard_iron is not None:
        mlog = rawlog.load_raw_log(manifest.path(manifest.magnetometer), "magnetometer",
                                   manifest.sample_rate)
        written.append(save(hard_iron_figure(mlog.vectors(rawlog.MAGNETOMETER),
                                             calibration.hard_iron),
                            out / "fig_b3_hard_iron.png"))
    if log.has_magnetometer and calibration.hard_iron is not None:
        phi = kalman.signals["phi"]
        field_b = calibration.misalignment.to_bicycle(
            calibration.hard_iron.corrected(log.vectors(rawlog.MAGNETOMETER)))
        psi_mag = magnetometer.relative_heading(
            magnetometer.tilt_compensated_heading(field_b, phi), max(int(quiet / dt), 100))
        raw_gyro = calibration.misalignment.to_bicycle(log.vectors(rawlog.GYROSCOPE))
        _, psidot_raw = orientation.euler_rates(raw_gyro, phi)
        integrated = np.concatenate([[0.0], np.cumsum(psidot_raw[1:]) * dt])
        fused = states(heading="complementary").signals["psi"]
        written.append(save(heading_figure(t, psi_mag, integrated, fused, truth.get("psi")),
                            out / "fig_b4_heading.png"))
    steer_col = "fork_angle_rad" if settings.steer == "fork" else "handlebar_angle_rad"
    d = torque.spline_derivatives(t, log[steer_col], settings.knot_spacing, log.path)
    start = t[0] + max(quiet, 0.0)
    written.append(save(steer_figure(t, log[steer_col], d, (start, start + 5.0)),
                        out / "fig_c2_steer.png"))
    if manifest.oscillation_files:
        olog = rawlog.load_raw_log(manifest.path(manifest.oscillation_files[0]), "oscillation",
                                   manifest.sample_rate)
        k = 2.0 * manifest.spring_stiffness * manifest.moment_arm**2
        h = calibration.handlebar
        written.append(save(oscillation_figure(olog.time, olog["handlebar_angle_rad"],
                                               h.inertia, h.damping, k),
                            out / "fig_c4_oscillation.png"))
    return written


def _truth_for(manifest, entry, log_time) -> dict:
    """Ground-truth signals of a synthetic ride on the log's time grid (empty if unknown)."""
    if manifest.truth is None:
        return {}
    try:
        info = json.loads(manifest.path(manifest.truth).read_text())["signals"][entry.run_id]
        table = read_signal_table(manifest.path(info["file"]))
    except (KeyError, OSError, ValueError):
        return {}
    t = np.asarray(log_time) - log_time[0] - entry.trim_start
    inside = (t >= table["time"][0]) & (t <= table["time"][-1])
    out = {}
    for name in ("phi", "psi"):
        if name in table:
            out[name] = np.where(inside, np.interp(t, table["time"], table[name]), np.nan)
    return out
