"""Built-in datasets: generated once into a seed-checked cache, reused, regenerated when
missing or corrupt, and resampled copies cached beside them."""

from __future__ import annotations

import numpy as np
import pytest

from bikeopt.data import default_dataset
from bikeopt.data.default import cache_root, cached_resampled, cached_synthetic
from bikeopt.data.population import STEERING_SPEEDS
from bikeopt.data.synthetic import default_settings

TINY = default_settings("lateral", riders=2, duration=10.0, speeds=(4.7,),
                        conditions=("haptics-on",))


def _snapshot(path):
    return {p.relative_to(path).as_posix(): p.read_bytes() for p in sorted(path.rglob("*"))
            if p.is_file()}


def test_cache_generates_once_then_reuses(tmp_path, capsys):
    first = cached_synthetic(TINY, cache=tmp_path, workers=1)
    assert "generating" in capsys.readouterr().err
    assert first.path.parent == cache_root(tmp_path) and TINY.digest()[:16] in first.path.name
    again = cached_synthetic(TINY, cache=tmp_path, workers=1)
    assert capsys.readouterr().err == ""  # loaded, not regenerated
    assert again.path == first.path and len(again) == len(first) == 2
    assert not [p for p in first.path.parent.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("damage", ["flip a byte", "delete a run", "delete the manifest",
                                    "other settings in the manifest"])
def test_damaged_cache_is_regenerated_identically(tmp_path, capsys, damage):
    path = cached_synthetic(TINY, cache=tmp_path, workers=1).path
    good = _snapshot(path)
    run = sorted((path / "runs").iterdir())[1]
    if damage == "flip a byte":
        data = bytearray(run.read_bytes())
        data[len(data) // 2] ^= 0x01
        run.write_bytes(bytes(data))
    elif damage == "delete a run":
        run.unlink()
    elif damage == "delete the manifest":  # a generation killed before its last file
        (path / "manifest.json").unlink()
    else:
        text = (path / "manifest.json").read_text()
        (path / "manifest.json").write_text(text.replace(TINY.digest(), "0" * 64))
    capsys.readouterr()
    again = cached_synthetic(TINY, cache=tmp_path, workers=1)
    assert "generating" in capsys.readouterr().err
    assert _snapshot(again.path) == good  # same seed, same bytes


def test_other_settings_get_their_own_cache_entry(tmp_path):
    a = cached_synthetic(TINY, cache=tmp_path, workers=1, verbose=False)
    b = cached_synthetic(default_settings("lateral", riders=2, duration=10.0, speeds=(4.7,),
                                          conditions=("haptics-on",), seed=5),
                         cache=tmp_path, workers=1, verbose=False)
    assert a.path != b.path and a.truth["seed"] == 1 and b.truth["seed"] == 5


def test_resampled_copy_is_cached_with_truth(tmp_path):
    source = cached_synthetic(TINY, cache=tmp_path, workers=1, verbose=False)
    low = cached_resampled(source, 200.0)
    assert low.sample_rate == 200.0 and low.path.name == source.path.name + "-200Hz"
    assert low.truth["seed"] == source.truth["seed"]
    for r_low, r in zip(low.runs, source.runs, strict=True):
        assert np.array_equal(r_low.time, r.time[::5])
        truth = np.load(low.path / low.truth["signals"][r.run_id]["file"])
        assert np.array_equal(truth["time"], r_low.time)  # the 5 ms truth grid
    before = _snapshot(low.path)
    assert _snapshot(cached_resampled(source, 200.0).path) == before


def test_default_dataset_uses_bikeopt_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("BIKEOPT_CACHE", str(tmp_path / "env"))
    assert cache_root() == tmp_path / "env" / "datasets"
    assert cache_root(tmp_path / "arg") == tmp_path / "arg" / "datasets"


@pytest.mark.slow
def test_default_steering_dataset(tmp_path, monkeypatch):
    # (cache= rather than $BIKEOPT_CACHE, which would also move the compiled closed loops)
    d = default_dataset("steering", cache=tmp_path, verbose=False)
    # Thesis 4.1.1: 14 riders; Table 4.1 speeds; haptics on only.
    assert d.kind == "steering" and len(d.riders) == 14 and d.speeds == STEERING_SPEEDS
    assert len(d) == 56 and d.conditions == ("haptics-on",) and d.sample_rate == 1000.0
    assert sum(r.subset == "train" for r in d) == 28
    assert all(r.duration == 60.0 for r in d)
    low = default_dataset("steering", sample_rate=200, cache=tmp_path, verbose=False)
    assert low.sample_rate == 200.0 and low.runs[0].n_samples == 12_000
    # Once cached, the 200 Hz copy loads without touching the 1000 Hz data.
    import bikeopt.data.default as default_module

    def no_source(*args, **kwargs):
        raise AssertionError("the 1000 Hz dataset was loaded")

    monkeypatch.setattr(default_module, "cached_synthetic", no_source)
    again = default_dataset("steering", sample_rate=200, cache=tmp_path, verbose=False)
    assert again.path == low.path and len(again) == 56
