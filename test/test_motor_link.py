"""The bridge's pure board logic against the emulator: transactions, wheel state, limits."""

import math

from hypothesis import given, strategies as st
from navkf_ros.core.simulator import (
    MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator)
from navkf_ros.devices.motor_board import (
    InvalidCommandReply, MalformedReply, ROSArduinoBridgeProtocol)
from navkf_ros.devices.motor_board_emulator import MotorBoardEmulator
from navkf_ros.devices.motor_link import (
    MotorBoardLink, READ_ENCODERS, WheelEncoderTracker, WheelSpeedLimiter)
import pytest

TPR = 1320
PID_HZ = 30.0
DT = 0.002


class Bench:
    """A link wired to an emulated board, stepped on one simulated clock."""

    def __init__(self, latency_s=0.0, startup_delay_s=0.1, reply_timeout_s=0.05):
        self.proto = ROSArduinoBridgeProtocol(TPR, PID_HZ)
        plant = RobotSimulator(RobotGeometry(ticks_per_rev=TPR), MotorModel(),
                               OdometryErrorModel.ideal(), seed=2)
        self.board = MotorBoardEmulator(plant, TPR, PID_HZ, reply_latency_s=latency_s)
        self.link = MotorBoardLink(self.proto, reply_timeout_s, startup_delay_s)
        self.t = 0.0
        self.events = []
        self.sent = []
        self.link.on_port_opened(self.t)

    def run(self, duration_s):
        """Step everything for duration_s; collect events and sent bytes."""
        received = b''
        for _ in range(int(round(duration_s / DT))):
            self.t += DT
            self.board.plant.advance(DT)
            out, events = self.link.step(self.t, received)
            self.events += events
            if out:
                self.sent.append(out)
                self.board.feed(out, self.t)
            received = self.board.tick(self.t)

    def kinds(self, kind):
        """Events of one kind."""
        return [e for e in self.events if e.kind == kind]


def test_handshake_waits_for_startup_delay():
    """Nothing is sent before startup_delay; then b until answered, then ready."""
    bench = Bench(startup_delay_s=0.2)
    bench.run(0.19)
    assert bench.sent == []
    bench.run(0.05)
    assert bench.sent == [b'b\r']
    assert bench.link.ready
    (ready,) = bench.kinds('ready')
    assert ready.value == 57600


def test_handshake_retries_a_silent_board():
    """A board that does not answer yet is pinged again every reply timeout."""
    bench = Bench(startup_delay_s=0.0, reply_timeout_s=0.05)
    bench.board.no_reply = True
    bench.run(0.26)
    assert not bench.link.ready
    assert len(bench.kinds('timeout')) >= 4
    bench.board.no_reply = False
    bench.run(0.1)
    assert bench.link.ready


def test_one_request_in_flight_and_encoders():
    """Motor command and encoder read go out one after the other, never overlapping."""
    bench = Bench(latency_s=0.01)
    bench.run(0.15)
    assert bench.link.ready
    bench.link.command_speeds(2 * math.pi, -math.pi)
    assert bench.link.request_encoders()
    assert not bench.link.request_encoders()    # already queued
    bench.run(0.1)
    assert bench.sent[-2:] == [b'm 44 -22\r', b'e\r']
    (enc,) = bench.kinds('encoders')
    assert enc.value == (0, 0)
    assert enc.rtt_s == pytest.approx(0.01, abs=2 * DT)
    assert bench.link.stats.requests == bench.link.stats.replies == 3
    assert bench.board.target_counts_per_frame == (44, -22)


def test_coalescing_and_stop_priority():
    """The newest motor command replaces a queued one; a stop jumps the queue."""
    bench = Bench()
    bench.run(0.15)
    bench.link.request_encoders()
    bench.link.command_speeds(1.0, 1.0)
    bench.link.command_speeds(2.0, 2.0)
    bench.link.command_stop()
    bench.run(0.05)
    assert bench.sent[1:] == [b'm 0 0\r', b'e\r']


