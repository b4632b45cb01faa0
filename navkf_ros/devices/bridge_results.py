"""
The plain results of :class:`~navkf_ros.devices.motor_bridge_logic.MotorBridgeLogic`.

Log lines, the diagnostics level, a port to drop and what one step asks of the node: the
``motor_bridge`` node turns them into log calls, diagnostics, port operations and messages.
"""

from __future__ import annotations

import dataclasses
import enum
from typing import List, Optional

from navkf_ros.devices.motor_link import LinkEvent
from navkf_ros.devices.wheel_encoders import WheelState


class LogLevel(enum.Enum):
    """Severity of a :class:`LogLine`."""

    INFO = 'info'
    WARNING = 'warning'
    ERROR = 'error'


@dataclasses.dataclass(frozen=True)
class LogLine:
    """
    A line for the node's logger.

    With ``throttle_s``, at most one line of the same ``throttle_key`` goes out per
    ``throttle_s`` seconds (the first one, then the first after the pause).
    """

    level: LogLevel
    text: str
    throttle_s: Optional[float] = None
    throttle_key: str = ''


class Health(enum.IntEnum):
    """The diagnostics level (the values of diagnostic_msgs/DiagnosticStatus)."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclasses.dataclass(frozen=True)
class PortDrop:
    """The port must be closed (after writing a stop when ``send_stop``) and reopened."""

    problem: str
    send_stop: bool


@dataclasses.dataclass
class BridgeStep:
    """
    What one :meth:`MotorBridgeLogic.step` asks of the node.

    Write ``write`` to the port; publish ``joint_states``; log ``logs``; then, when
    ``drop`` is set, close the port and call :meth:`MotorBridgeLogic.schedule_reopen`.
    ``events`` are the link's events, for observers.
    """

    write: bytes = b''
    joint_states: List[WheelState] = dataclasses.field(default_factory=list)
    logs: List[LogLine] = dataclasses.field(default_factory=list)
    drop: Optional[PortDrop] = None
    events: List[LinkEvent] = dataclasses.field(default_factory=list)
