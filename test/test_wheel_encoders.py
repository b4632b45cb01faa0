"""Raw board counters to wheel angles and speeds: wrap, damaged readings, reconnects."""

import math

from hypothesis import given, strategies as st
from navkf_ros.devices.motor_board import ROSArduinoBridgeProtocol, wrap_counter
from navkf_ros.devices.wheel_encoders import (
    DiscontinuityKind, ImplausibleEncoderReading, WheelEncoderTracker)
import pytest

TPR = 1320
#: counts per radian of wheel
K = TPR / (2 * math.pi)


def test_tracker_angles_and_speeds():
    """Angles are counts * 2 pi / tpr; speed is count delta over arrival-time delta."""
    tracker = WheelEncoderTracker(ROSArduinoBridgeProtocol(TPR))
    assert tracker.update(1.0, 0, 0) is None           # no speed from one reading
    state = tracker.update(1.5, 660, -1320)
    assert state.left_rad == pytest.approx(math.pi)
    assert state.right_rad == pytest.approx(-2 * math.pi)
    assert state.left_rad_s == pytest.approx(2 * math.pi)
    assert state.right_rad_s == pytest.approx(-4 * math.pi)
    assert tracker.update(1.5, 700, 0) is None         # zero time delta: skipped


def test_tracker_across_32_bit_wrap():
    """A counter wrapping from 2**31 - 1 to -2**31 is a small forward step."""
    tracker = WheelEncoderTracker(ROSArduinoBridgeProtocol(TPR))
    tracker.update(0.0, 2**31 - 100, -2**31 + 100)
    state = tracker.update(0.1, -2**31 + 32, 2**31 - 32)
    assert state.left_rad_s == pytest.approx(132 * 2 * math.pi / TPR / 0.1)
    assert state.right_rad_s == pytest.approx(-132 * 2 * math.pi / TPR / 0.1)


@given(st.integers(min_value=-2**40, max_value=2**40),
       st.lists(st.integers(min_value=-2**30, max_value=2**30), min_size=1, max_size=30))
def test_tracker_recovers_the_true_count_across_any_wrap(start, steps):
    """Wrapped 32-bit samples give the true count's changes, however often they wrap."""
    tracker = WheelEncoderTracker(ROSArduinoBridgeProtocol(TPR))
    tracker.update(0.0, wrap_counter(start), 0)
    true = start
    for i, step in enumerate(steps, start=1):
        true += step
        state = tracker.update(float(i), wrap_counter(true), 0)
        assert round(state.left_rad * K) == true - start + wrap_counter(start)


def test_tracker_rejects_a_reading_no_wheel_can_produce():
    """A digit flipped into another digit: a jump beyond the speed limit is rejected."""
    tracker = WheelEncoderTracker(ROSArduinoBridgeProtocol(TPR), speed_limit_rad_s=30.0)
    tracker.update(0.00, 1000, 2000, sent_s=0.0)
    assert tracker.update(0.03, 1050, 2050, sent_s=0.029) is not None
    with pytest.raises(ImplausibleEncoderReading, match='rad/s'):
        tracker.update(0.06, 7100, 2100, sent_s=0.059)       # 1 -> 7 in the thousands
    assert tracker.stats.rejected == 1
    state = tracker.update(0.09, 1150, 2150, sent_s=0.089)
    assert state.left_rad * K == pytest.approx(1150)
    # speed over the time since the last good reading
    assert state.left_rad_s * K == pytest.approx(100 / 0.06)


def test_tracker_window_spans_request_to_reply():
    """A reply that sat in a buffer: the window runs from the older request on."""
    tracker = WheelEncoderTracker(ROSArduinoBridgeProtocol(TPR), speed_limit_rad_s=30.0)
    tracker.update(0.0, 0, 0, sent_s=0.0)
    # sampled right after 0.0, read at 0.1; the next sampled at 0.101, read at 0.103:
    # 0.1 s of wheel turning between readings that arrived 3 ms apart
    tracker.update(0.1, 10, 10, sent_s=0.0)
    state = tracker.update(0.103, 500, 500, sent_s=0.1)
    assert state is not None and tracker.stats.rejected == 0