def test_timeout_then_recovery():
    """An unanswered request times out, is counted, and the next one goes out."""
    bench = Bench(reply_timeout_s=0.05)
    bench.run(0.15)
    bench.board.no_reply = True
    bench.link.request_encoders()
    bench.run(0.1)
    assert [e.request for e in bench.kinds('timeout')] == [READ_ENCODERS]
    assert bench.link.stats.consecutive_failures == 1
    bench.board.no_reply = False
    bench.link.request_encoders()
    bench.run(0.05)
    assert len(bench.kinds('encoders')) == 1
    assert bench.link.stats.consecutive_failures == 0
    assert bench.link.stats.timeouts == 1


def test_garbage_and_invalid_command_are_counted():
    """A garbage reply is a MalformedReply error event; the link carries on."""
    bench = Bench()
    bench.run(0.15)
    bench.board.inject_garbage(1)
    bench.link.request_encoders()
    bench.run(0.05)
    (err,) = bench.kinds('error')
    assert isinstance(err.error, MalformedReply) and err.request == READ_ENCODERS
    assert bench.link.stats.malformed_replies == 1
    bench.link.request_encoders()
    bench.run(0.05)
    assert len(bench.kinds('encoders')) == 1


def test_invalid_command_reply_event():
    """The board refusing a command surfaces as InvalidCommandReply."""
    proto = ROSArduinoBridgeProtocol(TPR, PID_HZ)
    link = MotorBoardLink(proto, 0.1, 0.0)
    link.on_port_opened(0.0)
    assert link.step(0.0) == (b'b\r', [])
    link.step(0.01, b'57600\r\n')
    link.request_encoders()
    out, _ = link.step(0.01)
    assert out == b'e\r'
    _, events = link.step(0.02, b'Invalid Command\r\n')
    assert isinstance(events[0].error, InvalidCommandReply)
    assert link.stats.invalid_command_replies == 1


def test_late_reply_and_stray_bytes():
    """A reply after its timeout is an unexpected reply; a partial one is dropped."""
    proto = ROSArduinoBridgeProtocol(TPR, PID_HZ)
    link = MotorBoardLink(proto, 0.05, 0.0)
    link.on_port_opened(0.0)
    link.step(0.0)
    link.step(0.01, b'57600\r\n')
    link.request_encoders()
    link.step(0.02)
    _, events = link.step(0.1, b'1 2')           # too late and partial
    assert events[0].kind == 'timeout'
    link.request_encoders()
    out, _ = link.step(0.11)                   # the partial line is dropped here
    assert out == b'e\r' and link.stats.stray_bytes == 3
    _, events = link.step(0.12, b'5 6\r\n')
    assert events[0].value == (5, 6)
    _, events = link.step(0.13, b'7 8\r\n')    # nobody asked
    assert events[0].kind == 'error' and link.stats.unexpected_replies == 1


def test_closed_link_sends_nothing():
    """Before on_port_opened or after on_port_closed, step is a no-op."""
    link = MotorBoardLink(ROSArduinoBridgeProtocol(TPR), 0.1, 0.0)
    assert link.step(1.0) == (b'', [])
    link.on_port_opened(1.0)
    link.on_port_closed()
    link.request_encoders()
    assert link.step(2.0) == (b'', [])
    assert not link.is_open and not link.ready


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


def test_tracker_rebase_keeps_angles_continuous():
    """After a reconnect (board counts reset) the angle continues from the last one."""
    tracker = WheelEncoderTracker(ROSArduinoBridgeProtocol(TPR))
    tracker.update(0.0, 1000, 2000)
    last = tracker.update(0.1, 1320, 2640)
    tracker.rebase()
    assert tracker.update(5.0, 0, 0) is None
    state = tracker.update(5.1, 132, -132)
    assert state.left_rad == pytest.approx(last.left_rad + 0.2 * math.pi)
    assert state.right_rad == pytest.approx(last.right_rad - 0.2 * math.pi)
    assert state.left_rad_s == pytest.approx(2 * math.pi)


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
    """Impossible limits and timings are refused."""
    with pytest.raises(ValueError, match='max_wheel_speed'):
        WheelSpeedLimiter(0.0, 1.0)
    with pytest.raises(ValueError, match='max_wheel_accel'):
        WheelSpeedLimiter(1.0, -1.0)
    with pytest.raises(ValueError, match='reply_timeout'):
        MotorBoardLink(ROSArduinoBridgeProtocol(TPR), 0.0)
