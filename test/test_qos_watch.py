"""QosWatch: the package's nodes report mismatched peers from the graph, without rmw events."""

from harness import RosTestContext, wait_until
from nav_msgs.msg import Odometry
from navkf_ros.nodes.qos_watch import event_handler_count, type_name, WatchedNode
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import String

pytestmark = [pytest.mark.process]

RELIABLE = QoSProfile(depth=10)
BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_type_name_is_the_ros_name():
    assert type_name(Imu) == 'sensor_msgs/msg/Imu'
    assert type_name(String) == 'std_msgs/msg/String'


@pytest.mark.timeout(60)
def test_watched_node_has_no_event_handlers_and_reports_each_mismatched_peer_once(ros):
    """Two mismatches of each side are found, named, logged once; compatible peers never."""
    # Three participants: one topic cannot have two types in one.
    context = Context()
    rclpy.init(context=context, domain_id=ros.domain_id)
    node = WatchedNode('watched', context=context)
    plain = Node('plain', context=context)
    other = RosTestContext(ros.domain_id, 'other_probe')
    try:
        node.create_publisher(Imu, 'imu/data', RELIABLE)
        node.create_subscription(Odometry, 'odom', lambda msg: None, RELIABLE)
        # What the watch replaces: rclpy's per-endpoint event handlers (2 per endpoint on
        # a plain node, /parameter_events included), each a waitable in every wait.
        plain.create_publisher(Imu, 'imu/other', RELIABLE)
        assert event_handler_count(plain) == 4
        assert event_handler_count(node) == 0

        ros.subscribe(Imu, 'imu/data', BEST_EFFORT)         # compatible
        ros.subscribe(Imu, 'imu/data', RELIABLE)            # compatible
        ros.subscribe(Imu, 'imu/data', LATCHED)             # durability
        other.subscribe(String, 'imu/data', RELIABLE)       # type
        ros.publisher(Odometry, 'odom', RELIABLE)           # compatible
        ros.publisher(Odometry, 'odom', BEST_EFFORT)        # reliability
        other.publisher(String, 'odom', RELIABLE)           # type

        reported = []
        assert wait_until(lambda: reported.extend(node.qos_watch.check()) or
                          len(node.qos_watch.found) >= 4, 20.0), node.qos_watch.found
        # Every peer of both topics is in the graph by now: nothing else gets reported.
        assert wait_until(lambda: len(node.get_subscriptions_info_by_topic('/imu/data')) == 4
                          and len(node.get_publishers_info_by_topic('/odom')) == 3, 10.0)
        reported.extend(node.qos_watch.check())
        assert node.qos_watch.check() == []          # once per peer
        found = sorted(node.qos_watch.found)
        assert len(found) == 4 and len(reported) == 4, found
        assert sorted(who for _, who, _ in found) == ['/navkf_test_probe'] * 2 + \
            ['/other_probe'] * 2
        by_topic = {}
        for topic, _, why in found:
            by_topic.setdefault(topic, []).append(why)
        imu, odom = sorted(by_topic['/imu/data']), sorted(by_topic['/odom'])
        assert 'transient local' in imu[0].lower() or 'durability' in imu[0].lower(), imu
        assert imu[1] == 'type std_msgs/msg/String, not sensor_msgs/msg/Imu', imu
        assert 'best effort' in odom[0].lower() or 'reliab' in odom[0].lower(), odom
        assert odom[1] == 'type std_msgs/msg/String, not nav_msgs/msg/Odometry', odom
        assert any("on topic '/imu/data' cannot receive from this publisher" in r
                   for r in reported)
        assert any("on topic '/odom' cannot be received by this subscription" in r
                   for r in reported)
    finally:
        other.close()
        node.destroy_node()
        plain.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.mark.timeout(30)
def test_a_failing_graph_query_is_logged_once_and_not_raised(ros, capfd):
    """The timer's check must not end the node it watches (a driver) when rcl fails."""
    context = Context()
    rclpy.init(context=context, domain_id=ros.domain_id)
    node = WatchedNode('watched', context=context)
    try:
        node.create_publisher(Imu, 'imu/data', RELIABLE)
        calls = []

        def broken(topic):
            calls.append(topic)
            raise RuntimeError('graph query failed')
        node.get_subscriptions_info_by_topic = broken
        capfd.readouterr()
        node.qos_watch.check_safely()
        node.qos_watch.check_safely()
        assert len(calls) == 2                  # it went on checking
        err = capfd.readouterr().err
        assert err.count('QoS check of the peers failed') == 1, err   # and said so once
        assert 'graph query failed' in err
        with pytest.raises(RuntimeError):
            node.qos_watch.check()              # the direct call still raises
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
