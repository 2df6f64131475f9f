"""The synthetic generator: determinism, ground truth that re-simulates the data, published
gains, stable riders, the train/validation split, pulses and the documented noise levels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikeopt.cli.main import main
from bikeopt.data import load_dataset, truth_gains, truth_signals
from bikeopt.data.pulses import find_pulses, pulse_train
from bikeopt.data.synthetic import SENSOR_STD, default_settings, split_riders, synthesize
from bikeopt.errors import BikeoptInputError
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.model import bicycle, riders
from bikeopt.model.plant import continuous_plant, discrete_plant
from bikeopt.thesis.published import LATERAL_GAINS, lateral_gains, table_4_1

SMALL = dict(riders=2, duration=12.0, speeds=(2.8, 5.7))


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _truth_signals(dataset, run_id):
    return truth_signals(dataset, run_id)  # checks the file against truth.json's SHA-256


@pytest.fixture(scope="module")
def lateral(tmp_path_factory):
    return load_dataset(synthesize(default_settings("lateral", **SMALL),
                                   tmp_path_factory.mktemp("lat") / "ds"))


@pytest.fixture(scope="module")
def steering(tmp_path_factory):
    return load_dataset(synthesize(default_settings("steering", **dict(SMALL, speeds=(2.68, 5.63))),
                                   tmp_path_factory.mktemp("steer") / "ds"))


def _closed_loop(dataset, run):
    """The run's closed loop rebuilt from the public API and the truth's description only."""
    model = dataset.truth["model"]
    if dataset.kind == "lateral":
        assert model["rider"] == "vdrop" and model["internal_model"] == "steer-by-wire (haptics on)"
        bike = bicycle.steer_by_wire("on" if run.condition == "haptics-on" else "off")
        assert model["plants"][run.condition] == bike.name
        rider = riders.vdrop().with_internal_model(bicycle.steer_by_wire("on"))
    else:
        assert model["rider"] == "cocontraction"
        bike, rider = bicycle.steering_perturbation(), riders.cocontraction()
    assert rider.delays.as_dict() == model["delays"] and model["dt"] == 0.005
    return ClosedLoop(bike, run.speed, rider), bike


def test_same_seed_gives_byte_identical_files(lateral, tmp_path):
    again = synthesize(default_settings("lateral", **SMALL), tmp_path / "again")
    first, second = _files(lateral.path), _files(again)
    assert list(first) == list(second) and len(first) == 2 + 2 * 8
    assert all(first[k] == second[k] for k in first)

def test_runs_depend_on_their_own_seed_streams_only(lateral, tmp_path):
    # One rider at one speed: its runs are those of the two-rider dataset (each rider and run
    # has its own stream), and another seed changes every one of them.
    first = _files(lateral.path)
    one = dict(riders=1, duration=SMALL["duration"], speeds=(2.8,))
    same = _files(synthesize(default_settings("lateral", **one), tmp_path / "one"))
    other = _files(synthesize(default_settings("lateral", seed=2, **one), tmp_path / "seed2"))
    runs = [k for k in same if k.startswith(("runs/", "truth/"))]
    assert len(runs) == 4 and all(same[k] == first[k] for k in runs)
    assert all(other[k] != first[k] for k in runs)


def test_generated_dataset_passes_check(lateral, capsys):
    assert main(["data", "check", str(lateral.path)]) == 0
    out = capsys.readouterr().out
    assert "OK: every run passed validation" in out and "8 runs" in out
    # The summary's perturbation count (found in the noisy w) equals the truth's pulse count.
    n_pulses = sum(len(r["pulses"]) for r in lateral.truth["runs"].values())
    assert out.splitlines()[-3].split()[-1] == str(n_pulses)
    assert out.splitlines()[-1].startswith("identity ") and "by the recipe" in out


@pytest.mark.parametrize("which", ["lateral", "steering"])
def test_truth_resimulates_noise_free_signals(which, request):
    dataset = request.getfixturevalue(which)
    for run in dataset.runs:
        truth = _truth_signals(dataset, run.run_id)
        facts = dataset.truth["runs"][run.run_id]
        settings = dataset.truth["generator"]["settings"]
        # The disturbance is the pulse train the truth lists, held on the 5 ms grid.
        from bikeopt.data.pulses import Pulse, PulseSettings
        pulses = [Pulse(*p) for p in facts["pulses"]]
        ps = PulseSettings(**{k: tuple(v) if isinstance(v, list) else v
                              for k, v in settings["pulses"].items()})
        assert np.array_equal(pulse_train(pulses, ps, truth["w"].size, 0.005), truth["w"])
        cl, _ = _closed_loop(dataset, run)
        sim = cl.simulate(truth["w"], facts["gains"], remnant=truth["remnant"])
        names = [n for n in truth if n in cl.output_names]
        assert {"phidot", "deltadot", "phi", "delta", "T_delta", "a"} <= set(names)
        for name in names:
            scale = np.max(np.abs(truth[name]))
            assert scale > 0
            assert np.max(np.abs(sim[name] - truth[name])) <= 1e-9 * scale, (run.run_id, name)


def _one_ms_record(dataset, run, truth):
    """Independent 1 kHz reconstruction from the truth: each 5 ms state stepped five times by
    the plant discretized at 1 ms, inputs held (heading integrated by trapezoids for the
    steering plant, which has no heading state). Also checks that the truth's 5 ms states obey
    the 5 ms plant step by step (the open-loop bicycle is unstable, so it cannot be re-run
    from the inputs alone: rounding would grow like exp(2 t))."""
    _, bike = _closed_loop(dataset, run)
    p1, p5 = (discrete_plant(bike, run.speed, dt=dt) for dt in (0.001, 0.005))
    steering = dataset.kind == "steering"
    names = p5.state_names
    torque = "T_ref" if steering else "T_delta"
    # The neuromuscular block is driven by a alone and is stable: recover T' from it.
    nm = slice(names.index(torque), names.index(torque) + 2)
    t_nm = np.zeros((truth["a"].size, 2))
    for k in range(1, truth["a"].size):
        t_nm[k] = p5.A[nm, nm] @ t_nm[k - 1] + p5.B[nm, 0] * truth["a"][k - 1]
    assert np.max(np.abs(t_nm[:, 0] - truth[torque])) < 1e-12 * np.max(np.abs(truth[torque]))
    X = np.column_stack([truth[n] for n in names[:nm.start]] + [t_nm])
    u = np.column_stack([truth["a"], truth["T_int"]] if steering else [truth["a"]])
    w = truth["w"]
    step = X[:-1] @ p5.A.T + u[:-1] @ p5.B.T + np.outer(w[:-1], p5.H)
    assert np.max(np.abs(step - X[1:]), axis=0).max() < 1e-12 * np.abs(X).max()
    fine = np.empty((w.size, 5, X.shape[1]))
    fine[:, 0] = X
    for j in range(1, 5):
        fine[:, j] = fine[:, j - 1] @ p1.A.T + u @ p1.B.T + np.outer(w, p1.H)
    fine = fine.reshape(-1, X.shape[1])
    rec = {n: fine[:, names.index(n)] for n in ("phidot", "deltadot", "phi", "delta")}
    if steering:
        rec["T_delta"] = fine[:, names.index("T_ref")] + np.repeat(truth["T_int"], 5)
        cl = math.cos(bike.steer_axis_tilt)
        rate = (run.speed * rec["delta"] + bike.trail * rec["deltadot"]) * cl / bike.wheelbase
        rate = np.append(rate, rate[-1])
        rec["psi"] = np.concatenate(([0.0], np.cumsum((rate[1:] + rate[:-1]) / 2) * 0.001))[:-1]
    else:
        rec["psi"], rec["T_delta"] = fine[:, names.index("psi")], fine[:, names.index("T_delta")]
    rec["w"], rec["speed"] = np.repeat(w, 5), np.full(fine.shape[0], run.speed)
    return rec


@pytest.mark.parametrize("which", ["lateral", "steering"])
def test_1khz_record_is_plant_at_1ms_plus_documented_sensor_noise(which, request):
    dataset = request.getfixturevalue(which)
    std = SENSOR_STD[which]
    for run in (dataset.runs[0], dataset.runs[-1]):
        truth = _truth_signals(dataset, run.run_id)
        rec = _one_ms_record(dataset, run, truth)
        # Heading from trapezoids lands on the simulated heading at the steps (trapezoid error
        # h^3/12 times the third derivative per 1 ms interval, summed: about 1e-5 of the peak).
        scale = np.max(np.abs(truth["psi"]))
        assert np.max(np.abs(rec["psi"][::5] - truth["psi"])) < 1e-4 * scale
        for name, sigma in std.items():
            e = run.signals[name] - rec[name]
            n = e.size
            assert abs(e.std() / sigma - 1) < 0.05, name          # the documented level
            assert abs(e.mean()) < 5 * sigma / math.sqrt(n), name  # no signal left in it
            lag1 = np.dot(e[1:], e[:-1]) / np.dot(e, e)
            assert abs(lag1) < 0.05, name                          # and white


def test_noise_free_record_every_fifth_sample_is_the_simulation(tmp_path):
    settings = default_settings("lateral", riders=1, duration=10.0, speeds=(3.6,),
                                sensor_std={k: 0.0 for k in SENSOR_STD["lateral"]})
    d = load_dataset(synthesize(settings, tmp_path / "clean"))
    for run in d.runs:
        truth = _truth_signals(d, run.run_id)
        for name in ("phidot", "deltadot", "phi", "delta", "psi", "T_delta", "w"):
            scale = np.max(np.abs(truth[name]))
            assert np.max(np.abs(run.signals[name][::5] - truth[name])) <= 1e-9 * scale
        assert np.all(run.signals["speed"] == 3.6)


def test_truth_accessors(lateral, tmp_path):
    import shutil

    run = lateral.runs[0]
    gains = truth_gains(lateral, run.run_id)
    assert tuple(gains) == LATERAL_GAINS  # canonical order, whatever truth.json's key order
    copy = load_dataset(shutil.copytree(lateral.path, tmp_path / "copy"))
    path = copy.path / copy.truth["signals"][run.run_id]["file"]
    path.write_bytes(path.read_bytes()[:-8] + bytes(8))
    with pytest.raises(BikeoptInputError, match="checksum listed in truth.json"):
        truth_signals(copy, run.run_id)
    with pytest.raises(BikeoptInputError, match="listed in the ground truth"):
        truth_gains(copy, "nobody")


def test_zero_spread_riders_have_the_published_gains(tmp_path):
    lat = load_dataset(synthesize(default_settings("lateral", riders=1, duration=10.0,
                                                   spread=0.0), tmp_path / "lat"))
    for run in lat.runs:  # thesis Table 3.4, VDROP, with T_delta feedback
        gains = lat.truth["runs"][run.run_id]["gains"]
        assert gains == lateral_gains("3.4", run.condition, run.speed)
    st = load_dataset(synthesize(default_settings("steering", riders=1, duration=10.0,
                                                  spread=0.0), tmp_path / "st"))
    for run in st.runs:  # thesis Table 4.1 means
        gains = st.truth["runs"][run.run_id]["gains"]
        assert gains == table_4_1(run.speed)


@pytest.mark.parametrize("which", ["lateral", "steering"])
def test_drawn_riders_are_stable_bounded_and_scattered(which, request):
    dataset = request.getfixturevalue(which)
    by_rider = {}
    for run in dataset.runs:
        gains = dataset.truth["runs"][run.run_id]["gains"]
        assert gains["K_delta"] >= 0 and gains["K_deltadot"] >= 0
        assert -250 <= gains["K_phi"] <= 250 and -250 <= gains.get("K_psi", 0) <= 250
        cl, _ = _closed_loop(dataset, run)
        assert cl.spectral_radius(gains) <= 0.999  # checked again by the closed-loop module
        by_rider.setdefault(run.rider, []).append(np.array([gains[g] for g in sorted(gains)]))
    a, b = (np.array(v) for v in by_rider.values())
    assert not np.allclose(a, b)  # two riders, two sets of gains


def test_split_is_half_and_half_and_seeded():
    for n, seed in ((20, 1), (14, 1), (20, 7)):
        s = default_settings("lateral", riders=n, seed=seed)
        split = split_riders(s)
        assert sorted(split.values()).count("train") == n // 2
        assert split == split_riders(s)
    assert split_riders(default_settings("lateral", seed=1)) != \
        split_riders(default_settings("lateral", seed=7))


def test_every_rider_keeps_one_subset(lateral):
    subsets = {}
    for run in lateral.runs:
        subsets.setdefault(run.rider, set()).add(run.subset)
    assert all(len(s) == 1 for s in subsets.values())
    assert {next(iter(s)) for s in subsets.values()} == {"train", "validation"}


def test_lateral_pulls_are_unilateral_and_realistic(lateral):
    for run in lateral.runs:
        facts = lateral.truth["runs"][run.run_id]
        onsets = np.array([p[0] for p in facts["pulses"]])
        assert np.all(np.diff(onsets) >= 3.5) and np.all(np.diff(onsets) <= 5.5)
        assert all(60 <= p[2] <= 140 and 0.15 <= p[1] <= 0.3 for p in facts["pulses"])
        assert np.min(_truth_signals(lateral, run.run_id)["w"]) == 0.0  # pulls only
        assert facts["max_abs_phi"] < math.radians(5)   # small roll: the linear model holds
        assert len(find_pulses(run.signals["w"], 1000.0)) == len(facts["pulses"])


def test_steering_pulses_are_bilateral_fixed_magnitude(steering):
    signs = set()
    for run in steering.runs:
        w = _truth_signals(steering, run.run_id)["w"]
        assert set(np.unique(w)) <= {-5.0, 0.0, 5.0}
        signs |= set(np.sign(w[w != 0]))
        assert steering.truth["runs"][run.run_id]["max_abs_phi"] < math.radians(5)
    assert signs == {-1.0, 1.0}


def test_steering_plant_input_is_a_steer_torque():
    # The recording's heading-augmented plant must agree with bicycle + neuromuscular plant.
    from bikeopt.data.recording import recording_plant
    A, G, names = recording_plant("steering", "haptics-on", 4.49)
    A0, B0, H0, states, _ = continuous_plant(bicycle.steering_perturbation(), 4.49)
    assert names == tuple(states) + ("psi",)
    assert np.array_equal(A[:-1, :-1], A0) and np.array_equal(G[:-1], np.column_stack([B0, H0]))


def test_cli_synth_writes_a_loadable_csv_dataset(tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["data", "synth", "--kind", "steering", "--riders", "2", "--seed", "3",
                 "--duration", "10", "--format", "csv", "--out", str(out)]) == 0
    assert "wrote 8 steering runs" in capsys.readouterr().out
    d = load_dataset(out)
    assert d.kind == "steering" and d.speeds == (2.68, 3.68, 4.49, 5.63)
    assert d.truth["seed"] == 3 and all(r.subset in ("train", "validation") for r in d)
    assert main(["data", "synth", "--kind", "steering", "--out", str(out)]) == 2  # no --force


@pytest.mark.slow
def test_bytes_do_not_depend_on_workers(lateral, tmp_path):
    parallel = synthesize(default_settings("lateral", **SMALL), tmp_path / "par", workers=2)
    assert _files(parallel) == _files(lateral.path)


@pytest.mark.parametrize("workers", [1, 2])
def test_unreachable_spread_is_a_clear_error(tmp_path, workers):
    settings = default_settings("lateral", riders=2, duration=10.0, speeds=(2.8,),
                                conditions=("haptics-off",), spread=5.0, max_attempts=2)
    with pytest.raises(BikeoptInputError, match="stable gains within 2 draws"):
        synthesize(settings, tmp_path / "x", workers=workers)
    assert not (tmp_path / "x" / "manifest.json").exists()
