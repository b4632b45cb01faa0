"""
Peers with an incompatible QoS or type, found from the ROS graph instead of rmw events.

By default rclpy gives every publisher and subscription two QoS event handlers
(incompatible QoS, incompatible type) that log a warning when a mismatched peer appears.
Each handler is a waitable that the executor re-adds to its wait set, in Python, at
every wake-up: 14 of them in ``ekf_node`` (its 4 publishers, ``/parameter_events``
included, and 3 subscriptions), a large share of the CPU one ``spin_once`` of such a
node costs, and the gyro chain wakes the driver and ``ekf_node`` at least once per
packet (the figures: doc/dds.md#qos-mismatches and doc/benchmarks.md, latency). The
package's nodes therefore create their endpoints without them (:class:`WatchedNode`) and
:class:`QosWatch` does what the handlers did, from the graph, every ``period_s`` (2 s):
for each endpoint of the node, each peer on its topic (a subscription for a publisher, a
publisher for a subscription) whose type differs or whose QoS cannot match
(``rclpy.qos.qos_check_compatible`` says ERROR) is logged once, as a warning naming the
peer's node and the policy. A peer that appears again (a new endpoint) is logged again.
A peer that another endpoint of the node on the same topic talks to is no mismatch (a
node may subscribe a topic twice on purpose: ``motor_bridge`` takes ``estop`` from
transient-local and from volatile publishers).
rclpy logs within milliseconds of discovery, this within ``period_s``; a user-supplied
``event_callbacks`` argument is passed through untouched (its handlers are rclpy's).
"""

from typing import Any, List, Optional, Set, Tuple

from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import LivelinessPolicy, qos_check_compatible, QoSCompatibility, QoSProfile

#: How often the graph is checked [s].
QOS_WATCH_PERIOD_S = 2.0
#: What the graph reports for an infinite duration (deadline, lifespan, lease) [ns].
INFINITE_NS = 2 ** 63 - 1
#: The node name the graph gives an endpoint before its participant's names are known.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'


def as_discovered(qos: QoSProfile) -> QoSProfile:
    """
    Return ``qos`` as the graph reports such an endpoint: defaults made explicit.

    An endpoint created with the default (0) deadline, lifespan or liveliness lease is
    discovered with an infinite one, and the system-default liveliness as automatic;
    compared as they are, rclpy would call a default publisher incompatible with every
    discovered subscription ("Subscription has a deadline, but publisher does not").
    """
    def duration(d: Duration) -> Duration:
        return Duration(nanoseconds=d.nanoseconds or INFINITE_NS)

    liveliness = qos.liveliness
    if liveliness == LivelinessPolicy.SYSTEM_DEFAULT:
        liveliness = LivelinessPolicy.AUTOMATIC
    return QoSProfile(history=qos.history, depth=qos.depth, reliability=qos.reliability,
                      durability=qos.durability, lifespan=duration(qos.lifespan),
                      deadline=duration(qos.deadline), liveliness=liveliness,
                      liveliness_lease_duration=duration(qos.liveliness_lease_duration))


def type_name(msg_type: Any) -> str:
    """Return the ROS name of a message class: ``sensor_msgs/msg/Imu``."""
    package = msg_type.__module__.split('.')[0]
    return f'{package}/msg/{msg_type.__name__}'


def peer_name(info: Any) -> str:
    """Return a graph endpoint's node as ``/namespace/name``."""
    namespace = info.node_namespace.rstrip('/')
    return f'{namespace}/{info.node_name}'


def mismatch(own_type: str, own_qos: Any, peer: Any, own_is_publisher: bool
             ) -> Optional[str]:
    """
    Return why ``peer`` (a graph endpoint on the topic) cannot talk to the node's endpoint.

    None when it can, or when rclpy cannot tell (a policy left at the system default).
    ``own_qos`` is the profile the endpoint was created with (see :func:`as_discovered`).
    """
    if peer.topic_type != own_type:
        return f'type {peer.topic_type}, not {own_type}'
    own = as_discovered(own_qos)
    pub, sub = (own, peer.qos_profile) if own_is_publisher else (peer.qos_profile, own)
    verdict, reason = qos_check_compatible(pub, sub)
    if verdict == QoSCompatibility.ERROR:
        parts = [r.strip() for r in reason.split(';') if r.strip()]
        return '; '.join(r[len('ERROR: '):] if r.startswith('ERROR: ') else r
                         for r in parts)
    return None


