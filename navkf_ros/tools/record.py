"""
``navkf_record``: record a run into a rosbag2 without the ``ros2`` CLI.

::

    navkf_record OUT [--storage mcap|sqlite3] [--duration S] [--topics T ...]

Subscribes, in this process, to every topic that matches ``--topics`` (default
:data:`DEFAULT_TOPICS`; relative names are resolved in the node's namespace, ``*``
matches any run of characters), as it appears, with raw subscriptions: the serialized
CDR bytes are written as they arrived, stamped with the receive time, by the ``rosbags``
library, together with the message definitions and the publishers' QoS that ``ros2 bag
info`` and ``ros2 bag play`` read. MCAP by default, as ``ros2 bag record`` in Jazzy.

Ctrl-C (or SIGTERM, or ``--duration``) closes the bag cleanly. Every ``--flush-period``
seconds the recorder closes its MCAP chunk (or commits its sqlite3 transaction) and
flushes the file, so a bag cut off by a crash is readable by ``navkf_replay`` up to the
last flush; what arrived after it is lost.
"""

from __future__ import annotations

import argparse
import fnmatch
import importlib
import signal
import sys
import time
from typing import Any, Dict, List, Optional

from navkf_ros.tools.bag_io import flush_writer
from navkf_ros.tools.ros_client import with_namespace
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.utilities import remove_ros_args

#: What a replay and a look at a run need (goal statuses of any controller).
DEFAULT_TOPICS = ('joint_states', 'imu/data_raw', 'imu/data', 'odom', 'odom/*',
                  'ground_truth/odom', '/tf', '/tf_static', 'goal_pose', '*/goal_status')
EXIT_BAD_ARGUMENT = 2


def matches(topic: str, patterns: List[str], namespace: str = '/') -> bool:
    """Tell whether an absolute topic name matches a pattern (relative ones in ``namespace``)."""
    ns = namespace.rstrip('/') + '/'
    for pattern in patterns:
        full = pattern if pattern.startswith('/') else ns + pattern
        if fnmatch.fnmatchcase(topic, full):
            return True
    return False


def _message_class(type_name: str) -> Any:
    pkg, sub, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{sub}'), name)


def _bag_qos(profile: QoSProfile) -> Any:
    """Convert an rclpy QoS profile to the rosbags one (for the bag's metadata)."""
    from rosbags.interfaces import (
        Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)

    def duration(d: Any) -> QosTime:
        ns = d.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(QosHistory(int(profile.history)), profile.depth,
               QosReliability(int(profile.reliability)),
               QosDurability(int(profile.durability)), duration(profile.deadline),
               duration(profile.lifespan), QosLiveliness(int(profile.liveliness)),
               duration(profile.liveliness_lease_duration),
               profile.avoid_ros_namespace_conventions)


