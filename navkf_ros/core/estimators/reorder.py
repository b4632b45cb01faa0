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
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Tuple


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


class Entry:
    """
    One message in the history of a :class:`RewindReplay`.

    ``kind``, ``t_s``, ``a``, ``b`` as in :class:`Released`; ``tag`` is the caller's (a ROS
    stamp, say); ``result`` is what the caller's ``apply`` stored on its last fusion;
    ``anchor`` is the stamp of the gyro sample a wheel reading is fused after (None: no
    gyro sample within ``max_wheel_lag_s`` after it yet).
    """

    __slots__ = ('kind', 't_s', 'a', 'b', 'tag', 'result', 'anchor', 'snap')

    def __init__(self, kind: StreamKind, t_s: float, a: Optional[float], b: Optional[float],
                 tag: Any = None) -> None:
        self.kind = kind
        self.t_s = t_s
        self.a = a
        self.b = b
        self.tag = tag
        self.result: Any = None
        self.anchor: Optional[float] = None
        self.snap: Any = None

    def key(self) -> Tuple[float, int, float]:
        """Return the sort key of the fusion order (see :class:`RewindReplay`)."""
        if self.kind is GYRO:
            return (self.t_s, 0, self.t_s)
        return (self.t_s if self.anchor is None else self.anchor, 1, self.t_s)


class RewindReplay:
    """
    Fuse every message at once, in stamp order whatever the arrival order: rewind, replay.

    The fusion order is stamp order, with each wheel reading just after the first gyro
    sample stamped at or after it (within ``max_wheel_lag_s``), so that its gyro heading
    is interpolated, never extrapolated, once that sample is in. A message is fused the
    moment it arrives: appended when it belongs at the end; otherwise the estimators are
    restored to a snapshot from before its place and the history from there is fused
    again in the new order (a wheel reading fused before the gyro sample after it arrived
    is fused again once it has). So the end state depends only on the messages, not on
    the order they came in, as long as none is later than ``history_s`` behind the newest
    stamp: older ones are dropped and counted (``late``), like exact duplicates of a
    stamp in the history (``duplicates``).

    The caller fuses: ``apply(entry)`` hands one :class:`Entry` to the estimators and
    returns False when they refused it (the entry then leaves the history);
    ``snapshot()`` returns a copy of the estimators' state and ``restore(state)`` puts one
    back. Snapshots are taken before every wheel reading (gyro samples between are fused
    again from the one before), and at least every ``snapshot_every_s`` of stamps.
    """

    def __init__(self, apply: Callable[[Entry], bool], snapshot: Callable[[], Any],
                 restore: Callable[[Any], None], history_s: float = 0.5,
                 max_wheel_lag_s: float = 0.12, snapshot_every_s: float = 0.1,
                 max_entries: int = 4096) -> None:
        for name, value in (('history_s', history_s), ('max_wheel_lag_s', max_wheel_lag_s),
                            ('snapshot_every_s', snapshot_every_s)):
            if isinstance(value, bool) or not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        if max_entries < 2:
            raise ValueError(f'max_entries must be >= 2, got {max_entries!r}')
        self._apply = apply
        self._snapshot = snapshot
        self._restore = restore
        self._history_s = float(history_s)
        self._lag_s = float(max_wheel_lag_s)
        self._snap_every_s = float(snapshot_every_s)
        self._max = int(max_entries)
        self._entries: List[Entry] = []
        self._floor: Optional[Tuple[float, int, float]] = None
        self._newest: Optional[float] = None
        self.late = 0
        self.duplicates = 0
        self.rewinds = 0
        self.refused = 0

    @property
    def history_s(self) -> float:
        """Return how far back a late message is still fused in order [s]."""
        return self._history_s

    @property
    def newest_s(self) -> Optional[float]:
        """Return the newest stamp fused (None before the first)."""
        return self._newest

    def __len__(self) -> int:
        """Return the number of messages in the history."""
        return len(self._entries)

    def clear(self) -> None:
        """Forget the history (after the caller reset the estimators)."""
        self._entries.clear()
        self._floor = None
        self._newest = None

    def push(self, kind: StreamKind, t_s: float, a: Optional[float], b: Optional[float],
             tag: Any = None) -> Optional[Entry]:
        """
        Fuse one message now; return its :class:`Entry` (None: dropped and counted).

        Raises
        ------
        ValueError
            ``t_s`` is not finite.

        """
        if not math.isfinite(t_s):
            raise ValueError(f'stamp must be finite, got {t_s!r}')
        entries = self._entries
        entry = Entry(kind, t_s, a, b, tag)
        if any(e.t_s == t_s and e.kind is kind for e in entries):
            self.duplicates += 1
            return None
        if kind is WHEELS:
            entry.anchor = next((e.t_s for e in entries if e.kind is GYRO
                                 and t_s <= e.t_s <= t_s + self._lag_s), None)
        if self._floor is not None and entry.key() <= self._floor:
            self.late += 1
            return None
        if kind is GYRO:
            for e in entries:
                if e.kind is WHEELS and e.t_s <= t_s <= e.t_s + self._lag_s \
                        and (e.anchor is None or e.anchor > t_s):
                    e.anchor = t_s
        new = sorted(entries + [entry], key=Entry.key)
        i = 0
        n = len(entries)
        while i < n and new[i] is entries[i]:
            i += 1
        if i < n:
            # Rewind to the newest snapshot from before the first change; fuse on from it.
            # (entries[0] always has one, and the entries before i did not move.)
            if entries[i].snap is not None:
                self._restore(entries[i].snap)
                new[i].snap = True   # forces a snapshot below
            else:
                i -= 1
                while new[i].snap is None:
                    i -= 1
                self._restore(new[i].snap)
            self.rewinds += 1
        self._entries = self._fuse(new, i)
        if self._newest is None or t_s > self._newest:
            self._newest = t_s
        self._prune()
        return entry if entry in self._entries else None

    def _fuse(self, entries: List[Entry], start: int) -> List[Entry]:
        kept = entries[:start]
        last_snap = next((e.t_s for e in reversed(kept) if e.snap is not None), -math.inf)
        for e in entries[start:]:
            if not kept or e.snap is not None or e.kind is WHEELS \
                    or e.t_s - last_snap >= self._snap_every_s:
                e.snap = self._snapshot()
                last_snap = e.t_s
            if self._apply(e):
                kept.append(e)
            else:
                self.refused += 1
                if e.snap is not None:
                    self._restore(e.snap)   # nothing of it is left in the state
        return kept

    def _prune(self) -> None:
        entries = self._entries
        cutoff = self._newest - self._history_s
        k = 0
        for idx, e in enumerate(entries):
            if e.t_s > cutoff and len(entries) - idx <= self._max:
                break
            if e.snap is not None:
                k = idx
        if k:
            self._floor = entries[k - 1].key()
            del entries[:k]
