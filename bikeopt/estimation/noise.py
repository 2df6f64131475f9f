"""The noise of a fit's data, estimated from its residuals (for the parametric bootstrap).

Model (the synthetic generator's, docs/data.md): a white remnant of standard deviation
``sigma_r`` [N m] on the neural command at every 5 ms step, and white sensor noise of standard
deviation ``sigma_c`` on every recorded channel ``c`` at the recording rate. For each fitted run
the record is compared with the fitted model's own noise-free record (the same recorded
perturbation, :class:`bikeopt.estimation.replay.Replay`):

- ``sigma_c``: from first differences of the residual, ``var(diff r_c) / 2``: white noise
  doubles its variance in a difference, while the closed loop's smooth response changes by
  almost nothing in one recorded sample;
- ``sigma_w``: the recorded perturbation's own white noise, from the median absolute deviation
  of its first differences (:func:`input_noise_std`; the pulses' edges are outliers to it). The
  model is driven by the record, so this noise reaches every residual through the loop;
- ``sigma_r``: the residual's remaining variance ``var(r_c) - sigma_c^2`` minus the variance of
  the loop's response to ``sigma_w``, over the variance of the channel's response to a unit
  white remnant (simulated through the fitted loop), pooled over the fitted channels and runs
  as a ratio of sums.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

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
        Remnant on the neural command per 5 ms step [N m]: white, or the stationary standard
        deviation of a first-order low-pass process (:attr:`remnant_corner`).
    sensor_std : dict
        Channel -> white sensor noise at :attr:`sample_rate` [channel units].
    sample_rate : float
        Rate of the samples the sensor noise is white at [Hz].
    input_std : float
        White noise of the recorded perturbation ``w`` at :attr:`sample_rate` [N or N m]: the
        model is driven by the record, so this noise passes through the loop (errors in
        variables).
    remnant_corner : float
        Corner of the remnant's first-order low-pass [Hz]; 0 for a white remnant
        (:mod:`bikeopt.estimation.parametric`, ``remnant="lowpass"``).
    """

    remnant_std: float
    sensor_std: dict
    sample_rate: float
    input_std: float = 0.0
    remnant_corner: float = 0.0

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        data = {"remnant_std": self.remnant_std, "sensor_std": dict(self.sensor_std),
                "sample_rate": self.sample_rate, "input_std": self.input_std}
        # A white remnant's record is as before the corner existed, so the specification
        # digests of stored bootstraps (bikeopt.batch.bootstrap) stay valid.
        if self.remnant_corner:
            data["remnant_corner"] = self.remnant_corner
        return data


def input_noise_std(w) -> float:
    """White noise level of a recorded perturbation, robust to its pulses.

    The perturbation is a few pulses on a quiet background, so the first differences are the
    noise's (variance ``2 sigma^2``) except at the pulses' edges; their median absolute
    deviation ignores those.

    Parameters
    ----------
    w : array_like, shape (N,)
        The record [N or N m].

    Returns
    -------
    float
        ``sigma`` at the record's rate.
    """
    d = np.diff(np.asarray(w, dtype=float))
    if d.size < 2:
        return 0.0
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(2.0))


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
    sigma_w = float(np.sqrt(np.mean([input_noise_std(w) ** 2 for w in replay.w])))
    # The loop's response to the perturbation's own noise is in every residual: simulated once
    # from that noise alone, it is taken out before the remnant is measured.
    noise_only = replace(replay, w=tuple(sigma_w * rng.standard_normal(w.size)
                                         for w in replay.w))
    from_input = noise_only.records(theta)
    sensor, rest, response = {}, 0.0, 0.0
    for run_id, sim, shaken, fed in zip(replay.run_ids, clean, unit, from_input, strict=True):
        run = recorded_run(products, run_id)
        n = sim["w"].size
        for c in SENSED:
            r = np.asarray(run[c][:n]) - sim[c]
            s2 = 0.5 * float(np.var(np.diff(r)))
            sensor.setdefault(c, []).append(s2)
            if c in replay.channels:
                # A ratio of sums over channels and runs: a channel the remnant hardly moves
                # (heading under sensor noise) weighs little.
                rest += n * max(float(np.var(r)) - s2 - float(np.var(fed[c][:n])), 0.0)
                response += n * float(np.var(shaken[c] - sim[c]))
    if response <= 0:
        raise BikeoptInputError("channels", replay.channels, "fitted channels that respond to "
                                "the remnant", replay.problem.name)
    return NoiseModel(remnant_std=float(np.sqrt(rest / response)),
                      sensor_std={c: float(np.sqrt(np.mean(v))) for c, v in sensor.items()},
                      sample_rate=replay.rate, input_std=sigma_w)
