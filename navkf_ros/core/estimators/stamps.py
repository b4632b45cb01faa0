"""
Message stamps, not arrival order: what a fusion node does with each input's time.

Each input stream (wheels, gyro) has a :class:`StampGuard`. A stamp newer than the last
accepted one is taken; an equal one is a duplicate and a slightly older one arrived out
of order: both are dropped and counted. A stamp more than ``jump_back_s`` older than the
last one is not a late message but a clock that went back (a restarted simulation, a
rosbag loop): the node resets and starts over on the new time line.
"""

from __future__ import annotations

import enum
import math
from typing import Optional


class StampVerdict(enum.Enum):
    """What :meth:`StampGuard.classify` says of a stamp."""

    ACCEPT = 'accept'
    DUPLICATE = 'duplicate'
    OUT_OF_ORDER = 'out_of_order'
    JUMP_BACK = 'jump_back'
    NOT_FINITE = 'not_finite'


class StampGuard:
    """
    Classify the stamps of one stream against the last accepted stamp.

    Parameters
    ----------
    jump_back_s
        A stamp this much older than the last accepted one is a time jump [s].

    """

    def __init__(self, jump_back_s: float) -> None:
        if not (math.isfinite(jump_back_s) and jump_back_s > 0.0):
            raise ValueError(f'jump_back_s must be positive and finite, got {jump_back_s!r}')
        self._jump_back_s = jump_back_s
        self._last: Optional[float] = None

    @property
    def last_s(self) -> Optional[float]:
        """Return the last accepted stamp (None before the first)."""
        return self._last

    def reset(self) -> None:
        """Forget the last stamp: the next one is accepted whatever it is."""
        self._last = None

    def classify(self, t_s: float) -> StampVerdict:
        """Return the :class:`StampVerdict` of ``t_s`` (no side effect)."""
        if not math.isfinite(t_s):
            return StampVerdict.NOT_FINITE
        last = self._last
        if last is None or t_s > last:
            return StampVerdict.ACCEPT
        if t_s == last:
            return StampVerdict.DUPLICATE
        if last - t_s > self._jump_back_s:
            return StampVerdict.JUMP_BACK
        return StampVerdict.OUT_OF_ORDER

    def accept(self, t_s: float) -> None:
        """Record ``t_s`` as the last accepted stamp."""
        self._last = t_s
