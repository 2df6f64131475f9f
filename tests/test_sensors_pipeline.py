"""Raw folder -> dataset: conversion against ground truth, the raw.json rules, and the CLI."""

import json
import math
import types

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from bikeopt.cli.main import main
from bikeopt.data import Dataset, Run, load_dataset
from bikeopt.errors import BikeoptInputError
from bikeopt.sensors import pipeline, rawdir, states, synthdir
from bikeopt.sensors.synthdir import read_signal_table


@pytest.fixture(scope="module")
def raw_folder(tmp_path_factory):
    """Two 25 s demo rides (one per condition) with all calibration recordings, seed 8."""
    folder = tmp_path_factory.mktemp("raw")
    rides = synthdir.demo_rides(2, seed=40, duration=25.0, speeds=(3.7, 5.6))
    synthdir.write_synthetic_raw_dir(folder, rides, seed=8, overwrite=True)
    return folder, rides


@pytest.fixture(scope="module")
def converted(raw_folder, tmp_path_factory):
    folder, rides = raw_folder
    out = tmp_path_factory.mktemp("dataset") / "ds"
    pipeline.convert(folder, out)
    return load_dataset(out), rides


def _rms(a, b):
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


@pytest.mark.slow
def test_converted_states_match_the_truth(converted):
    dataset, rides = converted
    lowpass = butter(4, 10.0, fs=1000.0, output="sos")
    assert [r.run_id for r in dataset.runs] == [r.run_id for r in rides]
    for run, ride in zip(dataset.runs, rides, strict=True):
        truth = ride.truth
        assert run.n_samples == truth.time.size  # the lead-in is trimmed again
        assert math.degrees(_rms(run["phi"], truth.phi)) < 0.3  # issue 8's criterion
        assert math.degrees(_rms(run["psi"], truth.psi)) < 0.5
        # What the default estimators reach (docs/sensors.md, "Filter tuning"): a few
        # hundredths of a degree, the level the magnetometer's tilt compensation needs.
        assert math.degrees(_rms(run["phi"], truth.phi)) < 0.04
        assert math.degrees(_rms(run["psi"], truth.psi)) < 0.06
        assert _rms(run["delta"], truth.delta) < 2e-4  # 13-bit encoder: step 7.7e-4 rad
        assert _rms(run["deltadot"], truth.deltadot) < 0.03 * np.std(truth.deltadot)
        assert _rms(run["phidot"], truth.phidot) < 0.006  # the gyro's 0.005 rad/s noise
        torque_error = _rms(sosfiltfilt(lowpass, run["T_delta"]),
                            sosfiltfilt(lowpass, truth.T_delta))
        assert torque_error < 0.03 * np.std(truth.T_delta)
        assert _rms(run["w"], truth.w) < 2.3642 / math.sqrt(12) * 1.1  # ADC step only
        assert run.condition == ride.condition and run.speed == ride.speed


def test_calibration_recovers_the_synthetic_sensors(raw_folder):
    folder, _ = raw_folder
    cal = pipeline.calibrate(rawdir.read_raw_manifest(folder))
    from bikeopt.sensors.synthetic import SensorModel

    model = SensorModel()
    np.testing.assert_allclose((cal.misalignment.phi, cal.misalignment.theta,
                                cal.misalignment.psi), model.misalignment, atol=7e-4)
    np.testing.assert_allclose(cal.hard_iron.offset, model.hard_iron, rtol=0.01)
    assert cal.imu_position == model.imu_position  # written to raw.json, read back
    assert cal.handlebar_source == "oscillation tests"
    assert cal.handlebar.inertia == pytest.approx(0.0960, rel=0.01)
    assert cal.handlebar.damping == pytest.approx(0.2663, rel=0.01)


def test_truth_travels_with_the_dataset(converted):
    dataset, rides = converted
    info = dataset.truth["signals"][rides[0].run_id]
    table = read_signal_table(dataset.path / info["file"])
    np.testing.assert_array_equal(table["phi"], rides[0].truth.phi)


def test_resampled_output(raw_folder, tmp_path):
    folder, rides = raw_folder
    pipeline.convert(folder, tmp_path / "ds200", sample_rate=200.0)
    ds = load_dataset(tmp_path / "ds200")
    assert ds.sample_rate == 200.0
    run, truth = ds.runs[0], rides[0].truth
    np.testing.assert_allclose(run.time[:3], [0.0, 0.005, 0.01])
    assert math.degrees(_rms(run["phi"], truth.phi[::5])) < 0.3


