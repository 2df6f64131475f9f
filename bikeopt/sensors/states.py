"""One ride log to the lateral states the identification fits (thesis appendices B and C).

:func:`estimate_states` turns one validated ride log into ``phidot, deltadot, phi, delta, psi,
T_delta`` (plus ``w`` and ``speed``): the gyroscope and accelerometer rotated into the bicycle
frame by the calibration, roll and heading by the filters of :mod:`bikeopt.sensors.fusion` or
the offline integration of :mod:`bikeopt.sensors.orientation`, the steer angle and rate from
a spline through the encoder, and the rider torque of eq. C.1. What it needs from the
calibration recordings is a :class:`SensorCalibration` (:func:`bikeopt.sensors.pipeline.calibrate`
reads one from a raw folder); how it estimates is a :class:`Settings`.

The defaults of :class:`Settings` are tuned on synthetic perturbation rides and differ from the
thesis's online values (docs/sensors.md, "Filter tuning", gives the errors of both).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.sensors import fusion, magnetometer, orientation, pseudoroll, rawlog, torque
from bikeopt.sensors.calibration import Misalignment
from bikeopt.sensors.magnetometer import HardIronFit
from bikeopt.sensors.steerbywire import Handlebar

ROLL_METHODS = ("kalman", "smoother", "complementary", "linear", "highpass")
HEADING_METHODS = ("auto", "smoother", "kalman", "complementary", "linear", "highpass")
ROLL_PSEUDO = ("kinematic", "sanjurjo")
PSEUDO_TUNING = {
    "kinematic": {"q_phi": 2.5e-8, "r": 1e-4, "roll_alpha": 1e-3},
    "sanjurjo": {"q_phi": 1e-7, "r": 0.5, "roll_alpha": 3e-5},
}
"""Defaults of ``q_phi``, ``r`` and ``roll_alpha`` for each roll pseudo measurement."""


@dataclass(frozen=True)
class Settings:
    """How raw logs become states.

    Attributes
    ----------
    roll : {"smoother", "kalman", "complementary", "linear", "highpass"}
        Kalman filter (B.10-B.12) with its RTS backward pass (offline) or without (online),
        complementary filter (B.9), or offline integration with linear / 0.05 Hz high-pass
        drift removal (B.1).
    heading : {"auto", "smoother", "kalman", "complementary", "linear", "highpass"}
        Fusion of eq. B.4 with the magnetometer heading (B.20) by the angle-bias Kalman filter
        with (``"smoother"``) or without its backward pass, or by the complementary filter;
        or offline integration of eq. B.4; ``"auto"``: smoother when the log has a
        magnetometer, else linear.
    roll_pseudo : {"kinematic", "sanjurjo"}
        Pseudo measurement of the roll filters (smoother, Kalman, complementary): gravity
        from the accelerometer with the IMU's acceleration removed
        (:func:`bikeopt.sensors.kinematics.kinematic_roll`; needs the IMU position,
        ``calibration.imu_position`` in ``raw.json``), or the steady-turn roll of Sanjurjo et
        al., eq. B.5-B.8 (the thesis's).
    roll_alpha, heading_alpha : float
        Complementary-filter constants at 1 kHz (thesis: 0.0022 and 0.00027); ``roll_alpha``
        None: the default of ``roll_pseudo`` (:data:`PSEUDO_TUNING`).
    q_phi, q_bias, r : float
        Kalman process intensities [rad^2/s], [(rad/s)^2/s] and measurement variance [rad^2]
        (thesis: 9e-4, 3e-4, 0.5); ``q_phi`` and ``r`` None: the defaults of
        ``roll_pseudo`` (:data:`PSEUDO_TUNING`).
    heading_q, heading_q_bias, heading_r : float
        The same for the heading filter: ``psi'`` noise [rad^2/s] (the gyroscope's, 0.005
        rad/s per sample at 1 kHz), bias [(rad/s)^2/s] and magnetometer heading variance
        [rad^2] (ten times the white noise of 0.3 uT over a 19 uT horizontal field, for the
        slow error the roll estimate brings into eq. B.20).
    bias_std : float
        Prior standard deviation of the roll-rate bias left after the quiet-window correction
        [rad/s] (the Kalman filter's initial bias covariance); about the quiet window's
        gyroscope noise over its length.
    raw_bias_std : float
        The same without a quiet window: the whole bias is unknown (MPU-9250 zero-rate output
        up to +-5 deg/s, so 0.05 rad/s).
    roll0_std : float
        Prior standard deviation [rad] of the initial roll taken from the quiet window's
        accelerometer (the Kalman filter's initial roll covariance; the thesis uses zero).
    phi_bar2 : float
        ``phi_bar^2`` of eq. B.8 [rad^2].
    cutoff : float
        High-pass cut-off [Hz] of the offline methods.
    rate_knot_spacing : float
        Knot spacing [s] of the least-squares spline that differentiates the gyroscope for the
        kinematic pseudo measurement.
    knot_spacing : float or None
        Least-squares steer spline knot spacing [s] (None: interpolating spline).
    steer : {"fork", "handlebar"}
        Encoder that gives ``delta`` and ``deltadot``.
    default_quiet : float
        Quiet window [s] for runs whose entry gives none (0: no bias correction; the first
        0.1 s still gives the initial roll).
    """

    roll: str = "smoother"
    heading: str = "auto"
    roll_pseudo: str = "kinematic"
    roll_alpha: float | None = None
    heading_alpha: float = 1e-3
    q_phi: float | None = None
    q_bias: float = 1e-10
    r: float | None = None
    heading_q: float = 2.5e-8
    heading_q_bias: float = 1e-10
    heading_r: float = 2.4e-3
    bias_std: float = 2e-4
    raw_bias_std: float = 0.05
    roll0_std: float = 1e-3
    phi_bar2: float = 0.05
    cutoff: float = 0.05
    rate_knot_spacing: float = pseudoroll.RATE_KNOT_SPACING
    knot_spacing: float | None = torque.DEFAULT_KNOT_SPACING
    steer: str = "fork"
    default_quiet: float = 0.0

    def __post_init__(self):
        for name, allowed in (("roll", ROLL_METHODS), ("heading", HEADING_METHODS),
                              ("roll_pseudo", ROLL_PSEUDO), ("steer", ("fork", "handlebar"))):
            if getattr(self, name) not in allowed:
                raise BikeoptInputError(name, getattr(self, name), f"one of {list(allowed)}",
                                        "sensor settings")

    def tuning(self, name: str) -> float:
        """A roll-filter tuning value: the one set, else the pseudo measurement's default.

        Parameters
        ----------
        name : {"q_phi", "r", "roll_alpha"}
            The setting.

        Returns
        -------
        float
            The value set, or, if it is None, that of :data:`PSEUDO_TUNING` for
            :attr:`roll_pseudo`.
        """
        value = getattr(self, name)
        return PSEUDO_TUNING[self.roll_pseudo][name] if value is None else float(value)


@dataclass(frozen=True)
class SensorCalibration:
    """What the calibration recordings give.

    Attributes
    ----------
    misalignment : Misalignment
        IMU mounting (appendix A).
    hard_iron : HardIronFit or None
        Magnetometer offset (B.15), if a magnetometer calibration was recorded.
    handlebar : Handlebar
        ``I_H``, ``b_m`` for eq. C.1.
    handlebar_source : str
        ``"oscillation tests"``, ``"raw.json"`` or ``"thesis C.2"``.
    imu_position : tuple of 3 float or None
        IMU position relative to the rear contact point, bicycle frame, z down [m]
        (``calibration.imu_position`` of ``raw.json``; the kinematic pseudo roll needs it).
    """

    misalignment: Misalignment
    hard_iron: HardIronFit | None = None
    handlebar: Handlebar = field(default_factory=Handlebar)
    handlebar_source: str = "thesis C.2"
    imu_position: tuple | None = None


@dataclass(frozen=True, eq=False)
class States:
    """Estimated states of one ride.

    Attributes
    ----------
    time : ndarray, shape (N,)
        [s], starting at 0 after ``trim_start``.
    signals : dict of str -> ndarray, shape (N,)
        ``w, phidot, deltadot, phi, delta, psi, T_delta, speed`` (bikeopt.data.SIGNALS).
    gyro_bias : ndarray, shape (3,)
        Quiet-window gyroscope bias, bicycle frame [rad/s] (zeros without a quiet window).
    roll_bias : ndarray, shape (N,) or None
        Kalman residual roll-rate bias [rad/s] (``roll="kalman"`` or ``"smoother"`` only).
    """

    time: np.ndarray
    signals: dict
    gyro_bias: np.ndarray
    roll_bias: np.ndarray | None = None


def estimate_states(log: rawlog.RawLog, calibration: SensorCalibration,
                    settings: Settings | None = None, quiet: float | None = None,
                    trim_start: float = 0.0) -> States:
    """The lateral states of one ride log.

    Parameters
    ----------
    log : RawLog
        A validated ride log.
    calibration : SensorCalibration
    settings : Settings, optional
        Default ``Settings()``.
    quiet : float, optional
        Initial steady window [s] for the gyroscope bias and the initial roll (default
        ``settings.default_quiet``).
    trim_start : float
        Seconds dropped from the start of the output.

    Returns
    -------
    States
    """
    settings = settings or Settings()
    where = log.path
    dt = 1.0 / log.sample_rate
    n = log.time.size
    quiet = settings.default_quiet if quiet is None else quiet
    n_quiet = int(round(quiet * log.sample_rate))
    n_trim = int(round(trim_start * log.sample_rate))
    if n_quiet > n or n_trim >= n - 10:
        raise BikeoptInputError("quiet/trim_start", (quiet, trim_start),
                                f"shorter than the log ({n * dt:g} s)", where)
    mis = calibration.misalignment
    gyro = mis.to_bicycle(log.vectors(rawlog.GYROSCOPE))
    accel = mis.to_bicycle(log.vectors(rawlog.ACCELEROMETER))
    bias = gyro[:n_quiet].mean(axis=0) if n_quiet else np.zeros(3)
    gyro = gyro - bias
    phi0 = float(pseudoroll.accelerometer_roll(accel[:max(n_quiet, 100)]).mean())
    speed = log["velocity_ms"]
    roll_bias = None
    if settings.roll in ("kalman", "smoother", "complementary"):
        pseudo = _pseudo_roll(log, gyro, accel, calibration, settings)
    if settings.roll in ("kalman", "smoother"):
        prior = settings.bias_std if n_quiet else settings.raw_bias_std
        kf = fusion.kalman_roll(gyro, pseudo, dt, settings.tuning("q_phi"), settings.q_bias,
                                settings.tuning("r"), phi0=phi0,
                                p0=((settings.roll0_std**2, 0.0), (0.0, prior**2)),
                                smooth=settings.roll == "smoother")
        phi, roll_bias = kf.phi, kf.bias
        phidot = gyro[:, 0] - roll_bias
    elif settings.roll == "complementary":
        phi = fusion.complementary_roll(gyro, pseudo, dt, settings.tuning("roll_alpha"), phi0)
        phidot = gyro[:, 0]
    else:
        phi = orientation.integrate(gyro[:, 0], dt, settings.roll, settings.cutoff)
        phidot = gyro[:, 0]
    _, psidot = orientation.euler_rates(gyro, phi)
    heading = settings.heading
    if heading == "auto":
        heading = "smoother" if log.has_magnetometer else "linear"
    n_ref = max(n_quiet, 100)
    if heading in ("smoother", "kalman", "complementary"):
        if not log.has_magnetometer or calibration.hard_iron is None:
            raise BikeoptInputError("heading", heading, "magnetometer columns in the "
                                    "log and a magnetometer calibration in raw.json (or use "
                                    "--heading linear)", where)
        field_b = mis.to_bicycle(calibration.hard_iron.corrected(
            log.vectors(rawlog.MAGNETOMETER)))
        psi_mag = magnetometer.tilt_compensated_heading(field_b, phi)
    if heading == "complementary":
        psi = fusion.complementary_fuse(
            psidot, magnetometer.relative_heading(psi_mag, n_ref), dt, settings.heading_alpha)
    elif heading in ("smoother", "kalman"):
        # Relative to the fused heading over the quiet window: the smoother pins it with the
        # magnetometer over the whole ride, not just the window's own readings.
        prior = settings.bias_std if n_quiet else settings.raw_bias_std
        fused = fusion.kalman_heading(psidot, psi_mag, dt, settings.heading_q,
                                      settings.heading_q_bias, settings.heading_r, prior,
                                      smooth=heading == "smoother")
        psi = magnetometer.relative_heading(fused.angle, n_ref)
    else:
        psi = orientation.integrate(psidot, dt, heading, settings.cutoff)
    steer_column = "fork_angle_rad" if settings.steer == "fork" else "handlebar_angle_rad"
    steer = torque.spline_derivatives(log.time, log[steer_column], settings.knot_spacing, where)
    T_delta = torque.rider_torque(log.time, log["handlebar_angle_rad"],
                                  log["torque_handlebar_Nm"], calibration.handlebar,
                                  settings.knot_spacing)
    signals = {"w": log["analog_force_transducer_N"], "phidot": phidot,
               "deltadot": steer.rate, "phi": phi, "delta": steer.angle, "psi": psi,
               "T_delta": T_delta, "speed": speed}
    keep = slice(n_trim, None)
    time = log.time[keep] - log.time[n_trim]
    return States(time=time, signals={k: np.asarray(v)[keep] for k, v in signals.items()},
                  gyro_bias=bias, roll_bias=None if roll_bias is None else roll_bias[keep])


def _pseudo_roll(log: rawlog.RawLog, gyro, accel, calibration: SensorCalibration,
                 settings: Settings) -> pseudoroll.PseudoRoll:
    speed = log["velocity_ms"]
    if settings.roll_pseudo == "sanjurjo":
        return pseudoroll.PseudoRoll.build(gyro, speed, phi_bar2=settings.phi_bar2)
    if calibration.imu_position is None:
        raise BikeoptInputError(
            "calibration.imu_position", None, "the IMU position [x, y, z] m from the rear "
            "contact point (z down) in raw.json for the kinematic roll pseudo measurement, "
            "or roll_pseudo 'sanjurjo' (--roll-pseudo sanjurjo)", log.path)
    rate = pseudoroll.angular_acceleration(log.time, gyro, settings.rate_knot_spacing)
    return pseudoroll.PseudoRoll.build(gyro, speed, accel, "kinematic", settings.phi_bar2,
                                       gyro_rate=rate, position=calibration.imu_position)
