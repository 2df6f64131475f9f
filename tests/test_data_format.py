"""The dataset format: CSV and .npy hold the same data exactly, runs are immutable, datasets
filter, and the writer never leaves a half-written dataset that looks complete."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bikeopt.data import COLUMNS, SIGNALS, Dataset, Run, load_dataset, write_dataset
from bikeopt.data import writer as writer_module
from bikeopt.data.manifest import parse_manifest
from bikeopt.data.runfiles import decode_run, encode_run
from bikeopt.data.synthetic import default_settings, synthesize
from bikeopt.errors import BikeoptInputError


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    settings = default_settings("steering", riders=2, duration=10.0, speeds=(2.68, 5.63))
    return load_dataset(synthesize(settings, tmp_path_factory.mktemp("fmt") / "ds"))


def _same(a: Run, b: Run):
    assert a.metadata() == b.metadata() and a.sample_rate == b.sample_rate
    assert np.array_equal(a.time, b.time)
    assert all(np.array_equal(a.signals[n], b.signals[n]) for n in SIGNALS)


@pytest.mark.parametrize("fmt", ["csv", "npy"])
def test_round_trip_is_exact(dataset, tmp_path, fmt):
    path = write_dataset(tmp_path / fmt, dataset, file_format=fmt)
    again = load_dataset(path)
    assert again.kind == "steering" and again.sample_rate == 1000.0 and again.truth is None
    for a, b in zip(dataset.runs, again.runs, strict=True):
        _same(a, b)
    assert (path / "runs" / f"{dataset.runs[0].run_id}.{fmt}").is_file()


def test_csv_and_npy_decode_to_the_same_columns(dataset):
    run = dataset.runs[0]
    columns = {"time": run.time, **run.signals}
    csv = decode_run(encode_run(columns, COLUMNS, ".csv"), ".csv", "x.csv")
    # A CSV with its columns in another order is the same run.
    shuffled = decode_run(encode_run(columns, COLUMNS[::-1], ".csv"), ".csv", "y.csv")
    npy = decode_run(encode_run(columns, COLUMNS, ".npy"), ".npy", "x.npy")
    for name in COLUMNS:
        assert np.array_equal(csv[name], columns[name]) and np.array_equal(npy[name], csv[name])
        assert np.array_equal(shuffled[name], csv[name])
    assert encode_run(columns, COLUMNS, ".npy") == encode_run(columns, COLUMNS, ".npy")


def test_run_is_immutable(dataset):
    run = dataset.runs[0]
    with pytest.raises(ValueError):
        run.signals["phi"][0] = 1.0
    with pytest.raises(TypeError):
        run.signals["phi"] = np.zeros(3)
    with pytest.raises(AttributeError):
        run.speed = 9.0


def test_run_checks_its_fields(dataset):
    run = dataset.runs[0]
    with pytest.raises(BikeoptInputError, match="condition"):
        Run(**{**run.metadata(), "condition": "on"}, sample_rate=1000.0, time=run.time,
            signals=dict(run.signals))
    with pytest.raises(BikeoptInputError, match="missing \\['speed'\\]"):
        Run(**run.metadata(), sample_rate=1000.0, time=run.time,
            signals={k: v for k, v in run.signals.items() if k != "speed"})
    with pytest.raises(BikeoptInputError, match="shape"):
        Run(**run.metadata(), sample_rate=1000.0, time=run.time[:-1], signals=dict(run.signals))


def test_select_filters_runs(dataset):
    assert len(dataset) == 4 and dataset.speeds == (2.68, 5.63)
    fast = dataset.select(speed=5.63)
    assert len(fast) == 2 and {r.speed for r in fast} == {5.63}
    one = dataset.select(rider="rider01", speed=[2.68])
    assert [r.run_id for r in one] == ["rider01_v2.68_haptics-on"]
    train = dataset.select(subset="train")
    assert {r.subset for r in train} == {"train"} and len(train) == 2
    assert len(dataset.select(condition="haptics-off")) == 0
    with pytest.raises(BikeoptInputError, match="condition"):
        dataset.select(condition="off")
    assert dataset.run("rider02_v5.63_haptics-on").rider == "rider02"


def test_dataset_rejects_mixed_runs(dataset):
    run = dataset.runs[0]
    with pytest.raises(BikeoptInputError, match="unique run ids"):
        Dataset(kind="steering", sample_rate=1000.0, runs=(run, run))
    with pytest.raises(BikeoptInputError, match="'lateral' like the dataset"):
        Dataset(kind="lateral", sample_rate=1000.0, runs=(run,))


def test_writer_refuses_to_overwrite_unless_asked(dataset, tmp_path):
    path = write_dataset(tmp_path / "d", dataset.runs[:1])
    with pytest.raises(BikeoptInputError, match="overwrite"):
        write_dataset(path, dataset.runs[:2])
    write_dataset(path, dataset.runs[:2], overwrite=True)
    assert len(load_dataset(path)) == 2


def test_killed_writer_leaves_no_manifest(dataset, tmp_path, monkeypatch):
    calls = []
    real = writer_module.write_run

    def dies_on_third(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(writer_module, "write_run", dies_on_third)
    with pytest.raises(KeyboardInterrupt):
        write_dataset(tmp_path / "half", dataset)
    assert len(list((tmp_path / "half" / "runs").iterdir())) == 2  # two runs written...
    with pytest.raises(BikeoptInputError, match="manifest"):   # ...but no dataset
        load_dataset(tmp_path / "half")
    assert not list((tmp_path / "half").rglob(".*tmp*"))           # and no temporary files


def test_manifest_is_canonical_json(dataset):
    text = (dataset.path / "manifest.json").read_text()
    m = parse_manifest(json.loads(text))
    assert m.dumps() == text
    assert [r.run_id for r in m.runs] == [r.run_id for r in dataset.runs]
    with pytest.raises(BikeoptInputError, match="runs\\[1\\].run_id"):
        obj = json.loads(text)
        obj["runs"][1]["run_id"] = obj["runs"][0]["run_id"]
        parse_manifest(obj)
    with pytest.raises(BikeoptInputError, match="inside the dataset folder"):
        obj = json.loads(text)
        obj["runs"][0]["file"] = "../elsewhere.npy"
        parse_manifest(obj)
