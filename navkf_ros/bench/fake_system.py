"""
The fake-hardware system for the system benchmarks (latency, soak).

Brings the five nodes up as processes on a ROS domain of their own, with the device
links in a temporary folder, and gives the benchmark a probe node spun in a background
thread. Everything is stopped and removed on exit.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import tempfile
from typing import Any, Dict, Mapping, Optional, Sequence

from navkf_ros.core.params_file import write_with_overrides
from navkf_ros.installation import params_file, SYSTEM_NODES
from navkf_ros.tools.probe import BackgroundNode
from navkf_ros.tools.supervisor import Supervisor
from rclpy.node import Node


def add_domain_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--domain-id``: the ROS domain the benchmark's own system runs on."""
    parser.add_argument('--domain-id', type=int, default=None,
                        help="ROS domain of the benchmark's nodes (default: a random one in "
                             '150..229; tests pass one they have locked)')


class FakeSystem:
    """
    The running fake-hardware system plus a probe node (use as a context manager).

    Parameters
    ----------
    overrides
        Params-file overrides per node section (see ``navkf_ros.core.params_file.with_overrides``).
    domain_id
        ROS domain (default: a random one in 150..229, away from everyday use).
    nodes
        Which nodes to start, in order.
    keep_logs
        Keep the temporary folder with the logs (its path is printed by the caller).
    extra_args
        More ``--ros-args`` per node, after the params file (e.g. a second params file).
    single_process
        The robot's nodes in one ``navkf_robot`` process (the supervisor's ``process_plan``).

    """

    def __init__(self, overrides: Optional[Mapping[str, Mapping[str, Any]]] = None,
                 domain_id: Optional[int] = None, nodes: Sequence[str] = SYSTEM_NODES,
                 keep_logs: bool = False,
                 extra_args: Optional[Mapping[str, Sequence[str]]] = None,
                 single_process: bool = False) -> None:
        self.domain_id = random.randint(150, 229) if domain_id is None else domain_id
        self.dir = tempfile.mkdtemp(prefix='navkf_bench_')
        self.keep_logs = keep_logs
        gyro, motor = os.path.join(self.dir, 'gyro'), os.path.join(self.dir, 'motor')
        sections: Dict[str, Dict[str, Any]] = {
            'fake_hardware': {'gyro_port': gyro, 'motor_port': motor},
            'gyro_driver': {'port': gyro},
            'motor_bridge': {'port': motor},
        }
        for section, values in (overrides or {}).items():
            sections.setdefault(section, {}).update(values)
        self.params_file = write_with_overrides(
            params_file(), os.path.join(self.dir, 'params.yaml'), sections)
        env = dict(os.environ)
        env['ROS_DOMAIN_ID'] = str(self.domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.supervisor = Supervisor(self.params_file, os.path.join(self.dir, 'logs'), env)
        self.nodes = tuple(nodes)
        self.extra_args = dict(extra_args or {})
        self.single_process = single_process
        self.node: Optional[Node] = None
        self._probe: Optional[BackgroundNode] = None

    def __enter__(self) -> 'FakeSystem':
        """Start the probe and the nodes."""
        self._probe = BackgroundNode(self.domain_id, 'navkf_bench_probe')
        self.node = self._probe.node
        try:
            self.supervisor.start_all(lambda t: self.node.count_publishers(t) > 0,
                                      nodes=self.nodes, timeout_s=40.0,
                                      extra_args=self.extra_args,
                                      single_process=self.single_process)
        except Exception:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        """Stop the nodes and the probe, remove the temporary folder."""
        self.supervisor.stop_all()
        if self._probe is not None:
            self._probe.close()
            self._probe = None
        if not self.keep_logs:
            shutil.rmtree(self.dir, ignore_errors=True)
