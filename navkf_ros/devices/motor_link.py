"""
The motor board's request/reply link without I/O: transactions, timeouts, a lost board.

:class:`MotorBoardLink` is the state machine over any
:class:`~navkf_ros.devices.motor_board.MotorBoardProtocol`: one request on the wire at a
time, a reply timeout, a start-up handshake, coalescing of repeated requests, a retry of
a request whose reply came back damaged, counters (:class:`LinkStats`), a re-handshake on
the open port when the board stops answering, and the decision that the board is lost.
``step(t_s, received) -> (bytes_to_write, events)``; the caller moves the bytes. It is
pure and driven by the caller's clock, so it is tested against the board emulator byte
for byte without a serial port or ROS. What the motor bridge does with its events is
:mod:`navkf_ros.devices.motor_bridge_logic`; the counters to wheel angles are
:mod:`navkf_ros.devices.wheel_encoders`.

A damaged reply is not a silent board. Line noise garbles replies (with 1 % of the bytes
flipped, about one encoder reply in seven), but any byte that comes back proves the board
is there: such a request is counted as an error and retried, and only requests that get
no byte at all (or a long run of replies of which none is intelligible) lose the board.

A short silence is not a lost board either. A board that stops answering is first stopped
and pinged on the open port (a glitch on the line, a busy board), and only declared lost
when it stays silent for ``silent_timeout_s``: reopening an Arduino's port resets it,
which loses its counts and takes seconds.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import math
from typing import List, Optional, Tuple

from navkf_ros.devices.motor_board import (
    InvalidCommandReply, MalformedReply, MotorBoardError, MotorBoardProtocol)


class LinkRequest(enum.Enum):
    """The requests the link sends (the ``request`` of a :class:`LinkEvent`)."""

    PING = 'ping'
    READ_ENCODERS = 'read_encoders'
    MOTOR = 'motor'
    GAINS = 'gains'

    def __str__(self) -> str:
        """Return the request's name, as log lines show it."""
        return self.value


class LinkEventKind(enum.Enum):
    """What happened on the link (the ``kind`` of a :class:`LinkEvent`)."""

    READY = 'ready'
    ENCODERS = 'encoders'
    ACK = 'ack'
    TIMEOUT = 'timeout'
    ERROR = 'error'
    LOST = 'lost'
    SILENT = 'silent'

    def __str__(self) -> str:
        """Return the kind's name."""
        return self.value


class LostReason(enum.Enum):
    """Why a board was lost (the ``value`` of a :attr:`LinkEventKind.LOST` event)."""

    #: no byte of reply for ``silent_timeout_s`` after the board went silent
    SILENT = 'silent'
    #: bytes came, but nothing that parsed
    GARBLED = 'garbled'

    def __str__(self) -> str:
        """Return the reason's name."""
        return self.value


@dataclasses.dataclass(frozen=True)
class LinkEvent:
    """
    Something that happened on the link during one :meth:`MotorBoardLink.step`.

    ``kind`` is a :class:`LinkEventKind`: ``READY`` (handshake answered; ``value`` = what
    the ping returned), ``ENCODERS`` (``value`` = (left, right) raw counts), ``ACK``,
    ``TIMEOUT`` (no byte came back), ``ERROR`` (``error`` = the codec exception, for a
    damaged, partial or refused reply; ``request`` is None for a reply nobody asked for;
    ``retrying`` tells whether the request was queued again), ``LOST`` (the board counts
    as lost: ``value`` is a :class:`LostReason`; the link sends nothing more until
    :meth:`MotorBoardLink.on_port_opened`), ``SILENT`` (``max_silent`` requests in a row
    got no byte: the link sends a stop and pings the board on the open port; the next
    ``READY`` ends it). ``request`` is the :class:`LinkRequest` the event answers.
    ``t_s`` is when the reply arrived (or the timeout fired), ``rtt_s`` the request's
    round-trip time when there was a reply.
    """

    kind: LinkEventKind
    request: Optional[LinkRequest]
    t_s: float
    value: object = None
    error: Optional[MotorBoardError] = None
    rtt_s: Optional[float] = None
    retrying: bool = False