class Recorder(Node):
    """Subscribe to the matching topics and write what arrives into a rosbag2."""

    def __init__(self, out: str, storage: str, patterns: List[str],
                 flush_period_s: float, duration_s: Optional[float]) -> None:
        super().__init__('navkf_record')
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import get_typestore, Stores
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
        self._writer = Writer(out, version=9, storage_plugin=plugin)
        self._writer.open()
        self._out = out
        self._patterns = patterns
        self._conns: Dict[str, Any] = {}
        self._counts: Dict[str, int] = {}
        self._subs: List[Any] = []
        self._skipped: Dict[str, str] = {}
        self._closed = False
        self._dirty = False
        self.done = False
        self._deadline = None if duration_s is None else time.monotonic() + duration_s
        self.create_timer(0.2, self._discover)
        self.create_timer(flush_period_s, self.flush)
        self.get_logger().info(f'recording {", ".join(patterns)} into {out} ({storage})')
        self._discover()

    def _discover(self) -> None:
        if self._deadline is not None and time.monotonic() >= self._deadline:
            self.done = True
        for topic, types in self.get_topic_names_and_types():
            if topic in self._conns or topic in self._skipped:
                continue
            if not matches(topic, self._patterns, self.get_namespace()):
                continue
            self._subscribe(topic, types[0])

    def _subscribe(self, topic: str, type_name: str) -> None:
        try:
            cls = _message_class(type_name)
            self._typestore.hash_rihs01(type_name)
        except (ImportError, AttributeError, ValueError, KeyError) as exc:
            self._skipped[topic] = type_name
            self.get_logger().warning(f'{topic} ({type_name}) not recorded: {exc!r}')
            return
        pubs = self.get_publishers_info_by_topic(topic)
        offered = [_bag_qos(p.qos_profile) for p in pubs]
        best_effort = any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                          for p in pubs)
        latched = bool(pubs) and all(
            p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1000,
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
            else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
            else DurabilityPolicy.VOLATILE, liveliness=LivelinessPolicy.AUTOMATIC)
        conn = self._writer.add_connection(topic, type_name, typestore=self._typestore,
                                           offered_qos_profiles=offered)
        self._conns[topic] = conn
        self._counts[topic] = 0

        def on_message(data: bytes, topic: str = topic) -> None:
            if self._closed:
                return
            self._writer.write(self._conns[topic], self.get_clock().now().nanoseconds, data)
            self._counts[topic] += 1
            self._dirty = True

        self._subs.append(self.create_subscription(cls, topic, on_message, qos, raw=True))
        self.get_logger().info(f'recording {topic} ({type_name})')

    def flush(self) -> None:
        """Put what arrived so far on disk: a crash after this loses nothing before it."""
        if self._closed or not self._dirty:
            return
        flush_writer(self._writer)
        self._dirty = False

    def close(self) -> None:
        """Close the bag (writes its metadata) and print what was recorded."""
        if self._closed:
            return
        self._closed = True
        self._writer.close()
        total = sum(self._counts.values())
        print(f'navkf_record: {total} messages in {self._out}')
        for topic, n in sorted(self._counts.items()):
            print(f'  {topic}: {n}')
        sys.stdout.flush()


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser of ``navkf_record``."""
    parser = argparse.ArgumentParser(
        prog='navkf_record', description='Record a run into a rosbag2 (MCAP or sqlite3) '
                                         'without the ros2 CLI.')
    parser.add_argument('out', help='bag directory to create (must not exist)')
    parser.add_argument('--namespace', default='',
                        help="the robot's namespace: relative --topics resolve in it (the "
                             'same as --ros-args -r __ns:=/NAME)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help="storage plugin (default 'mcap', as ros2 bag record)")
    parser.add_argument('--duration', type=float, metavar='S',
                        help='stop after S seconds (default: until Ctrl-C)')
    parser.add_argument('--topics', nargs='+', metavar='T', default=list(DEFAULT_TOPICS),
                        help='topic names or patterns (default: %(default)s)')
    parser.add_argument('--flush-period', type=float, default=1.0, metavar='S',
                        help='put the bag on disk every S seconds (default 1)')
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Run ``navkf_record`` (console script); return the exit code."""
    argv = sys.argv if argv is None else ['navkf_record'] + list(argv)
    args = build_parser().parse_args(remove_ros_args(argv)[1:])
    argv = with_namespace(list(argv), args.namespace)
    if args.duration is not None and args.duration <= 0:
        print('navkf_record: --duration must be > 0', file=sys.stderr)
        return EXIT_BAD_ARGUMENT
    if not args.flush_period > 0:
        print('navkf_record: --flush-period must be > 0', file=sys.stderr)
        return EXIT_BAD_ARGUMENT
    from rosbags.rosbag2 import WriterError
    rclpy.init(args=argv)
    node = None
    try:
        node = Recorder(args.out, args.storage, args.topics, args.flush_period, args.duration)
        signal.signal(signal.SIGTERM, lambda *_: setattr(node, 'done', True))
        while rclpy.ok() and not node.done:
            rclpy.spin_once(node, timeout_sec=0.1)
    except WriterError as exc:
        print(f'navkf_record: {exc}', file=sys.stderr)
        return EXIT_BAD_ARGUMENT
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
