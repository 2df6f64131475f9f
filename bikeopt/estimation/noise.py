"""The noise of a fit's data, estimated from its residuals (for the parametric bootstrap).

Model (the synthetic generator's, docs/data.md): a white remnant of standard deviation
``sigma_r`` [N m] on the neural command at every 5 ms step, and white sensor noise of standard
deviation ``sigma_c`` on every recorded channel ``c`` at the recording rate. For each fitted run
the record is compared with the fitted model's own noise-free record (the same recorded
perturbation, :class:`bikeopt.estimation.replay.Replay`):

- ``sigma_c``: from first differences of the residual, ``var(diff r_c) / 2``: white noise
  doubles its variance in a difference, while the closed loop's smooth response changes by
  almost nothing in one recorded sample;
- ``sigma_r``: the residual's remaining variance ``var(r_c) - sigma_c^2`` over the variance of
  the channel's response to a unit white remnant (simulated through the fitted loop), pooled
  over the fitted channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.experiment import recorded_run

SENSED = ("phidot", "deltadot", "phi", "delta", "psi", "T_delta")


@dataclass(frozen=True)
class NoiseModel:
    """Noise levels of a fit's data: the remnant, and white sensor noise at a sample rate.

    :func:`estimate_noise` gives them at the recording rate (for the bootstrap's records),
    :func:`bikeopt.estimation.parametric.estimate` at the fit's rate (for the covariance).

    Attributes
    ----------
    remnant_std : float
        White remnant on the neural command per 5 ms step [N m].
    sensor_std : dict
        Channel -> white sensor noise at :attr:`sample_rate` [channel units].
    sample_rate : float
        Rate of the samples the sensor noise is white at [Hz].
    """

    remnant_std: float
    sensor_std: dict
    sample_rate: float

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        return {"remnant_std": self.remnant_std, "sensor_std": dict(self.sensor_std),
                "sample_rate": self.sample_rate}


def estimate_noise(replay, theta, products) -> NoiseModel:
    """Remnant and sensor noise of the runs a fit used, at its estimate.

    Parameters
    ----------
    replay : Replay
        The fit's pipeline.
    theta : array_like, shape (p,)
        The estimate.
    products : DataProducts
        The prepared data (the recorded runs).

    Returns
    -------
    NoiseModel
    """
    clean = replay.records(theta)
    rng = np.random.default_rng(0)
    unit = replay.records(theta, remnant_std=1.0, rng=rng)
    sensor, ratios, weights = {}, [], []
    for run_id, sim, shaken in zip(replay.run_ids, clean, unit, strict=True):
        run = recorded_run(products, run_id)
        n = sim["w"].size
        for c in SENSED:
            r = np.asarray(run[c][:n]) - sim[c]
            s2 = 0.5 * float(np.var(np.diff(r)))
            sensor.setdefault(c, []).append(s2)
            if c in replay.channels:
                response = float(np.var(shaken[c] - sim[c]))
                if response > 0:
                    ratios.append(max(float(np.var(r)) - s2, 0.0) / response)
                    weights.append(1.0)
    if not ratios:
        raise BikeoptInputError("channels", replay.channels, "fitted channels that respond to "
                                "the remnant", replay.problem.name)
    return NoiseModel(remnant_std=float(np.sqrt(np.average(ratios, weights=weights))),
                      sensor_std={c: float(np.sqrt(np.mean(v))) for c, v in sensor.items()},
                      sample_rate=replay.rate)
