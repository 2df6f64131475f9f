"""Built-in datasets: generated once into a verified cache product, reused, rebuilt when
damaged, and resampled copies cached as products of the source's content."""

from __future__ import annotations

import numpy as np
import pytest

from bikeopt.data import default_dataset, load_dataset
from bikeopt.data.default import resampled_product, synthetic_product
from bikeopt.data.population import STEERING_SPEEDS
from bikeopt.data.synthetic import default_settings
from bikeopt.runtime import cache_root

TINY = default_settings("lateral", riders=2, duration=10.0, speeds=(4.7,),
                        conditions=("haptics-on",))


def _snapshot(path):
    return {p.relative_to(path).as_posix(): p.read_bytes() for p in sorted(path.rglob("*"))
            if p.is_file()}


def test_cache_generates_once_then_reuses(tmp_path, capsys):
    first = synthetic_product(TINY, cache=tmp_path, workers=1)
    assert "generating" in capsys.readouterr().err
    assert first.folder.parent == tmp_path / "products" / "synthetic"
    again = synthetic_product(TINY, cache=tmp_path, workers=1)
    assert capsys.readouterr().err == ""  # verified, not regenerated
    assert again.folder == first.folder and len(load_dataset(again.folder)) == 2
    assert not [p for p in first.folder.parent.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("damage", ["flip a byte", "delete a run", "delete the manifest",
                                    "edit the manifest", "add a file"])
def test_damaged_cache_is_rebuilt_identically_with_a_message(tmp_path, capsys, damage):
    path = synthetic_product(TINY, cache=tmp_path, workers=1).folder
    good = _snapshot(path)
    run = sorted((path / "runs").iterdir())[1]
    if damage == "flip a byte":
        data = bytearray(run.read_bytes())
        data[len(data) // 2] ^= 0x01
        run.write_bytes(bytes(data))
    elif damage == "delete a run":
        run.unlink()
    elif damage == "delete the manifest":
        (path / "manifest.json").unlink()
    elif damage == "edit the manifest":
        text = (path / "manifest.json").read_text()
        (path / "manifest.json").write_text(text.replace("rider01", "rider99"))
    else:
        (path / "runs" / "extra.npy").write_bytes(b"x")
    capsys.readouterr()
    again = synthetic_product(TINY, cache=tmp_path, workers=1)
    err = capsys.readouterr().err
    assert "does not verify" in err and str(path) in err and "generating" in err
    assert _snapshot(again.folder) == good  # same seed, same bytes


def test_other_settings_get_their_own_product(tmp_path):
    a = synthetic_product(TINY, cache=tmp_path, workers=1, verbose=False)
    b = synthetic_product(default_settings("lateral", riders=2, duration=10.0, speeds=(4.7,),
                                           conditions=("haptics-on",), seed=5),
                          cache=tmp_path, workers=1, verbose=False)
    assert a.folder != b.folder
    assert load_dataset(a.folder).truth["seed"] == 1 and load_dataset(b.folder).truth["seed"] == 5


def test_resampled_copy_is_a_product_of_the_source_content(tmp_path):
    source = synthetic_product(TINY, cache=tmp_path, workers=1, verbose=False).folder
    low_path = resampled_product(source, 200.0, cache=tmp_path).folder
    low, full = load_dataset(low_path), load_dataset(source)
    assert low.sample_rate == 200.0 and low.truth["seed"] == full.truth["seed"]
    for r_low, r in zip(low.runs, full.runs, strict=True):
        assert np.array_equal(r_low.time, r.time[::5])
        truth = np.load(low.path / low.truth["signals"][r.run_id]["file"])
        assert np.array_equal(truth["time"], r_low.time)  # the 5 ms truth grid
    before = _snapshot(low_path)
    assert _snapshot(resampled_product(source, 200.0, cache=tmp_path).folder) == before


def test_cache_root_follows_bikeopt_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("BIKEOPT_CACHE", str(tmp_path / "env"))
    assert cache_root() == tmp_path / "env"


@pytest.mark.slow
def test_default_steering_dataset(tmp_path):
    d = default_dataset("steering", cache=tmp_path, verbose=False)
    # Thesis 4.1.1: 14 riders; Table 4.1 speeds; haptics on only.
    assert d.kind == "steering" and len(d.riders) == 14 and d.speeds == STEERING_SPEEDS
    assert len(d) == 56 and d.conditions == ("haptics-on",) and d.sample_rate == 1000.0
    assert sum(r.subset == "train" for r in d) == 28
    assert all(r.duration == 60.0 for r in d)
    low = default_dataset("steering", sample_rate=200, cache=tmp_path, verbose=False)
    assert low.sample_rate == 200.0 and low.runs[0].n_samples == 12_000


def test_data_check_accepts_the_default_names_of_the_command_line(tmp_path, monkeypatch,
                                                                  capsys):
    """README: the built-in datasets are ``default:lateral`` on the command line; ``data check``
    took the name for a folder ("expected an existing folder"). It resolves it as problems do
    (here to a small product, so that the test does not generate the full dataset)."""
    import bikeopt.estimation.experiment as experiment
    from bikeopt.cli.main import main

    folder = synthetic_product(TINY, cache=tmp_path, workers=1).folder
    asked = []
    monkeypatch.setattr(experiment, "default_dataset_path",
                        lambda kind, **kw: asked.append(kind) or folder)
    capsys.readouterr()
    assert main(["data", "check", "default:lateral"]) == 0
    out = capsys.readouterr().out
    assert asked == ["lateral"] and "OK: every run passed validation" in out
    assert "4.7" in out
