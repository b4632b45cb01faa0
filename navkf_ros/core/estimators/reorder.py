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
from typing import Any, Callable, Dict, List, Mapping, NamedTuple, Optional, Tuple

from navkf_ros.core.estimators.errors import EstimatorError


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
    Fuse every message in stamp order as soon as it can be, whatever the arrival order.

    The fusion order is stamp order, with each wheel reading just after the first gyro
    sample stamped at or after it (within ``max_wheel_lag_s``), so that its gyro heading
    is interpolated, never extrapolated. A gyro sample is fused the moment it arrives; a
    wheel reading newer than every gyro sample is held (``hold``) until the gyro sample
    after it arrives and then fused with it, or until the caller calls :meth:`release`
    (the gyro is late or silent). A message that belongs before what was already fused
    rewinds: the estimators are restored to a snapshot from before its place and the
    history from there is fused again in the new order. So the end state depends only on
    the messages, not on the order they came in, as long as none is later than
    ``history_s`` behind the newest stamp: older ones are dropped and counted (``late``),
    like exact duplicates of a stamp in the history (``duplicates``).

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
        self._held: List[Entry] = []
        self._floor: Optional[Tuple[float, int, float]] = None
        self._newest: Optional[float] = None
        self._newest_gyro = -math.inf
        #: The held wheel readings the last :meth:`push` or :meth:`release` fused.
        self.released: List[Entry] = []
        self.late = 0
        self.duplicates = 0
        self.rewinds = 0
        self.refused = 0

    @property
    def history_s(self) -> float:
        """Return how far back a late message is still fused in order [s]."""
        return self._history_s

    @property
    def newest_gyro_s(self) -> float:
        """Return the newest gyro stamp taken (-inf before the first)."""
        return self._newest_gyro

    @property
    def held(self) -> int:
        """Return the number of wheel readings held for the gyro sample after them."""
        return len(self._held)

    def __len__(self) -> int:
        """Return the number of messages in the history (fused ones)."""
        return len(self._entries)

    def clear(self) -> None:
        """Forget the history and what is held (after the caller reset the estimators)."""
        self._entries.clear()
        self._held.clear()
        self.released = []
        self._floor = None
        self._newest = None
        self._newest_gyro = -math.inf

    def barrier(self) -> None:
        """
        Start the history at the estimators' present state (after the caller changed it).

        For a change that is no message (``set_pose``): a rewind to a snapshot from
        before it would undo it. The fused history is forgotten, so a message that sorts
        before the newest one fused is dropped as late (counted in :attr:`late`) instead
        of replayed over the change. Held wheel readings stay held.
        """
        if self._entries:
            self._floor = self._entries[-1].key()
            self._entries.clear()

    def push(self, kind: StreamKind, t_s: float, a: Optional[float], b: Optional[float],
             tag: Any = None, hold: bool = True) -> Optional[Entry]:
        """
        Take one message; return its :class:`Entry` (None: dropped and counted).

        A gyro sample is fused now, with the held wheel readings it is the sample after
        (in :attr:`released`). A wheel reading is fused now unless ``hold`` and no gyro
        sample at or after its stamp is in: then it is held (``entry in`` nothing yet,
        :attr:`held` counts it) and fused later.

        Raises
        ------
        ValueError
            ``t_s`` is not finite.

        """
        if not math.isfinite(t_s):
            raise ValueError(f'stamp must be finite, got {t_s!r}')
        self.released = []
        entries = self._entries
        entry = Entry(kind, t_s, a, b, tag)
        if any(e.t_s == t_s and e.kind is kind for e in entries) \
                or any(e.t_s == t_s for e in self._held if kind is WHEELS):
            self.duplicates += 1
            return None
        if kind is WHEELS:
            entry.anchor = next((e.t_s for e in entries if e.kind is GYRO
                                 and t_s <= e.t_s <= t_s + self._lag_s), None)
        if self._floor is not None and entry.key() <= self._floor:
            self.late += 1
            return None
        if self._newest is None or t_s > self._newest:
            self._newest = t_s
        if kind is WHEELS:
            if hold and t_s > self._newest_gyro:
                self._held.append(entry)
                return entry
            self._insert([entry])
            return entry if self._fused(entry) else None
        self._newest_gyro = max(self._newest_gyro, t_s)
        for e in entries:
            if e.kind is WHEELS and e.t_s <= t_s <= e.t_s + self._lag_s \
                    and (e.anchor is None or e.anchor > t_s):
                e.anchor = t_s
        due = [e for e in self._held if e.t_s <= t_s]
        if due:
            self._held = [e for e in self._held if e.t_s > t_s]
            for e in due:
                if t_s <= e.t_s + self._lag_s:
                    e.anchor = t_s
        self._insert([entry] + due)
        self.released = [e for e in due if self._fused(e)]
        return entry if self._fused(entry) else None

    def release(self) -> List[Entry]:
        """Fuse every held wheel reading now (the gyro is late or silent); return them."""
        due, self._held = self._held, []
        if due:
            self._insert(due)
        self.released = [e for e in due if self._fused(e)]
        return self.released

    def is_held(self, entry: Entry) -> bool:
        """Return whether ``entry`` is a wheel reading still waiting to be fused."""
        return any(e is entry for e in self._held)

    def _fused(self, entry: Entry) -> bool:
        return any(e is entry for e in reversed(self._entries))

    def _insert(self, added: List[Entry]) -> None:
        entries = self._entries
        new = sorted(entries + added, key=Entry.key)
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
        self._prune()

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


class EstimatorSet:
    """
    The ``apply``, ``snapshot`` and ``restore`` of a :class:`RewindReplay` for estimators.

    ``apply`` hands an :class:`Entry` to every estimator; a wheel reading's ``result`` is
    ``{name: whether that estimator advanced}``. An :class:`EstimatorError` refuses the
    entry and is passed to ``on_refused(entry, error)``.
    """

    def __init__(self, estimators: Mapping[str, Any],
                 on_refused: Optional[Callable[[Entry, Exception], None]] = None) -> None:
        self.estimators = estimators
        self._on_refused = on_refused

    def apply(self, entry: Entry) -> bool:
        """Fuse one message into every estimator (False: refused)."""
        try:
            if entry.kind is GYRO:
                for est in self.estimators.values():
                    est.update_gyro(entry.t_s, yaw_rad=entry.a, yaw_rate_rad_s=entry.b)
            else:
                entry.result = {name: est.update_wheels(entry.t_s, entry.a, entry.b)
                                for name, est in self.estimators.items()}
        except EstimatorError as exc:
            if self._on_refused is not None:
                self._on_refused(entry, exc)
            return False
        return True

    def snapshot(self) -> List[Dict[str, Any]]:
        """Return every estimator's :meth:`~Estimator.snapshot`."""
        return [est.snapshot() for est in self.estimators.values()]

    def restore(self, states: List[Dict[str, Any]]) -> None:
        """Put back what :meth:`snapshot` returned."""
        for est, state in zip(self.estimators.values(), states):
            est.restore(state)
