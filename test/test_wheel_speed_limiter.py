"""Wheel command limits: the maximum speed and acceleration, keeping the wheels' ratio."""

import math

from hypothesis import given, strategies as st
from navkf_ros.devices.wheel_speed_limiter import WheelSpeedLimiter
import pytest


def test_limiter_clamps_keeping_the_ratio():
    """A target over max speed is scaled as a pair, so the turn radius is kept."""
    limiter = WheelSpeedLimiter(10.0, 1e9)
    assert limiter.step(20.0, 10.0, 0.1) == pytest.approx((10.0, 5.0))
    assert limiter.step(-30.0, 15.0, 0.1) == pytest.approx((-10.0, 5.0))
    with pytest.raises(ValueError):
        limiter.step(math.nan, 0.0, 0.1)


def test_limiter_ramps_at_max_accel():
    """Each step changes the output by at most max_accel * dt, both wheels together."""
    limiter = WheelSpeedLimiter(10.0, 5.0)
    assert limiter.step(4.0, 2.0, 0.1) == pytest.approx((0.5, 0.25))
    for _ in range(7):
        limiter.step(4.0, 2.0, 0.1)
    assert limiter.output == pytest.approx((4.0, 2.0))
    limiter.reset()
    assert limiter.output == (0.0, 0.0)


@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50),
                          st.floats(0.0, 0.2)), min_size=1, max_size=30))
def test_limiter_never_exceeds_limits(steps):
    """Whatever the targets, speed and acceleration limits hold on every step."""
    limiter = WheelSpeedLimiter(8.0, 20.0)
    prev = limiter.output
    for left, right, dt in steps:
        out = limiter.step(left, right, dt)
        assert max(abs(out[0]), abs(out[1])) <= 8.0 + 1e-9
        assert max(abs(out[0] - prev[0]), abs(out[1] - prev[1])) <= 20.0 * dt + 1e-9
        prev = out


def test_bad_construction():
    """Impossible limits are refused."""
    with pytest.raises(ValueError, match='max_wheel_speed'):
        WheelSpeedLimiter(0.0, 1.0)
    with pytest.raises(ValueError, match='max_wheel_accel'):
        WheelSpeedLimiter(1.0, -1.0)
