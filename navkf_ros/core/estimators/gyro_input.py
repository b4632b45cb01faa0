"""
Which IMU topic and which of its fields feed the estimators (``gyro_input``).

One rule for ``ekf_node`` and ``navkf_replay`` (pure, no rclpy):

* ``'angle'``: ``imu/data``'s orientation (a message without one is dropped);
* ``'rate'``: ``imu/data_raw``'s ``angular_velocity.z``;
* ``'auto'`` (the default): the topic is ``imu/data`` when it has a publisher (a log: when
  it holds messages), else ``imu/data_raw``; each message of that topic gives its
  orientation when it carries one (:func:`has_orientation`), else its rate. Messages of
  the other topic are ignored, so a driver that publishes both is fused once.

:class:`GyroInputChooser` keeps the decision and says when it changes (for the log and
``/diagnostics``).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

from navkf_ros.core.estimators.config import GYRO_INPUTS
from navkf_ros.core.kinematics import yaw_from_quaternion

#: The two IMU topics, in order of preference.
IMU_DATA = 'imu/data'
IMU_DATA_RAW = 'imu/data_raw'
IMU_TOPICS = (IMU_DATA, IMU_DATA_RAW)


def has_orientation(quaternion_xyzw: Sequence[float], orientation_covariance_0: float) -> bool:
    """
    Whether an IMU message carries an orientation (REP 145).

    No orientation: ``orientation_covariance[0] == -1`` (the message says so) or an all-zero
    quaternion (not a rotation: what a driver without orientation leaves in the message).
    """
    if orientation_covariance_0 == -1.0:
        return False
    return any(v != 0.0 for v in quaternion_xyzw)


def topics_for(setting: str) -> Tuple[str, ...]:
    """Return the IMU topics a ``gyro_input`` setting listens on."""
    if setting not in GYRO_INPUTS:
        raise ValueError(f'gyro_input must be one of {GYRO_INPUTS}, got {setting!r}')
    if setting == 'angle':
        return (IMU_DATA,)
    if setting == 'rate':
        return (IMU_DATA_RAW,)
    return IMU_TOPICS


class GyroInputChooser:
    """
    The ``gyro_input`` decision, message by message.

    Call :meth:`set_publishers` whenever the publisher counts are known (a node: every
    graph check; a log: once, with the message counts), then :meth:`take` for every
    message: it returns ``'angle'``, ``'rate'`` or None (ignore the message).
    :attr:`decision` is the current ``(topic, kind)``; :attr:`changed` turns True when it
    changes (the caller logs it and clears the flag with :meth:`acknowledge`). ``topic``
    names the one IMU topic instead of the setting's (a renamed one: navkf_replay
    ``--imu``); each of its messages is then taken as the setting says.
    """

    def __init__(self, setting: str, topic: Optional[str] = None) -> None:
        self._topics = topics_for(setting) if topic is None else (topic,)
        self.setting = setting
        self._publishers = dict.fromkeys(IMU_TOPICS, 0)
        self._known = False
        self._first_heard: Optional[str] = None
        self.decision: Optional[Tuple[str, str]] = None
        self.changed = False

    def set_publishers(self, data: int, data_raw: int) -> None:
        """Record how many publishers ``imu/data`` and ``imu/data_raw`` have."""
        self._publishers = {IMU_DATA: int(data), IMU_DATA_RAW: int(data_raw)}
        self._known = True

    def topic(self) -> Optional[str]:
        """
        Return the topic to take messages from now.

        The first of the setting's topics with a publisher; while none is known to have
        one (before the first graph check, or a message faster than discovery), the first
        topic a message came from (None: no message yet).
        """
        if len(self._topics) == 1:
            return self._topics[0]
        if self._known:
            for t in self._topics:
                if self._publishers[t] > 0:
                    return t
        return self._first_heard

    def listened(self) -> Tuple[str, ...]:
        """
        Return the topics whose messages can be used now (a node subscribes to these only).

        While a topic of the setting is known to have a publisher, :meth:`topic` is the
        only one whose messages are taken: the others' are ignored, so a node need not
        receive them (a driver that publishes both topics, as gyro_driver does, would
        otherwise cost the node a second message per sample, unread). Before that (no
        graph check yet, or no publisher on any), every topic of the setting.
        """
        if len(self._topics) > 1 and self._known and any(
                self._publishers[t] > 0 for t in self._topics):
            return (self.topic(),)
        return self._topics

    def take(self, topic: str, orientation: bool) -> Optional[str]:
        """
        Return how to use one message of ``topic`` (``orientation``: it carries one).

        ``'angle'``, ``'rate'``, or None when the message is not used: another topic is
        the source, or ``'angle'`` was asked for and the message has no orientation.
        """
        if self._first_heard is None and topic in self._topics:
            self._first_heard = topic
        if topic != self.topic():
            return None
        if self.setting == 'rate' or (self.setting == 'auto' and not orientation):
            kind = 'rate'
        elif orientation:
            kind = 'angle'
        else:
            return None
        if self.decision != (topic, kind):
            self.decision = (topic, kind)
            self.changed = True
        return kind

    def read(self, topic: str, quaternion_xyzw: Sequence[float], orientation_covariance_0: float,
             rate_z: float) -> Optional[Tuple[str, float]]:
        """
        Return ``('angle', yaw)`` or ``('rate', rate)`` of one message, None to ignore it.

        :meth:`take` decides; the yaw is the quaternion's (NaN when it is not a rotation,
        which the estimators refuse as not finite).
        """
        kind = self.take(topic, has_orientation(quaternion_xyzw, orientation_covariance_0))
        if kind != 'angle':
            return None if kind is None else (kind, float(rate_z))
        try:
            return kind, yaw_from_quaternion(*quaternion_xyzw)
        except ValueError:
            return kind, math.nan

    def acknowledge(self) -> None:
        """Clear :attr:`changed` (the change was logged)."""
        self.changed = False

    def describe(self) -> str:
        """One line: the setting and what it decided (for the log and the diagnostics)."""
        if self.decision is None:
            return f'gyro_input {self.setting}: no IMU message taken yet'
        topic, kind = self.decision
        what = 'orientation' if kind == 'angle' else 'angular_velocity.z'
        return f'gyro_input {self.setting}: {what} of {topic} ({kind})'
