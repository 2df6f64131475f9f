"""Raw steer-by-wire logs to bicycle states (thesis appendices A-C).

Modules, one concept each:

- :mod:`~bikeopt.sensors.rawlog`: the raw 1 kHz CSV log, its loader and validation;
- :mod:`~bikeopt.sensors.rawdir`: a folder of raw recordings described by ``raw.json``;
- :mod:`~bikeopt.sensors.kinematics`: rotations (A.1), body rates (B.2), IMU specific force
  and its inverse, the kinematic roll;
- :mod:`~bikeopt.sensors.calibration`: IMU misalignment from two static configurations (A.2-A.6);
- :mod:`~bikeopt.sensors.orientation`: roll and heading rates from body rates (B.3-B.4) and
  their offline integration (B.1);
- :mod:`~bikeopt.sensors.pseudoroll`: pseudo-absolute roll measurements (B.5-B.8, the kinematic
  roll, the accelerometer's A.3);
- :mod:`~bikeopt.sensors.fusion`: online roll and heading by the complementary and Kalman
  filters (B.9-B.12);
- :mod:`~bikeopt.sensors.kalman`: the angle and rate-bias Kalman filter and its RTS smoother;
- :mod:`~bikeopt.sensors.magnetometer`: hard-iron fit and tilt-compensated heading (B.13-B.20);
- :mod:`~bikeopt.sensors.steerbywire`: the double PD controller (eq. 2.1-2.2), the handlebar;
- :mod:`~bikeopt.sensors.torque`: spline derivatives, rider torque, handlebar fit (C.1-C.4);
- :mod:`~bikeopt.sensors.states`: one ride log to the lateral states (settings, calibration
  input, estimated states);
- :mod:`~bikeopt.sensors.pipeline`: a raw folder to a dataset (calibrate, convert every ride);
- :mod:`~bikeopt.sensors.truth`, :mod:`~bikeopt.sensors.synthetic`,
  :mod:`~bikeopt.sensors.synthdir`: ground truth and synthetic raw logs.

Frames, signs and every decision the thesis leaves open are in docs/sensors.md.
"""
