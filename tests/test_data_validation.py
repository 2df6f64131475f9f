"""One test per validation rule of the dataset loader, each on a corrupted copy of a generated
file (docs/data.md, "Validation rules")."""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import warnings

import numpy as np
import pytest

from bikeopt.cli.main import main
from bikeopt.data import check_dataset, load_dataset
from bikeopt.data.synthetic import default_settings, synthesize
from bikeopt.errors import BikeoptInputError

# Two riders at one speed and condition, 10 s at 1000 Hz: 2 runs of 10,000 rows.
TINY = dict(riders=2, duration=10.0, speeds=(2.8,), conditions=("haptics-on",))


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    base = tmp_path_factory.mktemp("validation")
    settings = default_settings("lateral", **TINY)
    return {fmt: synthesize(settings, base / fmt, file_format=fmt) for fmt in ("npy", "csv")}


@pytest.fixture
def copy(generated, tmp_path):
    def make(fmt):
        return shutil.copytree(generated[fmt], tmp_path / fmt)
    return make


def _manifest(folder):
    return json.loads((folder / "manifest.json").read_text())


def _write_manifest(folder, manifest):
    (folder / "manifest.json").write_text(json.dumps(manifest))


def _run_file(folder, index=0):
    return folder / _manifest(folder)["runs"][index]["file"]


def _resign(folder, index=0):
    """Give the manifest the corrupted file's checksum, so only the intended rule can fail."""
    m = _manifest(folder)
    m["runs"][index]["sha256"] = hashlib.sha256(_run_file(folder, index).read_bytes()).hexdigest()
    _write_manifest(folder, m)


def _edit_npy(folder, edit, index=0):
    path = _run_file(folder, index)
    table = np.load(path)
    table = edit(table)
    buf = io.BytesIO()
    np.save(buf, table)
    path.write_bytes(buf.getvalue())
    _resign(folder, index)


def _edit_csv(folder, edit, index=0):
    path = _run_file(folder, index)
    lines = path.read_text().split("\n")
    path.write_text("\n".join(edit(lines)))
    _resign(folder, index)


def _error(folder) -> str:
    with pytest.raises(BikeoptInputError) as info:
        load_dataset(folder)
    return str(info.value)


def test_untouched_copies_load(copy):
    for fmt in ("npy", "csv"):
        d = load_dataset(copy(fmt))
        assert len(d) == 2 and d.runs[0].n_samples == 10_000


def test_missing_column(copy):
    folder = copy("csv")

    def drop_phi(lines):
        header = lines[0].split(",")
        j = header.index("phi")
        return [",".join(f for i, f in enumerate(line.split(",")) if i != j) if line else line
                for line in lines]

    _edit_csv(folder, drop_phi)
    msg = _error(folder)
    assert _run_file(folder).name in msg and "['phi']" in msg and "exactly once" in msg


def test_extra_column(copy):
    folder = copy("npy")

    def add_field(table):
        names = table.dtype.names + ("roll_rate",)
        out = np.zeros(table.shape, dtype=[(n, "<f8") for n in names])
        for n in table.dtype.names:
            out[n] = table[n]
        return out

    _edit_npy(folder, add_field)
    msg = _error(folder)
    assert _run_file(folder).name in msg and "['roll_rate']" in msg and "only" in msg


def test_nan_value(copy):
    folder = copy("csv")

    def nan_in_delta(lines):
        j = lines[0].split(",").index("delta")
        fields = lines[1 + 123].split(",")
        fields[j] = "nan"
        lines[1 + 123] = ",".join(fields)
        return lines

    _edit_csv(folder, nan_in_delta)
    msg = _error(folder)
    assert "column 'delta', row 123" in msg and "finite" in msg and ".csv" in msg


def test_infinite_value(copy):
    folder = copy("npy")

    def inf_torque(table):
        table["T_delta"][7] = np.inf
        return table

    _edit_npy(folder, inf_torque)
    msg = _error(folder)
    assert "column 'T_delta', row 7" in msg and "inf" in msg and "finite" in msg


def test_non_monotonic_time(copy):
    folder = copy("npy")

    def swap(table):
        table["time"][[500, 501]] = table["time"][[501, 500]]
        return table

    _edit_npy(folder, swap)
    msg = _error(folder)
    assert "column 'time', row 501" in msg and "increase strictly" in msg


