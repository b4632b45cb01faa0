"""The wheelbase spin test (navkf_ros.core.calibration): the formula and its refusals."""

import math

from navkf_ros.core.calibration import spin_test_wheel_separation
import pytest

TEN_TURNS = 10 * 2.0 * math.pi


def test_an_odometry_that_over_reads_a_turn_gets_a_wider_wheelbase():
    """The odometry said 3600 deg, the floor mark 3564 deg: the wheelbase grows by 1 %."""
    measured = TEN_TURNS / 1.01
    assert spin_test_wheel_separation(0.16, TEN_TURNS, measured) == pytest.approx(0.1616)
    # Turning the other way gives the same answer; an exact odometry keeps its wheelbase.
    assert spin_test_wheel_separation(0.16, -TEN_TURNS, -measured) == pytest.approx(0.1616)
    assert spin_test_wheel_separation(0.16, TEN_TURNS, TEN_TURNS) == 0.16


def test_the_corrected_wheelbase_makes_the_odometry_read_the_true_turn():
    """Recomputing the test's turn with the result gives the measured angle."""
    wheel_travel_diff_m = 0.16 * TEN_TURNS          # (d_R - d_L) the odometry saw
    measured = TEN_TURNS * 0.9937
    b = spin_test_wheel_separation(0.16, TEN_TURNS, measured)
    assert wheel_travel_diff_m / b == pytest.approx(measured, rel=1e-12)


@pytest.mark.parametrize('args, fragment', [
    ((0.16, math.nan, TEN_TURNS), 'odometry_turn_rad must be finite'),
    ((0.16, TEN_TURNS, math.inf), 'measured_turn_rad must be finite'),
    ((0.0, TEN_TURNS, TEN_TURNS), 'wheel_separation_m must be > 0'),
    ((0.16, 3.0, 3.0), 'at least one full turn'),
    ((0.16, TEN_TURNS, TEN_TURNS * 0.7), 'more than 20 %'),
    ((0.16, TEN_TURNS, -TEN_TURNS), 'more than 20 %'),
    ((0.16, TEN_TURNS, 0.0), 'more than 20 %'),
])
def test_bad_inputs_are_refused_with_a_reason(args, fragment):
    """A non-finite value, under a turn, or a miscounted turn is an error, not a result."""
    with pytest.raises(ValueError, match=fragment):
        spin_test_wheel_separation(*args)
