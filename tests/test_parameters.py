"""Benchmark parameter sets, merged bodies and the validation rules."""

import math
from dataclasses import replace

import numpy as np
import pytest

from bikeopt.errors import BikeoptInputError
from bikeopt.model.parameters import (
    BenchmarkParameters,
    RigidBody,
    battery_rack_table35,
    meijaard2007,
    merge_into_rear_frame,
    steer_by_wire_table35,
)


def test_every_field_has_a_unit():
    units = BenchmarkParameters.units()
    assert len(units) == 25
    assert units["lam"] == "rad" and units["IBxz"] == "kg m^2" and units["mB"] == "kg"


def test_parallel_axis_by_hand():
    # Rear frame: 2 kg at (0, -1) with inertia diag(2, 3, 4), Ixz = 0.5. Extra: 2 kg at (2, -3),
    # inertia diag(0.1, 0.2, 0.3), Ixz = 0. Combined centre of mass (1, -2); offsets (-1, +1)
    # and (+1, -1). By hand: Ixx = 2 + 2*1 + 0.1 + 2*1 = 6.1; Iyy = 3 + 2*2 + 0.2 + 2*2 = 11.2;
    # Izz = 4 + 2*1 + 0.3 + 2*1 = 8.3; Ixz = 0.5 - 2*(-1)(1) + 0 - 2*(1)(-1) = 4.5.
    base = replace(meijaard2007(), mB=2.0, xB=0.0, zB=-1.0, IBxx=2.0, IByy=3.0, IBzz=4.0,
                   IBxz=0.5)
    body = RigidBody(mass=2.0, x=2.0, z=-3.0, Ixx=0.1, Iyy=0.2, Izz=0.3, Ixz=0.0)
    merged = merge_into_rear_frame(base, body)
    assert merged.mB == pytest.approx(4.0)
    assert (merged.xB, merged.zB) == pytest.approx((1.0, -2.0))
    assert (merged.IBxx, merged.IByy, merged.IBzz, merged.IBxz) == pytest.approx(
        (6.1, 11.2, 8.3, 4.5))


def test_merge_battery_rack_keeps_total_mass_and_moment():
    p = steer_by_wire_table35()
    rack = battery_rack_table35()
    merged = merge_into_rear_frame(p, rack)
    assert merged.mB == pytest.approx(99.0)
    assert merged.mB * merged.xB == pytest.approx(95 * 0.4 + 4 * 0.4)
    assert merged.mB * merged.zB == pytest.approx(95 * -0.6 + 4 * -0.55)


@pytest.mark.parametrize("name", ["mR", "mB", "mH", "mF"])
def test_non_positive_mass(name):
    with pytest.raises(BikeoptInputError, match=f"{name} = 0.0; expected a mass > 0 kg"):
        replace(meijaard2007(), **{name: 0.0})


@pytest.mark.parametrize("name", ["rR", "rF", "w"])
def test_non_positive_length(name):
    with pytest.raises(BikeoptInputError, match=f"{name} = -0.1; expected a length > 0 m"):
        replace(meijaard2007(), **{name: -0.1})


def test_nan_is_named():
    with pytest.raises(BikeoptInputError, match="xH = nan; expected a finite real number"):
        replace(meijaard2007(), xH=float("nan"))


@pytest.mark.parametrize("lam", [math.pi / 2, -math.pi / 2, 2.0])
def test_steer_axis_tilt_range(lam):
    with pytest.raises(BikeoptInputError, match=r"lam = .*\(-pi/2, pi/2\)"):
        replace(meijaard2007(), lam=lam)


def test_tensor_not_positive_definite():
    with pytest.raises(BikeoptInputError, match="IBxx/IByy/IBzz/IBxz.*positive definite"):
        replace(meijaard2007(), IBxz=6.0)  # det of the xz block 9.2*2.8 - 36 < 0


def test_tensor_triangle_inequality():
    with pytest.raises(BikeoptInputError, match="IHxx/IHyy/IHzz/IHxz.*triangle inequality"):
        replace(meijaard2007(), IHyy=0.5)  # principal moments 0.060, 0.006, 0.5


def test_wheel_triangle_inequality():
    with pytest.raises(BikeoptInputError, match=r"IRyy = 0.5; expected at most 2 IRxx"):
        replace(meijaard2007(), IRyy=0.5)


def test_rigid_body_validation():
    with pytest.raises(BikeoptInputError, match="rigid body 'rider': mass = -1"):
        RigidBody(mass=-1, x=0, z=-1, Ixx=1, Iyy=1, Izz=1, Ixz=0, name="rider")


def test_error_is_a_value_error():
    assert issubclass(BikeoptInputError, ValueError)
    assert np.isfinite(meijaard2007().as_dict()["IFyy"])
