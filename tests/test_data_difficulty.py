"""The ``thesis`` difficulty: its settings are the documented ones, its remnant, delays, upper
body and sensor noise are what docs/data.md says (checked on generated runs against independent
computations), every new setting is validated, and its VAFs are in the thesis's range."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from bikeopt.data import load_dataset, truth_signals
from bikeopt.data.synthetic import (
    DIFFICULTIES,
    SENSOR_STD,
    SynthSettings,
    default_settings,
    realize,
    single_run_settings,
)
from bikeopt.data.upperbody import UpperBody
from bikeopt.errors import BikeoptInputError
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders
from bikeopt.model.delays import DelaySet

# docs/data.md, "Difficulty": the thesis preset of lateral runs.
DOCUMENTED = {"remnant_std": 0.5, "remnant_cutoff": 1.0, "delay_scale": 1.2,
              "upper_body": (2.6e-4, 2.0, 0.3)}
DOCUMENTED_DELAYS = {"phidot": 0.06, "deltadot": 0.03, "phi": 0.24, "delta": 0.03, "psi": 0.24,
                     "T_delta": 0.03}


@pytest.fixture(scope="module")
def thesis_run():
    data = realize(single_run_settings("vdrop", 2.8, difficulty="thesis", duration=120.0))
    return data, data.runs[0], truth_signals(data, data.runs[0].run_id)


def test_presets_are_the_documented_settings():
    s = default_settings("lateral", difficulty="thesis")
    u = s.upper_body
    assert (s.remnant_std, s.remnant_cutoff, s.delay_scale) == (0.5, 1.0, 1.2)
    assert (u.compliance, u.frequency, u.damping) == DOCUMENTED["upper_body"]
    assert dict(s.sensor_std) == SENSOR_STD["lateral"] and s.spread == 0.1
    assert s.model == "vdrop" and s.riders == 20
    # steering: chapter 4 prints no VAFs to aim at, and the default data already has the
    # "significantly low" FIR fit VAFs of Fig. 4.3; the preset leaves it alone
    assert default_settings("steering", difficulty="thesis") == default_settings("steering")
    assert DIFFICULTIES["default"] == {"lateral": {}, "steering": {}}
    # later changes win over the preset's
    assert default_settings("lateral", difficulty="thesis", remnant_std=0.1).remnant_std == 0.1


def test_thesis_remnant_is_a_unit_first_order_lowpass(thesis_run):
    data, _, truth = thesis_run
    r = truth["remnant"]
    alpha = math.exp(-2 * math.pi * 1.0 * 0.005)
    # The innovations of the documented AR(1) must be white with the documented variance.
    e = (r[1:] - alpha * r[:-1]) / math.sqrt(1 - alpha ** 2)
    assert abs(e.std() / 0.5 - 1) < 0.03 and abs(e.mean()) < 3 * 0.5 / math.sqrt(e.size)
    assert abs(np.dot(e[1:], e[:-1]) / np.dot(e, e)) < 0.03
    assert np.dot(r[1:], r[:-1]) / np.dot(r, r) > 0.95  # and r itself is strongly coloured
    assert "low-pass with corner 1 Hz" in data.truth["noise"]["remnant"]


def test_thesis_riders_have_longer_delays_than_the_model(thesis_run):
    data, run, truth = thesis_run
    assert data.truth["model"]["delays"] == DOCUMENTED_DELAYS
    gains = data.truth["runs"][run.run_id]["gains"]
    rider = riders.vdrop().with_internal_model(bicycle.steer_by_wire("on"))
    plant = bicycle.steer_by_wire("on")

    def error(r):
        sim = ClosedLoop(plant, 2.8, r).simulate(truth["w"], gains, remnant=truth["remnant"])
        return np.max(np.abs(sim["delta"] - truth["delta"])) / np.max(np.abs(truth["delta"]))

    assert error(rider.with_delays(DelaySet.from_dict(DOCUMENTED_DELAYS))) < 1e-9
    assert error(rider) > 1e-2  # the estimator's (thesis) delays do not reproduce the run


def test_upper_body_roll_is_the_documented_hinge_outside_the_loop():
    settings = single_run_settings("vdrop", 2.8, difficulty="thesis", duration=20.0,
                                   sensor_std={k: 0.0 for k in SENSOR_STD["lateral"]})
    data = realize(settings)
    run = data.runs[0]
    truth = truth_signals(data, run.run_id)
    # Independent exact discretization of phi_r'' + 2 z om phi_r' + om^2 phi_r = om^2 c w.
    c, f, z = DOCUMENTED["upper_body"]
    om = 2 * math.pi * f
    M = np.zeros((3, 3))
    M[:2, :2] = [[0.0, 1.0], [-om * om, -2 * z * om]]
    M[1, 2] = om * om * c
    E = expm(M * 0.005)
    x = np.zeros((truth["w"].size, 2))
    for k in range(x.shape[0] - 1):
        x[k + 1] = E[:2, :2] @ x[k] + E[:2, 2] * truth["w"][k]
    scale = np.max(np.abs(x), axis=0)
    assert np.max(np.abs(truth["phi_ub"] - x[:, 0])) < 1e-9 * scale[0]
    assert np.max(np.abs(truth["phidot_ub"] - x[:, 1])) < 1e-9 * scale[1]
    # Pulls of 60-140 N lean the frame about 2 degrees against the trunk (docs/data.md).
    assert 1.0 < math.degrees(scale[0]) < 3.0
    # Recorded roll = loop roll + hinge; the loop itself (truth phi) does not contain it.
    for name in ("phi", "phidot"):
        rec = run.signals[name][::5]
        peak = np.max(np.abs(rec))
        assert np.max(np.abs(rec - truth[name] - truth[name + "_ub"])) < 1e-9 * peak
    for name in ("delta", "psi", "T_delta"):
        assert np.max(np.abs(run.signals[name][::5] - truth[name])) < 1e-9 * np.max(
            np.abs(truth[name]))


def test_thesis_sensor_noise_is_the_default_white_noise():
    clean = single_run_settings("vdrop", 4.7, difficulty="thesis", duration=20.0,
                                sensor_std={k: 0.0 for k in SENSOR_STD["lateral"]})
    noisy = single_run_settings("vdrop", 4.7, difficulty="thesis", duration=20.0)
    a, b = realize(clean).runs[0], realize(noisy).runs[0]
    for name, sigma in SENSOR_STD["lateral"].items():
        e = b.signals[name] - a.signals[name]
        assert abs(e.std() / sigma - 1) < 0.03, name
        assert abs(np.dot(e[1:], e[:-1]) / np.dot(e, e)) < 0.03, name


def test_thesis_data_is_seeded():
    settings = single_run_settings("vdrop", 5.7, difficulty="thesis", duration=10.0)
    one, two, other = realize(settings), realize(settings), realize(settings, seed=2)
    for name in one.runs[0].signals:
        if name == "speed":
            continue
        assert np.array_equal(one.runs[0].signals[name], two.runs[0].signals[name])
        assert not np.array_equal(one.runs[0].signals[name], other.runs[0].signals[name])


@pytest.mark.parametrize(("change", "message"), [
    ({"difficulty": "hard"}, "difficulty = 'hard'; expected one of ['default', 'thesis', "),
    ({"remnant_cutoff": -1.0}, "remnant_cutoff = -1.0; expected 0 (white)"),
    ({"remnant_cutoff": 100.0}, "remnant_cutoff = 100.0; expected 0 (white)"),
    ({"remnant_cutoff": float("nan")}, "remnant_cutoff = nan"),
    ({"delay_scale": 0.0}, "delay_scale = 0.0; expected a factor in (0, 5]"),
    ({"delay_scale": "1.2"}, "delay_scale = '1.2'; expected a factor"),
    ({"upper_body": 2e-4}, "upper_body = 0.0002; expected an UpperBody or None"),
])
def test_new_settings_are_validated(change, message):
    with pytest.raises(BikeoptInputError, match=message.replace("(", r"\(").replace(
            ")", r"\)").replace("[", r"\[").replace("]", r"\]")):
        default_settings("lateral", **change)


def test_upper_body_is_validated_and_lateral_only():
    for kwargs, field in (({"compliance": -1e-4}, "compliance"), ({"compliance": 1e-4,
                          "frequency": 0.0}, "frequency"),
                          ({"compliance": 1e-4, "damping": 0.0}, "damping")):
        with pytest.raises(BikeoptInputError, match=f"upper body: {field} = "):
            UpperBody(**kwargs)
    with pytest.raises(BikeoptInputError, match="None for steering riders"):
        default_settings("steering", upper_body=UpperBody(1e-4))
    s = default_settings("lateral", difficulty="thesis")
    assert SynthSettings.from_json(s.to_json()) == s
    assert s.to_json()["upper_body"] == {"compliance": 2.6e-4, "frequency": 2.0, "damping": 0.3}
    assert s.digest() != default_settings("lateral").digest()


@pytest.mark.slow
def test_thesis_vafs_are_in_the_thesis_range(tmp_path):
    # Thesis Table 3.4, VDROP, haptics on, 2.8 m/s: VAF_phi 78.8 %, VAF_delta 98.2 %; the FIR
    # fit VAFs of chapter 2 above its 60 % exclusion threshold. The default data, by contrast,
    # is fitted to about 99 %.
    from bikeopt.data.synthetic import synthesize
    from bikeopt.estimation import FitSettings, NonparametricOutputs, fit
    from bikeopt.nonparametric.identify import identify_run
    from bikeopt.thesis.conditions import lateral_problem

    vafs = {}
    for difficulty in ("default", "thesis"):
        folder = synthesize(single_run_settings("vdrop", 2.8, difficulty=difficulty, spread=0.1),
                            tmp_path / difficulty)
        fir = identify_run(load_dataset(folder).runs[0]).fit_vaf
        problem = lateral_problem(riders.vdrop(), "haptics-on", 2.8,
                                  data=NonparametricOutputs(dataset=str(folder)))
        vafs[difficulty] = fir, fit(problem, FitSettings(starts=2)).vaf
    fir, gray = vafs["thesis"]
    assert 70 < fir["delta"] < 98 and 70 < fir["phi"] < 98
    assert 70 < gray["phi"] < 85 and 93 < gray["delta"] < 99.5
    fir0, gray0 = vafs["default"]
    assert gray0["phi"] > 98.5 and gray0["delta"] > 98.5 and fir0["delta"] > 98.5


def test_realistic_preset_is_the_thesis_mechanisms_with_drawn_structure():
    # Issue 23: the thesis preset's coloured remnant and upper body, every rider with its own
    # delays and filter (drawn within riderstructure.RANGES, recorded in the truth) instead of
    # the model's delays scaled by 1.2.
    from bikeopt.data.riderstructure import RANGES
    from bikeopt.data.truth import truth_structure

    s = default_settings("lateral", difficulty="realistic")
    thesis = default_settings("lateral", difficulty="thesis")
    assert (s.remnant_std, s.remnant_cutoff, s.upper_body) == (
        thesis.remnant_std, thesis.remnant_cutoff, thesis.upper_body)
    assert (s.delay_scale, s.structure) == (1.0, "drawn")
    data = realize(single_run_settings("vdrop", 2.8, difficulty="realistic", seed=7,
                                       duration=20.0))
    drawn = truth_structure(data, data.runs[0].run_id)
    for name, (lo, hi) in RANGES.items():
        assert lo <= drawn[name] <= hi, name
    # Its own filter, not Schwab et al.'s 2.17 Hz and 1/sqrt(2).
    assert abs(drawn["omega_c"] - 2 * math.pi * 2.17) > 1e-6
    assert abs(drawn["zeta"] - 1 / math.sqrt(2)) > 1e-6
