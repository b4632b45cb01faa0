"""
The nodes' QoS profiles (REP 2003) and the policies a params file may override.

:func:`sensor_qos` for subscriptions to sensor data (best effort: both best-effort and
reliable publishers reach them), :func:`default_qos` for publishers and other
subscriptions; :data:`OVERRIDABLE` lets the parameters file override any endpoint's
policies (``qos_overrides./<topic>.<publisher|subscription>.<policy>``).
"""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, QoSPolicyKind, QoSProfile, ReliabilityPolicy)
from rclpy.qos_overriding_options import QoSOverridingOptions

#: the QoS policies the parameters file may override on every endpoint
OVERRIDABLE = QoSOverridingOptions(
    policy_kinds=(QoSPolicyKind.RELIABILITY, QoSPolicyKind.DURABILITY,
                  QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH))


def sensor_qos(depth: int = 50) -> QoSProfile:
    """Return the sensor-data profile (best effort, volatile, keep last ``depth``)."""
    return QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=depth)


def default_qos(depth: int = 10) -> QoSProfile:
    """Return the system-default profile (reliable, volatile, keep last ``depth``)."""
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=depth)