class QosWatch:
    """Check a node's endpoints against their peers in the graph (see the module doc)."""

    def __init__(self, node: Node, period_s: float = QOS_WATCH_PERIOD_S) -> None:
        """Start checking ``node``'s endpoints every ``period_s``."""
        self._node = node
        self._reported: Set[Tuple[str, str, bytes]] = set()
        #: Every mismatch found so far, newest last: (topic, peer node, why).
        self.found: List[Tuple[str, str, str]] = []
        self._failed = False
        self._timer = node.create_timer(period_s, self.check_safely)

    def check_safely(self) -> None:
        """Check from the timer: a failing graph query is logged once, never raised."""
        try:
            self.check()
        except Exception as exc:  # noqa: B902 - a check must not end a driver
            if not self._failed and self._node.context.ok():
                self._failed = True
                self._node.get_logger().warning(
                    f'QoS check of the peers failed ({exc!r}); it goes on every '
                    'period, this is logged once')

    def check(self) -> List[str]:
        """Check now; log and return the mismatches not reported before."""
        node = self._node
        new = []
        ends: List[Tuple[Any, bool]] = [(p, True) for p in node.publishers] + \
            [(s, False) for s in node.subscriptions]
        for end, is_publisher in ends:
            topic = end.topic_name
            own_type = type_name(end.msg_type)
            peers = (node.get_subscriptions_info_by_topic(topic) if is_publisher
                     else node.get_publishers_info_by_topic(topic))
            for peer in peers:
                key = (topic, 'pub' if is_publisher else 'sub', bytes(peer.endpoint_gid))
                if key in self._reported or peer.node_name == UNKNOWN_NODE:
                    continue   # (a peer whose name is not known yet: at the next check)
                why = mismatch(own_type, end.qos_profile, peer, is_publisher)
                if why is None or any(
                        other is not end and other.topic_name == topic and mismatch(
                            own_type, other.qos_profile, peer, is_publisher) is None
                        for other, other_is_publisher in ends
                        if other_is_publisher == is_publisher):
                    continue
                self._reported.add(key)
                who = peer_name(peer)
                self.found.append((topic, who, why))
                if is_publisher:
                    text = (f"subscription of {who} on topic '{topic}' cannot receive from "
                            f'this publisher ({why}): no messages will be sent to it')
                else:
                    text = (f"publisher of {who} on topic '{topic}' cannot be received by "
                            f'this subscription ({why}): no messages will be received '
                            'from it')
                node.get_logger().warning(text)
                new.append(text)
        return new


class WatchedNode(Node):
    """
    A Node whose endpoints have no rclpy QoS event handlers, and a :class:`QosWatch`.

    The package's nodes derive from it; everything else is rclpy's ``Node``.
    """

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        """Create the node, then its watch."""
        super().__init__(node_name, **kwargs)
        self.qos_watch = QosWatch(self)

    def create_publisher(self, *args: Any, **kwargs: Any) -> Any:
        """Create a publisher (rclpy's), without the default event handlers."""
        kwargs.setdefault('event_callbacks',
                          PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(*args, **kwargs)

    def create_subscription(self, *args: Any, **kwargs: Any) -> Any:
        """Create a subscription (rclpy's), without the default event handlers."""
        kwargs.setdefault('event_callbacks',
                          SubscriptionEventCallbacks(use_default_callbacks=False))
        return super().create_subscription(*args, **kwargs)


def event_handler_count(node: Node) -> int:
    """Return how many rmw event handlers (waitables) the node's executor waits on."""
    from rclpy.event_handler import EventHandler
    return sum(isinstance(w, EventHandler) for w in node.waitables)