@dataclasses.dataclass
class LinkStats:
    """
    Counters of a :class:`MotorBoardLink` since it was created.

    ``timeouts`` are requests without a single byte of reply; damaged, partial and
    refused replies are ``errors`` (``partial_replies`` are the ones whose line never
    ended). ``consecutive_timeouts`` counts silent requests in a row (any byte resets
    it), ``consecutive_failures`` requests in a row without a good reply.
    """

    requests: int = 0
    replies: int = 0
    timeouts: int = 0
    errors: int = 0
    invalid_command_replies: int = 0
    malformed_replies: int = 0
    partial_replies: int = 0
    unexpected_replies: int = 0
    stray_bytes: int = 0
    retries: int = 0
    consecutive_failures: int = 0
    consecutive_timeouts: int = 0
    last_rtt_s: float = math.nan
    max_rtt_s: float = 0.0
    sum_rtt_s: float = 0.0
    last_reply_s: float = -math.inf

    @property
    def mean_rtt_s(self) -> float:
        """Mean round-trip time over all answered requests (nan before the first)."""
        return self.sum_rtt_s / self.replies if self.replies else math.nan


@dataclasses.dataclass
class _InFlight:
    name: LinkRequest
    sent_s: float
    data: bytes
    attempt: int
    got_bytes: bool = False
    last_byte_s: float = -math.inf