def test_dataset_runs_become_raw_logs_and_back(tmp_path):
    # The path the synthetic experiments take: a dataset's runs (here made from demo truths at
    # 200 Hz, no truth files) -> raw folder -> converted dataset at 200 Hz.
    from bikeopt.sensors.truth import demo_truth

    runs = []
    for i, (speed, cond) in enumerate(((3.6, "haptics-on"), (5.7, "haptics-off"))):
        t = demo_truth(60 + i, 20.0, speed, cond).resampled(200.0)
        signals = {k: getattr(t, k) for k in ("w", "phidot", "deltadot", "phi", "delta", "psi",
                                              "T_delta", "speed")}
        runs.append(Run(run_id=f"r{i}", rider="r", speed=speed, condition=cond,
                        perturbation="lateral", subset="train", sample_rate=200.0,
                        time=np.arange(t.time.size) / 200.0, signals=signals))
    source = Dataset(kind="lateral", sample_rate=200.0, runs=tuple(runs))
    rides = synthdir.truths_from_dataset(source)
    assert rides[0].truth.dt == pytest.approx(0.005)
    synthdir.write_synthetic_raw_dir(tmp_path / "raw", rides, seed=1,
                                     model=synthdir.synthetic.SensorModel(magnetometer=False))
    pipeline.convert(tmp_path / "raw", tmp_path / "ds", sample_rate=200.0)
    out = load_dataset(tmp_path / "ds")
    for run, src in zip(out.runs, source.runs, strict=True):
        assert run.n_samples == src.n_samples
        assert math.degrees(_rms(run["phi"], src["phi"])) < 0.3
        assert _rms(run["delta"], src["delta"]) < 1e-3


def test_complementary_heading_needs_a_magnetometer(tmp_path):
    rides = synthdir.demo_rides(1, seed=1, duration=10.0)
    synthdir.write_synthetic_raw_dir(tmp_path / "raw", rides,
                                     model=synthdir.synthetic.SensorModel(magnetometer=False))
    with pytest.raises(BikeoptInputError, match="magnetometer"):
        pipeline.convert(tmp_path / "raw", tmp_path / "ds",
                         states.Settings(heading="complementary"))


@pytest.mark.slow
def test_convert_without_imu_position_says_which_field(manifest_obj, raw_folder, tmp_path):
    # A raw folder from before the kinematic pseudo measurement: the default conversion names
    # the missing raw.json field; the thesis's pseudo measurement converts it as before.
    import shutil

    folder, obj = manifest_obj
    del obj["calibration"]["imu_position"]
    obj["runs"] = obj["runs"][:1]
    shutil.copytree(folder, tmp_path / "old")
    (tmp_path / "old" / "raw.json").write_text(json.dumps(obj))
    with pytest.raises(BikeoptInputError, match="calibration.imu_position"):
        pipeline.convert(tmp_path / "old", tmp_path / "ds")
    pipeline.convert(tmp_path / "old", tmp_path / "ds2", states.Settings(roll_pseudo="sanjurjo"))
    run, truth = load_dataset(tmp_path / "ds2").runs[0], raw_folder[1][0].truth
    assert math.degrees(_rms(run["phi"], truth.phi)) < 0.3


def test_settings_validation():
    with pytest.raises(BikeoptInputError, match="roll"):
        states.Settings(roll="median")


# --- raw.json rules, one test each ----------------------------------------------------------

@pytest.fixture()
def manifest_obj(raw_folder):
    folder, _ = raw_folder
    return folder, json.loads((folder / "raw.json").read_text())


def _check(folder, obj, tmp_path, match):
    target = tmp_path / "copy"
    import shutil

    shutil.copytree(folder, target)
    (target / "raw.json").write_text(json.dumps(obj))
    with pytest.raises(BikeoptInputError, match=match):
        rawdir.read_raw_manifest(target)


def test_raw_dir_without_manifest(tmp_path):
    with pytest.raises(BikeoptInputError, match="raw.json"):
        rawdir.read_raw_manifest(tmp_path)


def test_raw_manifest_invalid_json(manifest_obj, tmp_path):
    folder, _ = manifest_obj
    import shutil

    shutil.copytree(folder, tmp_path / "c")
    (tmp_path / "c" / "raw.json").write_text("{not json")
    with pytest.raises(BikeoptInputError, match="valid JSON"):
        rawdir.read_raw_manifest(tmp_path / "c")


