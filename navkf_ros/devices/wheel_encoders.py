"""
Raw encoder counters of a motor board to continuous wheel angles and speeds.

:class:`WheelEncoderTracker` unwraps the board's 32-bit counters, rejects readings no
wheel could produce (a digit damaged on the wire still parses), and keeps the angles
continuous across reconnects (the board's counts went on, or it reset them). Pure code,
driven by the caller's clock.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import List, NamedTuple, Optional, Tuple

from navkf_ros.devices.motor_board import MotorBoardError, MotorBoardProtocol, wrap_counter


class ImplausibleEncoderReading(MotorBoardError):
    """An encoder reading that implies a wheel faster than any wheel turns: a damaged reply."""


class WheelState(NamedTuple):
    """Both wheels at one encoder reading: angles [rad] and speeds [rad/s]."""

    t_s: float
    left_rad: float
    right_rad: float
    left_rad_s: float
    right_rad_s: float


class DiscontinuityKind(enum.Enum):
    """How a break in the counts was joined (see :class:`CounterDiscontinuity`)."""

    CONTINUED = 'continued'
    RESET = 'reset'
    JUMP = 'jump'

    def __str__(self) -> str:
        """Return the kind's name."""
        return self.value


@dataclasses.dataclass(frozen=True)
class CounterDiscontinuity:
    """
    How :class:`WheelEncoderTracker` joined the counts across a break.

    ``kind`` is a :class:`DiscontinuityKind`: ``CONTINUED`` (after a reconnect the board's
    counts went on: the ``counts`` turned during the ``gap_s`` are kept), ``RESET`` (after
    a reconnect the board's counts started again from about zero; ``counts`` are the new
    raw counts, which are added, but what the wheels turned during the gap before the
    reset is lost) or
    ``JUMP`` (the counts jumped, after a reconnect or between readings, by more than any
    wheel turns, and kept agreeing with each other at the new place; ``counts`` are the
    jump: the angles carry on from the last good reading).
    """

    kind: DiscontinuityKind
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
    reading after construction gives no speed and returns None.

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
    (a ``JUMP`` :class:`CounterDiscontinuity`).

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
        self._reconnected_s: Optional[float] = None
        self._suspects: List[_Reading] = []
        self._discontinuity: Optional[CounterDiscontinuity] = None

    # -- breaks --------------------------------------------------------------------

    def reconnected(self, t_s: float) -> None:
        """Tell that the board answers again since ``t_s`` after a break (a reconnect)."""
        if self._last is not None:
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

    def _restart(self, t_s: float, sent_s: float, raw: Tuple[int, int], kind: DiscontinuityKind,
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
            self._discontinuity = CounterDiscontinuity(
                DiscontinuityKind.CONTINUED, t_s, t_s - last.t_s, delta)
            return True
        if near_zero:
            self.stats.resets += 1
            # counted from zero since the reset: that much turning is known
            self._restart(t_s, sent_s, raw, DiscontinuityKind.RESET, raw, turned=raw)
        else:
            self.stats.jumps += 1
            self._restart(t_s, sent_s, raw, DiscontinuityKind.JUMP, delta)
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
            self._restart(t_s, sent_s, raw, DiscontinuityKind.JUMP, delta)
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
