"""ROSArduinoBridge codec: command bytes, strict reply parsing, conversions, counter wrap."""

import math

from hypothesis import given, strategies as st
from navkf_ros.devices.motor_board import (
    check_pid_gains, CommandOutOfRange, executable_counts, InvalidCommandReply,
    MalformedReply, MotorBoardError, MotorBoardProtocol, ReplyFramer,
    ROSArduinoBridgeProtocol, round_half_away, wrap_counter)
import pytest

INT32 = st.integers(min_value=-2**31, max_value=2**31 - 1)


@pytest.fixture
def proto():
    """Codec of a 1320 count/rev wheel under a 30 Hz PID (the firmware default)."""
    return ROSArduinoBridgeProtocol(ticks_per_rev=1320, pid_rate_hz=30.0)


def test_is_a_protocol(proto):
    """The node only needs the abstract interface; the codec implements all of it."""
    assert isinstance(proto, MotorBoardProtocol)


def test_command_bytes(proto):
    """Commands are one letter, single-space separated arguments, CR terminated."""
    assert proto.encode_read_encoders() == b'e\r'
    assert proto.encode_reset_encoders() == b'r\r'
    assert proto.encode_ping() == b'b\r'
    assert proto.encode_stop() == b'm 0 0\r'
    assert proto.encode_motor_counts(12, -7) == b'm 12 -7\r'
    assert proto.encode_pid_gains(20, 12, 0, 50) == b'u 20:12:0:50\r'


def test_wheel_speed_to_m_arguments(proto):
    """The m argument is round(w / 2pi * ticks_per_rev * frame), frame = 1000 // PID_RATE ms."""
    # 2 pi rad/s = 1 rev/s = 1320 counts/s = 43.56 counts per 33 ms frame (PID_RATE 30)
    assert proto.frame_s == pytest.approx(0.033)
    assert proto.encode_wheel_speeds(2 * math.pi, -math.pi) == b'm 44 -22\r'
    assert proto.exact_counts_per_frame(2 * math.pi) == pytest.approx(43.56)
    assert proto.wheel_speed_to_counts_per_frame(10.0) == round(10 * 1320 / (2 * math.pi) * 0.033)
    assert proto.counts_per_frame_to_wheel_speed(33) == pytest.approx(1000 * 2 * math.pi / 1320)
    other = ROSArduinoBridgeProtocol(ticks_per_rev=4000, pid_rate_hz=50.0)   # 20 ms frames
    assert other.encode_wheel_speeds(math.pi, 0.5 * math.pi) == b'm 40 20\r'
    # PID_RATE 7: 1000 // 7 = 142 ms
    assert ROSArduinoBridgeProtocol(1000, 7.0).frame_s == pytest.approx(0.142)


@pytest.mark.parametrize('exact, expected', [
    (0.0, 0), (0.4, 0), (1.49, 0), (1.5, 3), (2.2, 3), (2.6, 3), (3.4, 3), (3.6, 4),
    (-1.49, 0), (-1.5, -3), (-2.9, -3), (-7.4, -7)])
def test_targets_below_the_board_minimum_are_raised_or_zeroed(exact, expected):
    """min_counts 3: at least half of it is raised to it, less is 0; the sign is kept."""
    assert executable_counts(exact, 3) == expected
    assert executable_counts(exact, 0) == round_half_away(exact)


def test_the_codec_applies_the_board_minimum():
    """Speeds the board could not start become 0 or the minimum, in m and in the quantiser."""
    proto = ROSArduinoBridgeProtocol(1320, 30.0, min_counts=3)
    one_count = proto.counts_per_frame_to_wheel_speed(1.0)
    assert proto.encode_wheel_speeds(2.0 * one_count, -1.0 * one_count) == b'm 3 0\r'
    assert proto.quantize_wheel_speeds(2.0 * one_count, -1.6 * one_count) == (
        pytest.approx(3 * one_count), pytest.approx(-3 * one_count))
    with pytest.raises(ValueError, match='min_counts'):
        ROSArduinoBridgeProtocol(1320, 30.0, min_counts=-1)


def test_pid_gains_are_checked():
    """Four ints in the firmware's int range, Ko positive (it divides)."""
    assert check_pid_gains([20, 12, 0, 50]) == (20, 12, 0, 50)
    for bad in ([20, 12, 0], [20, 12, 0, 0], [20.0, 12, 0, 50], [40000, 0, 0, 1],
                [True, 0, 0, 1], [20, 12, 0, -50]):
        with pytest.raises(ValueError):
            check_pid_gains(bad)


