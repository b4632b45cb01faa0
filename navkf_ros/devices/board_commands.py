"""
What the motor bridge keeps about the board's own loop: its PID gains, stalled wheels.

Pure code, driven by the caller's clock, used by
:class:`~navkf_ros.devices.motor_bridge_logic.MotorBridgeLogic`:

- :class:`GainsKeeper`: the firmware forgets gains set with ``u`` at every reset (an
  Arduino resets when its port is opened), so the bridge sends its ``pid_gains`` after
  every connect and every detected reset, and holds the motors stopped until the board
  answered ``OK``; a ``u`` that got no ``OK`` is sent again every ``retry_s``.
- :class:`StallMonitor`: a wheel commanded to move that does not move (below the board's
  deadband, a jammed wheel, a dead motor driver, gains that cannot drive it) is reported
  with the counts: the command [counts per frame] and what the wheel moved over the window.
- :func:`discontinuity_text`: the log line for a break in the encoder counts.
"""

from __future__ import annotations

import collections
import math
from typing import Deque, List, Optional, Sequence, Tuple

from navkf_ros.devices.motor_board import check_pid_gains, wrap_counter
from navkf_ros.devices.wheel_encoders import CounterDiscontinuity, DiscontinuityKind

#: a u without OK is sent again after this long [s]
GAINS_RETRY_S = 1.0


class GainsKeeper:
    """The PID gains the board must run, and whether it acknowledged them since its reset."""

    def __init__(self, gains: Sequence[int], retry_s: float = GAINS_RETRY_S) -> None:
        self.gains = check_pid_gains(gains)
        self.retry_s = float(retry_s)
        #: the board answered OK to u since its last reset
        self.acknowledged = False
        #: u sent, and u that got no OK, since the bridge started
        self.sent = 0
        self.failures = 0
        #: failures since the last OK
        self.failures_in_a_row = 0
        self._due_s: Optional[float] = None

    @property
    def text(self) -> str:
        """Return the command as the board sees it (``u Kp:Kd:Ki:Ko``)."""
        return 'u ' + ':'.join(str(g) for g in self.gains)

    def board_reset(self, t_s: float) -> None:
        """Note that the board (re)started at ``t_s``: its gains are the defaults again."""
        self.acknowledged = False
        self._due_s = t_s

    def forget(self) -> None:
        """Forget the board (port closed): nothing is due until the next connect."""
        self.acknowledged = False
        self._due_s = None

    def due(self, t_s: float) -> bool:
        """Tell whether ``u`` is to be sent now."""
        return not self.acknowledged and self._due_s is not None and t_s >= self._due_s

    def on_sent(self) -> None:
        """``u`` was queued; wait for its reply."""
        self.sent += 1
        self._due_s = None

    def on_ack(self) -> None:
        """Note that the board answered ``OK``."""
        self.acknowledged = True
        self.failures_in_a_row = 0

    def on_failure(self, t_s: float) -> None:
        """No ``OK`` (no reply, a refused or damaged one): send it again later."""
        self.failures += 1
        self.failures_in_a_row += 1
        self._due_s = t_s + self.retry_s


class WheelStall:
    """A wheel that did not move: ``commanded`` counts per frame, ``moved`` in ``window_s``."""

    def __init__(self, wheel: str, commanded: int, moved: int, window_s: float) -> None:
        self.wheel = wheel
        self.commanded = commanded
        self.moved = moved
        self.window_s = window_s

    def __str__(self) -> str:
        """Say what the wheel was told and what it did."""
        return (f'{self.wheel} wheel commanded {self.commanded} counts/frame moved '
                f'{self.moved} counts in {self.window_s:.1f} s')


class StallMonitor:
    """
    Report a wheel commanded to move that does not move.

    A wheel is stalled when it was commanded the same direction (non-zero counts per
    frame) for the whole ``window_s`` and moved, in that direction, less than the smallest
    command of the window: less than one frame's worth over the whole window.
    """

    WHEELS = ('left', 'right')

    def __init__(self, window_s: float) -> None:
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise ValueError(f'stall_window must be positive, got {window_s!r}')
        self.window_s = float(window_s)
        self._history: Tuple[Deque[Tuple[float, int, int]], ...] = (
            collections.deque(), collections.deque())
        self.stalled: List[Optional[WheelStall]] = [None, None]
        #: times a wheel was found stalled (a new stall, not every reading of it)
        self.stalls = 0

    def clear(self) -> None:
        """Forget the history (port closed, board reset)."""
        for history in self._history:
            history.clear()
        self.stalled = [None, None]

    def update(self, t_s: float, raw_counts: Sequence[int], commanded: Sequence[int]) -> None:
        """Take one encoder reading (raw counts) and the command in force [counts per frame]."""
        for i, history in enumerate(self._history):
            cmd = int(commanded[i])
            if cmd == 0 or (history and (history[-1][2] > 0) != (cmd > 0)):
                history.clear()
                self.stalled[i] = None
            if cmd == 0:
                continue
            history.append((t_s, int(raw_counts[i]), cmd))
            while len(history) >= 2 and history[1][0] <= t_s - self.window_s:
                history.popleft()
            first_s, first_count, _ = history[0]
            if first_s > t_s - self.window_s:
                continue
            moved = wrap_counter(int(raw_counts[i]) - first_count)
            least = min(abs(c) for _, _, c in history)
            if (moved if cmd > 0 else -moved) < least:
                if self.stalled[i] is None:
                    self.stalls += 1
                self.stalled[i] = WheelStall(self.WHEELS[i], cmd, moved, t_s - first_s)
            else:
                self.stalled[i] = None

    @property
    def text(self) -> str:
        """Return the stalled wheels, '' when none."""
        return '; '.join(str(s) for s in self.stalled if s is not None)


def discontinuity_text(note: CounterDiscontinuity, to_rad) -> Tuple[bool, str]:
    """Return (is a warning, text) for a break in the counts the tracker joined."""
    if note.kind == DiscontinuityKind.CONTINUED:
        return False, (
            f'encoder counts went on across the {note.gap_s:.2f} s break: keeping '
            f'{note.counts[0]} {note.counts[1]} counts ({to_rad(note.counts[0]):.3f} '
            f'{to_rad(note.counts[1]):.3f} rad) turned meanwhile')
    if note.kind == DiscontinuityKind.RESET:
        return True, (
            f'the board reset its encoder counts (now {note.counts[0]} '
            f'{note.counts[1]}): wheel motion during the {note.gap_s:.2f} s break is '
            'lost; angles carry on from the last published ones')
    return True, (
        f'encoder counts jumped by {note.counts[0]} {note.counts[1]} and stayed '
        f'there (board restarted?): motion over the last {note.gap_s:.2f} s is '
        'lost; angles carry on from the last published ones')
