"""Weave and capsize speeds and the stable range."""

import json

import numpy as np
import pytest

from bikeopt.cli.main import main
from bikeopt.model import bicycle, eigen


def test_benchmark_weave_and_capsize_speeds():
    # Meijaard et al. (2007), section 5: v_w = 4.29238253634111, v_c = 6.02426201538837 m/s.
    a = eigen.analyse(bicycle.benchmark(), eigen.speed_grid(0, 10, 0.1))
    assert a.weave_speed == pytest.approx(4.29238253634111, abs=1e-8)
    assert a.capsize_speed == pytest.approx(6.02426201538837, abs=1e-8)
    assert a.stable_ranges == [pytest.approx((4.29238253634111, 6.02426201538837), abs=1e-8)]


def test_capsize_speed_is_where_stiffness_is_singular():
    # Independent check: a real eigenvalue crosses zero where det(g K0 + v^2 K2) = 0.
    _, _, K0, K2 = bicycle.steer_by_wire("on").matrices
    a = eigen.analyse(bicycle.steer_by_wire("on"), eigen.speed_grid(0, 10, 0.25))
    assert abs(np.linalg.det(9.81 * K0 + a.capsize_speed**2 * K2)) < 1e-9


def test_steer_by_wire_stable_range_of_fig_3_3():
    # Thesis Fig. 3.3: stable for about 4.4 <= v <= 6.2 m/s.
    a = eigen.analyse(bicycle.steer_by_wire("on"), eigen.speed_grid(0, 10, 0.01))
    (lo, hi), = a.stable_ranges
    assert lo == pytest.approx(4.4, abs=0.05) and hi == pytest.approx(6.2, abs=0.05)


def test_cli_json_benchmark(capsys):
    assert main(["eig", "--bicycle", "benchmark", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["weave_speed"] == pytest.approx(4.29238253634111, abs=1e-8)
    assert out["capsize_speed"] == pytest.approx(6.02426201538837, abs=1e-8)
    assert len(out["speeds"]) == len(out["eigenvalues"]["real"]) == 1001


def test_cli_haptics_off_has_no_crossings(capsys, tmp_path):
    png = tmp_path / "locus.png"
    assert main(["eig", "--bicycle", "steer-by-wire", "--haptics", "off", "--json",
                 "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["weave_speed"] is None and out["capsize_speed"] is None
    assert out["stable_ranges"] == []
    # The inverted-pendulum roll mode stays unstable at every speed.
    assert min(max(r) for r in out["eigenvalues"]["real"]) > 1.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv", [
    ["eig", "--bicycle", "tricycle"],
    ["eig", "--bicycle", "benchmark", "--speeds", "5:1:0.1"],
    ["eig", "--bicycle", "benchmark", "--speeds", "0:1"],
    ["eig", "--bicycle", "benchmark", "--speeds", "0:1:-1"],
])
def test_cli_bad_input_exits_2_with_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err