def test_rounding_is_symmetric():
    """Halves round away from zero, so forward and backward commands mirror each other."""
    assert [round_half_away(x) for x in (0.5, 1.5, 2.5, -0.5, -2.5, 0.49)] == \
        [1, 2, 3, -1, -3, 0]


@given(st.floats(min_value=-50.0, max_value=50.0))
def test_quantized_speed_is_within_half_a_count(w):
    """The speed the board holds is the target quantised to whole counts per frame."""
    proto = ROSArduinoBridgeProtocol(ticks_per_rev=1320, pid_rate_hz=30.0)
    q_left, q_right = proto.quantize_wheel_speeds(w, -w)
    count_rad_s = proto.counts_per_frame_to_wheel_speed(1)
    assert abs(q_left - w) <= 0.5 * count_rad_s + 1e-12
    assert q_right == -q_left


def test_out_of_range_commands(proto):
    """Non-finite speeds and arguments beyond the firmware's 16-bit int are refused."""
    for bad in (math.nan, math.inf):
        with pytest.raises(CommandOutOfRange):
            proto.encode_wheel_speeds(bad, 0.0)
    with pytest.raises(CommandOutOfRange):
        proto.encode_motor_counts(40000, 0)
    with pytest.raises(TypeError):
        proto.encode_motor_counts(1.5, 0)
    assert proto.max_wheel_speed_rad_s() == pytest.approx(32767 / 0.033 * 2 * math.pi / 1320)


def test_bad_configuration():
    """A codec with impossible conversion constants is refused, naming the value."""
    with pytest.raises(ValueError, match='ticks_per_rev'):
        ROSArduinoBridgeProtocol(ticks_per_rev=0)
    for bad in (-3.0, math.nan, math.inf, True, '1320'):
        with pytest.raises(ValueError, match='ticks_per_rev'):
            ROSArduinoBridgeProtocol(ticks_per_rev=bad)
    with pytest.raises(ValueError, match='pid_rate'):
        ROSArduinoBridgeProtocol(ticks_per_rev=100, pid_rate_hz=0.0)


def test_counts_to_angle(proto):
    """Counts -> angle = counts * 2 pi / ticks_per_rev."""
    assert proto.counts_to_angle_rad(1320) == pytest.approx(2 * math.pi)
    assert proto.counts_to_angle_rad(-330) == pytest.approx(-0.5 * math.pi)


def test_fractional_ticks_per_rev():
    """253.3 counts a turn (a gear ratio that is not whole): exact angles and commands."""
    proto = ROSArduinoBridgeProtocol(ticks_per_rev=253.3, pid_rate_hz=30.0)
    assert proto.counts_to_angle_rad(2533) == pytest.approx(20 * math.pi)
    # One turn per second: 253.3 counts/s x 33 ms = 8.36 counts per frame, rounded.
    assert proto.command_counts(2 * math.pi, -2 * math.pi) == (8, -8)


def test_parse_replies(proto):
    """Well-formed replies parse to their values."""
    assert proto.parse_encoders(b'123 -45\r\n') == (123, -45)
    assert proto.parse_encoders(b'2147483647 -2147483648\r\n') == (2**31 - 1, -2**31)
    assert proto.parse_ack(b'OK\r\n') is None
    assert proto.parse_ping(b'57600\r\n') == 57600


def test_invalid_command_reply(proto):
    """The firmware's refusal is its own error type, whatever we expected."""
    for parse in (proto.parse_encoders, proto.parse_ack, proto.parse_ping):
        with pytest.raises(InvalidCommandReply):
            parse(b'Invalid Command\r\n')


@pytest.mark.parametrize('frame', [
    b'123 45',            # no terminator (partial line)
    b'123 45\n',          # LF only
    b'123\r\n',           # one field
    b'1 2 3\r\n',         # three fields
    b'1  2\r\n',          # double space
    b' 1 2\r\n',          # leading space
    b'1 2x\r\n',          # not an integer
    b'1 +2\r\n',          # sign the firmware never prints
    b'2147483648 0\r\n',  # beyond 32 bit
    b'OK\r\n',            # the wrong reply
    b'\xff\xfe\r\n',      # garbage
    b'1 2\r\r\n',         # stray CR
])
def test_malformed_encoder_replies(proto, frame):
    """Anything but exactly two signed 32-bit integers is malformed."""
    with pytest.raises(MalformedReply):
        proto.parse_encoders(frame)


