"""
The motor bridge's board logic without I/O: transactions, wheel state, command limits.

Everything here is pure and driven by the caller's clock, so it is tested against the
board emulator byte for byte without a serial port or ROS:

- :class:`MotorBoardLink`: the request/reply state machine over any
  :class:`~navkf_ros.devices.motor_board.MotorBoardProtocol`. One request on the wire at a
  time, a reply timeout, a start-up handshake, coalescing of repeated requests, a retry
  of a request whose reply came back damaged, counters, a re-handshake on the open port
  when the board stops answering, and the decision that the board is lost.
  ``step(t_s, received) -> (bytes_to_write, events)``; the node moves the bytes.
- :class:`WheelEncoderTracker`: raw counters to wheel angles and speeds (32-bit wrap,
  readings no wheel could produce rejected, continuity across reconnects).
- :class:`WheelSpeedLimiter`: clamp to the maximum wheel speed and ramp at the maximum
  wheel acceleration, keeping the ratio of the two wheels (so the path's curvature).

A damaged reply is not a silent board. Line noise garbles replies (with 1 % of the bytes
flipped, about one encoder reply in seven), but any byte that comes back proves the board
is there: such a request is counted as an error and retried, and only requests that get
no byte at all (or a long run of replies of which none is intelligible) lose the board.

A short silence is not a lost board either. A board that stops answering is first stopped
and pinged on the port that is still open (a glitch on the line, a busy board), and only
declared lost when it stays silent for ``silent_timeout_s``: reopening an Arduino's port
resets it, which loses its counts and takes seconds.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import List, NamedTuple, Optional, Tuple

from navkf_ros.devices.motor_board import (
    InvalidCommandReply, MalformedReply, MotorBoardError, MotorBoardProtocol, wrap_counter)

# request names, also used in events
PING = 'ping'
READ_ENCODERS = 'read_encoders'
MOTOR = 'motor'
RESET_ENCODERS = 'reset_encoders'

# why a board was lost (the ``value`` of a ``'lost'`` event)
LOST_SILENT = 'silent'
LOST_GARBLED = 'garbled'


@dataclasses.dataclass(frozen=True)
class LinkEvent:
    """
    Something that happened on the link during one :meth:`MotorBoardLink.step`.

    ``kind`` is one of ``'ready'`` (handshake answered; ``value`` = what the ping
    returned), ``'encoders'`` (``value`` = (left, right) raw counts), ``'ack'``,
    ``'timeout'`` (no byte came back), ``'error'`` (``error`` = the codec exception, for a
    damaged, partial or refused reply; ``request`` is None for a reply nobody asked for;
    ``retrying`` tells whether the request was queued again), ``'lost'`` (the board counts
    as lost: ``value`` is :data:`LOST_SILENT` or :data:`LOST_GARBLED`; the link sends
    nothing more until :meth:`MotorBoardLink.on_port_opened`), ``'silent'`` (``max_silent``
    requests in a row got no byte: the link sends a stop and pings the board on the open
    port; the next ``'ready'`` ends it). ``t_s`` is when the reply
    arrived (or the timeout fired), ``rtt_s`` the request's round-trip time when there was
    a reply.
    """

    kind: str
    request: Optional[str]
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
    name: str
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
    silent (a ``'silent'`` event): the queue is dropped, one stop goes out (a board that
    still listens halts) and then pings, every ``reply_timeout_s``, on the open port. The
    first answered ping makes it ready again (a ``'ready'`` event, with no start-up delay:
    the port was not reopened). A board still silent ``silent_timeout_s`` after it went
    silent is lost (a ``'lost'`` event, :data:`LOST_SILENT`, or :data:`LOST_GARBLED` when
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
        # name -> (bytes, attempt)
        self._queue: 'collections.OrderedDict[str, Tuple[bytes, int]]' = \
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

    def pending(self, name: str) -> bool:
        """Tell whether a request of this name is queued or in flight."""
        return name in self._queue or (self._in_flight is not None
                                       and self._in_flight.name == name)

    # -- requests ------------------------------------------------------------------

    def command_speeds(self, left_rad_s: float, right_rad_s: float) -> None:
        """Queue wheel speed targets [rad/s] (replaces a queued motor command)."""
        self._queue[MOTOR] = (self.protocol.encode_wheel_speeds(left_rad_s, right_rad_s), 0)

    def command_stop(self) -> None:
        """Queue a stop ahead of everything else (replaces a queued motor command)."""
        self._queue[MOTOR] = (self.protocol.encode_stop(), 0)
        self._queue.move_to_end(MOTOR, last=False)

    def request_encoders(self) -> bool:
        """Queue an encoder read unless one is queued or in flight; True if queued."""
        if self.pending(READ_ENCODERS):
            return False
        self._queue[READ_ENCODERS] = (self.protocol.encode_read_encoders(), 0)
        return True

    def request_reset_encoders(self) -> None:
        """Queue an encoder reset."""
        self._queue[RESET_ENCODERS] = (self.protocol.encode_reset_encoders(), 0)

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
                events.append(LinkEvent('timeout', flight.name, t_s))
        if self._ready:
            if self.stats.consecutive_timeouts >= self.max_silent:
                self._go_silent(t_s, events)
            elif self.stats.consecutive_failures >= self.max_bad_replies:
                self._lose(LOST_GARBLED, t_s, events)
        elif self._silent_s is not None and t_s - self._silent_s >= self.silent_timeout_s:
            self._lose(LOST_GARBLED if self._got_bytes_silent else LOST_SILENT, t_s, events)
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
        events.append(LinkEvent('silent', None, t_s))

    def _lose(self, why: str, t_s: float, events: List[LinkEvent]) -> None:
        self._lost = True
        self._queue.clear()
        self._in_flight = None
        events.append(LinkEvent('lost', None, t_s, value=why))

    def _send_next(self, t_s: float) -> bytes:
        if not self._ready:
            if t_s - self._opened_s < self.startup_delay_s:
                return b''
            if self._stop_first:
                # a board that still listens (only its replies are lost) halts
                self._stop_first = False
                name, data, attempt = MOTOR, self.protocol.encode_stop(), 0
            else:
                name, data, attempt = PING, self.protocol.encode_ping(), 0
        elif self._queue:
            name, (data, attempt) = self._queue.popitem(last=False)
        else:
            return b''
        # nothing may be arriving between transactions: leftovers are a dead reply's
        self.stats.stray_bytes += self._framer.clear()
        self._in_flight = _InFlight(name, t_s, data, attempt)
        self.stats.requests += 1
        return data

    def _parse(self, name: str, frame: bytes) -> object:
        if name == READ_ENCODERS:
            return self.protocol.parse_encoders(frame)
        if name == PING:
            return self.protocol.parse_ping(frame)
        self.protocol.parse_ack(frame)
        return None

    def _retry(self, flight: _InFlight) -> bool:
        """Queue a failed request again at the front (behind a queued stop)."""
        if flight.name == PING or flight.attempt >= self.max_retries \
                or flight.name in self._queue:
            return False
        self._queue[flight.name] = (flight.data, flight.attempt + 1)
        self._queue.move_to_end(flight.name, last=False)
        if MOTOR in self._queue and self._queue[MOTOR][0] == self.protocol.encode_stop():
            self._queue.move_to_end(MOTOR, last=False)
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
        events.append(LinkEvent('error', flight.name, t_s, error=exc, rtt_s=rtt_s,
                                retrying=retrying))

    def _on_frame(self, frame: bytes, t_s: float, events: List[LinkEvent]) -> None:
        if self._in_flight is None:
            # a reply that came after its timeout, or noise
            self.stats.unexpected_replies += 1
            self.stats.errors += 1
            events.append(LinkEvent(
                'error', None, t_s, error=MalformedReply(f'unexpected reply {frame!r}')))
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
        if name == PING and not self._ready:
            self._ready = True
            self._end_silence()
            events.append(LinkEvent('ready', name, t_s, value=value, rtt_s=rtt_s))
        elif name == READ_ENCODERS:
            events.append(LinkEvent('encoders', name, t_s, value=value, rtt_s=rtt_s))
        else:
            events.append(LinkEvent('ack', name, t_s, value=value, rtt_s=rtt_s))


class ImplausibleEncoderReading(MotorBoardError):
    """An encoder reading that implies a wheel faster than any wheel turns: a damaged reply."""


class WheelState(NamedTuple):
    """Both wheels at one encoder reading: angles [rad] and speeds [rad/s]."""

    t_s: float
    left_rad: float
    right_rad: float
    left_rad_s: float
    right_rad_s: float


@dataclasses.dataclass(frozen=True)
class CounterDiscontinuity:
    """
    How :class:`WheelEncoderTracker` joined the counts across a break.

    ``kind`` is ``'continued'`` (after a reconnect the board's counts went on: the
    ``counts`` turned during the ``gap_s`` are kept), ``'reset'`` (after a reconnect the
    board's counts started again from about zero; ``counts`` are the new raw counts, which
    are added, but what the wheels turned during the gap before the reset is lost) or
    ``'jump'`` (the counts jumped, after a reconnect or between readings, by more than any
    wheel turns, and kept agreeing with each other at the new place; ``counts`` are the
    jump: the angles carry on from the last good reading).
    """

    kind: str
    t_s: float
    gap_s: float
    counts: Tuple[int, int]


@dataclasses.dataclass
class TrackerStats:
    """
    Counters of a :class:`WheelEncoderTracker`.

    ``rejected``: readings dropped as damaged; ``repaired``: good readings that showed
    the reading before them was damaged (it had got through the speed check); the others
    count the kinds of :class:`CounterDiscontinuity`.
    """

    readings: int = 0
    rejected: int = 0
    repaired: int = 0
    continued: int = 0
    resets: int = 0
    jumps: int = 0


class _Reading(NamedTuple):
    t_s: float
    sent_s: float
    raw: Tuple[int, int]
    total: Tuple[int, int]


class WheelEncoderTracker:
    """
    Raw board counters to continuous wheel angles and speeds.

    Speeds are count deltas over the delta of the readings' arrival times. The first
    reading after construction or :meth:`rebase` gives no speed and returns None; after
    :meth:`rebase` the angle continues from the last one reported.

    With ``speed_limit_rad_s``, a reading whose counts moved further from the last good
    reading than ``speed_limit_rad_s`` allows in the longest time that can have passed
    between the two samples (from the last good reading's request to this reply), plus
    ``margin_counts``, is rejected with :class:`ImplausibleEncoderReading` and leaves the
    state alone: a damaged reply in which a digit became another digit still parses. A
    damaged reading small enough to pass is shown up by the next one, which is then taken
    against the reading before it, so the angles never keep its error. Which of the two
    is the damaged one: a reading that does not follow the last one, but does follow the
    one before it, is itself rejected when the last one lies on the way between the two
    (on both wheels): the wheels were there, the new reading overshot. If
    ``relatch_after`` rejected readings in a row agree with each other, the counts did
    jump (the board restarted): the tracker starts afresh there, the angles carrying on
    (a ``'jump'`` :class:`CounterDiscontinuity`).

    After :meth:`reconnected` the first reading is joined to the last one before the
    break: if it is a plausible continuation (within the speed limit over the time that
    passed), the counts turned during the break are kept and reported at once; if it is
    near zero (within what the wheels can have turned since the board answered again)
    and nearer to zero than to a continuation, the board reset its counters and the
    motion during the break is lost (an Arduino resets when its port is opened).
    """

    def __init__(self, protocol: MotorBoardProtocol,
                 speed_limit_rad_s: Optional[float] = None, margin_counts: int = 2,
                 relatch_after: int = 3) -> None:
        if speed_limit_rad_s is not None and not (
                math.isfinite(speed_limit_rad_s) and speed_limit_rad_s > 0.0):
            raise ValueError(f'speed limit must be positive, got {speed_limit_rad_s!r}')
        if isinstance(margin_counts, bool) or not isinstance(margin_counts, int) \
                or margin_counts < 0:
            raise ValueError(f'margin_counts must be an integer >= 0, got {margin_counts!r}')
        if isinstance(relatch_after, bool) or not isinstance(relatch_after, int) \
                or relatch_after < 1:
            raise ValueError(f'relatch_after must be an integer >= 1, got {relatch_after!r}')
        self.protocol = protocol
        self.speed_limit_rad_s = speed_limit_rad_s
        self.margin_counts = margin_counts
        self.relatch_after = relatch_after
        self.stats = TrackerStats()
        self._bits = protocol.counter_bits
        self._half = 1 << (self._bits - 1)
        self._counts_per_rad = 1.0 / protocol.counts_to_angle_rad(1.0)
        # the last reading taken, and the last one a later reading agreed with
        self._last: Optional[_Reading] = None
        self._confirmed: Optional[_Reading] = None
        self._rebase = False
        self._reconnected_s: Optional[float] = None
        self._suspects: List[_Reading] = []
        self._discontinuity: Optional[CounterDiscontinuity] = None

    # -- breaks --------------------------------------------------------------------

    def rebase(self) -> None:
        """Start over from the next reading, continuing the angles from the last ones."""
        self._rebase = True
        self._reconnected_s = None
        self._suspects = []

    def reconnected(self, t_s: float) -> None:
        """Tell that the board answers again since ``t_s`` after a break (a reconnect)."""
        if self._last is not None and not self._rebase:
            self._reconnected_s = t_s
        self._suspects = []

    def take_discontinuity(self) -> Optional[CounterDiscontinuity]:
        """Return how the last break was joined, once (None when nothing new)."""
        out, self._discontinuity = self._discontinuity, None
        return out

    # -- readings ------------------------------------------------------------------

    def _plausible(self, delta: Tuple[int, int], dt_s: float) -> bool:
        if self.speed_limit_rad_s is None:
            return True
        allowed = self.speed_limit_rad_s * self._counts_per_rad * max(dt_s, 0.0) \
            + self.margin_counts
        return abs(delta[0]) <= allowed and abs(delta[1]) <= allowed

    def _delta(self, raw: Tuple[int, int], since: _Reading) -> Tuple[int, int]:
        return (wrap_counter(raw[0] - since.raw[0], self._bits),
                wrap_counter(raw[1] - since.raw[1], self._bits))

    def _follows(self, raw: Tuple[int, int], t_s: float, since: _Reading) -> bool:
        """Tell whether counts ``raw`` replied at ``t_s`` can follow reading ``since``."""
        return self._plausible(self._delta(raw, since), t_s - since.sent_s)

    def _on_the_way(self, last: _Reading, confirmed: _Reading, raw: Tuple[int, int]) -> bool:
        """Tell whether ``last`` lies between ``confirmed`` and ``raw`` on both wheels."""
        to_last = self._delta(last.raw, confirmed)
        to_raw = self._delta(raw, confirmed)
        margin = self.margin_counts
        return all(min(0, d_raw) - margin <= d_last <= max(0, d_raw) + margin
                   for d_last, d_raw in zip(to_last, to_raw))

    def _restart(self, t_s: float, sent_s: float, raw: Tuple[int, int], kind: str,
                 counts: Tuple[int, int], turned: Tuple[int, int] = (0, 0)) -> None:
        """Take this reading as the new baseline: the angles go on from the last, + turned."""
        last = self._last
        self._discontinuity = CounterDiscontinuity(kind, t_s, t_s - last.t_s, counts)
        total = (last.total[0] + turned[0], last.total[1] + turned[1])
        self._last = self._confirmed = _Reading(t_s, sent_s, raw, total)
        self._suspects = []

    def _join_reconnect(self, t_s: float, sent_s: float, raw: Tuple[int, int]) -> bool:
        """Join the first reading after a reconnect; True if it continues the counts."""
        last = self._last
        delta = self._delta(raw, last)
        continues = self._follows(raw, t_s, last)
        near_zero = self._plausible(raw, t_s - self._reconnected_s)
        self._reconnected_s = None
        if continues and not (near_zero and max(map(abs, raw)) < max(map(abs, delta))):
            self.stats.continued += 1
            self._discontinuity = CounterDiscontinuity('continued', t_s, t_s - last.t_s,
                                                       delta)
            return True
        if near_zero:
            self.stats.resets += 1
            # counted from zero since the reset: that much turning is known
            self._restart(t_s, sent_s, raw, 'reset', raw, turned=raw)
        else:
            self.stats.jumps += 1
            self._restart(t_s, sent_s, raw, 'jump', delta)
        return False

    def _reject(self, t_s: float, sent_s: float, raw: Tuple[int, int]) -> None:
        """Reject a reading; after ``relatch_after`` agreeing ones, restart there."""
        last = self._last
        delta = self._delta(raw, last)
        if self._suspects and not self._follows(raw, t_s, self._suspects[-1]):
            self._suspects = []
        self._suspects.append(_Reading(t_s, sent_s, raw, last.total))
        if len(self._suspects) >= self.relatch_after:
            self.stats.jumps += 1
            self._restart(t_s, sent_s, raw, 'jump', delta)
            return
        self.stats.rejected += 1
        dt_s = t_s - last.sent_s
        speed = max(map(abs, delta)) / self._counts_per_rad / max(dt_s, 1e-9)
        raise ImplausibleEncoderReading(
            f'encoder reading {raw} is {delta} counts from the last good one {last.raw} '
            f'within {dt_s:.3f} s ({speed:.1f} rad/s, limit {self.speed_limit_rad_s} rad/s)')

    def update(self, t_s: float, left_raw: int, right_raw: int,
               sent_s: Optional[float] = None) -> Optional[WheelState]:
        """
        Feed one reading; return the wheel state, or None when it only sets the baseline.

        ``t_s`` is when the reply arrived, ``sent_s`` when its request went out (default
        ``t_s``): the board sampled its counters in between. Raises
        :class:`ImplausibleEncoderReading` for a reading no wheel can produce (the state
        is left as it was).
        """
        for value in (left_raw, right_raw):
            if not -self._half <= value < self._half:
                raise ValueError(f'raw counter value {value} outside the signed counter range')
        raw = (left_raw, right_raw)
        sent_s = t_s if sent_s is None else min(sent_s, t_s)
        last = self._last
        if last is None:
            # the first reading: the angle is the board's count
            self._last = self._confirmed = _Reading(t_s, sent_s, raw, raw)
            self.stats.readings += 1
            return None
        if t_s <= last.t_s:
            # two replies read in the same instant: no speed from a zero time delta
            return None
        self.stats.readings += 1
        if self._rebase:
            self._rebase = False
            self._last = self._confirmed = _Reading(t_s, sent_s, raw, last.total)
            self._suspects = []
            return None
        anchor = last
        if self._reconnected_s is not None:
            if not self._join_reconnect(t_s, sent_s, raw):
                return None
        elif not self._follows(raw, t_s, last):
            confirmed = self._confirmed
            if confirmed is None or confirmed is last \
                    or not self._follows(raw, t_s, confirmed) \
                    or self._on_the_way(last, confirmed, raw):
                self._reject(t_s, sent_s, raw)
                return None
            # the last reading was the damaged one: count from the one before it
            self.stats.repaired += 1
            anchor = confirmed
        delta = self._delta(raw, anchor)
        total = (anchor.total[0] + delta[0], anchor.total[1] + delta[1])
        self._confirmed = anchor
        self._last = _Reading(t_s, sent_s, raw, total)
        self._suspects = []
        dt_s = t_s - anchor.t_s
        to_rad = self.protocol.counts_to_angle_rad
        return WheelState(t_s, to_rad(total[0]), to_rad(total[1]),
                          to_rad(delta[0]) / dt_s, to_rad(delta[1]) / dt_s)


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
