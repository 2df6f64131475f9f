"""Canonical matrices and state-space forms of the Whipple-Carvallo bicycle."""

import math
from dataclasses import replace

import numpy as np
import pytest

from bikeopt.model import bicycle
from bikeopt.model.parameters import (
    battery_rack_table35,
    meijaard2007,
    merge_into_rear_frame,
    steer_by_wire_table35,
)

# Meijaard et al. (2007), Proc. R. Soc. A 463, eq. (5.3)-(5.6), as quoted in docs/conventions.md.
PUBLISHED = {
    "M": [[80.81722, 2.31941332208709], [2.31941332208709, 0.29784188199686]],
    "C1": [[0, 33.86641391492494], [-0.85035641456978, 1.68540397397560]],
    "K0": [[-80.95, -2.59951685249872], [-2.59951685249872, -0.80329488458618]],
    "K2": [[0, 76.59734589573222], [0, 2.65431523794604]],
}


def test_benchmark_matrices_match_meijaard_2007():
    got = dict(zip(("M", "C1", "K0", "K2"), bicycle.canonical_matrices(meijaard2007()),
                   strict=True))
    for name, expected in PUBLISHED.items():
        np.testing.assert_allclose(got[name], expected, rtol=1e-10, atol=1e-12, err_msg=name)


def _perturbed_benchmark(seed):
    rng = np.random.default_rng(seed)
    p = meijaard2007()
    scale = {k: 1 + 0.1 * rng.uniform(-1, 1) for k in p.as_dict()}
    # Wheels stay axisymmetric-feasible (Iyy <= 2 Ixx) when both moments scale together.
    scale["IRyy"], scale["IFyy"] = scale["IRxx"], scale["IFxx"]
    return replace(p, **{k: v * scale[k] for k, v in p.as_dict().items()}, name=f"perturbed {seed}")


@pytest.mark.parametrize("params", [
    merge_into_rear_frame(steer_by_wire_table35(), battery_rack_table35()),
    _perturbed_benchmark(1),
    _perturbed_benchmark(2),
], ids=["table3.5+rack", "perturbed-1", "perturbed-2"])
def test_agrees_with_bicycleparameters(params):
    bp = pytest.importorskip("bicycleparameters.bicycle")
    theirs = bp.benchmark_par_to_canonical(dict(params.as_dict()))
    ours = bicycle.canonical_matrices(params)
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_allclose(a, np.asarray(b, dtype=float), rtol=1e-12, atol=1e-12)


def test_state_space_reproduces_equations_of_motion():
    # A x + B T + H w must equal the accelerations solved directly from eq. 3.1.
    bike = bicycle.steer_by_wire("on")
    v = 3.6
    A, B, H = bike.state_space(v)
    M, C1, K0, K2 = bike.matrices
    rng = np.random.default_rng(0)
    x = rng.normal(size=5)
    T, w = 0.7, 50.0
    qdd = np.linalg.solve(M, np.array([0.84 * w, T + 0.014408 * w])
                          - v * C1 @ x[:2] - (9.81 * K0 + v**2 * K2) @ x[2:4])
    xdot = A @ x + B[:, 0] * T + H[:, 0] * w
    np.testing.assert_allclose(xdot[:2], qdd, rtol=1e-12)
    np.testing.assert_allclose(xdot[2:4], x[:2])
    # Heading, eq. 3.3: psi' = (v delta + c delta') cos(lambda) / w.
    assert xdot[4] == pytest.approx((v * x[3] + 0.0665 * x[1]) * math.cos(math.pi / 10) / 1.03)


def test_haptics_off_decouples_the_handlebar():
    # Eq. 3.4: the steer row reduces to I_Fxx delta'' = T_delta, with no disturbance torque.
    A, B, H = bicycle.steer_by_wire("off").state_space(4.0)
    np.testing.assert_allclose(A[1], 0.0, atol=1e-14)
    assert B[1, 0] == pytest.approx(1 / 0.096)
    assert H[1, 0] == pytest.approx(0.0)


def test_steering_perturbation_variant():
    bike = bicycle.steering_perturbation()
    M_on = np.array(bicycle.steer_by_wire("on").M)
    assert bike.M[1][1] == pytest.approx(M_on[1, 1] + 0.21)
    A, B, H = bike.state_space(3.0)
    assert A.shape == (4, 4)
    np.testing.assert_allclose(H, B)  # l_g = 0, c_s = 1: w is a steer torque


def test_bad_speed_is_named():
    with pytest.raises(ValueError, match="speed = nan"):
        bicycle.benchmark().state_space(float("nan"))
