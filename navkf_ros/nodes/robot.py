"""
``navkf_robot``: the robot's nodes in one process, one context and one executor.

::

    navkf_robot [--nodes gyro_driver,motor_bridge,ekf_node,quadratic_controller]
                --ros-args --params-file params/robot.yaml

Each node is still its own class with its own name, parameters (its section of the
params file), topics, services and diagnostics, as when it runs alone; only the process
is shared (ROS 2's composition, done by hand: rclpy has no component container). It
saves the three other interpreters, DDS participants and executors
(doc/benchmarks.md#cpu): for a robot whose computer is small.

What it costs: the nodes are not isolated. One crash (an uncaught exception, a bad
parameter, the kernel's OOM killer) ends all four; then nothing sends wheel commands
and the motor board stops the motors by its own command timeout (the ROSArduinoBridge
firmware's ``AUTO_STOP_INTERVAL``, 2 s by default), as it does when motor_bridge alone
dies in the separate mode. A node stuck in a callback stalls the others (one thread).
The bring-up scripts start this with ``--single-process`` (doc/tools.md).
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable, Dict, List, Optional

from navkf_ros.installation import ROBOT_NODES
from navkf_ros.nodes.runner import run_nodes
from rclpy.node import Node
from rclpy.utilities import remove_ros_args


def node_classes() -> Dict[str, Callable[[], Node]]:
    """Return the robot's node classes by node name (imported here: each imports rclpy)."""
    from navkf_ros.nodes.ekf_node import EkfNode
    from navkf_ros.nodes.gyro_driver import GyroDriver
    from navkf_ros.nodes.motor_bridge import MotorBridge
    from navkf_ros.nodes.quadratic_controller import QuadraticController
    return {'gyro_driver': GyroDriver, 'motor_bridge': MotorBridge, 'ekf_node': EkfNode,
            'quadratic_controller': QuadraticController}


def parse_nodes(text: str) -> List[str]:
    """Return the nodes named in ``--nodes`` (comma-separated) in start order; raise on others."""
    names = [n.strip() for n in text.split(',') if n.strip()]
    unknown = [n for n in names if n not in ROBOT_NODES]
    if unknown or not names:
        raise ValueError(f'unknown node {unknown[0]!r}' if unknown else 'no node named')
    return [n for n in ROBOT_NODES if n in names]


def main(args: Optional[List[str]] = None) -> int:
    """Run the robot's nodes in one process (console script ``navkf_robot``)."""
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog='navkf_robot', description=__doc__.split('\n\n')[0])
    parser.add_argument('--nodes', default=','.join(ROBOT_NODES),
                        help='comma-separated robot nodes to run (default: all four)')
    own = parser.parse_args(remove_ros_args(argv)[1:])
    try:
        names = parse_nodes(own.nodes)
    except ValueError as exc:
        parser.error(str(exc))
    classes = node_classes()
    return run_nodes([classes[name] for name in names], argv, names=names)
