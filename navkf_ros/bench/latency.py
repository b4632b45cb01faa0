"""
Gyro-to-odometry latency through the running fake-hardware system.

Brings up fake_hardware, gyro_driver, motor_bridge and ekf_node as processes, and
measures, for each gyro packet, the time from the moment fake_hardware wrote it on the
pty to the arrival of the ``odom`` message that includes it: pty, driver read and
decode, DDS to the ekf_node, the filter update, DDS to this probe.

How a packet is matched to its odometry: fake_hardware publishes the wall time of every
packet it writes (``publish_packet_times``); the driver stamps ``imu/data`` with the
packet's arrival time, and the ekf_node stamps the odometry it publishes on a gyro
update with that imu stamp. For every odom whose stamp is an imu stamp, the packet is
the newest one written before that stamp; latency = odom arrival - packet write.
On a busy machine messages bunch up: the ekf_node then takes a wheel reading newer than
the queued gyro messages first and, since odom stamps never go back, publishes no odom
at their stamps; the next gyro-stamped odom includes them (the filter handles gyro
messages in order), which bounds their latency from above. Those are counted and
their bound reported, but not mixed into the percentiles. Recording goes on (up to a
deadline) until the packets are written and at least one is matched exactly.
The ekf_node runs as on the robot (``publish_comparison`` off). Targets: p50 <= 3 ms,
p99 <= 10 ms.
"""

from __future__ import annotations

import argparse
import bisect
import sys
import threading
import time
from typing import List, NamedTuple, Tuple

from nav_msgs.msg import Odometry
from navkf_ros.bench._system import add_domain_argument, FakeSystem
from sensor_msgs.msg import Imu
from std_msgs.msg import Header


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def percentile(sorted_values: List[float], q: float) -> float:
    """Return the q-quantile (0..1) of sorted values by linear interpolation."""
    if not sorted_values:
        return float('nan')
    pos = q * (len(sorted_values) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(sorted_values) - 1)
    return sorted_values[lo] + (sorted_values[hi] - sorted_values[lo]) * (pos - lo)


class Matches(NamedTuple):
    """Latencies [ms] of the matched packets: exact ones, and upper bounds of bunched ones."""

    exact: List[float]
    bounded: List[float]


def match_latencies(packet_ns: List[int], imu_ns: List[int],
                    odoms: List[Tuple[int, int]]) -> Matches:
    """
    Match each gyro packet that reached the ekf_node to the odometry that includes it.

    ``packet_ns``: write times of the packets (sorted); ``imu_ns``: imu stamps;
    ``odoms``: (stamp, arrival) of each odom message, all in ns of one wall clock.
    An imu stamp with an odom of its own gives an exact latency; one without (it came
    in a bunch behind a newer wheel reading) is bounded by the next gyro-stamped odom.
    """
    imu_set = set(imu_ns)
    gyro_odoms: List[Tuple[int, int]] = []   # (stamp, first arrival), stamps increasing
    for stamp, arrival in odoms:
        if stamp in imu_set and (not gyro_odoms or stamp > gyro_odoms[-1][0]):
            gyro_odoms.append((stamp, arrival))
    stamps = [stamp for stamp, _ in gyro_odoms]
    out = Matches([], [])
    for imu in sorted(imu_set):
        i = bisect.bisect_right(packet_ns, imu) - 1
        j = bisect.bisect_left(stamps, imu)
        if i < 0 or j == len(stamps):
            continue
        latency_ms = (gyro_odoms[j][1] - packet_ns[i]) / 1e6
        if 0.0 <= latency_ms < 1000.0:
            (out.exact if stamps[j] == imu else out.bounded).append(latency_ms)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the benchmark's options."""
    parser.add_argument('--packets', type=int, default=1500,
                        help='gyro packets to measure (default 1500, at 100 Hz)')
    parser.add_argument('--warmup', type=float, default=2.0,
                        help='seconds to skip after the system is up (default 2)')
    add_domain_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and print p50/p99/max."""
    lock = threading.Lock()
    packets: List[int] = []
    imus: List[int] = []
    odoms: List[Tuple[int, int]] = []
    recording = threading.Event()

    def on_packet(msg: Header) -> None:
        if recording.is_set():
            with lock:
                packets.append(_ns(msg.stamp))

    def on_imu(msg: Imu) -> None:
        if recording.is_set():
            with lock:
                imus.append(_ns(msg.header.stamp))

    def on_odom(msg: Odometry) -> None:
        arrival = time.time_ns()
        if recording.is_set():
            with lock:
                odoms.append((_ns(msg.header.stamp), arrival))

    # As on the robot (params/robot.yaml): no comparison topics, only the ekf's odometry.
    overrides = {'fake_hardware': {'publish_packet_times': True},
                 'ekf_node': {'publish_comparison': False}}
    nodes = ('fake_hardware', 'gyro_driver', 'motor_bridge', 'ekf_node')
    print(f'latency: bringing up {", ".join(nodes)}', file=sys.stderr, flush=True)
    with FakeSystem(overrides, domain_id=args.domain_id, nodes=nodes) as system:
        node = system.node
        node.create_subscription(Header, '/fake_hardware/gyro_packet_times', on_packet, 1000)
        node.create_subscription(Imu, '/imu/data', on_imu, 1000)
        node.create_subscription(Odometry, '/odom', on_odom, 1000)
        time.sleep(args.warmup)
        recording.set()
        deadline = time.monotonic() + args.packets / 100.0 * 2.0 + 10.0
        while time.monotonic() < deadline:
            with lock:
                if len(packets) >= args.packets and match_latencies(
                        sorted(packets), imus, odoms).exact:
                    break
            time.sleep(0.1)
        time.sleep(0.2)
        recording.clear()
    with lock:
        matches = match_latencies(sorted(packets), imus, odoms)
    latencies = sorted(matches.exact)
    print(f'\nGyro packet written on the pty -> odom received ({len(latencies)} packets '
          f'matched of {len(packets)} written):\n')
    print('| p50 [ms] | p99 [ms] | max [ms] | target p50 / p99 [ms] |')
    print('|---|---|---|---|')
    if not latencies:
        print('| - | - | - | 3 / 10 |')
        print('latency: no odometry message could be matched to a gyro packet '
              '(does ekf_node publish on gyro updates?)', file=sys.stderr)
        return 1
    print(f'| {percentile(latencies, 0.5):.2f} | {percentile(latencies, 0.99):.2f} | '
          f'{latencies[-1]:.2f} | 3 / 10 |')
    if matches.bounded:
        bounds = sorted(matches.bounded)
        print(f'\n{len(bounds)} more packets came in a bunch behind a newer wheel reading '
              f'(a busy machine): no odom at their stamp; the next one arrived after '
              f'{percentile(bounds, 0.5):.2f} ms (p50), {bounds[-1]:.2f} ms (max).')
    return 0
