"""Delays and neuromuscular parameters as parameters: exact derivatives (issue 15, item 1-2).

Every check is against an independent method: central finite differences of the cost through
a loop rebuilt at each perturbed value (the delays interpolated afresh, the ZOH recomputed by
``scipy.linalg.expm``), the gains-only derivative routes of :mod:`bikeopt.loop.derivatives`,
the whole-step delay lines, and polynomials the cubic interpolation must reproduce.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikeopt.errors import BikeoptInputError
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.loop.extended import LoopDerivatives, LoopParameter
from bikeopt.loop.interpolation import cubic_weights
from bikeopt.model import bicycle, riders
from bikeopt.model.delays import THESIS_DELAYS, DelaySet
from bikeopt.model.neuromuscular import NeuromuscularParameters
from bikeopt.model.plant import discrete_plant
from bikeopt.thesis.published import lateral_gains, table_4_1

ON = bicycle.steer_by_wire("on")
LATERAL_GROUPS = {"tau_visual": ("phi", "psi"), "tau_vestibular": ("phidot",),
                  "tau_proprioceptive": ("deltadot", "delta")}
STEERING_GROUPS = {"tau_vestibular": ("phidot",), "tau_proprioceptive": ("deltadot", "delta"),
                   "tau_golgi": ("T_delta",)}
# Off the 5 ms grid (fractions 0.46, 0.34, 0.62 and 0.24 of a step).
LATERAL_POINT = {"tau_visual": 0.2123, "tau_vestibular": 0.0517, "tau_proprioceptive": 0.0281}
STEERING_POINT = {"tau_vestibular": 0.0517, "tau_proprioceptive": 0.0281, "tau_golgi": 0.0262}
NM_POINT = {"omega_c": 2 * math.pi * 2.17, "zeta": 0.707}


def _case(kind):
    if kind == "cocontraction":
        return (bicycle.steering_perturbation(), 3.68, riders.cocontraction,
                list(table_4_1(3.68).values()), STEERING_GROUPS, STEERING_POINT)
    make = {"variable-delay": riders.variable_delay, "vdrop": riders.vdrop, "dop": riders.dop}
    table = "3.3" if kind == "variable-delay" else "3.4"
    return (ON, 4.7, make[kind], list(lateral_gains(table, "haptics-on", 4.7).values()),
            LATERAL_GROUPS, LATERAL_POINT)


def _cost_and_loop(kind, theta, want):
    """A cost on two outputs of one pulse run, and with ``want`` its exact derivatives."""
    plant, speed, make, gains, groups, _ = _case(kind)
    n_gains = len(gains)
    delays = dict(THESIS_DELAYS) if kind != "cocontraction" else {
        c: THESIS_DELAYS[c] for c in ("phidot", "deltadot", "phi", "delta", "T_delta")}
    for channels, value in zip(groups.values(), theta[n_gains:n_gains + 3], strict=True):
        delays.update({c: value for c in channels})
    rider = make(DelaySet.from_dict(delays, tuple(delays)))
    windows = {c: 0.3 for chans in groups.values() for c in chans}
    loop = ClosedLoop(plant, speed, rider, NeuromuscularParameters(*theta[-2:]),
                      windows=windows, state_inputs=True)
    w = np.zeros(500)
    w[40:60] = 50.0 if plant.has_heading else 2.0
    K = np.asarray(theta[:n_gains])
    out = loop.run(loop.inputs(w), K)
    names = loop.output_names
    c1, c2 = names.index("delta"), names.index("phi")
    target = 0.01 * np.sin(0.02 * np.arange(w.size))
    value = np.sum((out[:, c1] - target) ** 2) + 3.0 * np.sum(out[:, c2] ** 2)
    if not want:
        return value
    g, c = np.zeros_like(out), np.zeros_like(out)
    g[:, c1], g[:, c2] = 2.0 * (out[:, c1] - target), 6.0 * out[:, c2]
    c[:, c1], c[:, c2] = 2.0, 6.0
    params = ([LoopParameter(n, "gain", (n,)) for n in rider.gain_names]
              + [LoopParameter(k, "delay", v) for k, v in groups.items()]
              + [LoopParameter(n, "neuromuscular", (n,)) for n in ("omega_c", "zeta")])
    grad, hess, _ = LoopDerivatives(loop, params).derivatives(out, w, K, g, c)
    return value, grad, hess


def _point(kind):
    _, _, _, gains, _, point = _case(kind)
    return np.array(gains + list(point.values()) + list(NM_POINT.values()))


def _steps(theta, n_gains):
    # gains 1e-4 of their size, delays 1e-6 s (a fifth of a thousandth of a step), filter 1e-6
    h = np.abs(theta) * 1e-5 + 1e-6
    h[n_gains:n_gains + 3] = 1e-6
    return h


@pytest.mark.parametrize("kind", ["variable-delay", "vdrop", "dop", "cocontraction"])
def test_gradient_and_hessian_equal_central_differences(kind):
    theta = _point(kind)
    n_gains = len(_case(kind)[3])
    _, grad, hess = _cost_and_loop(kind, theta, True)
    h = _steps(theta, n_gains)
    eye = np.eye(theta.size)
    fd = np.array([(_cost_and_loop(kind, theta + h[i] * eye[i], False)
                    - _cost_and_loop(kind, theta - h[i] * eye[i], False)) / (2 * h[i])
                   for i in range(theta.size)])
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * np.abs(grad).max())
    fd2 = np.array([(_cost_and_loop(kind, theta + h[i] * eye[i], True)[1]
                     - _cost_and_loop(kind, theta - h[i] * eye[i], True)[1]) / (2 * h[i])
                    for i in range(theta.size)])
    # Column i relative to its largest entry: the units of gains, delays and filter differ.
    scale = np.abs(hess).max(axis=0)
    assert np.max(np.abs(fd2 - hess) / scale) < 1e-6


def test_gains_only_derivatives_equal_the_injection_routes():
    # Second formulation: DerivativeRoutes (adjoint gradient, cost_hessian) for the gains.
    loop = ClosedLoop(ON, 4.7, riders.vdrop(internal_model=ON.with_changes(name="copy")))
    K = np.array(list(lateral_gains("3.4", "haptics-on", 4.7).values()))
    w = np.zeros(600)
    w[50:70] = 40.0
    out = loop.run(loop.inputs(w), K)
    g, c = np.zeros_like(out), np.zeros_like(out)
    col = loop.output_names.index("delta")
    g[:, col], c[:, col] = 2.0 * out[:, col], 2.0
    params = [LoopParameter(n, "gain", (n,)) for n in loop.rider.gain_names]
    grad, hess, _ = LoopDerivatives(loop, params).derivatives(out, w, K, g, c)
    np.testing.assert_allclose(grad, loop.gradient(w, K, g, out=out), rtol=1e-10,
                               atol=1e-14)
    np.testing.assert_allclose(hess, loop.cost_hessian(out, K, g, c), rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("make", [riders.variable_delay, riders.vdrop, riders.dop],
                         ids=["variable-delay", "vdrop", "dop"])
def test_whole_step_delays_reproduce_the_fixed_delay_loop(make):
    # A delay line that may move (windows) and the predictor's interpolated error filter give
    # the thesis's loop exactly at the thesis's delays.
    w = np.zeros(900)
    w[100:140] = 50.0
    gains = lateral_gains("3.3" if make is riders.variable_delay else "3.4", "haptics-on", 3.6)
    fixed = ClosedLoop(ON, 3.6, make()).simulate(w, gains)
    moving = ClosedLoop(ON, 3.6, make(), windows={c: 0.3 for c in THESIS_DELAYS})
    assert moving.layout.windows or moving.tap_derivatives is not None
    sim = moving.simulate(w, gains)
    for name in fixed.signals:
        np.testing.assert_allclose(sim[name], fixed[name], rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(fixed[name]).max()))


@pytest.mark.parametrize("make", [riders.variable_delay, riders.vdrop],
                         ids=["variable-delay", "vdrop"])
def test_delay_is_continuously_differentiable_across_a_grid_point(make):
    # The cubic interpolation's slope is continuous at whole steps: one-sided differences on
    # either side of 200 ms agree to their truncation error.
    w = np.zeros(900)
    w[100:140] = 50.0
    gains = lateral_gains("3.3" if make is riders.variable_delay else "3.4", "haptics-on", 4.7)

    def delta(d):
        rider = make(DelaySet.from_dict({**THESIS_DELAYS, "phi": d, "psi": d}))
        return ClosedLoop(ON, 4.7, rider, windows={"phi": 0.3, "psi": 0.3}).simulate(
            w, gains)["delta"]

    h = 1e-4
    left = (delta(0.2) - delta(0.2 - h)) / h
    right = (delta(0.2 + h) - delta(0.2)) / h
    assert np.max(np.abs(right - left)) < 0.02 * np.max(np.abs(right))


def test_cubic_weights_reproduce_cubics_and_their_derivatives():
    # Catmull-Rom is exact for quadratics; its slope at a sample is the central difference.
    dt = 0.005
    y = lambda lag: 0.3 + 2.0 * lag - 0.7 * lag**2  # noqa: E731 (samples at lags)
    for d in (0.0012, 0.0071, 0.0134, 0.2018):
        m, f = int(d // dt), d / dt - int(d // dt)
        lags, w, dw, d2w = cubic_weights(m, f, dt)
        x = d / dt
        if m >= 1:  # the extrapolated step below one sample is only linear
            assert np.dot(w, y(lags)) == pytest.approx(y(x), rel=1e-12)
            assert np.dot(dw, y(lags)) == pytest.approx((2.0 - 1.4 * x) / dt, rel=1e-10)
            assert np.dot(d2w, y(lags)) == pytest.approx(-1.4 / dt**2, rel=1e-10)
        assert np.sum(w) == pytest.approx(1.0, abs=1e-15)


def test_neuromuscular_derivatives_equal_differences_of_the_zoh():
    from bikeopt.loop.extended import LoopDerivatives as D

    loop = ClosedLoop(ON, 3.6, riders.zero_delay(), NeuromuscularParameters(15.0, 0.6),
                      state_inputs=True)
    params = [LoopParameter(n, "neuromuscular", (n,)) for n in ("omega_c", "zeta")]
    nm = D(loop, params)._nm
    for k, (name, h) in enumerate((("omega_c", 1e-5), ("zeta", 1e-7))):
        def plant(v, name=name):
            values = {"omega_c": 15.0, "zeta": 0.6, name: v}
            return discrete_plant(ON, 3.6, NeuromuscularParameters(**values))
        base = {"omega_c": 15.0, "zeta": 0.6}[name]
        up, down = plant(base + h), plant(base - h)
        dA = (up.A - down.A) / (2 * h)
        dB = (up.B[:, 0] - down.B[:, 0]) / (2 * h)
        np.testing.assert_allclose(nm["d1"][k][0], dA, rtol=0, atol=1e-7 * np.abs(dA).max())
        np.testing.assert_allclose(nm["d1"][k][1], dB, rtol=0, atol=1e-7 * np.abs(dB).max())


def test_fractional_delay_with_an_imperfect_internal_model_is_refused():
    rider = riders.vdrop(DelaySet.from_dict({**THESIS_DELAYS, "phi": 0.2012}),
                         internal_model=bicycle.steer_by_wire("off"))
    with pytest.raises(BikeoptInputError, match="imperfect internal model"):
        ClosedLoop(ON, 3.6, rider)
