"""
A node of its own, on a private rclpy context, spun in a background thread.

What the system tests and the system benchmarks use to watch and poke the running
processes (subscriptions, publishers, service calls) while their own code waits.
"""

from __future__ import annotations

import os
import threading

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


class BackgroundNode:
    """
    A private context on ``domain_id`` with one node, spinning until :meth:`close`.

    Discovery is limited to this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
    """

    def __init__(self, domain_id: int, node_name: str) -> None:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(node_name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.02)
            except Exception:  # noqa: B902 - shutting down while spinning
                if not self._running:
                    return
                raise

    def close(self) -> None:
        """Stop spinning and shut the private context down."""
        self._running = False
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
