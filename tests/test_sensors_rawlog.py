"""Raw steer-by-wire log loader: round trip, firmware aliases and one test per validation rule."""

import numpy as np
import pytest

from bikeopt.errors import BikeoptInputError
from bikeopt.sensors import rawlog


def _columns(n=200, rate=1000.0, seed=0):
    rng = np.random.default_rng(seed)
    cols = {c: rng.normal(size=n) for c in rawlog.RIDE_COLUMNS}
    cols[rawlog.TIME] = np.arange(n) / rate
    return cols


def _write_text(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(r) for r in rows) + "\n")
    return path


def _table(cols):
    header = list(cols)
    rows = [[repr(float(cols[h][i])) for h in header] for i in range(len(cols[rawlog.TIME]))]
    return header, rows


def test_round_trip_keeps_values(tmp_path):
    cols = _columns()
    cols.update({c: np.linspace(-30, 30, 200) for c in rawlog.MAGNETOMETER})
    log = rawlog.load_raw_log(rawlog.write_raw_log(tmp_path / "r.csv", cols))
    assert log.has_magnetometer
    for name, values in cols.items():
        np.testing.assert_allclose(log[name], values, rtol=1e-8, atol=1e-12)


def test_firmware_header_is_accepted(tmp_path):
    # The bicycle's own firmware names (angle_hand_rad, accelX_mss, start_time in us), its
    # bookkeeping columns and the trailing comma on every line.
    names = {"angle_hand_rad": "handlebar_angle_rad", "angle_fork_rad": "fork_angle_rad",
             "accelX_mss": "accelerometer_x_ms2", "accelY_mss": "accelerometer_y_ms2",
             "accelZ_mss": "accelerometer_z_ms2", "gyroX_rads": "gyroscope_x_rads",
             "gyroY_rads": "gyroscope_y_rads", "gyroZ_rads": "gyroscope_z_rads"}
    cols = _columns(50)
    header = ["write_time_us", "index", "start_time", "end_time"]
    header += [next((k for k, v in names.items() if v == c), c) for c in rawlog.RIDE_COLUMNS
               if c != rawlog.TIME] + ["analog_torque_sensor_Nm"]
    rows = []
    for i in range(50):
        values = [str(i), str(i), str(1_000_000 + 1000 * i), str(1_000_000 + 1000 * i + 300)]
        values += [repr(float(cols[c][i])) for c in rawlog.RIDE_COLUMNS if c != rawlog.TIME]
        rows.append(values + ["0.1", ""])
    path = tmp_path / "fw.csv"
    path.write_text(", ".join(header) + ", \n" + "\n".join(",".join(r) for r in rows) + "\n")
    log = rawlog.load_raw_log(path)
    np.testing.assert_allclose(log.time, 1.0 + np.arange(50) * 1e-3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log["gyroscope_y_rads"], cols["gyroscope_y_rads"], rtol=1e-15)
    assert "analog_torque_sensor_Nm" not in log.columns


def test_missing_file(tmp_path):
    with pytest.raises(BikeoptInputError, match="existing CSV file"):
        rawlog.load_raw_log(tmp_path / "nope.csv")


def test_empty_file(tmp_path):
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(BikeoptInputError, match="file is empty"):
        rawlog.load_raw_log(tmp_path / "e.csv")


def test_header_without_rows(tmp_path):
    _write_text(tmp_path / "h.csv", rawlog.RIDE_COLUMNS, [])
    with pytest.raises(BikeoptInputError, match="at least one data row"):
        rawlog.load_raw_log(tmp_path / "h.csv")


def test_missing_column_is_named(tmp_path):
    cols = _columns()
    del cols["torque_fork_Nm"]
    rawlog.write_raw_log(tmp_path / "m.csv", cols)
    with pytest.raises(BikeoptInputError, match="torque_fork_Nm") as exc:
        rawlog.load_raw_log(tmp_path / "m.csv")
    assert "m.csv" in str(exc.value)


def test_unknown_column_is_named(tmp_path):
    header, rows = _table(_columns(20))
    _write_text(tmp_path / "x.csv", header + ["wind_speed"], [r + ["1.0"] for r in rows])
    with pytest.raises(BikeoptInputError, match="wind_speed"):
        rawlog.load_raw_log(tmp_path / "x.csv")


