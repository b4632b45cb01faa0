"""The one private rclpy call (``nodes/rclpy_private.take_queued``): loud if rclpy changes it."""

import inspect

from harness import wait_until
from navkf_ros.nodes.rclpy_private import take_queued
import pytest
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import Int32

pytestmark = [pytest.mark.process]


def test_rclpy_executor_still_takes_with_the_same_private_call():
    """The executor of rclpy takes a message as take_queued does; a changed rclpy fails here."""
    source = inspect.getsource(Executor._take_subscription)
    assert 'sub.handle.take_message(sub.msg_type, sub.raw)' in source, (
        'rclpy changed how its executor takes a message: navkf_ros.nodes.rclpy_private.'
        'take_queued calls subscription.handle.take_message(msg_type, raw) and must follow')


@pytest.mark.timeout(60)
def test_take_queued_takes_what_is_queued_oldest_first_with_its_info(ros):
    """Messages published but not yet executed are taken in order, with their message info."""
    node = Node('take_probe', context=ros.context)   # not spun: its queue only fills
    try:
        sub = node.create_subscription(Int32, 'take_probe_topic', lambda m: None,
                                       QoSProfile(depth=20))
        pub = ros.publisher(Int32, 'take_probe_topic', 20)
        assert ros.wait_for_subscribers(pub, 1, 20.0)
        for k in range(5):
            pub.publish(Int32(data=k))
        taken = []
        assert wait_until(lambda: taken.extend(take_queued(sub, 10)) or len(taken) >= 5,
                          20.0), taken
        assert [m.data for m, _ in taken] == [0, 1, 2, 3, 4]
        info = taken[0][1]
        assert 'source_timestamp' in info and 'received_timestamp' in info, info
        for k in range(3):
            pub.publish(Int32(data=10 + k))
        calls = []
        assert wait_until(lambda: calls.append(take_queued(sub, 2))
                          or sum(map(len, calls)) >= 3, 20.0)
        assert max(map(len, calls)) <= 2   # at most the limit per call
        assert [m.data for call in calls for m, _ in call] == [10, 11, 12]
        node.destroy_subscription(sub)
        assert take_queued(sub, 10) == []   # a destroyed subscription gives nothing
    finally:
        node.destroy_node()
