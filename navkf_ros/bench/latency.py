"""
Gyro-to-odometry latency through the running fake-hardware system.

Brings up fake_hardware, gyro_driver, motor_bridge and ekf_node as processes, and
measures, for each gyro packet, the time from the moment fake_hardware wrote it on the
pty to the reception of the ``odom`` message that includes it by this probe's DDS: pty,
driver read and decode, DDS to the ekf_node, the filter update, DDS to this probe. (The
probe's own executor, which a consumer in C++ or with another executor would not have,
is shown apart: time to the probe's Python callback.)

How a packet is matched to its odometry: fake_hardware publishes the wall time of every
packet it writes (``publish_packet_times``); the driver stamps ``imu/data`` with the
packet's arrival time, and the ekf_node stamps the odometry it publishes on a gyro
update with that imu stamp. For every odom whose stamp is an imu stamp, the packet is
the newest one written before that stamp; latency = odom reception - packet write.
On a busy machine messages bunch up: the ekf_node may take a wheel reading newer than
queued gyro messages first and, since odom stamps never go back, publishes no odom at
their stamps; the next gyro-stamped odom includes them, which bounds their latency from
above. Those are counted and their bound reported, but not mixed into the percentiles.
Recording goes on (up to a deadline) until the packets are written and one is matched.
The ekf_node runs as on the robot (``publish_comparison`` off). Targets: p99 <= 5 ms,
max <= 20 ms.

Per stage (:data:`TIMES`, for the exactly matched packets): the packet's write time;
the imu stamp (the driver stamps a packet with the time its bytes were read); the imu
message's DDS source and reception times and the callback's entry and the odom's
publication in ekf_node (its ``publish_timing`` debug topic); the odom's DDS reception
time here (rmw's message info). All are one machine's system clock.
"""

from __future__ import annotations

import argparse
import bisect
import os
import sys
import threading
import time
from typing import Any, Dict, List, NamedTuple, Optional, Tuple

from nav_msgs.msg import Odometry
from navkf_ros.bench.fake_system import add_domain_argument, FakeSystem
from std_msgs.msg import Header, Int64MultiArray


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


#: The gyro's sample period in the fake-hardware system [ns] (100 Hz).
GYRO_PERIOD_NS = 10_000_000


def packet_writes(packet_ns: List[int], imu_ns: List[int],
                  period_ns: Optional[int] = None) -> Dict[int, int]:
    """
    Return imu stamp -> write time of its packet.

    The packet of a stamp is the newest one written before it; but packets the driver
    read together (written in one burst by a late fake_hardware loop) are back-dated by
    one ``period_ns`` each, so stamps exactly ``period_ns`` apart are one read: its ``k``
    stamps get the ``k`` newest packets written before the read (the last stamp).
    """
    out: Dict[int, int] = {}
    stamps = sorted(set(imu_ns))
    k = 0
    while k < len(stamps):
        end = k
        while period_ns and end + 1 < len(stamps) \
                and stamps[end + 1] - stamps[end] == period_ns:
            end += 1
        i = bisect.bisect_right(packet_ns, stamps[end]) - 1
        for j in range(end, k - 1, -1):
            if i >= 0:
                out[stamps[j]] = packet_ns[i]
            i -= 1
        k = end + 1
    return out


def match_latencies(packet_ns: List[int], imu_ns: List[int],
                    odoms: List[Tuple[int, int]], period_ns: Optional[int] = None
                    ) -> Matches:
    """
    Match each gyro packet that reached the ekf_node to the odometry that includes it.

    ``packet_ns``: write times of the packets (sorted); ``imu_ns``: imu stamps;
    ``odoms``: (stamp, arrival) of each odom message, all in ns of one wall clock;
    ``period_ns``: see :func:`packet_writes`. An imu stamp with an odom of its own gives
    an exact latency; one without (it came in a bunch behind a newer wheel reading) is
    bounded by the next gyro-stamped odom.
    """
    imu_set = set(imu_ns)
    writes = packet_writes(packet_ns, imu_ns, period_ns)
    gyro_odoms: List[Tuple[int, int]] = []   # (stamp, first arrival), stamps increasing
    for stamp, arrival in odoms:
        if stamp in imu_set and (not gyro_odoms or stamp > gyro_odoms[-1][0]):
            gyro_odoms.append((stamp, arrival))
    stamps = [stamp for stamp, _ in gyro_odoms]
    out = Matches([], [])
    for imu in sorted(imu_set):
        j = bisect.bisect_left(stamps, imu)
        if imu not in writes or j == len(stamps):
            continue
        latency_ms = (gyro_odoms[j][1] - writes[imu]) / 1e6
        if 0.0 <= latency_ms < 1000.0:
            (out.exact if stamps[j] == imu else out.bounded).append(latency_ms)
    return out