def test_duplicate_column(tmp_path):
    header, rows = _table(_columns(20))
    _write_text(tmp_path / "d.csv", header + ["velocity_ms"], [r + ["1.0"] for r in rows])
    with pytest.raises(BikeoptInputError, match="each column once"):
        rawlog.load_raw_log(tmp_path / "d.csv")


def test_partial_magnetometer(tmp_path):
    cols = _columns()
    cols["magnetometer_x_uT"] = np.zeros(200)
    rawlog.write_raw_log(tmp_path / "p.csv", cols)
    with pytest.raises(BikeoptInputError, match="magnetometer_y_uT"):
        rawlog.load_raw_log(tmp_path / "p.csv")


def test_non_numeric_cell_names_row_and_column(tmp_path):
    header, rows = _table(_columns(20))
    rows[6][header.index("velocity_ms")] = "fast"
    _write_text(tmp_path / "n.csv", header, rows)
    with pytest.raises(BikeoptInputError, match=r"velocity_ms \(row 8\)"):
        rawlog.load_raw_log(tmp_path / "n.csv")


def test_empty_cell(tmp_path):
    header, rows = _table(_columns(20))
    rows[3][header.index("fork_angle_rad")] = ""
    _write_text(tmp_path / "c.csv", header, rows)
    with pytest.raises(BikeoptInputError, match=r"fork_angle_rad \(row 5\).*a number"):
        rawlog.load_raw_log(tmp_path / "c.csv")


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_non_finite_cell(tmp_path, bad):
    header, rows = _table(_columns(20))
    rows[10][header.index("gyroscope_z_rads")] = bad
    _write_text(tmp_path / "f.csv", header, rows)
    with pytest.raises(BikeoptInputError, match=r"gyroscope_z_rads \(row 12\).*finite"):
        rawlog.load_raw_log(tmp_path / "f.csv")


def test_ragged_row(tmp_path):
    header, rows = _table(_columns(20))
    rows[4] = rows[4][:-2]
    _write_text(tmp_path / "r.csv", header, rows)
    with pytest.raises(BikeoptInputError, match="row 6"):
        rawlog.load_raw_log(tmp_path / "r.csv")


def test_time_not_increasing(tmp_path):
    cols = _columns()
    cols[rawlog.TIME][50] = cols[rawlog.TIME][49]
    rawlog.write_raw_log(tmp_path / "t.csv", cols)
    with pytest.raises(BikeoptInputError, match=r"time_s \(row 52\).*strictly increasing"):
        rawlog.load_raw_log(tmp_path / "t.csv")


def test_irregular_time(tmp_path):
    cols = _columns()
    cols[rawlog.TIME][120:] += 0.0005  # a half-sample gap
    rawlog.write_raw_log(tmp_path / "i.csv", cols)
    with pytest.raises(BikeoptInputError, match=r"time_s \(row 122\).*irregular"):
        rawlog.load_raw_log(tmp_path / "i.csv")


def test_jitter_within_tolerance_is_accepted(tmp_path):
    cols = _columns()
    cols[rawlog.TIME] = cols[rawlog.TIME] + np.random.default_rng(1).uniform(-3e-5, 3e-5, 200)
    rawlog.write_raw_log(tmp_path / "j.csv", cols)
    assert rawlog.load_raw_log(tmp_path / "j.csv").time.size == 200


def test_wrong_sample_rate(tmp_path):
    rawlog.write_raw_log(tmp_path / "s.csv", _columns(rate=500.0))
    with pytest.raises(BikeoptInputError, match="sample rate = '500 Hz'.*1000 Hz"):
        rawlog.load_raw_log(tmp_path / "s.csv")


def test_single_row(tmp_path):
    rawlog.write_raw_log(tmp_path / "o.csv", {k: v[:1] for k, v in _columns().items()})
    with pytest.raises(BikeoptInputError, match="at least 2 samples"):
        rawlog.load_raw_log(tmp_path / "o.csv")


def test_static_kind_needs_only_accelerometer(tmp_path):
    cols = {k: v for k, v in _columns().items() if k in rawlog.KINDS["static"]}
    rawlog.write_raw_log(tmp_path / "st.csv", cols)
    assert rawlog.load_raw_log(tmp_path / "st.csv", "static").time.size == 200
    with pytest.raises(BikeoptInputError, match="handlebar_angle_rad"):
        rawlog.load_raw_log(tmp_path / "st.csv", "ride")


def test_unknown_kind(tmp_path):
    with pytest.raises(BikeoptInputError, match="kind"):
        rawlog.load_raw_log(tmp_path / "a.csv", "ride-ish")
