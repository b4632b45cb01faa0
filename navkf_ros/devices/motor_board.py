r"""
Motor board serial codecs: the protocol interface and the ROSArduinoBridge codec.

Pure code on bytes: no serial I/O, no rclpy. The node talks to a board only through
:class:`MotorBoardProtocol`, so a second board protocol (RoboClaw packet serial, ODrive
ASCII, ...) is one more subclass and no change to the node.

The default protocol is the one of the ROSArduinoBridge firmware
(``doc/protocols/motor_board.md``): ASCII commands terminated by ``\r``, one reply
line per command terminated by ``\r\n``, speed targets in encoder counts per PID frame,
32-bit signed cumulative encoder counters.
"""

from __future__ import annotations

import abc
import math
import re
from typing import List, Optional, Tuple

from navkf_ros.core.kinematics import (
    checked_ticks_per_rev, counts_per_pid_frame_to_wheel_speed, pid_frame_s, ticks_to_angle,
    wheel_speed_to_counts_per_pid_frame)

#: the ROSArduinoBridge firmware's default PID gains Kp, Kd, Ki, Ko (``diff_controller.h``)
FIRMWARE_PID_GAINS: Tuple[int, int, int, int] = (20, 12, 0, 50)
#: the smallest target [counts/frame] the firmware's PID starts a wheel with from rest,
#: with the default gains: Kp * 3 / Ko = 60 / 50 = 1, while 2 gives 40 / 50 = 0
FIRMWARE_MIN_COUNTS = 3


class MotorBoardError(Exception):
    """Base class of every error a motor board codec raises."""


class InvalidCommandReply(MotorBoardError):
    """The board answered ``Invalid Command``: it did not understand what we sent."""


class MalformedReply(MotorBoardError):
    """A reply that is partial, has the wrong number of fields or unparsable fields."""


class CommandOutOfRange(MotorBoardError, ValueError):
    """A command argument the board cannot represent (e.g. beyond the firmware's int)."""


def round_half_away(value: float) -> int:
    """
    Round to the nearest integer, halves away from zero (C ``lround``).

    Python's :func:`round` rounds halves to even, which would make ``+0.5`` and ``-0.5``
    counts per frame both 0 but ``1.5`` and ``2.5`` both 2; the symmetric rule keeps
    forward and backward commands mirror images of each other.
    """
    if not math.isfinite(value):
        raise CommandOutOfRange(f'cannot round a non-finite value {value!r}')
    return int(math.copysign(math.floor(abs(value) + 0.5), value))


def executable_counts(counts_per_frame: float, min_counts: int) -> int:
    """
    Round a wheel target [counts per frame] to one the board can execute.

    The firmware's integer PID does not start a wheel from rest below ``min_counts``
    counts per frame (with Kp 20, Ko 50: ``20 * 2 / 50 = 0``). The rule: a target whose
    magnitude is at least ``min_counts / 2`` is rounded and raised to at least
    ``min_counts``; a smaller one becomes 0 (that wheel is held still). The sign is kept.
    ``min_counts`` 0 or 1 is plain rounding (halves away from zero).
    """
    if isinstance(min_counts, bool) or not isinstance(min_counts, int) or min_counts < 0:
        raise ValueError(f'min_counts must be an integer >= 0, got {min_counts!r}')
    rounded = round_half_away(counts_per_frame)
    if min_counts <= 1 or abs(rounded) >= min_counts:
        return rounded
    if abs(counts_per_frame) < min_counts / 2.0:
        return 0
    return int(math.copysign(min_counts, counts_per_frame))


def check_pid_gains(gains) -> Tuple[int, int, int, int]:
    """Return ``gains`` as four ints Kp, Kd, Ki, Ko in the firmware's int range (Ko > 0)."""
    values = tuple(gains)
    if len(values) != 4 or not all(isinstance(g, int) and not isinstance(g, bool)
                                   for g in values):
        raise ValueError(f'PID gains must be four integers Kp, Kd, Ki, Ko, got {gains!r}')
    if not all(_ARG_MIN <= g <= _ARG_MAX for g in values):
        raise ValueError(f'PID gains must be in [{_ARG_MIN}, {_ARG_MAX}], got {gains!r}')
    if values[3] <= 0:
        raise ValueError(f'PID gain Ko must be positive (the PID divides by it), got {gains!r}')
    return values  # type: ignore[return-value]


