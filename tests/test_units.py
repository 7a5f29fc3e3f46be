"""Unit conversion as FMI 2.0 defines it (section 2.2.2): SI = factor * value + offset."""

import math

import pytest
from robocosim.orchestrator.common.errors import RobocosimError
from robocosim.orchestrator.core.units import EXPONENTS, Conversion, Unit, conversion, known_units


def unit(name, factor=1.0, offset=0.0, **exps):
    return Unit(name, tuple(exps.get(e, 0) for e in EXPONENTS), factor, offset)


RAD_S = unit("rad/s", rad=1, s=-1)
RPM_NO_RAD = unit("rpm", 2 * math.pi / 60, s=-1)


def test_units_that_differ_only_in_rad_convert_with_a_note():
    c = conversion("rad/s", RAD_S, "rpm", RPM_NO_RAD, "here")
    assert c.factor == pytest.approx(60 / (2 * math.pi), rel=1e-15) and c.offset == 0.0
    assert "differ only in the rad exponent" in c.note


def test_an_offset_unit_converts_both_ways():
    deg_c = known_units()["degC"]
    k = known_units()["K"]
    c = conversion("degC", deg_c, "K", k, "here")
    assert c.factor * 25.0 + c.offset == pytest.approx(298.15)
    back = c.inverse()
    assert back.factor * 298.15 + back.offset == pytest.approx(25.0)


def test_conversions_compose_in_order():
    milli = Conversion(1e-3)
    shift = Conversion(1.0, 5.0)
    both = milli.then(shift)  # (1e-3 v) + 5
    assert both.factor * 2000.0 + both.offset == pytest.approx(7.0)


def test_same_name_defined_differently_is_refused():
    with pytest.raises(RobocosimError, match=r"here: unit 'rpm' is defined differently on the "
                                             r"two sides \(s=-1 factor=.* against s=-1 rad=1 "
                                             r"factor=.*\)"):
        conversion("rpm", RPM_NO_RAD, "rpm", unit("rpm", 0.5, rad=1, s=-1), "here")


def test_same_name_with_one_side_undefined_passes():
    assert conversion("rpm", None, "rpm", RPM_NO_RAD, "here").identity


def test_different_dimensions_show_both_base_units():
    with pytest.raises(RobocosimError, match=r"here: unit 'rad/s' \(s=-1 rad=1\) cannot be "
                                             r"converted to 'A' \(A=1\): different dimensions"):
        conversion("rad/s", RAD_S, "A", unit("A", A=1), "here")


def test_an_undefined_unit_is_never_converted_by_one():
    with pytest.raises(RobocosimError, match="unit 'furlong/fortnight' has no definition"):
        conversion("furlong/fortnight", None, "m/s", unit("m/s", m=1, s=-1), "here")
    with pytest.raises(RobocosimError, match="one side has no unit while the other is "
                                             "in 'm/s'"):
        conversion(None, None, "m/s", unit("m/s", m=1, s=-1), "here")
