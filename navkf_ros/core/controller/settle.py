"""
Measured standstill and stalled wheels: what the tracker's end of a goal rests on.

A motor board's PID lags the command: when the command reaches zero the wheels may still
turn. :class:`Standstill` says when the odometry's own speed (the twist the controller
receives, not the command) has stayed below small thresholds for a dwell time; the goal
is declared reached only then. :class:`StallWatch` says when a command the wheels should
follow (at or above the speed floors) has produced no measured motion for a while: the
board cannot execute it, and repeating it forever would not help.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple


class Standstill:
    """
    Measured standstill held for a dwell time.

    Parameters
    ----------
    linear_m_s, angular_rad_s
        Largest ``|v|`` [m/s] and ``|w|`` [rad/s] that count as standing still.
    dwell_s
        How long they must hold [s].

    """

    def __init__(self, linear_m_s: float, angular_rad_s: float, dwell_s: float) -> None:
        self.linear_m_s = linear_m_s
        self.angular_rad_s = angular_rad_s
        self.dwell_s = dwell_s
        self._since: Optional[float] = None

    def reset(self) -> None:
        """Forget the dwell (motion was commanded)."""
        self._since = None

    def still(self, twist: Tuple[float, float]) -> bool:
        """Return True when ``twist`` (v, w) is below the thresholds."""
        return abs(twist[0]) <= self.linear_m_s and abs(twist[1]) <= self.angular_rad_s

    def update(self, twist: Tuple[float, float], t_s: float) -> bool:
        """Feed the measured twist at ``t_s``; True once still for the whole dwell."""
        if not self.still(twist):
            self._since = None
            return False
        if self._since is None:
            self._since = t_s
        return t_s - self._since >= self.dwell_s - 1e-9


class StallWatch:
    """
    A command at or above the floors with no measured motion, for ``stall_s``.

    Parameters
    ----------
    floor_v_m_s, floor_w_rad_s
        The tracker's speed floors: a command at least this large should move the robot.
    still
        What counts as no motion (a :class:`Standstill`, its thresholds only).
    stall_s
        How long such a command may go without motion [s].

    """

    def __init__(self, floor_v_m_s: float, floor_w_rad_s: float, still: Standstill,
                 stall_s: float) -> None:
        self._floor_v = floor_v_m_s
        self._floor_w = floor_w_rad_s
        self._still = still
        self.stall_s = stall_s
        self._since: Optional[float] = None

    def reset(self) -> None:
        """Forget the watch (a new goal, a new phase)."""
        self._since = None

    def update(self, command: Tuple[float, float], twist: Tuple[float, float],
               t_s: float) -> float:
        """Feed the command sent and the measured twist; return how long it has stalled [s]."""
        v, w = command
        moving_cmd = (self._floor_v > 0.0 and abs(v) >= self._floor_v * (1.0 - 1e-6)) or \
            (self._floor_w > 0.0 and abs(w) >= self._floor_w * (1.0 - 1e-6))
        if not moving_cmd or not self._still.still(twist):
            self._since = None
            return 0.0
        if self._since is None:
            self._since = t_s
        return t_s - self._since


def straight_creep(origin_xy: Tuple[float, float], heading_rad: float, distance_m: float,
                   xy: Tuple[float, float]) -> float:
    """Distance still to creep along ``heading_rad`` from ``origin_xy`` [m], signed."""
    along = (xy[0] - origin_xy[0]) * math.cos(heading_rad) + \
        (xy[1] - origin_xy[1]) * math.sin(heading_rad)
    return distance_m - along


class HeadingPulse:
    """
    Small heading corrections as timed pulses at the yaw-rate floor.

    A board's PID starts a wheel from rest by raising its PWM a step per frame, and the
    odometry shows the motion only after a delay; a correction of a fraction of a degree
    stopped on the measured heading overshoots by more than it corrects. A pulse is
    open-loop instead: the floor rate for ``T`` seconds, then zero, and the result is
    read at the next standstill. The turn of a pulse grows about as ``c T^2`` (the PWM
    ramp); ``c`` starts at ``c0_rad_s2`` and is learned from each pulse's result, so the
    next pulse is sized from what the robot really did: by at most a factor 4 per pulse,
    and a pulse that turned less than a quarter of what it was sized for (too short to
    start the wheels, or cut short) only makes the next one a little longer.

    Parameters
    ----------
    max_error_rad
        Errors up to this are corrected by pulses (larger ones by the profile's turn).
    c0_rad_s2
        Initial ``c`` [rad/s^2].

    """

    def __init__(self, max_error_rad: float, c0_rad_s2: float = 1.0) -> None:
        self.max_error_rad = max_error_rad
        self._c0 = c0_rad_s2
        self.reset()

    def reset(self) -> None:
        """Forget what was learned (a new goal)."""
        self.c = self._c0
        self._last: Optional[Tuple[float, float]] = None   # (error before, duration)
        self.until_s: Optional[float] = None
        self.sign = 0.0

    @property
    def active(self) -> bool:
        """Return True while a pulse is being commanded."""
        return self.until_s is not None

    def start(self, err_rad: float, t_s: float) -> bool:
        """Size and start a pulse for ``err_rad`` at ``t_s``; False when it is too large."""
        if abs(err_rad) > self.max_error_rad:
            self._last = None
            return False
        if self._last is not None:
            before, duration, planned = self._last
            moved = abs(before - err_rad)
            if moved < 0.25 * planned:
                # It hardly moved: the pulse ended before the PWM ramp started the wheels
                # (or the command came late). c T^2 does not describe that dead time:
                # a little longer each time, not a pulse sized from the few counts seen.
                self.c = max(0.05 * self._c0, 0.5 * self.c)
            else:
                # one result is one sample (a late command makes a pulse longer): at most
                # a factor 4 per pulse
                learned = min(4.0 * self.c, max(0.25 * self.c, moved / duration ** 2))
                self.c = min(20.0 * self._c0, max(0.05 * self._c0, learned))
        duration = min(1.0, max(0.05, math.sqrt(abs(err_rad) / self.c)))
        self._last = (err_rad, duration, min(abs(err_rad), self.c * duration ** 2))
        self.until_s = t_s + duration
        self.sign = math.copysign(1.0, err_rad)
        return True

    def step(self, t_s: float) -> bool:
        """Return True while the pulse lasts at ``t_s`` (then it ends)."""
        if self.until_s is not None and t_s < self.until_s - 1e-9:
            return True
        self.until_s = None
        return False