def test_tracker_repairs_after_a_damaged_reading_that_passed():
    """A damaged reading small enough to pass does not shift the angles."""
    tracker = WheelEncoderTracker(ROSArduinoBridgeProtocol(TPR), speed_limit_rad_s=30.0)
    tracker.update(0.0, 1000, 1000, sent_s=0.0)
    tracker.update(0.1, 1100, 1100, sent_s=0.1)
    tracker.update(0.2, 700, 1200, sent_s=0.2)     # 1300 -> 700 passed the check
    state = tracker.update(0.23, 1330, 1230, sent_s=0.23)
    assert tracker.stats.repaired == 1 and tracker.stats.rejected == 0
    assert (state.left_rad * K, state.right_rad * K) == pytest.approx((1330, 1230))
    assert state.left_rad_s * K == pytest.approx(230 / 0.13)


def test_tracker_rejects_an_overshoot_after_a_good_reading():
    """A reading past the last one, within reach of the one before: it is the damaged one."""
    tracker = WheelEncoderTracker(ROSArduinoBridgeProtocol(TPR), speed_limit_rad_s=30.0)
    tracker.update(0.0, 1000, 1000, sent_s=0.0)
    tracker.update(0.034, 950, 950, sent_s=0.03)
    tracker.update(0.074, 900, 900, sent_s=0.07)
    # 300 counts from 900 in 0.03 s is too fast, 350 from 950 in 0.07 s is not: but the
    # wheels passed 900 on their way, so 600 overshot (a damaged digit), 900 was right
    with pytest.raises(ImplausibleEncoderReading):
        tracker.update(0.1, 600, 880, sent_s=0.096)
    assert tracker.stats.repaired == 0
    state = tracker.update(0.134, 860, 860, sent_s=0.13)
    assert (state.left_rad * K, state.right_rad * K) == pytest.approx((860, 860))


def test_tracker_relatches_after_a_real_jump():
    """Three agreeing readings far from the last good one: the counts did jump."""
    tracker = WheelEncoderTracker(ROSArduinoBridgeProtocol(TPR), speed_limit_rad_s=30.0)
    tracker.update(0.0, 50000, 60000)
    tracker.update(0.03, 50010, 60010)
    for t in (0.06, 0.09):
        with pytest.raises(ImplausibleEncoderReading):
            tracker.update(t, 5, 5, sent_s=t)
    assert tracker.update(0.12, 6, 6, sent_s=0.12) is None
    jump = tracker.take_discontinuity()
    assert jump.kind == DiscontinuityKind.JUMP and jump.counts == (6 - 50010, 6 - 60010)
    state = tracker.update(0.15, 16, 26, sent_s=0.15)
    assert (state.left_rad * K, state.right_rad * K) == pytest.approx((50020, 60030))
    assert tracker.take_discontinuity() is None


CONTINUED, RESET, JUMP = DiscontinuityKind


@pytest.mark.parametrize('last, new, kind, angle', [
    ((5000, 6000), (5400, 5600), CONTINUED, (5400, 5600)),   # turned during the break
    ((5000, 6000), (3, -2), RESET, (5003, 5998)),            # an Arduino reset on open
    ((300, 200), (310, 190), CONTINUED, (310, 190)),         # near zero, but continuing
    ((300, 200), (1, 0), RESET, (301, 200)),
    ((5000, 6000), (90000, 6000), JUMP, (5000, 6000)),       # neither: start afresh
])
def test_tracker_joins_a_reconnect(last, new, kind, angle):
    """After a reconnect the counts go on if they can, else the board was reset."""
    tracker = WheelEncoderTracker(ROSArduinoBridgeProtocol(TPR), speed_limit_rad_s=30.0)
    tracker.update(0.0, last[0] - 10, last[1] - 10)
    tracker.update(0.03, *last)
    tracker.reconnected(1.5)                     # the board answered again
    state = tracker.update(1.55, *new, sent_s=1.545)
    note = tracker.take_discontinuity()
    assert note.kind == kind and note.gap_s == pytest.approx(1.52)
    assert (state is None) == (kind != DiscontinuityKind.CONTINUED)
    if state is None:
        state = tracker.update(1.6, new[0] + 1, new[1] + 1)
        angle = (angle[0] + 1, angle[1] + 1)
    assert (state.left_rad * K, state.right_rad * K) == pytest.approx(angle)
