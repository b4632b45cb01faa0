"""
Diagnostics: :class:`DiagnosticsPublisher` on ``/diagnostics`` from status callbacks.

diagnostic_updater is not available as a wheel, so this is the small subset the nodes
need, with its conventions: status names ``"<node's full name>: <task>"``,
``hardware_id`` ``'none'`` for software (:data:`NO_HARDWARE`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, List, Mapping, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE

#: diagnostic_updater's hardware_id of a node that drives no hardware
NO_HARDWARE = 'none'

StatusCallback = Callable[[], Tuple[bytes, str, Mapping[str, Any]]]


@dataclass
class _Task:
    name: str
    callback: StatusCallback


@dataclass
class DiagnosticsPublisher:
    """
    Publish DiagnosticArray on ``/diagnostics`` from status callbacks at a fixed period.

    Each task's callback returns ``(level, message, values)`` where ``level`` is one of
    :data:`OK`, :data:`WARN`, :data:`ERROR`, :data:`STALE` and ``values`` a mapping whose
    items become KeyValue pairs. Status names follow diagnostic_updater's
    ``"<node name>: <task>"``, the name being the node's full name (with its namespace,
    without the leading slash) so that two namespaced robots' statuses differ.
    """

    node: Node
    hardware_id: str = NO_HARDWARE
    period_s: float = 1.0
    topic: str = '/diagnostics'
    _tasks: List[_Task] = field(default_factory=list)

    def __post_init__(self) -> None:
        """Create the publisher and the timer."""
        self._full_name = self.node.get_fully_qualified_name().lstrip('/')
        self._pub = self.node.create_publisher(DiagnosticArray, self.topic, 10)
        self._timer = self.node.create_timer(self.period_s, self.publish)

    def add(self, name: str, callback: StatusCallback) -> None:
        """Register a status task."""
        self._tasks.append(_Task(name, callback))

    def publish(self) -> None:
        """Collect every task's status and publish one array now."""
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        for task in self._tasks:
            status = DiagnosticStatus()
            status.name = f'{self._full_name}: {task.name}'
            status.hardware_id = self.hardware_id
            try:
                level, message, values = task.callback()
            except Exception as exc:  # noqa: B902 - a broken callback must not kill the node
                level, message, values = ERROR, f'diagnostic task failed: {exc!r}', {}
            status.level = level
            status.message = message
            status.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
            msg.status.append(status)
        self._pub.publish(msg)


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)