#: The times of one packet, in this order: written on the pty, read by the driver (the
#: imu stamp), imu published by the driver and received by ekf_node (DDS's source and
#: reception times), ekf_node's callback entered, odom published, odom received by the
#: probe's DDS (its reception time), the probe's callback.
TIMES = ('written', 'read', 'imu published', 'imu received', 'callback', 'odom published',
         'odom received', 'probe callback')

#: The stages of the breakdown: (label, index of the start time, of the end time).
STAGES = (
    ('packet written -> driver read (pty, driver wake-up, read)', 0, 1),
    ('driver read -> imu published (decode, imu/data publish)', 1, 2),
    ('imu published -> received by ekf_node (DDS)', 2, 3),
    ('imu received -> ekf_node callback entered (executor)', 3, 4),
    ('(driver read -> ekf_node callback entered: the three above)', 1, 4),
    ('callback entered -> odom published (fusion, message)', 4, 5),
    ('odom published -> received by the probe (DDS)', 5, 6),
    ('**total: packet written -> odom received**', 0, 6),
    ("(odom received -> probe callback: the probe's own executor)", 6, 7),
    ('(packet written -> probe callback)', 0, 7),
)


class Timing(NamedTuple):
    """ekf_node's debug record of one imu message (``publish_timing``), ns."""

    imu_published: int
    imu_received: int
    entered: int
    odom_published: int


def stage_times(packet_ns: List[int], timings: Dict[int, Timing],
                odoms: List[Tuple[int, int, int]], period_ns: Optional[int] = None
                ) -> List[Tuple[int, ...]]:
    """
    Return the :data:`TIMES` of each packet with an odom of its own at its imu stamp.

    ``packet_ns``: write times (sorted); ``timings``: imu stamp -> :class:`Timing`;
    ``odoms``: (stamp, DDS reception, probe callback) of each odom message; all ns;
    ``period_ns``: see :func:`packet_writes`.
    """
    writes = packet_writes(packet_ns, list(timings), period_ns)
    first: Dict[int, Tuple[int, int]] = {}
    for stamp, received, callback in odoms:
        first.setdefault(stamp, (received, callback))
    out = []
    for imu, t in sorted(timings.items()):
        if imu not in writes or imu not in first or not t.odom_published:
            continue
        out.append((writes[imu], imu, t.imu_published, t.imu_received, t.entered,
                    t.odom_published) + first[imu])
    return out