@pytest.mark.parametrize('frame', [b'OK', b'ok\r\n', b'OK \r\n', b'1 2\r\n', b'\r\n'])
def test_malformed_ack(proto, frame):
    """An acknowledgement is exactly OK CR LF."""
    with pytest.raises(MalformedReply):
        proto.parse_ack(frame)


@pytest.mark.parametrize('frame', [b'0\r\n', b'-9600\r\n', b'57600 1\r\n', b'fast\r\n'])
def test_malformed_ping(proto, frame):
    """A baud reply is one positive integer."""
    with pytest.raises(MalformedReply):
        proto.parse_ping(frame)


def test_errors_share_a_base():
    """Callers can catch every codec error with one except clause."""
    assert issubclass(InvalidCommandReply, MotorBoardError)
    assert issubclass(MalformedReply, MotorBoardError)
    assert issubclass(CommandOutOfRange, MotorBoardError)


@given(INT32, INT32)
def test_encoder_reply_round_trip(left, right):
    """Every pair of 32-bit counts the firmware can print parses back exactly."""
    proto = ROSArduinoBridgeProtocol(ticks_per_rev=1320)
    assert proto.parse_encoders(b'%d %d\r\n' % (left, right)) == (left, right)


@given(st.binary(max_size=40))
def test_parsers_never_raise_anything_else(data):
    """Arbitrary bytes give a value or a MotorBoardError, never another exception."""
    proto = ROSArduinoBridgeProtocol(ticks_per_rev=1320)
    for parse in (proto.parse_encoders, proto.parse_ack, proto.parse_ping):
        try:
            parse(data)
        except MotorBoardError:
            pass


@given(st.lists(st.tuples(INT32, INT32), min_size=1, max_size=8),
       st.lists(st.integers(min_value=1, max_value=7), min_size=1, max_size=30))
def test_framer_any_chunking(pairs, cuts):
    """Replies split at arbitrary points come out whole and in order."""
    stream = b''.join(b'%d %d\r\n' % p for p in pairs)
    for framer in (ReplyFramer(), ROSArduinoBridgeProtocol(1320).new_framer()):
        check_chunking(framer, stream, cuts, pairs)


def check_chunking(framer, stream, cuts, pairs):
    """Feed ``stream`` cut by ``cuts``; the frames must parse back to ``pairs``."""
    frames, pos, i = [], 0, 0
    while pos < len(stream):
        step = cuts[i % len(cuts)]
        frames += framer.feed(stream[pos:pos + step])
        pos += step
        i += 1
    proto = ROSArduinoBridgeProtocol(ticks_per_rev=1320)
    assert [proto.parse_encoders(f) for f in frames] == pairs
    assert framer.pending == 0


def test_framer_bare_cr_ends_a_damaged_line():
    r"""A ``\r`` followed by anything but ``\n`` ends the line: its ``\n`` was damaged."""
    proto = ROSArduinoBridgeProtocol(ticks_per_rev=1320)
    framer = proto.new_framer()
    assert framer.feed(b'12 34\r\x9d') == [b'12 34\r']
    with pytest.raises(MalformedReply):
        proto.parse_encoders(b'12 34\r')
    assert framer.pending == 1
    assert framer.feed(b'56 78\r\n') == [b'\x9d56 78\r\n']
    # a \r at the end of what arrived so far waits for the next byte
    assert framer.feed(b'OK\r') == []
    assert framer.feed(b'\n') == [b'OK\r\n']
    assert framer.feed(b'1\r2 3\r\n') == [b'1\r', b'2 3\r\n']
    # the plain framer splits only at \n
    assert ReplyFramer().feed(b'12 34\r\x9d\n') == [b'12 34\r\x9d\n']


def test_framer_bounds_garbage_without_newline():
    """Endless bytes without a line end are cut into bounded, rejected frames."""
    framer = ReplyFramer(max_line=16)
    frames = framer.feed(b'x' * 40)
    assert [len(f) for f in frames] == [16, 16]
    assert framer.pending == 8
    assert framer.clear() == 8
    assert framer.feed(b'OK\r\n') == [b'OK\r\n']


def test_wrap_counter():
    """Unbounded counts wrap as a C long does."""
    assert wrap_counter(2**31) == -2**31
    assert wrap_counter(-2**31 - 1) == 2**31 - 1
    assert wrap_counter(12345) == 12345
