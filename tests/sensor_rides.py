"""Synthetic raw rides shared by the sensor tests (seeded, with their ground truth)."""

import numpy as np

from bikeopt.sensors import calibration, rawlog, states, synthetic
from bikeopt.sensors.truth import demo_truth


def raw_rides(rides, seed: int, duration: float = 40.0, lead_in: float = 2.0):
    """Demo rides as validated 1 kHz raw logs (no magnetometer) with a calibration.

    Parameters
    ----------
    rides : sequence of (int, float, str)
        ``(truth seed, speed [m/s], condition)`` per ride.
    seed : int
        Seed of the sensor noise (static calibration logs first, then the rides in order).

    Returns
    -------
    list of (truth, RawLog, SensorCalibration, SensorModel)
    """
    model = synthetic.SensorModel(magnetometer=False)
    rng = np.random.default_rng(seed)
    mis = calibration.from_static_logs(*synthetic.static_logs(model, rng=rng))
    cal = states.SensorCalibration(mis, imu_position=model.imu_position)
    out = []
    for truth_seed, speed, condition in rides:
        truth = demo_truth(truth_seed, duration, speed, condition).shifted(lead_in)
        log = rawlog.RawLog("synthetic", "ride", 1000.0, synthetic.ride_log(truth, model, rng=rng))
        out.append((truth, log, cal, model))
    return out