def print_breakdown(times: List[Tuple[int, ...]]) -> None:
    """Print p50/p99/max of every stage, and the stages of the slowest 1 % of packets."""
    if not times:
        print('\n(no per-stage times: ekf_node published no timing record)')
        return
    by_total = sorted(range(len(times)), key=lambda k: times[k][6] - times[k][0])
    worst = by_total[-max(1, len(times) // 100):]
    print(f'\nPer stage ({len(times)} packets; the last column: mean over the '
          f'{len(worst)} slowest):\n')
    print('| stage | p50 [ms] | p99 [ms] | max [ms] | slowest 1 % [ms] |')
    print('|---|---|---|---|---|')
    missing = False
    for label, a, b in STAGES:
        known = [k for k, t in enumerate(times) if t[a] and t[b]]
        if not known:   # DDS times (0): ekf_node's executor gave no message info
            missing = True
            print(f'| {label} | n/a | n/a | n/a | n/a |')
            continue
        values = sorted((times[k][b] - times[k][a]) / 1e6 for k in known)
        slow_known = [k for k in worst if times[k][a] and times[k][b]] or known[-1:]
        slow = sum((times[k][b] - times[k][a]) / 1e6 for k in slow_known) / len(slow_known)
        print(f'| {label} | {percentile(values, 0.5):.2f} | {percentile(values, 0.99):.2f} '
              f'| {values[-1]:.2f} | {slow:.2f} |')
    if missing:
        print('\n(n/a: no DDS source and reception times of the imu messages: ekf_node '
              "runs on rclpy's EventsExecutor, whose subscriptions give no message info; "
              'NAVKF_EXECUTOR=single_threaded has them)')
    start = min(t[0] for t in times)
    slowest = ', '.join(f'{(times[k][6] - times[k][0]) / 1e6:.1f} ms at '
                        f'{(times[k][0] - start) / 1e9:.1f} s' for k in reversed(by_total[-3:]))
    print(f'\nSlowest packets (time into the recording): {slowest}')


class Measured(NamedTuple):
    """One latency recording: the matches, the per-stage times, and the machine's load."""

    matches: Matches
    times: List[Tuple[int, ...]]
    packets: int
    load_start: float
    load_end: float


def measure(packets_wanted: int, warmup_s: float, domain_id: Optional[int] = None,
            single_process: bool = False) -> Measured:
    """Bring the system up (the robot's nodes in one process or not) and record."""
    lock = threading.Lock()
    packets: List[int] = []
    odoms: List[Tuple[int, int, int]] = []
    timings: Dict[int, Timing] = {}
    recording = threading.Event()

    def on_packet(msg: Header) -> None:
        if recording.is_set():
            with lock:
                packets.append(_ns(msg.stamp))

    def on_timing(msg: Int64MultiArray) -> None:
        if recording.is_set() and len(msg.data) == 5:
            with lock:
                timings[int(msg.data[0])] = Timing(*(int(v) for v in msg.data[1:]))

    def on_odom(msg: Odometry, info: Dict[str, Any]) -> None:
        callback = time.time_ns()
        if recording.is_set():
            received = int(info.get('received_timestamp') or 0) or callback
            with lock:
                odoms.append((_ns(msg.header.stamp), received, callback))

    # As on the robot (params/robot.yaml): no comparison topics, only the ekf's odometry.
    overrides = {'fake_hardware': {'publish_packet_times': True},
                 'ekf_node': {'publish_comparison': False, 'publish_timing': True}}
    nodes = ('fake_hardware', 'gyro_driver', 'motor_bridge', 'ekf_node')
    print(f'latency: bringing up {", ".join(nodes)}'
          + (" (the robot's in one process)" if single_process else ''),
          file=sys.stderr, flush=True)
    with FakeSystem(overrides, domain_id=domain_id, nodes=nodes,
                    single_process=single_process) as system:
        node = system.node
        node.create_subscription(Header, '/fake_hardware/gyro_packet_times', on_packet, 1000)
        node.create_subscription(Int64MultiArray, '/ekf_node/timing', on_timing, 1000)
        node.create_subscription(Odometry, '/odom', on_odom, 1000)
        time.sleep(warmup_s)
        load_start = os.getloadavg()[0]
        recording.set()
        deadline = time.monotonic() + packets_wanted / 100.0 * 2.0 + 10.0
        while time.monotonic() < deadline:
            with lock:
                done = len(packets) >= packets_wanted and any(
                    stamp in timings for stamp, _, _ in odoms[-50:])
            if done:
                break
            time.sleep(0.1)
        time.sleep(0.2)
        recording.clear()
        load_end = os.getloadavg()[0]
    with lock:
        packet_ns = sorted(packets)
        matches = match_latencies(packet_ns, list(timings),
                                  [(stamp, received) for stamp, received, _ in odoms],
                                  GYRO_PERIOD_NS)
        times = stage_times(packet_ns, timings, odoms, GYRO_PERIOD_NS)
    return Measured(matches, times, len(packet_ns), load_start, load_end)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the benchmark's options."""
    parser.add_argument('--packets', type=int, default=1500,
                        help='gyro packets to measure (default 1500, at 100 Hz)')
    parser.add_argument('--warmup', type=float, default=2.0,
                        help='seconds to skip after the system is up (default 2)')
    parser.add_argument('--single-process', action='store_true',
                        help="the robot's nodes in one process (navkf_robot)")
    add_domain_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and print p50/p99/max and the per-stage breakdown."""
    measured = measure(args.packets, args.warmup, args.domain_id, args.single_process)
    matches, times = measured.matches, measured.times
    latencies = sorted(matches.exact)
    print(f'\nGyro packet written on the pty -> odom received ({len(latencies)} packets '
          f'matched of {measured.packets} written; load average {measured.load_start:.2f} '
          f'at the start, {measured.load_end:.2f} at the end):\n')
    print('| p50 [ms] | p99 [ms] | max [ms] | target p99 / max [ms] |')
    print('|---|---|---|---|')
    if not latencies:
        print('| - | - | - | 5 / 20 |')
        print('latency: no odometry message could be matched to a gyro packet '
              '(does ekf_node publish on gyro updates?)', file=sys.stderr)
        return 1
    print(f'| {percentile(latencies, 0.5):.2f} | {percentile(latencies, 0.99):.2f} | '
          f'{latencies[-1]:.2f} | 5 / 20 |')
    print_breakdown(times)
    if matches.bounded:
        bounds = sorted(matches.bounded)
        print(f'\n{len(bounds)} more packets had no odom at their stamp (publish_rate '
              f'publishes the first input of each slot; on a busy machine, also those that '
              f'came in a bunch behind a newer wheel reading); the next odom arrived after '
              f'{percentile(bounds, 0.5):.2f} ms (p50), {bounds[-1]:.2f} ms (max).')
    return 0
