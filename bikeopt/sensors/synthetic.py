"""Synthetic raw logs of the steer-by-wire bicycle from a ground-truth trajectory.

:func:`ride_log` turns a :class:`~bikeopt.sensors.truth.Truth` into the columns of a raw log
(:mod:`bikeopt.sensors.rawlog`): gyroscope with bias and noise, accelerometer with the
centripetal, tangential and gravity terms, magnetometer with a hard-iron offset, all seen through
a misaligned IMU; quantized encoders; the handlebar simulated under the rider torque and the
double PD controller of eq. 2.1-2.2, whose outputs are the logged motor torques; a noisy speed
and a quantized force transducer. :func:`static_logs`, :func:`magnetometer_calibration_log` and
:func:`oscillation_log` make the calibration recordings of appendices A, B.15 and C.2. Every
random draw comes from the generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError, require_positive
from bikeopt.model.bicycle import GRAVITY
from bikeopt.sensors import rawlog
from bikeopt.sensors.kinematics import body_rates, rotation_xyz, specific_force
from bikeopt.sensors.steerbywire import (
    DoublePDGains,
    Handlebar,
    controller_torques,
    simulate_handlebar,
)
from bikeopt.sensors.truth import Truth

# Misalignment angles that reproduce thesis eq. A.6 (see tests/test_sensors_calibration.py).
THESIS_MISALIGNMENT = (0.0, -0.110720, 0.006106)


@dataclass(frozen=True)
class SensorModel:
    """Sensor errors of a synthetic raw log (defaults: docs/sensors.md, "Synthetic logs").

    Attributes
    ----------
    sample_rate : float
        [Hz].
    misalignment : tuple of 3 float
        IMU mounting angles ``(phi_o, theta_o, psi_o)`` [rad] (eq. A.1-A.2): sensor-frame
        vectors are ``R_xyz(phi_o, theta_o, psi_o) @ v_bicycle``.
    imu_position : tuple of 3 float
        IMU position relative to the rear contact point, bicycle frame (z down) [m].
    gyro_bias : tuple of 3 float
        Constant gyroscope bias, sensor axes [rad/s].
    gyro_noise : float
        White-noise standard deviation per sample [rad/s].
    accel_noise : float
        [m/s^2] per sample.
    field_strength : float
        Geomagnetic field ``B`` [uT] (thesis B.3: 49.0913 uT at TU Delft).
    inclination : float
        ``zeta`` [rad], downwards from horizontal (about 67 deg at Delft).
    hard_iron : tuple of 3 float
        Hard-iron offset ``V``, sensor axes [uT] (thesis eq. B.16).
    mag_noise : float
        [uT] per sample.
    magnetic_heading : float
        Heading of the bicycle's start direction from magnetic north [rad].
    encoder_bits : int
        Encoder resolution: ``2 pi / 2**bits`` rad (13 bits: the firmware's 8191 counts/rev).
    speed_noise : float
        [m/s] per sample.
    force_resolution : float
        Force transducer quantization [N] (firmware: 2.3642 N per ADC count).
    magnetometer : bool
        Whether ride logs carry magnetometer columns.
    noise_free : bool
        No noise, no quantization (biases, offsets and misalignment stay).
    """

    sample_rate: float = 1000.0
    misalignment: tuple = THESIS_MISALIGNMENT
    imu_position: tuple = (0.35, 0.0, -0.95)
    gyro_bias: tuple = (0.02, -0.015, 0.01)
    gyro_noise: float = 0.005
    accel_noise: float = 0.06
    field_strength: float = 49.0913
    inclination: float = math.radians(67.0)
    hard_iron: tuple = (-22.03, -26.14, -1.651)
    mag_noise: float = 0.3
    magnetic_heading: float = 0.7
    encoder_bits: int = 13
    speed_noise: float = 0.03
    force_resolution: float = 2.3642
    magnetometer: bool = True
    noise_free: bool = False

    def __post_init__(self):
        require_positive("sample_rate", self.sample_rate, "sensor model")
        for name in ("misalignment", "imu_position", "gyro_bias", "hard_iron"):
            if np.shape(getattr(self, name)) != (3,):
                raise BikeoptInputError(name, getattr(self, name), "three numbers",
                                        "sensor model")
        if int(self.encoder_bits) != self.encoder_bits or not 4 <= self.encoder_bits <= 32:
            raise BikeoptInputError("encoder_bits", self.encoder_bits, "an integer in 4..32",
                                    "sensor model")

    @property
    def mounting(self) -> np.ndarray:
        """``R_xyz`` of the misalignment, shape (3, 3): bicycle frame -> sensor frame."""
        return rotation_xyz(*self.misalignment)

    @property
    def encoder_step(self) -> float:
        """Encoder resolution [rad]."""
        return 2.0 * math.pi / 2 ** int(self.encoder_bits)

    def quantize_angle(self, angle):
        """An encoder reading of ``angle`` [rad] (unchanged if :attr:`noise_free`).

        Parameters
        ----------
        angle : array_like
            True angle [rad].

        Returns
        -------
        ndarray
            The angle rounded to a whole number of :attr:`encoder_step` [rad].
        """
        if self.noise_free:
            return np.asarray(angle, dtype=float)
        q = self.encoder_step
        return np.round(np.asarray(angle) / q) * q

    def reference_field(self) -> np.ndarray:
        """Eq. B.13: the field in the world frame (x magnetic north, z down) [uT]."""
        z = self.inclination
        return self.field_strength * np.array([math.cos(z), 0.0, math.sin(z)])


def _noise(rng, model: SensorModel, std: float, shape):
    if model.noise_free or std == 0:
        return np.zeros(shape)
    return rng.normal(0.0, std, size=shape)


def imu_signals(truth: Truth, model: SensorModel, rng):
    """Gyroscope, accelerometer and magnetometer readings, sensor axes, shape (N, 3) each.

    Parameters
    ----------
    truth : Truth
        The trajectory, at ``model.sample_rate``.
    model : SensorModel
        Mounting, biases, hard iron, field and noise levels.
    rng : numpy.random.Generator or None
        Source of the noise (may be None only if ``model.noise_free``).

    Returns
    -------
    gyro : ndarray, shape (N, 3)
        Angular velocity [rad/s], with bias and noise.
    accel : ndarray, shape (N, 3)
        Specific force [m/s^2], with noise.
    mag : ndarray, shape (N, 3)
        Magnetic field [uT], with hard iron and noise.
    """
    speed_rate, phiddot, psiddot = truth.derivatives()
    zero = np.zeros_like(truth.time)
    omega = body_rates(truth.phi, zero, truth.phidot, zero, truth.psidot)
    force = specific_force(truth.speed, speed_rate, truth.phi, truth.phidot, phiddot,
                           truth.psidot, psiddot, model.imu_position)
    heading = truth.psi + model.magnetic_heading
    field_body = rotation_xyz(truth.phi, zero, heading) @ model.reference_field()
    R = model.mounting
    n = truth.time.size
    gyro = omega @ R.T + np.asarray(model.gyro_bias) + _noise(rng, model, model.gyro_noise, (n, 3))
    accel = force @ R.T + _noise(rng, model, model.accel_noise, (n, 3))
    mag = (field_body @ R.T + np.asarray(model.hard_iron)
           + _noise(rng, model, model.mag_noise, (n, 3)))
    return gyro, accel, mag


def ride_log(truth: Truth, model: SensorModel | None = None, gains: DoublePDGains | None = None,
             handlebar: Handlebar | None = None, rng=None) -> dict:
    """The columns of a raw ride log made from a ground-truth trajectory.

    Parameters
    ----------
    truth : Truth
        At any uniform rate; resampled (cubic splines) to ``model.sample_rate`` if needed.
        ``truth.T_delta`` is the rider torque at the handlebar, ``truth.delta`` the fork angle.
    model : SensorModel, optional
        Default ``SensorModel()``.
    gains : DoublePDGains, optional
        Steer-by-wire controller (default: the firmware's gains); the handlebar feedback is
        switched off for ``truth.condition == "haptics-off"``.
    handlebar : Handlebar, optional
        Upper handlebar assembly simulated under ``T_H - T_PDH`` (default: thesis C.2).
    rng : numpy.random.Generator
        Source of all noise (required unless ``model.noise_free``).

    Returns
    -------
    dict of str -> ndarray, shape (N,)
        Canonical raw-log columns (:data:`bikeopt.sensors.rawlog.RIDE_COLUMNS`, plus the
        magnetometer if ``model.magnetometer``).
    """
    model = model or SensorModel()
    gains = gains or DoublePDGains()
    handlebar = handlebar or Handlebar()
    if rng is None and not model.noise_free:
        raise BikeoptInputError("rng", None, "a numpy.random.Generator (seeded)", "ride_log")
    if abs(truth.dt * model.sample_rate - 1.0) > 1e-9:
        truth = truth.resampled(model.sample_rate)
    dt = 1.0 / model.sample_rate
    gyro, accel, mag = imu_signals(truth, model, rng)
    fork = model.quantize_angle(truth.delta)
    condition_gains = gains.for_condition(truth.condition)
    theta, t_pdh = simulate_handlebar(truth.T_delta, fork, dt, condition_gains, handlebar,
                                      quantize=model.quantize_angle)
    handlebar_angle = model.quantize_angle(theta)
    _, t_pdf = controller_torques(handlebar_angle, fork, dt, condition_gains)
    n = truth.time.size
    force = truth.w
    if model.force_resolution > 0 and not model.noise_free:
        force = np.round(force / model.force_resolution) * model.force_resolution
    columns = {
        rawlog.TIME: truth.time - truth.time[0],
        "handlebar_angle_rad": handlebar_angle,
        "fork_angle_rad": fork,
        "torque_handlebar_Nm": t_pdh,
        "torque_fork_Nm": t_pdf,
        "velocity_ms": truth.speed + _noise(rng, model, model.speed_noise, n),
        "analog_force_transducer_N": force,
    }
    columns.update(zip(rawlog.ACCELEROMETER, accel.T, strict=True))
    columns.update(zip(rawlog.GYROSCOPE, gyro.T, strict=True))
    if model.magnetometer:
        columns.update(zip(rawlog.MAGNETOMETER, mag.T, strict=True))
    return columns


def static_logs(model: SensorModel | None = None, seconds: float = 2.0, rng=None):
    """The two static configurations of appendix A (Fig. A.2), as raw-log columns.

    Configuration 1: bicycle upright, gravity along the bicycle's ``+z`` (down). Configuration 2:
    bicycle standing on its rear wheel against a vertical door, gravity along ``-x``. The
    accelerometer reads the specific force ``-g`` seen through the IMU's misalignment.

    Parameters
    ----------
    model : SensorModel, optional
        Default ``SensorModel()``.
    seconds : float
        Length of each recording [s].
    rng : numpy.random.Generator, optional
        Source of the noise (required unless ``model.noise_free``).

    Returns
    -------
    upright, vertical : dict of str -> ndarray
        Columns ``time_s`` and the accelerometer (and gyroscope: bias and noise only).
    """
    model = model or SensorModel()
    n = int(round(seconds * model.sample_rate))
    out = []
    for gravity_dir in ((0.0, 0.0, 1.0), (-1.0, 0.0, 0.0)):
        force = -GRAVITY * (model.mounting @ np.array(gravity_dir))
        accel = force + _noise(rng, model, model.accel_noise, (n, 3))
        gyro = np.asarray(model.gyro_bias) + _noise(rng, model, model.gyro_noise, (n, 3))
        cols = {rawlog.TIME: np.arange(n) / model.sample_rate}
        cols.update(zip(rawlog.ACCELEROMETER, accel.T, strict=True))
        cols.update(zip(rawlog.GYROSCOPE, gyro.T, strict=True))
        out.append(cols)
    return tuple(out)


def magnetometer_calibration_log(model: SensorModel | None = None, seconds: float = 60.0,
                                 rng=None) -> dict:
    """The IMU turned slowly through all orientations (B.15, Fig. B.3), as raw-log columns.

    The orientation follows yaw, pitch and roll sweeps at incommensurate rates, so the readings
    cover the field sphere.

    Parameters
    ----------
    model : SensorModel, optional
        Default ``SensorModel()``.
    seconds : float
        Length of the recording [s].
    rng : numpy.random.Generator, optional
        Source of the noise (required unless ``model.noise_free``).

    Returns
    -------
    dict of str -> ndarray, shape (N,)
        Columns ``time_s`` and the magnetometer [uT].
    """
    model = model or SensorModel()
    n = int(round(seconds * model.sample_rate))
    t = np.arange(n) / model.sample_rate
    s = t / seconds
    psi = 2 * math.pi * 3.0 * s
    theta = 1.3 * np.sin(2 * math.pi * 2.3 * s)
    phi = 2 * math.pi * 1.7 * s + 0.5 * np.sin(2 * math.pi * 5.1 * s)
    field_body = rotation_xyz(phi, theta, psi) @ model.reference_field()
    mag = (field_body @ model.mounting.T + np.asarray(model.hard_iron)
           + _noise(rng, model, model.mag_noise, (n, 3)))
    cols = {rawlog.TIME: t}
    cols.update(zip(rawlog.MAGNETOMETER, mag.T, strict=True))
    return cols


def oscillation_log(handlebar: Handlebar | None = None, spring_stiffness: float = 555.0,
                    moment_arm: float = 0.1, amplitude: float = 0.3, seconds: float = 4.0,
                    model: SensorModel | None = None) -> dict:
    """A spring-oscillation test of the handlebar (eq. C.2, Fig. C.3-C.4), as raw-log columns.

    The handlebar is released from rest at ``amplitude`` [rad] and oscillates freely under
    ``I_H delta'' + b_m delta' + 2 K alpha^2 delta = 0`` (exact solution); the encoder quantizes
    the angle unless ``model.noise_free``.

    Parameters
    ----------
    handlebar : Handlebar, optional
        ``I_H`` and ``b_m`` of the handlebar (default ``Handlebar()``, thesis C.2).
    spring_stiffness : float
        Stiffness ``K`` of each of the two springs [N/m].
    moment_arm : float
        Moment arm ``alpha`` of the springs about the steer axis [m].
    amplitude : float
        Initial angle [rad].
    seconds : float
        Length of the recording [s].
    model : SensorModel, optional
        Sample rate and encoder (default ``SensorModel()``).

    Returns
    -------
    dict of str -> ndarray, shape (N,)
        Columns ``time_s`` and ``handlebar_angle_rad``.

    Raises
    ------
    BikeoptInputError
        If the test would not be underdamped.
    """
    handlebar = handlebar or Handlebar()
    model = model or SensorModel()
    I, b = handlebar.inertia, handlebar.damping
    k = 2.0 * spring_stiffness * moment_arm**2
    wn = math.sqrt(k / I)
    zeta = b / (2.0 * math.sqrt(k * I))
    if zeta >= 1.0:
        raise BikeoptInputError("damping", b, f"an underdamped test (damping ratio {zeta:.3g} "
                                ">= 1)", "oscillation test")
    wd = wn * math.sqrt(1.0 - zeta**2)
    n = int(round(seconds * model.sample_rate))
    t = np.arange(n) / model.sample_rate
    angle = amplitude * np.exp(-zeta * wn * t) * (np.cos(wd * t)
                                                  + zeta * wn / wd * np.sin(wd * t))
    return {rawlog.TIME: t, "handlebar_angle_rad": model.quantize_angle(angle)}
