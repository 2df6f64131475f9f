"""The generator's choice of rider model, its stability errors, and datasets made in memory.

Each model's riders get their own thesis table's gains (Tables 3.2-3.4, 4.1), are simulated with
that model (the truth re-simulates with it), and a table whose loop is unstable is a named error
listing the runs, with spectral radii checked against :meth:`ClosedLoop.spectral_radius`
directly. The default settings keep the digest and output they had before the model choice
existed (within floating-point tolerance); :func:`realize` gives what :func:`synthesize` writes.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bikeopt.cli.main import main
from bikeopt.data import load_dataset, truth_signals
from bikeopt.data.fingerprint import disagreement, fingerprint
from bikeopt.data.synthetic import (
    SynthSettings,
    UnstableGainsError,
    default_settings,
    draw_rider,
    realize,
    single_run_settings,
    synthesize,
)
from bikeopt.errors import BikeoptInputError
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders
from bikeopt.thesis.published import lateral_gains, table_4_1

# The digest of default_settings(kind), computed on main at bfb868c (before the model choice and
# the difficulties existed): a hash of the settings' JSON text, not of computed numbers.
MAIN_DIGESTS = {"lateral": "fd7da6f09568b8ef5e57fd680c74602c9536ac9158ed8d04aff63e26ce070439",
                "steering": "92fff07ceda64ab9f71cccd1d92e2fe769784497fc7a06631c9e8d894ed79985"}
# Fingerprints (bikeopt.data.fingerprint) of every array file that
# synthesize(default_settings(kind, riders=1, duration=10.0, speeds=(first speed,)), folder)
# writes, recorded at 17da085, whose files were byte for byte those of bfb868c on the CI machine
# (the SHA-256 test this one replaces). Fingerprints, not hashes: the bytes depend on the CPU.
MAIN_FINGERPRINTS = Path(__file__).parent / "data" / "generator_fingerprints.json"

TABLES = {"zero-delay": "3.2", "variable-delay": "3.3", "vdrop": "3.4", "dop": "3.4"}
"""The table each lateral model's gains come from (docs/data.md)."""


def _plant_and_rider(model: str, condition: str):
    """The loop of a generated run rebuilt from the public model API only."""
    if model == "cocontraction":
        return bicycle.steering_perturbation(), riders.cocontraction()
    rider = riders.model(model)
    if rider.predictor:
        rider = rider.with_internal_model(bicycle.steer_by_wire("on"))
    return bicycle.steer_by_wire("on" if condition == "haptics-on" else "off"), rider


@pytest.mark.parametrize("kind", ["lateral", "steering"])
def test_default_settings_and_output_are_those_of_main(kind, tmp_path):
    assert default_settings(kind).digest() == MAIN_DIGESTS[kind]
    assert default_settings(kind, model="vdrop" if kind == "lateral" else "cocontraction"
                            ).digest() == MAIN_DIGESTS[kind]
    first = default_settings(kind).speeds[0]
    folder = synthesize(default_settings(kind, riders=1, duration=10.0, speeds=(first,)),
                        tmp_path / "ds")
    expected = json.loads(MAIN_FINGERPRINTS.read_text())[kind]
    written = {p.relative_to(folder).as_posix(): p for p in sorted(folder.rglob("*.npy"))}
    assert sorted(written) == sorted(expected)
    for name, path in written.items():
        table = np.load(path)
        assert not disagreement(expected[name], fingerprint({n: table[n]
                                                             for n in table.dtype.names})), name
    # A change the size of a modelling change is far outside the tolerance.
    table = np.load(written[sorted(written)[0]])
    table["phi"] *= 1 + 1e-6
    assert "phi" in disagreement(expected[sorted(written)[0]],
                                 fingerprint({n: table[n] for n in table.dtype.names}))


