"""The device model: configurations, limits, palm frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from palmopt.device import Device
from palmopt.errors import DeviceError


def test_palm_frames_follow_the_conventions():
    q = Device().configuration(30, 60)
    assert q.palm_direction("L") == pytest.approx([-math.cos(math.radians(30)), math.sin(math.radians(30))])
    assert q.palm_direction("R") == pytest.approx([math.cos(math.radians(60)), math.sin(math.radians(60))])
    for palm in ("L", "R"):
        assert q.palm_normal(palm) @ q.palm_direction(palm) == pytest.approx(0.0, abs=1e-15)
        assert q.palm_normal(palm)[1] > 0  # into the V, upwards
    assert q.opening_deg == pytest.approx(90.0)
    assert q.tilt_deg == pytest.approx(15.0)


@pytest.mark.parametrize("angles,message", [
    ((95, 45), r"phi_left 95 deg is outside the left palm's joint limits \[0, 90\] deg"),
    ((45, -1), r"phi_right -1 deg is outside the right palm's joint limits \[0, 90\] deg"),
    ((math.nan, 45), r"phi_left must be a finite number of degrees, got nan"),
    ((0, 0), r"the opening must be below 180 deg .* got 180 deg"),
])
def test_bad_configuration(angles, message):
    with pytest.raises(DeviceError, match=message):
        Device().configuration(*angles)


def test_opening_must_be_positive():
    wide = Device(left_limits_deg=(0, 120), right_limits_deg=(0, 120))
    with pytest.raises(DeviceError, match=r"opening 180 - phi_left - phi_right must be positive, got 0 deg"):
        wide.configuration(90, 90)
    with pytest.raises(DeviceError, match=r"must be positive, got -20 deg"):
        wide.configuration(100, 100)


@pytest.mark.parametrize("kwargs,message", [
    ({"palm_length": 0}, r"palm_length must be in \(0, 10.0\] m, got 0"),
    ({"palm_length": "long"}, r"palm_length must be a finite number of metres, got 'long'"),
    ({"left_limits_deg": (10, 5)}, r"left joint limits must satisfy 0 <= low < high < 180 deg, got \[10, 5\]"),
    ({"right_limits_deg": (0, 200)}, r"right joint limits must satisfy"),
    ({"right_limits_deg": 5}, r"right joint limits must be a pair"),
])
def test_bad_device(kwargs, message):
    with pytest.raises(DeviceError, match=message):
        Device(**kwargs)


def test_home_is_45_45():
    assert Device().home().as_deg() == pytest.approx((45.0, 45.0))
    assert np.isclose(Device().home().opening_deg, 90.0)


def test_accepts_is_configurations_test_on_whole_arrays():
    device = Device(left_limits_deg=(5.0, 80.0), right_limits_deg=(0.0, 120.0))
    rng = np.random.default_rng(5)
    left = np.concatenate([rng.uniform(-10, 130, 400), [5.0 - 1e-9, 5.0 - 2e-9, 80.0 + 1e-9, np.nan, np.inf]])
    right = np.concatenate([rng.uniform(-10, 130, 400), [40.0, 40.0, 40.0, 40.0, 40.0]])
    right[:20] = 180.0 - left[:20]                     # an opening of exactly 0
    expected = []
    for a, b in zip(left.tolist(), right.tolist()):
        try:
            device.configuration(a, b)
            expected.append(True)
        except DeviceError:
            expected.append(False)
    assert device.accepts(left, right).tolist() == expected
    assert 50 < sum(expected) < len(expected) - 50