def pid_gains_problem(gains) -> Optional[str]:
    """Return what is wrong with a PID gains parameter, or None (a ParamSpec check)."""
    try:
        check_pid_gains(gains)
    except ValueError as exc:
        return str(exc)
    return None


def wrap_counter(count: int, bits: int = 32) -> int:
    """Wrap an unbounded count into a signed ``bits``-wide counter, as the board does."""
    half = 1 << (bits - 1)
    return (count + half) % (1 << bits) - half


class ReplyFramer:
    r"""
    Cut a byte stream into reply frames, one per line.

    A frame is everything up to and including ``\n``. Bytes beyond ``max_line`` without
    a newline are cut off and emitted as a frame of their own (which the parsers reject as
    malformed), so garbage without line ends can never grow the buffer without bound.

    With ``cr_ends_line`` (for ``\r\n`` protocols), a ``\r`` followed by anything but
    ``\n`` also ends a frame: the line terminator's ``\n`` was damaged on the wire. The
    frame, which the parsers reject, comes out at once instead of the line running into
    the next reply, and the request it answers fails now instead of at its timeout.
    """

    def __init__(self, max_line: int = 64, cr_ends_line: bool = False) -> None:
        if max_line < 4:
            raise ValueError(f'max_line must be >= 4, got {max_line!r}')
        self._max_line = max_line
        self._cr_ends_line = cr_ends_line
        self._buf = bytearray()

    def _line_end(self) -> int:
        """Return the index of the byte that ends the first frame, or -1."""
        end = self._buf.find(b'\n')
        if self._cr_ends_line:
            limit = len(self._buf) - 1 if end < 0 else end
            cr = self._buf.find(b'\r', 0, limit)
            while cr >= 0:
                if self._buf[cr + 1] != 0x0A:
                    return cr
                cr = self._buf.find(b'\r', cr + 1, limit)
        return end

    def feed(self, data: bytes) -> List[bytes]:
        """Add received bytes, return the complete frames found so far, in order."""
        self._buf.extend(data)
        frames: List[bytes] = []
        while True:
            end = self._line_end()
            if end < 0:
                if len(self._buf) > self._max_line:
                    frames.append(bytes(self._buf[:self._max_line]))
                    del self._buf[:self._max_line]
                    continue
                return frames
            if end + 1 > self._max_line:
                frames.append(bytes(self._buf[:self._max_line]))
                del self._buf[:self._max_line]
                continue
            frames.append(bytes(self._buf[:end + 1]))
            del self._buf[:end + 1]

    def clear(self) -> int:
        """Drop a partial frame; return how many bytes were dropped."""
        n = len(self._buf)
        self._buf.clear()
        return n

    @property
    def pending(self) -> int:
        """Return the number of buffered bytes of an incomplete frame."""
        return len(self._buf)


