"""
Fuse in stamp order, not arrival order: a short buffer in front of the estimators.

Wheel and gyro messages reach a fusion node in whatever order the transports deliver
them: an IMU stamped when it sampled arrives tens of milliseconds later than a wheel
reading of the same instant, and two messages of one stream may swap. The estimators are
wheel-clocked: at a wheel update they read the gyro's heading at the wheel stamp off the
gyro track, interpolated when a gyro sample after the stamp is in, extrapolated with the
latest rate when none is yet. So the same messages in another arrival order give another
result, and a filter that gates its updates can make a small difference a large one.

:class:`StampOrderBuffer` holds every message until the newest stamp seen (of either
stream) is ``delay_s`` past it, and releases them in stamp order; a wheel reading is
held further, until the gyro sample after it has been released (so its gyro heading is
always interpolated), at most until the newest stamp is ``delay_s + max_wheel_lag_s``
past it (so a silent gyro does not stop the wheels). Within those tolerances the
estimators then see the same sequence of calls whatever the arrival order; a message
older than what was already released is dropped and counted (``late``), an exact
duplicate of a stamp likewise (``duplicates``).
"""

from __future__ import annotations

from enum import Enum
import heapq
import math
from typing import Dict, List, NamedTuple, Optional, Tuple


class StreamKind(Enum):
    """The two input streams of the estimators."""

    GYRO = 'gyro'
    WHEELS = 'wheels'


GYRO = StreamKind.GYRO
WHEELS = StreamKind.WHEELS


class Released(NamedTuple):
    """
    One message, released in stamp order.

    ``kind`` is :data:`GYRO` (``a``: yaw [rad] or None, ``b``: yaw rate [rad/s] or None)
    or :data:`WHEELS` (``a``, ``b``: cumulative left and right wheel angles [rad]).
    """

    kind: StreamKind
    t_s: float
    a: Optional[float]
    b: Optional[float]


class StampOrderBuffer:
    """
    Release wheel and gyro messages in stamp order after a short hold (see module doc).

    Parameters
    ----------
    delay_s
        How far the newest stamp must be past a message before it is released [s]: the
        largest lateness (of a message after a newer one of either stream) it absorbs.
    max_wheel_lag_s
        How much longer a wheel reading may wait for the gyro sample after it [s]; one
        gyro period or more (0.12 s covers a 10 Hz IMU).

    """

    def __init__(self, delay_s: float = 0.05, max_wheel_lag_s: float = 0.12) -> None:
        for name, value in (('delay_s', delay_s), ('max_wheel_lag_s', max_wheel_lag_s)):
            if isinstance(value, bool) or not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        self._delay_s = float(delay_s)
        self._lag_s = float(max_wheel_lag_s)
        self._heaps: Dict[StreamKind, List[Tuple[float, Optional[float], Optional[float]]]] = {
            GYRO: [], WHEELS: []}
        self._newest: Optional[float] = None
        self._released: Dict[StreamKind, Optional[float]] = {GYRO: None, WHEELS: None}
        self._pending_stamps: Dict[StreamKind, set] = {GYRO: set(), WHEELS: set()}
        self.late = 0
        self.duplicates = 0

    @property
    def delay_s(self) -> float:
        """Return the hold of every message [s]."""
        return self._delay_s

    def __len__(self) -> int:
        """Return the number of messages held."""
        return len(self._heaps[GYRO]) + len(self._heaps[WHEELS])

    def clear(self) -> None:
        """Drop everything held and forget the stamps (after a time jump or a reset)."""
        for kind in (GYRO, WHEELS):
            self._heaps[kind].clear()
            self._pending_stamps[kind].clear()
            self._released[kind] = None
        self._newest = None

    def push_gyro(self, t_s: float, yaw_rad: Optional[float] = None,
                  yaw_rate_rad_s: Optional[float] = None) -> List[Released]:
        """Take one gyro message; return what is now due, in stamp order."""
        return self._push(GYRO, t_s, yaw_rad, yaw_rate_rad_s)

    def push_wheels(self, t_s: float, left_rad: float, right_rad: float) -> List[Released]:
        """Take one wheel reading; return what is now due, in stamp order."""
        return self._push(WHEELS, t_s, left_rad, right_rad)

    def flush(self) -> List[Released]:
        """Release everything held, in stamp order (at the end of a log or a shutdown)."""
        return self._release(math.inf, math.inf)

    def _push(self, kind: StreamKind, t_s: float, a: Optional[float], b: Optional[float]
              ) -> List[Released]:
        if not math.isfinite(t_s):
            raise ValueError(f'stamp must be finite, got {t_s!r}')
        released = self._released[kind]
        if released is not None and t_s <= released:
            if t_s == released:
                self.duplicates += 1
            else:
                self.late += 1
            return []
        if t_s in self._pending_stamps[kind]:
            self.duplicates += 1
            return []
        self._pending_stamps[kind].add(t_s)
        heapq.heappush(self._heaps[kind], (t_s, a, b))
        if self._newest is None or t_s > self._newest:
            self._newest = t_s
        mark = self._newest - self._delay_s
        return self._release(mark, mark - self._lag_s)

    def _release(self, mark: float, wheel_mark: float) -> List[Released]:
        out: List[Released] = []
        gyro = self._heaps[GYRO]
        wheels = self._heaps[WHEELS]
        while True:
            last_g = self._released[GYRO]
            t_w = wheels[0][0] if wheels else math.inf
            # A wheel reading is ready once the gyro sample after it is out (its gyro
            # heading is then interpolated), or once it waited max_wheel_lag_s for it.
            has_after = last_g is not None and last_g >= t_w
            if gyro and gyro[0][0] <= mark and (gyro[0][0] < t_w or not has_after):
                out.append(self._pop(GYRO))
            elif wheels and t_w <= mark and (has_after or t_w <= wheel_mark):
                out.append(self._pop(WHEELS))
            else:
                return out

    def _pop(self, kind: StreamKind) -> Released:
        t_s, a, b = heapq.heappop(self._heaps[kind])
        self._pending_stamps[kind].discard(t_s)
        self._released[kind] = t_s
        return Released(kind, t_s, a, b)
