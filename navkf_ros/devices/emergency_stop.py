"""
A latched emergency stop with an explicit re-arm, and a dead-man heartbeat.

Pure code, driven by the caller's clock (:class:`EmergencyStop`); ``motor_bridge`` feeds
it the ``estop`` topic, the ``~/estop`` and ``~/release`` services and its clock, and
refuses every wheel command while :attr:`EmergencyStop.latched`.

The rules (``doc/safety.md``):

- Any stop request latches: ``estop: true`` on the topic, a ``~/estop`` call with
  ``data: true``, a stale heartbeat, or ``start_latched``. A latched stop stays latched
  whatever happens next (the topic going back to ``false``, a reconnect, a board reset).
- Only a release clears it, and a release is refused while any stop *source* still
  holds: the topic's last value is ``true``, or the heartbeat is stale. A stop that
  arrives after a release latches again: requests are taken in the order they arrive,
  and a release is one atomic decision, so a stop never loses to a release.
- The heartbeat (``heartbeat_timeout_s`` > 0, off by default): the stop source (a
  button node, a remote) must publish ``estop: false`` at least that often; with no
  ``false`` for longer, the stop latches (a dead-man switch). From start-up it has one
  timeout to send its first one.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import List, Optional, Tuple


class StopSource(enum.Enum):
    """What latched the stop."""

    TOPIC = 'topic'
    SERVICE = 'service'
    HEARTBEAT = 'heartbeat'
    START = 'start_latched'

    def __str__(self) -> str:
        return self.value


@dataclasses.dataclass(frozen=True)
class StopCause:
    """Why the stop is latched: its source, who asked for it (as far as known) and when."""

    source: StopSource
    who: str
    since_s: float

    def text(self, now_s: float) -> str:
        """Return the cause as one line, with how long ago it latched."""
        return f'{self.source} by {self.who}, {now_s - self.since_s:.1f} s ago'


class EmergencyStop:
    """
    The latch (see the module docstring).

    Parameters
    ----------
    heartbeat_timeout_s
        Longest time between two ``false`` on the topic [s]; 0 turns the dead-man off.
    start_latched
        Start latched (an explicit release is needed before the first command).
    t_s
        The clock at start-up [s]: the heartbeat's first deadline counts from here.

    """

    def __init__(self, heartbeat_timeout_s: float = 0.0, start_latched: bool = False,
                 t_s: float = 0.0) -> None:
        if not (math.isfinite(heartbeat_timeout_s) and heartbeat_timeout_s >= 0.0):
            raise ValueError(
                f'heartbeat_timeout_s must be >= 0, got {heartbeat_timeout_s!r}')
        self.heartbeat_timeout_s = float(heartbeat_timeout_s)
        #: the cause that latched the stop (the first one since the last release)
        self.cause: Optional[StopCause] = None
        #: the topic's last value and its publisher (None before the first message)
        self.topic_value: Optional[bool] = None
        self.topic_who = ''
        self._heartbeat_s = float(t_s)
        self.counters = {'stops': 0, 'releases': 0, 'releases_refused': 0,
                         'heartbeat_timeouts': 0}
        if start_latched:
            self._latch(StopSource.START, 'parameter start_latched', t_s)

    @property
    def latched(self) -> bool:
        """Return True while the stop holds (every command refused)."""
        return self.cause is not None

    @property
    def heartbeat_enabled(self) -> bool:
        """Return True when the dead-man heartbeat is on."""
        return self.heartbeat_timeout_s > 0.0

    def heartbeat_age_s(self, t_s: float) -> float:
        """Return the time since the last ``false`` (or since start-up) [s]."""
        return t_s - self._heartbeat_s

    def _latch(self, source: StopSource, who: str, t_s: float) -> bool:
        if self.cause is not None:
            return False
        self.cause = StopCause(source, who, t_s)
        self.counters['stops'] += 1
        return True

    def on_topic(self, stop: bool, t_s: float, who: str = 'unknown publisher') -> bool:
        """Take one ``estop`` message; return True when it latched the stop now."""
        self.topic_value = bool(stop)
        self.topic_who = who
        if stop:
            return self._latch(StopSource.TOPIC, who, t_s)
        self._heartbeat_s = max(self._heartbeat_s, t_s)
        return False

    def name_topic_publisher(self, who: str) -> None:
        """Name the topic's publisher once known (the graph can learn it after a message)."""
        self.topic_who = who
        self.name_cause(StopSource.TOPIC, who)

    def name_cause(self, source: StopSource, who: str) -> None:
        """Name who latched the stop, when it was ``source`` (found out after the fact)."""
        if self.cause is not None and self.cause.source == source:
            self.cause = dataclasses.replace(self.cause, who=who)

    def request_stop(self, t_s: float, who: str) -> bool:
        """Latch on a service request; return True when it latched the stop now."""
        return self._latch(StopSource.SERVICE, who, t_s)

    def heartbeat_stale(self, t_s: float) -> bool:
        """Return True when the heartbeat is on and its last ``false`` is too old."""
        return self.heartbeat_enabled and \
            self.heartbeat_age_s(t_s) > self.heartbeat_timeout_s

    def check(self, t_s: float) -> bool:
        """Latch when the heartbeat is stale; return True when it latched the stop now."""
        if not self.heartbeat_stale(t_s):
            return False
        latched = self._latch(StopSource.HEARTBEAT, f'no estop heartbeat for '
                              f'{self.heartbeat_timeout_s:g} s (dead-man)', t_s)
        if latched:
            self.counters['heartbeat_timeouts'] += 1
        return latched

    def holding(self, t_s: float) -> List[str]:
        """Return the stop sources that still hold (a release is refused while any does)."""
        held = []
        if self.topic_value:
            held.append(f'topic estop is still true (last from {self.topic_who})')
        if self.heartbeat_stale(t_s):
            held.append(f'no estop heartbeat for {self.heartbeat_age_s(t_s):.1f} s '
                        f'(timeout {self.heartbeat_timeout_s:g} s)')
        return held

    def release(self, t_s: float, who: str = 'service ~/release') -> Tuple[bool, str]:
        """Re-arm when no stop source holds; return (released, why)."""
        self.check(t_s)
        held = self.holding(t_s)
        if held:
            self.counters['releases_refused'] += 1
            return False, 'release refused: ' + '; '.join(held)
        if self.cause is None:
            return True, 'not stopped'
        cause = self.cause
        self.cause = None
        self.counters['releases'] += 1
        return True, f'released by {who} (was: {cause.text(t_s)})'
