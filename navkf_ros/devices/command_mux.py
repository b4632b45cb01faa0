"""
A command multiplexer: named inputs, each with a priority and a timeout (twist_mux's rule).

Pure code, driven by the caller's clock. Every input keeps its last command and when it
arrived; :meth:`CommandMux.select` returns the command of the highest-priority input
whose last command is younger than its timeout. So a higher-priority source takes over
with its first message and gives the wheels back when it has been quiet for its
timeout, as ros-teleop/twist_mux does (priority: larger wins, 0-255; timeout in seconds).
Commands are opaque to the mux (``motor_bridge`` passes wheel speed pairs).
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any, Dict, List, Optional, Sequence, Tuple

#: twist_mux's priorities are uint8
MAX_PRIORITY = 255
_NAME_RE = re.compile(r'[A-Za-z][A-Za-z0-9_]*\Z')


@dataclasses.dataclass(frozen=True)
class MuxInput:
    """One input: its name, priority (larger wins) and timeout [s]."""

    name: str
    priority: int
    timeout_s: float

    def __post_init__(self) -> None:
        """Validate; raise ValueError naming the bad value."""
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise ValueError(f'input name must be letters, digits and _, got {self.name!r}')
        if isinstance(self.priority, bool) or not isinstance(self.priority, int) or \
                not 0 <= self.priority <= MAX_PRIORITY:
            raise ValueError(f'input {self.name}: priority must be an integer 0-'
                             f'{MAX_PRIORITY}, got {self.priority!r}')
        if not (isinstance(self.timeout_s, (int, float)) and math.isfinite(self.timeout_s)
                and self.timeout_s > 0.0):
            raise ValueError(f'input {self.name}: timeout must be > 0 s, got '
                             f'{self.timeout_s!r}')


class CommandMux:
    """
    Pick the command of the highest-priority live input.

    Raises
    ------
    ValueError
        No inputs, two inputs with one name, or two with one priority (which of them
        wins would depend on timing).

    """

    def __init__(self, inputs: Sequence[MuxInput]) -> None:
        inputs = list(inputs)
        if not inputs:
            raise ValueError('the command mux needs at least one input')
        names = [i.name for i in inputs]
        for name in names:
            if names.count(name) > 1:
                raise ValueError(f'two command inputs are named {name!r}')
        by_priority: Dict[int, str] = {}
        for i in inputs:
            if i.priority in by_priority:
                raise ValueError(f'inputs {by_priority[i.priority]} and {i.name} have the '
                                 f'same priority {i.priority}')
            by_priority[i.priority] = i.name
        #: the inputs, highest priority first
        self.inputs: List[MuxInput] = sorted(inputs, key=lambda i: -i.priority)
        self._by_name = {i.name: i for i in inputs}
        self._last: Dict[str, Tuple[float, Any]] = {}
        #: commands taken, per input
        self.received = {i.name: 0 for i in inputs}

    def get_input(self, name: str) -> MuxInput:
        """Return the input called ``name`` (KeyError for an unknown one)."""
        return self._by_name[name]

    def offer(self, name: str, command: Any, t_s: float) -> None:
        """Take a command of input ``name`` that arrived at ``t_s``."""
        if name not in self._by_name:
            raise KeyError(f'no command input named {name!r}')
        self._last[name] = (t_s, command)
        self.received[name] += 1

    def select(self, t_s: float) -> Optional[Tuple[str, Any]]:
        """Return (input name, command) of the highest-priority live input, or None."""
        for i in self.inputs:
            last = self._last.get(i.name)
            if last is not None and t_s - last[0] <= i.timeout_s:
                return i.name, last[1]
        return None

    def age_s(self, name: str, t_s: float) -> float:
        """Return the age of input ``name``'s last command [s] (inf before the first)."""
        last = self._last.get(name)
        return math.inf if last is None else t_s - last[0]

    def clear(self) -> None:
        """Forget every input's last command (after a stop: nothing old is replayed)."""
        self._last.clear()


def default_inputs(timeout_s: float) -> List[MuxInput]:
    """Return ``motor_bridge``'s inputs by default: teleop over cmd_vel over wheel_commands."""
    return [MuxInput('teleop', 100, timeout_s), MuxInput('cmd_vel', 50, timeout_s),
            MuxInput('wheel_commands', 10, timeout_s)]