class MotorBoardProtocol(abc.ABC):
    """
    What the motor bridge needs from a board protocol.

    Commands are built from SI values (wheel speed in rad/s); replies come back as raw
    board values (encoder counts in the board's own counter width) and are converted to
    wheel angles with :meth:`counts_to_angle_rad`. Every ``parse_*`` method takes one
    frame from :meth:`new_framer` and raises :class:`InvalidCommandReply` or
    :class:`MalformedReply` on anything it does not accept.
    """

    #: width of the board's encoder counters (they wrap as signed integers of this width)
    counter_bits: int = 32

    @abc.abstractmethod
    def new_framer(self) -> ReplyFramer:
        """Return a fresh framer for this protocol's replies."""

    @abc.abstractmethod
    def encode_ping(self) -> bytes:
        """Encode a cheap request the board always answers (to check it is there)."""

    @abc.abstractmethod
    def parse_ping(self, frame: bytes) -> int:
        """Parse the answer to :meth:`encode_ping`; returns what the board reported."""

    @abc.abstractmethod
    def encode_read_encoders(self) -> bytes:
        """Request both cumulative encoder counts."""

    @abc.abstractmethod
    def parse_encoders(self, frame: bytes) -> Tuple[int, int]:
        """Parse the encoder reply: (left, right) raw counts."""

    @abc.abstractmethod
    def encode_wheel_speeds(self, left_rad_s: float, right_rad_s: float) -> bytes:
        """Closed-loop wheel speed targets [rad/s], left and right."""

    @abc.abstractmethod
    def quantize_wheel_speeds(
            self, left_rad_s: float, right_rad_s: float) -> Tuple[float, float]:
        """Return the speeds [rad/s] the board will actually hold for these targets."""

    @abc.abstractmethod
    def encode_stop(self) -> bytes:
        """Stop both motors now."""

    @abc.abstractmethod
    def encode_reset_encoders(self) -> bytes:
        """Reset both encoder counters to zero."""

    @abc.abstractmethod
    def parse_ack(self, frame: bytes) -> None:
        """Parse the acknowledgement of a command that returns no data."""

    @abc.abstractmethod
    def counts_to_angle_rad(self, counts: float) -> float:
        """Convert encoder counts to wheel angle [rad]."""

    def encode_pid_gains(self, kp: int, kd: int, ki: int, ko: int) -> bytes:
        """Set the board's speed-loop gains; a board without settable gains raises."""
        raise NotImplementedError(f'{type(self).__name__} has no PID gains command')

    def command_counts(self, left_rad_s: float, right_rad_s: float) -> Tuple[int, int]:
        """Return the board's integer speed units a command carries (for diagnostics)."""
        raise NotImplementedError(f'{type(self).__name__} has no integer speed units')

    def speed_ceiling_rad_s(self, limit_rad_s: float) -> float:
        """Return the largest speed whose command does not exceed ``limit_rad_s`` [rad/s]."""
        return limit_rad_s


_INT_RE = re.compile(rb'-?[0-9]+\Z')
# the firmware parses arguments with AVR atoi(), a 16-bit int
_ARG_MIN = -32768
_ARG_MAX = 32767
_COUNTER_MIN = -(1 << 31)
_COUNTER_MAX = (1 << 31) - 1


