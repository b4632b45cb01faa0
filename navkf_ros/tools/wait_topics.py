"""
Wait until every given topic has at least one publisher (used by the bring-up scripts).

    python3 -m navkf_ros.tools.wait_topics [--timeout S] TOPIC [TOPIC ...]

Exits 0 when all topics have a publisher, 1 on timeout (naming the missing ones). The
ros2 CLI is not needed.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import List, Optional

from navkf_ros.tools.ros_client import run_client
import rclpy
from rclpy.node import Node


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point."""
    parser = argparse.ArgumentParser(prog='wait_topics', description=__doc__.strip())
    parser.add_argument('topics', nargs='+', help='topic names (relative names are '
                        'taken in the root namespace)')
    parser.add_argument('--timeout', type=float, default=30.0, help='seconds (default 30)')
    args = parser.parse_args(argv)
    topics = [t if t.startswith('/') else '/' + t for t in args.topics]

    def wait(node: Node) -> int:
        deadline = time.monotonic() + args.timeout
        missing = topics
        while time.monotonic() < deadline:
            missing = [t for t in topics if node.count_publishers(t) == 0]
            if not missing:
                return 0
            rclpy.spin_once(node, timeout_sec=0.1)
        print('wait_topics: no publisher after %.0f s on: %s'
              % (args.timeout, ' '.join(missing)), file=sys.stderr)
        return 1

    return run_client(['wait_topics'], lambda: Node('navkf_wait_topics'), wait)


if __name__ == '__main__':
    sys.exit(main())
