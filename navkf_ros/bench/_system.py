"""
The fake-hardware system for the system benchmarks (latency, soak).

Brings the five nodes up as processes on a ROS domain of their own, with the device
links in a temporary folder, and gives the benchmark a probe node spun in a background
thread. Everything is stopped and removed on exit.
"""

from __future__ import annotations

import os
import random
import shutil
import tempfile
import threading
from typing import Any, Dict, Mapping, Optional, Sequence

from navkf_ros.tools.launcher import (
    default_params_file, SYSTEM_NODES, SystemLauncher, write_params)
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


class FakeSystem:
    """
    The running fake-hardware system plus a probe node (use as a context manager).

    Parameters
    ----------
    overrides
        Params-file overrides per node section (see ``launcher.write_params``).
    domain_id
        ROS domain (default: a random one in 150..229, away from everyday use).
    nodes
        Which nodes to start, in order.
    keep_logs
        Keep the temporary folder with the logs (its path is printed by the caller).

    """

    def __init__(self, overrides: Optional[Mapping[str, Mapping[str, Any]]] = None,
                 domain_id: Optional[int] = None, nodes: Sequence[str] = SYSTEM_NODES,
                 keep_logs: bool = False) -> None:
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
        self.params_file = write_params(default_params_file(),
                                        os.path.join(self.dir, 'params.yaml'), sections)
        env = dict(os.environ)
        env['ROS_DOMAIN_ID'] = str(self.domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.launcher = SystemLauncher(self.params_file, os.path.join(self.dir, 'logs'), env)
        self.nodes = tuple(nodes)
        self.context = Context()
        self.node: Optional[Node] = None
        self._executor: Optional[SingleThreadedExecutor] = None
        self._thread: Optional[threading.Thread] = None
        self._running = False

    def __enter__(self) -> 'FakeSystem':
        """Start the probe and the nodes."""
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.node = Node('navkf_bench_probe', context=self.context)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        try:
            self.launcher.start_all(lambda t: self.node.count_publishers(t) > 0,
                                    nodes=self.nodes, timeout_s=40.0)
        except Exception:
            self.__exit__()
            raise
        return self

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.02)
            except Exception:  # noqa: B902 - shutting down while spinning
                if not self._running:
                    return
                raise

    def __exit__(self, *exc) -> None:
        """Stop the nodes and the probe, remove the temporary folder."""
        self.launcher.stop_all()
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self.node is not None:
            self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        if not self.keep_logs:
            shutil.rmtree(self.dir, ignore_errors=True)