class ROSArduinoBridgeProtocol(MotorBoardProtocol):
    """
    The ROSArduinoBridge firmware's ASCII protocol (``e``, ``m``, ``r``, ``u``, ``b``).

    Parameters
    ----------
    ticks_per_rev
        Encoder counts per wheel revolution (CPR x quadrature x gear ratio); must match
        the board and the wheels. May be fractional (a gear ratio that is not whole).
    pid_rate_hz
        The firmware's ``PID_RATE``: ``m`` arguments are counts per PID frame, and the
        firmware's frame is ``1000 // PID_RATE`` integer milliseconds
        (:func:`~navkf_ros.core.kinematics.pid_frame_s`: 33 ms for 30).
    min_counts
        The smallest wheel target [counts per frame] the board starts a wheel with;
        smaller targets follow :func:`executable_counts` (0: plain rounding).

    """

    INVALID_COMMAND = b'Invalid Command'
    OK = b'OK'

    def __init__(self, ticks_per_rev: float, pid_rate_hz: float = 30.0,
                 min_counts: int = 0) -> None:
        checked_ticks_per_rev(ticks_per_rev)
        if not (math.isfinite(pid_rate_hz) and pid_rate_hz > 0.0):
            raise ValueError(f'pid_rate must be a positive number [Hz], got {pid_rate_hz!r}')
        self.ticks_per_rev = ticks_per_rev
        self.pid_rate_hz = float(pid_rate_hz)
        #: the firmware's PID frame [s] (1000 // PID_RATE ms)
        self.frame_s = pid_frame_s(self.pid_rate_hz)
        executable_counts(0.0, min_counts)  # validates
        self.min_counts = min_counts

    # -- conversions ---------------------------------------------------------------

    def exact_counts_per_frame(self, wheel_speed_rad_s: float) -> float:
        """``w / (2 pi) * ticks_per_rev * frame_s``, unrounded."""
        if not math.isfinite(wheel_speed_rad_s):
            raise CommandOutOfRange(f'wheel speed must be finite, got {wheel_speed_rad_s!r}')
        return wheel_speed_to_counts_per_pid_frame(
            wheel_speed_rad_s, self.ticks_per_rev, self.pid_rate_hz)

    def wheel_speed_to_counts_per_frame(self, wheel_speed_rad_s: float) -> int:
        """Return the ``m`` argument: the exact counts, by :func:`executable_counts`."""
        return executable_counts(self.exact_counts_per_frame(wheel_speed_rad_s),
                                 self.min_counts)

    def counts_per_frame_to_wheel_speed(self, counts_per_frame: float) -> float:
        """Convert counts per PID frame to wheel speed [rad/s]."""
        return counts_per_pid_frame_to_wheel_speed(
            counts_per_frame, self.ticks_per_rev, self.pid_rate_hz)

    def max_wheel_speed_rad_s(self) -> float:
        """Return the largest speed [rad/s] an ``m`` argument can carry (firmware int)."""
        return self.counts_per_frame_to_wheel_speed(_ARG_MAX)

    def speed_ceiling_rad_s(self, limit_rad_s: float) -> float:
        """
        Return the speed of the largest whole ``m`` count at most ``limit_rad_s`` [rad/s].

        ``m`` rounds to whole counts per frame, so a speed just under a limit can round up
        past it; a target clamped to this ceiling never does (0 when no count fits).
        """
        counts = math.floor(self.exact_counts_per_frame(limit_rad_s) + 1e-9)
        return self.counts_per_frame_to_wheel_speed(max(0, min(counts, _ARG_MAX)))

    def counts_to_angle_rad(self, counts: float) -> float:
        """Convert encoder counts to wheel angle [rad]: ``counts * 2 pi / ticks_per_rev``."""
        return ticks_to_angle(counts, self.ticks_per_rev)

    # -- commands ------------------------------------------------------------------

    @staticmethod
    def format_command(letter: str, *args: object) -> bytes:
        r"""Build one command line: the letter, arguments separated by single spaces, ``\r``."""
        if len(letter) != 1 or not letter.isalpha():
            raise ValueError(f'a command is a single letter, got {letter!r}')
        text = ' '.join([letter] + [str(a) for a in args])
        return text.encode('ascii') + b'\r'

    def encode_ping(self) -> bytes:
        """``b``: the board reports its baud rate."""
        return self.format_command('b')

    def encode_read_encoders(self) -> bytes:
        """``e``: both cumulative encoder counts."""
        return self.format_command('e')

    def encode_reset_encoders(self) -> bytes:
        """``r``: reset both encoder counts and the PID state."""
        return self.format_command('r')

    def encode_motor_counts(self, left_counts: int, right_counts: int) -> bytes:
        """``m L R``: speed targets in counts per PID frame."""
        for name, value in (('left', left_counts), ('right', right_counts)):
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError(f'{name} counts per frame must be an int, got {value!r}')
            if not _ARG_MIN <= value <= _ARG_MAX:
                raise CommandOutOfRange(
                    f'{name} counts per frame {value} outside the firmware range '
                    f'[{_ARG_MIN}, {_ARG_MAX}]')
        return self.format_command('m', left_counts, right_counts)

    def encode_wheel_speeds(self, left_rad_s: float, right_rad_s: float) -> bytes:
        """``m L R`` for wheel speeds [rad/s], rounded to whole counts per frame."""
        return self.encode_motor_counts(self.wheel_speed_to_counts_per_frame(left_rad_s),
                                        self.wheel_speed_to_counts_per_frame(right_rad_s))

    def command_counts(self, left_rad_s: float, right_rad_s: float) -> Tuple[int, int]:
        """Return the ``m`` arguments [counts per frame] for these wheel speeds."""
        return (self.wheel_speed_to_counts_per_frame(left_rad_s),
                self.wheel_speed_to_counts_per_frame(right_rad_s))

    def quantize_wheel_speeds(
            self, left_rad_s: float, right_rad_s: float) -> Tuple[float, float]:
        """Return the speeds [rad/s] the ``m`` command for these targets asks for."""
        return (self.counts_per_frame_to_wheel_speed(
                    self.wheel_speed_to_counts_per_frame(left_rad_s)),
                self.counts_per_frame_to_wheel_speed(
                    self.wheel_speed_to_counts_per_frame(right_rad_s)))

    def encode_stop(self) -> bytes:
        """``m 0 0``: stop and reset the PID."""
        return self.encode_motor_counts(0, 0)

    def encode_pid_gains(self, kp: int, kd: int, ki: int, ko: int) -> bytes:
        """``u Kp:Kd:Ki:Ko``: PID gains (integers, as the firmware parses them)."""
        gains = (kp, kd, ki, ko)
        for value in gains:
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError(f'PID gains must be ints, got {gains!r}')
            if not _ARG_MIN <= value <= _ARG_MAX:
                raise CommandOutOfRange(f'PID gain {value} outside the firmware int range')
        if ko <= 0:
            raise CommandOutOfRange(f'PID gain Ko must be positive, got {ko}')
        return b'u ' + ':'.join(str(g) for g in gains).encode('ascii') + b'\r'

    # -- replies -------------------------------------------------------------------

    def new_framer(self) -> ReplyFramer:
        r"""Return a framer for ``\r\n``-terminated reply lines (a bare ``\r`` ends one too)."""
        return ReplyFramer(max_line=64, cr_ends_line=True)

    def _body(self, frame: bytes) -> bytes:
        """Check the terminator and the ``Invalid Command`` reply, return the line body."""
        if not frame.endswith(b'\r\n'):
            raise MalformedReply(f'partial or unterminated reply line {frame!r}')
        body = frame[:-2]
        if body == self.INVALID_COMMAND:
            raise InvalidCommandReply('the board answered "Invalid Command"')
        if b'\r' in body or b'\n' in body:
            raise MalformedReply(f'stray line break inside reply {frame!r}')
        return body

    @staticmethod
    def _parse_int(field: bytes, frame: bytes) -> int:
        if not _INT_RE.match(field):
            raise MalformedReply(f'not an integer field {field!r} in reply {frame!r}')
        return int(field)

    def parse_encoders(self, frame: bytes) -> Tuple[int, int]:
        r"""Parse ``<left> <right>\r\n`` into (left, right), signed 32-bit counts."""
        body = self._body(frame)
        fields = body.split(b' ')
        if len(fields) != 2:
            raise MalformedReply(
                f'encoder reply needs 2 fields separated by one space, got {frame!r}')
        left, right = (self._parse_int(f, frame) for f in fields)
        for value in (left, right):
            if not _COUNTER_MIN <= value <= _COUNTER_MAX:
                raise MalformedReply(f'encoder count {value} outside the 32-bit range')
        return left, right

    def parse_ack(self, frame: bytes) -> None:
        r"""Parse ``OK\r\n`` (the reply to ``m``, ``r``, ``u``)."""
        body = self._body(frame)
        if body != self.OK:
            raise MalformedReply(f'expected OK, got {frame!r}')

    def parse_ping(self, frame: bytes) -> int:
        r"""Parse ``<baud>\r\n`` into the baud rate."""
        body = self._body(frame)
        value = self._parse_int(body, frame)
        if value <= 0:
            raise MalformedReply(f'baud rate must be positive, got {frame!r}')
        return value