class MotorBoardLink:
    """
    One request at a time to a motor board, with timeouts, over a protocol codec.

    Usage: :meth:`on_port_opened` when the port was opened; queue requests with
    :meth:`command_speeds`, :meth:`command_stop`, :meth:`request_encoders`; call
    :meth:`step` often (every few ms) with the bytes read from the port, write what it
    returns. Until the board answered the ping (sent from ``startup_delay_s`` after
    :meth:`on_port_opened` on, repeated every ``reply_timeout_s``) only the ping goes out.

    Queued requests of the same name coalesce (the newest motor command wins, there is
    never more than one encoder request waiting); a stop jumps the queue. A request whose
    reply came back damaged, partial or refused is queued again at the front, up to
    ``max_retries`` times, unless a newer request of its name is already waiting.

    A reply whose line has not ended ``partial_timeout_s`` after its last byte arrived
    (its line end was damaged on the wire) fails then, as a partial reply, rather than at
    the reply timeout.

    Once ready, after ``max_silent`` requests in a row got no byte at all the board is
    silent (a ``SILENT`` event): the queue is dropped, one stop goes out (a board that
    still listens halts) and then pings, every ``reply_timeout_s``, on the open port. The
    first answered ping makes it ready again (a ``READY`` event, with no start-up delay:
    the port was not reopened). A board still silent ``silent_timeout_s`` after it went
    silent is lost (a ``LOST`` event, :attr:`LostReason.SILENT`, or ``GARBLED`` when
    bytes came but no answered ping). A ready board is lost at once after
    ``max_bad_replies`` requests in a row got no good reply (the board talks, but nothing
    it says parses: wrong baud rate, a broken line).
    """

    def __init__(self, protocol: MotorBoardProtocol, reply_timeout_s: float = 0.1,
                 startup_delay_s: float = 2.0, max_silent: int = 3,
                 max_bad_replies: int = 20, max_retries: int = 2,
                 partial_timeout_s: float = 0.03, silent_timeout_s: float = 1.0) -> None:
        if not (math.isfinite(reply_timeout_s) and reply_timeout_s > 0.0):
            raise ValueError(f'reply_timeout must be positive, got {reply_timeout_s!r}')
        if not (math.isfinite(partial_timeout_s) and partial_timeout_s > 0.0):
            raise ValueError(f'partial_timeout must be positive, got {partial_timeout_s!r}')
        if not (math.isfinite(startup_delay_s) and startup_delay_s >= 0.0):
            raise ValueError(f'startup_delay must be >= 0, got {startup_delay_s!r}')
        if not (math.isfinite(silent_timeout_s) and silent_timeout_s > 0.0):
            raise ValueError(f'silent_timeout must be positive, got {silent_timeout_s!r}')
        for name, value, least in (('max_silent', max_silent, 1),
                                   ('max_bad_replies', max_bad_replies, 1),
                                   ('max_retries', max_retries, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f'{name} must be an integer >= {least}, got {value!r}')
        self.protocol = protocol
        self.reply_timeout_s = float(reply_timeout_s)
        self.startup_delay_s = float(startup_delay_s)
        self.max_silent = max_silent
        self.max_bad_replies = max_bad_replies
        self.max_retries = max_retries
        self.partial_timeout_s = float(partial_timeout_s)
        self.silent_timeout_s = float(silent_timeout_s)
        self.stats = LinkStats()
        self._framer = protocol.new_framer()
        # request -> (bytes, attempt)
        self._queue: 'collections.OrderedDict[LinkRequest, Tuple[bytes, int]]' = \
            collections.OrderedDict()
        self._in_flight: Optional[_InFlight] = None
        self._ready = False
        self._lost = False
        self._opened_s: Optional[float] = None
        # since when the board is silent (re-handshaking on the open port), else None
        self._silent_s: Optional[float] = None
        self._got_bytes_silent = False
        self._stop_first = False

    # -- state ---------------------------------------------------------------------

    def on_port_opened(self, t_s: float) -> None:
        """Start over after the port was (re)opened at ``t_s``: handshake again."""
        self._framer.clear()
        self._queue.clear()
        self._in_flight = None
        self._ready = False
        self._lost = False
        self._opened_s = t_s
        self._end_silence()
        self.stats.consecutive_failures = 0
        self.stats.consecutive_timeouts = 0

    def on_port_closed(self) -> None:
        """Forget the port: nothing is in flight, nothing is ready."""
        self._framer.clear()
        self._queue.clear()
        self._in_flight = None
        self._ready = False
        self._lost = False
        self._opened_s = None
        self._end_silence()

    def _end_silence(self) -> None:
        self._silent_s = None
        self._got_bytes_silent = False
        self._stop_first = False

    @property
    def is_open(self) -> bool:
        """Tell whether the link is between :meth:`on_port_opened` and :meth:`on_port_closed`."""
        return self._opened_s is not None

    @property
    def ready(self) -> bool:
        """Tell whether the board answered the handshake and is not lost since."""
        return self._ready and not self._lost

    @property
    def silent(self) -> bool:
        """Tell whether the board stopped answering and is pinged on the open port."""
        return self._silent_s is not None and not self._lost

    @property
    def silent_since_s(self) -> Optional[float]:
        """When the board went silent (None unless :attr:`silent`)."""
        return self._silent_s if self.silent else None

    @property
    def lost(self) -> bool:
        """Tell whether the board was declared lost since the last :meth:`on_port_opened`."""
        return self._lost

    @property
    def busy(self) -> bool:
        """Tell whether a request waits for its reply."""
        return self._in_flight is not None

    def pending(self, name: LinkRequest) -> bool:
        """Tell whether a request of this name is queued or in flight."""
        return name in self._queue or (self._in_flight is not None
                                       and self._in_flight.name == name)

    # -- requests ------------------------------------------------------------------

    def command_speeds(self, left_rad_s: float, right_rad_s: float) -> None:
        """Queue wheel speed targets [rad/s] (replaces a queued motor command)."""
        self._queue[LinkRequest.MOTOR] = (
            self.protocol.encode_wheel_speeds(left_rad_s, right_rad_s), 0)

    def command_stop(self) -> None:
        """Queue a stop ahead of everything else (replaces a queued motor command)."""
        self._queue[LinkRequest.MOTOR] = (self.protocol.encode_stop(), 0)
        self._queue.move_to_end(LinkRequest.MOTOR, last=False)

    def set_pid_gains(self, gains) -> None:
        """Queue ``u`` with the PID gains (Kp, Kd, Ki, Ko) first, behind a queued stop."""
        self._queue[LinkRequest.GAINS] = (self.protocol.encode_pid_gains(*gains), 0)
        self._queue.move_to_end(LinkRequest.GAINS, last=False)
        queued_motor = self._queue.get(LinkRequest.MOTOR)
        if queued_motor is not None and queued_motor[0] == self.protocol.encode_stop():
            self._queue.move_to_end(LinkRequest.MOTOR, last=False)

    def request_encoders(self) -> bool:
        """Queue an encoder read unless one is queued or in flight; True if queued."""
        if self.pending(LinkRequest.READ_ENCODERS):
            return False
        self._queue[LinkRequest.READ_ENCODERS] = (self.protocol.encode_read_encoders(), 0)
        return True

    # -- the state machine ---------------------------------------------------------

    def step(self, t_s: float, received: bytes = b'') -> Tuple[bytes, List[LinkEvent]]:
        """Process received bytes and timeouts at ``t_s``; return (bytes to send, events)."""
        events: List[LinkEvent] = []
        if self._opened_s is None or self._lost:
            return b'', events
        if received:
            if self._silent_s is not None:
                self._got_bytes_silent = True
            if self._in_flight is not None:
                self._in_flight.got_bytes = True
                self._in_flight.last_byte_s = t_s
            else:
                # bytes nobody asked for are still a sign of life
                self.stats.consecutive_timeouts = 0
            for frame in self._framer.feed(received):
                self._on_frame(frame, t_s, events)
        flight = self._in_flight
        if flight is not None and flight.got_bytes \
                and t_s - flight.last_byte_s > self.partial_timeout_s:
            # something came back, but the line never ended: a damaged line end
            self._in_flight = None
            self.stats.partial_replies += 1
            self._failed(flight, MalformedReply(
                f'reply to {flight.name} did not end within {self.partial_timeout_s} s of '
                'its last byte'), t_s, None, events)
        elif flight is not None and t_s - flight.sent_s > self.reply_timeout_s:
            self._in_flight = None
            if flight.got_bytes or self._framer.pending:
                self.stats.partial_replies += 1
                self._failed(flight, MalformedReply(
                    f'incomplete reply to {flight.name} within {self.reply_timeout_s} s'),
                    t_s, None, events)
            else:
                self.stats.timeouts += 1
                self.stats.consecutive_failures += 1
                self.stats.consecutive_timeouts += 1
                events.append(LinkEvent(LinkEventKind.TIMEOUT, flight.name, t_s))
        if self._ready:
            if self.stats.consecutive_timeouts >= self.max_silent:
                self._go_silent(t_s, events)
            elif self.stats.consecutive_failures >= self.max_bad_replies:
                self._lose(LostReason.GARBLED, t_s, events)
        elif self._silent_s is not None and t_s - self._silent_s >= self.silent_timeout_s:
            why = LostReason.GARBLED if self._got_bytes_silent else LostReason.SILENT
            self._lose(why, t_s, events)
        if self._lost or self._in_flight is not None:
            return b'', events
        return self._send_next(t_s), events

    def _go_silent(self, t_s: float, events: List[LinkEvent]) -> None:
        """Stop trusting the board: a stop, then pings on the open port until it answers."""
        self._ready = False
        self._silent_s = t_s
        self._got_bytes_silent = False
        self._stop_first = True
        self._queue.clear()
        events.append(LinkEvent(LinkEventKind.SILENT, None, t_s))

    def _lose(self, why: LostReason, t_s: float, events: List[LinkEvent]) -> None:
        self._lost = True
        self._queue.clear()
        self._in_flight = None
        events.append(LinkEvent(LinkEventKind.LOST, None, t_s, value=why))

    def _send_next(self, t_s: float) -> bytes:
        if not self._ready:
            if t_s - self._opened_s < self.startup_delay_s:
                return b''
            if self._stop_first:
                # a board that still listens (only its replies are lost) halts
                self._stop_first = False
                name, data, attempt = LinkRequest.MOTOR, self.protocol.encode_stop(), 0
            else:
                name, data, attempt = LinkRequest.PING, self.protocol.encode_ping(), 0
        elif self._queue:
            name, (data, attempt) = self._queue.popitem(last=False)
        else:
            return b''
        # nothing may be arriving between transactions: leftovers are a dead reply's
        self.stats.stray_bytes += self._framer.clear()
        self._in_flight = _InFlight(name, t_s, data, attempt)
        self.stats.requests += 1
        return data

    def _parse(self, name: LinkRequest, frame: bytes) -> object:
        if name == LinkRequest.READ_ENCODERS:
            return self.protocol.parse_encoders(frame)
        if name == LinkRequest.PING:
            return self.protocol.parse_ping(frame)
        self.protocol.parse_ack(frame)
        return None

    def _retry(self, flight: _InFlight) -> bool:
        """Queue a failed request again at the front (behind a queued stop)."""
        if flight.name == LinkRequest.PING or flight.attempt >= self.max_retries \
                or flight.name in self._queue:
            return False
        self._queue[flight.name] = (flight.data, flight.attempt + 1)
        self._queue.move_to_end(flight.name, last=False)
        queued_motor = self._queue.get(LinkRequest.MOTOR)
        if queued_motor is not None and queued_motor[0] == self.protocol.encode_stop():
            self._queue.move_to_end(LinkRequest.MOTOR, last=False)
        self.stats.retries += 1
        return True

    def _failed(self, flight: _InFlight, exc: MotorBoardError, t_s: float,
                rtt_s: Optional[float], events: List[LinkEvent]) -> None:
        """Count a reply that came back unusable (the board is there), retry the request."""
        stats = self.stats
        stats.errors += 1
        stats.consecutive_failures += 1
        stats.consecutive_timeouts = 0
        if isinstance(exc, InvalidCommandReply):
            stats.invalid_command_replies += 1
        else:
            stats.malformed_replies += 1
        retrying = self._ready and self._retry(flight)
        events.append(LinkEvent(LinkEventKind.ERROR, flight.name, t_s, error=exc, rtt_s=rtt_s,
                                retrying=retrying))

    def _on_frame(self, frame: bytes, t_s: float, events: List[LinkEvent]) -> None:
        if self._in_flight is None:
            # a reply that came after its timeout, or noise
            self.stats.unexpected_replies += 1
            self.stats.errors += 1
            events.append(LinkEvent(
                LinkEventKind.ERROR, None, t_s,
                error=MalformedReply(f'unexpected reply {frame!r}')))
            return
        flight = self._in_flight
        self._in_flight = None
        rtt_s = t_s - flight.sent_s
        try:
            value = self._parse(flight.name, frame)
        except MotorBoardError as exc:
            self._failed(flight, exc, t_s, rtt_s, events)
            return
        name = flight.name
        stats = self.stats
        stats.replies += 1
        stats.consecutive_failures = 0
        stats.consecutive_timeouts = 0
        stats.last_rtt_s = rtt_s
        stats.max_rtt_s = max(stats.max_rtt_s, rtt_s)
        stats.sum_rtt_s += rtt_s
        stats.last_reply_s = t_s
        if name == LinkRequest.PING and not self._ready:
            self._ready = True
            self._end_silence()
            events.append(LinkEvent(LinkEventKind.READY, name, t_s, value=value, rtt_s=rtt_s))
        elif name == LinkRequest.READ_ENCODERS:
            events.append(LinkEvent(LinkEventKind.ENCODERS, name, t_s, value=value,
                                    rtt_s=rtt_s))
        else:
            events.append(LinkEvent(LinkEventKind.ACK, name, t_s, value=value, rtt_s=rtt_s))