def test_irregular_time(copy):
    folder = copy("npy")

    def jitter(table):
        table["time"][800] += 0.0004  # one sample 0.4 ms late
        return table

    _edit_npy(folder, jitter)
    msg = _error(folder)
    assert "column 'time', row 800" in msg and "regular step of 0.001 s" in msg


def test_sample_rate_other_than_manifest(copy):
    folder = copy("npy")
    m = _manifest(folder)
    m["sample_rate"] = 500.0
    _write_manifest(folder, m)
    msg = _error(folder)
    assert "sample rate" in msg and "1000 Hz" in msg and "500 Hz (the manifest" in msg


def test_run_length_other_than_manifest(copy):
    folder = copy("npy")
    _edit_npy(folder, lambda table: table[:-10])
    msg = _error(folder)
    assert "rows = 9990" in msg and "10000 samples" in msg and _run_file(folder).name in msg


def test_incomplete_csv_row(copy):
    folder = copy("csv")

    def drop_field(lines):
        lines[1 + 42] = lines[1 + 42].rsplit(",", 1)[0]
        return lines

    _edit_csv(folder, drop_field)
    msg = _error(folder)
    assert "row 42 (line 44)" in msg and "8 fields" in msg and "9 comma-separated" in msg


def test_text_in_csv(copy):
    folder = copy("csv")

    def text(lines):
        fields = lines[1 + 9].split(",")
        fields[2] = "abc"
        lines[1 + 9] = ",".join(fields)
        return lines

    _edit_csv(folder, text)
    msg = _error(folder)
    assert "row 9 (line 11), field 3" in msg and "'abc'" in msg and "a number" in msg


def test_unknown_condition(copy):
    folder = copy("npy")
    m = _manifest(folder)
    m["runs"][1]["condition"] = "haptics-maybe"
    _write_manifest(folder, m)
    msg = _error(folder)
    assert "runs[1].condition = 'haptics-maybe'" in msg and "'haptics-off'" in msg
    assert "manifest.json" in msg


def test_unknown_subset(copy):
    folder = copy("npy")
    m = _manifest(folder)
    m["runs"][0]["subset"] = "test"
    _write_manifest(folder, m)
    assert "runs[0].subset = 'test'" in _error(folder)


def test_wrong_unit(copy):
    folder = copy("npy")
    m = _manifest(folder)
    m["channels"] = [dict(c, unit="deg") if c["name"] == "phi" else c for c in m["channels"]]
    _write_manifest(folder, m)
    msg = _error(folder)
    assert "unit = 'deg'" in msg and "'rad' for 'phi'" in msg


def test_manifest_names_missing_file(copy):
    folder = copy("npy")
    _run_file(folder, 1).unlink()
    msg = _error(folder)
    assert _manifest(folder)["runs"][1]["file"] in msg and "existing file" in msg


def test_checksum_mismatch(copy):
    folder = copy("npy")
    path = _run_file(folder)
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF  # one corrupted byte in the last value
    path.write_bytes(bytes(data))
    msg = _error(folder)
    assert "sha256" in msg and "file changed" in msg and path.name in msg
    load_dataset(folder, verify_checksums=False)  # the bytes still decode


def test_speed_column_far_from_nominal_speed(copy):
    folder = copy("npy")

    def faster(table):
        table["speed"] *= 1.5
        return table

    _edit_npy(folder, faster)
    msg = _error(folder)
    assert "column 'speed' (mean)" in msg and "nominal speed 2.8 m/s" in msg


def test_missing_manifest(copy):
    folder = copy("npy")
    (folder / "manifest.json").unlink()
    assert "manifest.json" in _error(folder)


def test_skip_invalid_says_what_it_left_out(copy):
    folder = copy("npy")
    _run_file(folder, 0).unlink()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        d = load_dataset(folder, skip_invalid=True)
    assert len(d) == 1 and d.skipped[0][0] == _manifest(folder)["runs"][0]["run_id"]
    assert any("1 of 2 runs failed validation" in str(w.message) for w in caught)


def test_check_reports_every_problem(copy, capsys):
    folder = copy("npy")
    _run_file(folder, 0).unlink()
    _edit_npy(folder, lambda t: t[:-1], index=1)
    report = check_dataset(folder)
    assert not report.ok and len(report.problems) == 2
    assert main(["data", "check", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "2 problem(s)" in err and "existing file" in err and "rows = 9999" in err
