"""
motor_bridge's command inputs and emergency stop: parameters, QoS and graph look-ups.

The inputs follow ros-teleop/twist_mux's parameter layout, so a twist_mux ``topics:``
section can be pasted into motor_bridge's: ``command_inputs`` lists the names, and each
name ``N`` has ``topics.N.topic``, ``topics.N.timeout`` [s] and ``topics.N.priority``
(0-255, larger wins), plus ``topics.N.type``: ``twist`` (geometry_msgs/Twist, or
TwistStamped with ``cmd_vel_stamped``) or ``wheels`` (std_msgs/Float64MultiArray
[left, right] rad/s). The defaults: ``teleop`` on ``teleop/cmd_vel`` (100) over
``cmd_vel`` on ``cmd_vel`` (50) over ``wheel_commands`` on ``wheel_commands`` (10), each
timing out after ``command_timeout``.

rclpy tells a subscriber nothing about a message's publisher and a service nothing about
its caller, so who stopped the robot is looked up in the graph: the nodes publishing
``estop``, the nodes with a client of ``~/estop``.
"""

from __future__ import annotations

from typing import Any, Dict, List, Sequence

from navkf_ros.devices.command_mux import MAX_PRIORITY, MuxInput
from navkf_ros.nodes.parameters import ParamSpec
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

#: name -> (topic, type, priority) of the default inputs
DEFAULT_INPUTS = {
    'teleop': ('teleop/cmd_vel', 'twist', 100),
    'cmd_vel': ('cmd_vel', 'twist', 50),
    'wheel_commands': ('wheel_commands', 'wheels', 10),
}
INPUT_TYPES = ('twist', 'wheels')
#: what the graph says for an endpoint whose node is not discovered yet
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'


def _names_problem(names: Any):
    if not names or not all(isinstance(n, str) and n for n in names):
        return 'must be a non-empty list of input names'
    if len(set(names)) != len(names):
        return 'names an input twice'
    return None


def safety_specs() -> List[ParamSpec]:
    """Return the parameters of the emergency stop and of the list of command inputs."""
    return [
        ParamSpec('command_inputs', list(DEFAULT_INPUTS),
                  'Names of the command inputs (each with topics.<name>.topic, type, '
                  'priority and timeout, as twist_mux)', check=_names_problem),
        ParamSpec('estop_heartbeat_timeout', 0.0,
                  'Dead-man switch: stop when no estop false arrived for this long '
                  '(0: off)', 's', min_value=0.0, max_value=60.0),
        ParamSpec('start_latched', False,
                  'Start with the emergency stop latched (~/release before driving)'),
    ]


def input_specs(names: Sequence[str], timeout_s: float) -> List[ParamSpec]:
    """Return the parameters of each named input (defaults from :data:`DEFAULT_INPUTS`)."""
    specs = []
    for name in names:
        topic, kind, priority = DEFAULT_INPUTS.get(name, (name, 'twist', 0))
        prefix = f'topics.{name}.'
        specs += [
            ParamSpec(prefix + 'topic', topic, f'Topic of command input {name}',
                      check=lambda v: None if v else 'must not be empty'),
            ParamSpec(prefix + 'type', kind, f'Message type of command input {name}',
                      choices=INPUT_TYPES),
            ParamSpec(prefix + 'priority', priority,
                      f'Priority of command input {name} (larger wins)',
                      min_value=0, max_value=MAX_PRIORITY),
            ParamSpec(prefix + 'timeout', float(timeout_s),
                      f'Command input {name} lets go this long after its last command', 's',
                      min_value=0.0, max_value=60.0, exclusive_min=True),
        ]
    return specs


def mux_inputs(names: Sequence[str], values: Dict[str, Any]) -> List[MuxInput]:
    """Return the mux's inputs from the declared values (ValueError on a bad set)."""
    return [MuxInput(name, values[f'topics.{name}.priority'],
                     values[f'topics.{name}.timeout']) for name in names]


def latched_qos() -> QoSProfile:
    """Return reliable + transient local, depth 1: the last value reaches late joiners."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _full_name(namespace: str, name: str) -> str:
    return (namespace.rstrip('/') + '/' + name) if namespace else '/' + name


def _listing(names: List[str], what: str) -> str:
    names = sorted(set(names))
    if not names:
        return f'no {what} in the graph'
    if len(names) == 1:
        return names[0]
    return f"one of {', '.join(names)}"


def graph_publishers(node: Node, topic: str) -> str:
    """Return the nodes publishing ``topic`` (other than ``node``), as text."""
    own = node.get_fully_qualified_name()
    try:
        infos = node.get_publishers_info_by_topic(topic)
    except Exception as exc:  # noqa: B902 - a graph query must not end the e-stop's callback
        return f'unknown publisher ({exc})'
    names = [_full_name(i.node_namespace, i.node_name) for i in infos]
    return _listing([n for n in names if n != own], 'publisher')


def is_unknown(who: str) -> bool:
    """Return True when a graph look-up could not name a node (not discovered yet)."""
    return not who or UNKNOWN_NODE in who


def graph_clients(node: Node, service: str) -> str:
    """Return the nodes with a client of ``service``, as text ('client /x')."""
    try:
        found = [_full_name(ns, name) for name, ns in node.get_node_names_and_namespaces()
                 if any(s == service for s, _ in
                        node.get_client_names_and_types_by_node(name, ns))]
    except Exception as exc:  # noqa: B902 - a graph query must not end the service call
        return f'caller unknown ({exc})'
    text = _listing(found, 'client')
    return text if text.startswith('no ') else 'client ' + text