CASES = [("zero-delay", (2.8, 3.6, 4.7, 5.7), ("haptics-on", "haptics-off")),
         # Table 3.3 at 3.6 m/s haptics off is unstable with margin (the next test)
         ("variable-delay", (2.8, 4.7, 5.7), ("haptics-on", "haptics-off")),
         ("vdrop", (2.8, 3.6, 4.7, 5.7), ("haptics-on", "haptics-off")),
         ("dop", (2.8, 3.6, 4.7, 5.7), ("haptics-on",)),
         ("cocontraction", (2.68, 3.68, 4.49, 5.63), ("haptics-on",))]


@pytest.mark.parametrize(("model", "speeds", "conditions"), CASES)
def test_zero_spread_riders_have_their_models_table_gains(model, speeds, conditions):
    kind = "steering" if model == "cocontraction" else "lateral"
    settings = default_settings(kind, riders=1, spread=0.0, model=model, speeds=speeds,
                                conditions=conditions)
    gains, loops, _, attempts, _ = draw_rider(settings, 0)
    assert attempts == 1 and set(gains) == {(c, v) for c in conditions for v in speeds}
    for (cond, v), g in gains.items():
        expected = table_4_1(v) if kind == "steering" else lateral_gains(TABLES[model], cond, v)
        assert g == expected
        assert loops[cond, v].closed_loop.rider.kind == model
        plant, rider = _plant_and_rider(model, cond)
        assert ClosedLoop(plant, v, rider).spectral_radius(g) <= 0.999


@pytest.mark.parametrize("model", ["zero-delay", "variable-delay", "dop", "cocontraction"])
def test_runs_are_simulated_with_the_chosen_model(model):
    speed = 5.63 if model == "cocontraction" else 4.7
    data = realize(single_run_settings(model, speed, duration=12.0))
    run = data.runs[0]
    truth, facts = truth_signals(data, run.run_id), data.truth["runs"][run.run_id]
    assert data.truth["model"]["rider"] == model
    # the default model of a kind is left out of the settings (and so of the product key)
    assert data.truth["generator"]["settings"].get("model", "cocontraction") == model
    plant, rider = _plant_and_rider(model, run.condition)
    sim = ClosedLoop(plant, speed, rider).simulate(truth["w"], facts["gains"],
                                                   remnant=truth["remnant"])
    for name in ("phi", "delta", "T_delta", "a"):
        assert np.max(np.abs(sim[name] - truth[name])) <= 1e-9 * np.max(np.abs(truth[name]))
    if model != "cocontraction":  # VDROP's loop, at the same gains, does not reproduce it
        other = riders.vdrop().with_internal_model(bicycle.steer_by_wire("on"))
        sim = ClosedLoop(plant, speed, other).simulate(truth["w"], facts["gains"],
                                                       remnant=truth["remnant"])
        assert np.max(np.abs(sim["delta"] - truth["delta"])) > 1e-3 * np.max(
            np.abs(truth["delta"]))


def test_unstable_table_gains_are_a_named_error_listing_the_runs():
    # Table 3.3 (variable delay) at 3.6 m/s haptics off: radius above the 0.999 margin.
    table = lateral_gains("3.3", "haptics-off", 3.6)
    plant, rider = _plant_and_rider("variable-delay", "haptics-off")
    radius = ClosedLoop(plant, 3.6, rider).spectral_radius(table)
    assert 0.999 < radius < 1.0
    settings = default_settings("lateral", riders=1, spread=0.0, model="variable-delay",
                                speeds=(2.8, 3.6))
    with pytest.raises(UnstableGainsError, match="Table 3.3") as info:
        realize(settings)
    assert info.value.runs == ("rider01_v3.6_haptics-off",)
    assert f"spectral radius {radius:.5f}" in str(info.value) and info.value.field == "model"
    assert isinstance(info.value, BikeoptInputError)  # the CLI prints it and exits 2
    # DOP with the haptics-on internal model cannot balance the haptics-off bicycle at all.
    settings = default_settings("lateral", riders=1, spread=0.0, model="dop",
                                conditions=("haptics-on", "haptics-off"))
    with pytest.raises(UnstableGainsError) as info:
        draw_rider(settings, 0)
    assert info.value.runs == tuple(f"rider01_v{v:g}_haptics-off" for v in (2.8, 3.6, 4.7, 5.7))
    plant, rider = _plant_and_rider("dop", "haptics-off")
    for v in (2.8, 3.6, 4.7, 5.7):
        radius = ClosedLoop(plant, v, rider).spectral_radius(lateral_gains("3.4", "haptics-off",
                                                                           v))
        assert radius > 1.0 and f"spectral radius {radius:.5f}" in str(info.value)


