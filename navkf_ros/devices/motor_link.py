"""
The motor bridge's board logic without I/O: transactions, wheel state, command limits.

Everything here is pure and driven by the caller's clock, so it is tested against the
board emulator byte for byte without a serial port or ROS:

- :class:`MotorBoardLink`: the request/reply state machine over any
  :class:`~navkf_ros.devices.motor_board.MotorBoardProtocol`. One request on the wire at a
  time, a reply timeout, a start-up handshake, coalescing of repeated requests, counters.
  ``step(t_s, received) -> (bytes_to_write, events)``; the node moves the bytes.
- :class:`WheelEncoderTracker`: raw counters to wheel angles and speeds (32-bit wrap,
  continuity across reconnects).
- :class:`WheelSpeedLimiter`: clamp to the maximum wheel speed and ramp at the maximum
  wheel acceleration, keeping the ratio of the two wheels (so the path's curvature).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import List, NamedTuple, Optional, Tuple

from navkf_ros.devices.motor_board import (
    CounterUnwrapper, InvalidCommandReply, MalformedReply, MotorBoardError,
    MotorBoardProtocol)

# request names, also used in events
PING = 'ping'
READ_ENCODERS = 'read_encoders'
MOTOR = 'motor'
RESET_ENCODERS = 'reset_encoders'


@dataclasses.dataclass(frozen=True)
class LinkEvent:
    """
    Something that happened on the link during one :meth:`MotorBoardLink.step`.

    ``kind`` is one of ``'ready'`` (handshake answered; ``value`` = what the ping
    returned), ``'encoders'`` (``value`` = (left, right) raw counts), ``'ack'``,
    ``'timeout'``, ``'error'`` (``error`` = the codec exception; ``request`` may be None
    for a reply nobody asked for). ``t_s`` is when the reply arrived (or the timeout
    fired), ``rtt_s`` the request's round-trip time when there was a reply.
    """

    kind: str
    request: Optional[str]
    t_s: float
    value: object = None
    error: Optional[MotorBoardError] = None
    rtt_s: Optional[float] = None


@dataclasses.dataclass
class LinkStats:
    """Counters of a :class:`MotorBoardLink` since it was created."""

    requests: int = 0
    replies: int = 0
    timeouts: int = 0
    errors: int = 0
    invalid_command_replies: int = 0
    malformed_replies: int = 0
    unexpected_replies: int = 0
    stray_bytes: int = 0
    consecutive_failures: int = 0
    last_rtt_s: float = math.nan
    max_rtt_s: float = 0.0
    sum_rtt_s: float = 0.0
    last_reply_s: float = -math.inf

    @property
    def mean_rtt_s(self) -> float:
        """Mean round-trip time over all answered requests (nan before the first)."""
        return self.sum_rtt_s / self.replies if self.replies else math.nan


class _InFlight(NamedTuple):
    name: str
    sent_s: float


class MotorBoardLink:
    """
    One request at a time to a motor board, with timeouts, over a protocol codec.

    Usage: :meth:`on_port_opened` when the port was opened; queue requests with
    :meth:`command_speeds`, :meth:`command_stop`, :meth:`request_encoders`; call
    :meth:`step` often (every few ms) with the bytes read from the port, write what it
    returns. Until the board answered the ping (sent from ``startup_delay_s`` after
    :meth:`on_port_opened` on, repeated every ``reply_timeout_s``) only the ping goes out.

    Queued requests of the same name coalesce (the newest motor command wins, there is
    never more than one encoder request waiting); a stop jumps the queue.
    """

    def __init__(self, protocol: MotorBoardProtocol, reply_timeout_s: float = 0.1,
                 startup_delay_s: float = 2.0) -> None:
        if not (math.isfinite(reply_timeout_s) and reply_timeout_s > 0.0):
            raise ValueError(f'reply_timeout must be positive, got {reply_timeout_s!r}')
        if not (math.isfinite(startup_delay_s) and startup_delay_s >= 0.0):
            raise ValueError(f'startup_delay must be >= 0, got {startup_delay_s!r}')
        self.protocol = protocol
        self.reply_timeout_s = float(reply_timeout_s)
        self.startup_delay_s = float(startup_delay_s)
        self.stats = LinkStats()
        self._framer = protocol.new_framer()
        self._queue: 'collections.OrderedDict[str, bytes]' = collections.OrderedDict()
        self._in_flight: Optional[_InFlight] = None
        self._ready = False
        self._opened_s: Optional[float] = None

    # -- state ---------------------------------------------------------------------

    def on_port_opened(self, t_s: float) -> None:
        """Start over after the port was (re)opened at ``t_s``: handshake again."""
        self._framer.clear()
        self._queue.clear()
        self._in_flight = None
        self._ready = False
        self._opened_s = t_s
        self.stats.consecutive_failures = 0

    def on_port_closed(self) -> None:
        """Forget the port: nothing is in flight, nothing is ready."""
        self._framer.clear()
        self._queue.clear()
        self._in_flight = None
        self._ready = False
        self._opened_s = None

    @property
    def is_open(self) -> bool:
        """Tell whether the link is between :meth:`on_port_opened` and :meth:`on_port_closed`."""
        return self._opened_s is not None

    @property
    def ready(self) -> bool:
        """Tell whether the board answered the handshake since the last :meth:`on_port_opened`."""
        return self._ready

    @property
    def busy(self) -> bool:
        """Tell whether a request waits for its reply."""
        return self._in_flight is not None

    def pending(self, name: str) -> bool:
        """Tell whether a request of this name is queued or in flight."""
        return name in self._queue or (self._in_flight is not None
                                       and self._in_flight.name == name)

    # -- requests ------------------------------------------------------------------

    def command_speeds(self, left_rad_s: float, right_rad_s: float) -> None:
        """Queue wheel speed targets [rad/s] (replaces a queued motor command)."""
        self._queue[MOTOR] = self.protocol.encode_wheel_speeds(left_rad_s, right_rad_s)

    def command_stop(self) -> None:
        """Queue a stop ahead of everything else (replaces a queued motor command)."""
        self._queue[MOTOR] = self.protocol.encode_stop()
        self._queue.move_to_end(MOTOR, last=False)

    def request_encoders(self) -> bool:
        """Queue an encoder read unless one is queued or in flight; True if queued."""
        if self.pending(READ_ENCODERS):
            return False
        self._queue[READ_ENCODERS] = self.protocol.encode_read_encoders()
        return True

    def request_reset_encoders(self) -> None:
        """Queue an encoder reset."""
        self._queue[RESET_ENCODERS] = self.protocol.encode_reset_encoders()

    # -- the state machine ---------------------------------------------------------

    def step(self, t_s: float, received: bytes = b'') -> Tuple[bytes, List[LinkEvent]]:
        """Process received bytes and timeouts at ``t_s``; return (bytes to send, events)."""
        events: List[LinkEvent] = []
        if self._opened_s is None:
            return b'', events
        if received:
            for frame in self._framer.feed(received):
                self._on_frame(frame, t_s, events)
        if self._in_flight is not None and t_s - self._in_flight.sent_s > self.reply_timeout_s:
            self.stats.timeouts += 1
            self.stats.consecutive_failures += 1
            events.append(LinkEvent('timeout', self._in_flight.name, t_s))
            self._in_flight = None
        if self._in_flight is not None:
            return b'', events
        return self._send_next(t_s), events

    def _send_next(self, t_s: float) -> bytes:
        if not self._ready:
            if t_s - self._opened_s < self.startup_delay_s:
                return b''
            name, data = PING, self.protocol.encode_ping()
        elif self._queue:
            name, data = self._queue.popitem(last=False)
        else:
            return b''
        # nothing may be arriving between transactions: leftovers are a dead reply's
        self.stats.stray_bytes += self._framer.clear()
        self._in_flight = _InFlight(name, t_s)
        self.stats.requests += 1
        return data

    def _parse(self, name: str, frame: bytes) -> object:
        if name == READ_ENCODERS:
            return self.protocol.parse_encoders(frame)
        if name == PING:
            return self.protocol.parse_ping(frame)
        self.protocol.parse_ack(frame)
        return None

    def _on_frame(self, frame: bytes, t_s: float, events: List[LinkEvent]) -> None:
        if self._in_flight is None:
            # a reply that came after its timeout, or noise
            self.stats.unexpected_replies += 1
            self.stats.errors += 1
            events.append(LinkEvent(
                'error', None, t_s, error=MalformedReply(f'unexpected reply {frame!r}')))
            return
        name, sent_s = self._in_flight
        self._in_flight = None
        rtt_s = t_s - sent_s
        try:
            value = self._parse(name, frame)
        except MotorBoardError as exc:
            self.stats.errors += 1
            self.stats.consecutive_failures += 1
            if isinstance(exc, InvalidCommandReply):
                self.stats.invalid_command_replies += 1
            else:
                self.stats.malformed_replies += 1
            events.append(LinkEvent('error', name, t_s, error=exc, rtt_s=rtt_s))
            return
        stats = self.stats
        stats.replies += 1
        stats.consecutive_failures = 0
        stats.last_rtt_s = rtt_s
        stats.max_rtt_s = max(stats.max_rtt_s, rtt_s)
        stats.sum_rtt_s += rtt_s
        stats.last_reply_s = t_s
        if name == PING and not self._ready:
            self._ready = True
            events.append(LinkEvent('ready', name, t_s, value=value, rtt_s=rtt_s))
        elif name == READ_ENCODERS:
            events.append(LinkEvent('encoders', name, t_s, value=value, rtt_s=rtt_s))
        else:
            events.append(LinkEvent('ack', name, t_s, value=value, rtt_s=rtt_s))


class WheelState(NamedTuple):
    """Both wheels at one encoder reading: angles [rad] and speeds [rad/s]."""

    t_s: float
    left_rad: float
    right_rad: float
    left_rad_s: float
    right_rad_s: float


class WheelEncoderTracker:
    """
    Raw board counters to continuous wheel angles and speeds.

    Speeds are count deltas over the delta of the readings' arrival times. The first
    reading after construction or :meth:`rebase` gives no speed and returns None.
    After :meth:`rebase` (a reconnect: the board may have been reset, and the wheels may
    have turned while nobody listened) the angle continues from the last one reported, so
    consumers that difference angles see no jump.
    """

    def __init__(self, protocol: MotorBoardProtocol) -> None:
        self.protocol = protocol
        self._unwrap = (CounterUnwrapper(protocol.counter_bits),
                        CounterUnwrapper(protocol.counter_bits))
        self._offset = (0, 0)
        self._last: Optional[Tuple[float, int, int]] = None
        self._continue_from: Optional[Tuple[int, int]] = None

    def rebase(self) -> None:
        """Start over from the next reading, continuing the angles from the last ones."""
        if self._last is not None:
            self._continue_from = (self._last[1], self._last[2])
        for unwrap in self._unwrap:
            unwrap.reset()
        self._last = None

    def update(self, t_s: float, left_raw: int, right_raw: int) -> Optional[WheelState]:
        """Feed one reading (raw counts, arrival time); return the wheel state or None."""
        left = self._unwrap[0].update(left_raw)
        right = self._unwrap[1].update(right_raw)
        if self._continue_from is not None:
            self._offset = (self._continue_from[0] - left, self._continue_from[1] - right)
            self._continue_from = None
        left += self._offset[0]
        right += self._offset[1]
        last = self._last
        if last is not None and t_s <= last[0]:
            # two replies read in the same instant: no speed from a zero time delta
            return None
        self._last = (t_s, left, right)
        if last is None:
            return None
        dt_s = t_s - last[0]
        to_rad = self.protocol.counts_to_angle_rad
        return WheelState(t_s, to_rad(left), to_rad(right),
                          to_rad(left - last[1]) / dt_s, to_rad(right - last[2]) / dt_s)


class WheelSpeedLimiter:
    """
    Clamp wheel speed targets to a maximum and ramp them at a maximum acceleration.

    Both limits scale the two wheels together: a target over the speed limit is scaled
    down as a pair, and the step towards the target is shortened as a pair, so the
    ratio of the wheel speeds (the turning radius) is kept while limiting.
    """

    def __init__(self, max_speed_rad_s: float, max_accel_rad_s2: float) -> None:
        if not (math.isfinite(max_speed_rad_s) and max_speed_rad_s > 0.0):
            raise ValueError(f'max_wheel_speed must be positive, got {max_speed_rad_s!r}')
        if not (math.isfinite(max_accel_rad_s2) and max_accel_rad_s2 > 0.0):
            raise ValueError(f'max_wheel_accel must be positive, got {max_accel_rad_s2!r}')
        self.max_speed_rad_s = float(max_speed_rad_s)
        self.max_accel_rad_s2 = float(max_accel_rad_s2)
        self._out = (0.0, 0.0)

    @property
    def output(self) -> Tuple[float, float]:
        """Return the last limited (left, right) speeds [rad/s]."""
        return self._out

    def reset(self) -> None:
        """Set the output to zero at once (a stop)."""
        self._out = (0.0, 0.0)

    def clamp(self, left_rad_s: float, right_rad_s: float) -> Tuple[float, float]:
        """Scale a target pair down so that neither wheel exceeds the maximum speed."""
        if not (math.isfinite(left_rad_s) and math.isfinite(right_rad_s)):
            raise ValueError(f'wheel speeds must be finite, got {(left_rad_s, right_rad_s)!r}')
        peak = max(abs(left_rad_s), abs(right_rad_s))
        if peak <= self.max_speed_rad_s:
            return left_rad_s, right_rad_s
        scale = self.max_speed_rad_s / peak
        return left_rad_s * scale, right_rad_s * scale

    def step(self, left_rad_s: float, right_rad_s: float, dt_s: float) -> Tuple[float, float]:
        """Move the output towards the clamped target by at most ``max_accel * dt_s``."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f'dt_s must be >= 0, got {dt_s!r}')
        target_left, target_right = self.clamp(left_rad_s, right_rad_s)
        d_left = target_left - self._out[0]
        d_right = target_right - self._out[1]
        peak = max(abs(d_left), abs(d_right))
        max_step = self.max_accel_rad_s2 * dt_s
        if peak > max_step:
            scale = max_step / peak
            d_left *= scale
            d_right *= scale
            self._out = (self._out[0] + d_left, self._out[1] + d_right)
        else:
            self._out = (target_left, target_right)
        return self._out