@pytest.mark.parametrize("change, match", [
    (lambda o: o.update(format="something"), "format"),
    (lambda o: o.update(version=7), "version"),
    (lambda o: o.update(sample_rate=-1), "sample_rate"),
    (lambda o: o["calibration"].pop("upright"), "calibration.upright"),
    (lambda o: o["calibration"].update(gps="x.csv"), "calibration"),
    (lambda o: o["calibration"].update(upright="calibration/none.csv"), "existing file"),
    (lambda o: o["calibration"].update(upright="../raw.json"), "inside the raw folder"),
    (lambda o: o["calibration"]["oscillation"].update(files=[]), "non-empty"),
    (lambda o: o["calibration"]["oscillation"].update(moment_arm=0), "moment_arm"),
    (lambda o: o["calibration"].update(handlebar={"inertia": 0.1}), "damping"),
    (lambda o: o["calibration"].update(imu_position=[0.35, -0.95]), "imu_position"),
    (lambda o: o["calibration"].update(imu_position=[0.35, "0", -0.95]), "imu_position"),
    (lambda o: o["calibration"].update(imu_position=[0.35, 0.0, 0.95]), "z < 0"),
    (lambda o: o.update(runs=[]), "non-empty list"),
    (lambda o: o["runs"][0].update(colour="red"), "colour"),
    (lambda o: o["runs"][0].update(run_id="a b"), "run_id"),
    (lambda o: o["runs"][0].update(condition="haptics"), "condition"),
    (lambda o: o["runs"][0].update(subset="test"), "subset"),
    (lambda o: o["runs"][0].update(quiet=-2), "quiet"),
    (lambda o: o["runs"][0].update(speed="fast"), "speed"),
    (lambda o: o["runs"][1].update(run_id=o["runs"][0]["run_id"]), "unique"),
])
def test_raw_manifest_rules(manifest_obj, tmp_path, change, match):
    folder, obj = manifest_obj
    change(obj)
    _check(folder, obj, tmp_path, match)


# --- CLI -------------------------------------------------------------------------------------

@pytest.mark.slow
def test_cli_synth_convert_calibrate_figures(tmp_path, capsys):
    raw, ds, figs = tmp_path / "raw", tmp_path / "ds", tmp_path / "figs"
    assert main(["sensors", "synth", str(raw), "--rides", "1", "--duration", "12",
                 "--seed", "3"]) == 0
    assert main(["sensors", "convert", str(raw), "--out", str(ds), "--rate", "200"]) == 0
    dataset = load_dataset(ds)
    ride = synthdir.demo_rides(1, seed=3, duration=12.0)[0]  # the same seeded truth
    assert math.degrees(_rms(dataset.runs[0]["phi"], ride.truth.phi[::5])) < 0.3
    capsys.readouterr()
    assert main(["sensors", "calibrate", str(raw), "--json"]) == 0
    cal = json.loads(capsys.readouterr().out)
    assert cal["handlebar"]["inertia"] == pytest.approx(0.096, rel=0.01)
    assert main(["sensors", "figures", str(raw), "--out", str(figs)]) == 0
    names = sorted(p.name for p in figs.iterdir())
    assert names == ["fig_b1_roll.png", "fig_b3_hard_iron.png", "fig_b4_heading.png",
                     "fig_c2_steer.png", "fig_c4_oscillation.png"]


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["sensors", "convert", str(tmp_path / "missing"), "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "raw.json" in err
    assert main(["sensors", "synth", str(tmp_path / "r"), "--rides", "0"]) == 2
    assert "--rides" in capsys.readouterr().err


def test_cli_figures_unknown_run(raw_folder, tmp_path, capsys):
    folder, _ = raw_folder
    assert main(["sensors", "figures", str(folder), "--out", str(tmp_path), "--run",
                 "nope"]) == 2
    assert "--run" in capsys.readouterr().err


def test_truth_from_run_needs_the_channels():
    from bikeopt.sensors.truth import Truth

    run = types.SimpleNamespace(time=np.arange(10) * 0.005, speed=4.0, run_id="x",
                                signals={"phi": np.zeros(10)})
    with pytest.raises(BikeoptInputError, match="channels"):
        Truth.from_run(run)


def test_truth_resampling_interpolates_states_and_holds_the_pulses():
    # Subsample a 1 kHz truth to 200 Hz and interpolate back: cubic splines recover the smooth
    # states, the perturbation is held sample by sample (zero-order hold, as simulated).
    from bikeopt.sensors.truth import Truth, demo_truth

    fine = demo_truth(5, 10.0, 4.5)
    coarse = Truth(time=fine.time[::5], speed=fine.speed[::5], condition=fine.condition,
                   **{k: getattr(fine, k)[::5] for k in ("phi", "delta", "psi", "phidot",
                                                         "deltadot", "psidot", "T_delta", "w")})
    back = coarse.resampled(1000.0)
    assert back.time.size == fine.time.size
    assert np.max(np.abs(back.phi - fine.phi)) < 1e-3 * np.max(np.abs(fine.phi))
    np.testing.assert_array_equal(back.w, np.repeat(coarse.w, 5)[:back.time.size])