def test_spread_that_never_gives_a_stable_rider_names_its_runs():
    settings = default_settings("lateral", riders=1, model="dop", speeds=(4.7,),
                                conditions=("haptics-off",), max_attempts=3)
    with pytest.raises(UnstableGainsError, match="stable gains within 3 draws") as info:
        draw_rider(settings, 0)
    assert info.value.runs == ("rider01_v4.7_haptics-off",) and info.value.field == "spread"
    again = pickle.loads(pickle.dumps(info.value))  # it crosses worker processes whole
    assert again.runs == info.value.runs and str(again) == str(info.value)


def test_model_setting_is_validated_and_part_of_the_key():
    for kind, model in (("lateral", "cocontraction"), ("steering", "vdrop"),
                        ("lateral", "VDROP")):
        with pytest.raises(BikeoptInputError, match=f"model = '{model}'; expected one of"):
            default_settings(kind, model=model)
    with pytest.raises(BikeoptInputError, match="model = 'pid'"):
        single_run_settings("pid", 2.8)
    zero = default_settings("lateral", model="zero-delay")
    assert zero.digest() != default_settings("lateral").digest()
    assert zero.to_json()["model"] == "zero-delay" and "model" not in \
        default_settings("lateral").to_json()
    assert SynthSettings.from_json(zero.to_json()) == zero
    assert default_settings("lateral", model="dop").conditions == ("haptics-on",)


def test_realize_equals_what_synthesize_writes(tmp_path):
    for settings in (single_run_settings("vdrop", 5.7, "haptics-off", duration=12.0),
                     single_run_settings("vdrop", 2.8, difficulty="thesis", duration=12.0,
                                         spread=0.1),
                     default_settings("steering", riders=2, duration=10.0, speeds=(4.49,))):
        for seed in (None, 7):
            memory = realize(settings, seed)
            used = settings if seed is None else replace(settings, seed=seed)
            written = load_dataset(synthesize(used, tmp_path / f"{used.digest()[:8]}"))
            assert [r.run_id for r in memory] == [r.run_id for r in written]
            for a, b in zip(memory.runs, written.runs, strict=True):
                assert a.metadata() == b.metadata() and np.array_equal(a.time, b.time)
                assert all(np.array_equal(a.signals[k], b.signals[k]) for k in a.signals)
                ta, tb = truth_signals(memory, a.run_id), truth_signals(written, b.run_id)
                assert list(ta) == list(tb) and all(np.array_equal(ta[k], tb[k]) for k in ta)
            assert {k: v for k, v in memory.truth.items() if k != "signal_arrays"} == \
                written.truth
            assert memory.path is None and memory.truth["seed"] == used.seed


def test_cli_model_option(tmp_path, capsys):
    out = tmp_path / "zd"
    assert main(["data", "synth", "--kind", "lateral", "--riders", "1", "--duration", "10",
                 "--model", "zero-delay", "--out", str(out)]) == 0
    data = load_dataset(out)
    assert data.truth["model"]["rider"] == "zero-delay"
    for run in data.runs:
        assert data.truth["runs"][run.run_id]["gains"] != lateral_gains("3.2", run.condition,
                                                                        run.speed)  # spread
    capsys.readouterr()
    assert main(["data", "synth", "--kind", "steering", "--model", "vdrop", "--out",
                 str(tmp_path / "bad")]) == 2
    assert "model = 'vdrop'; expected one of ['cocontraction']" in capsys.readouterr().err
