"""
CPU and memory of the robot's nodes on the fake hardware, standing and driving, both modes.

For each mode (``separate``: one process per node, as ``bringup_fake.sh``; ``single``:
the robot's four nodes in one ``navkf_robot`` process, ``--single-process``) it brings
the system up, lets the robot stand ``--warmup`` s, then measures each process's CPU
(``utime + stime`` of ``/proc/<pid>/stat``, all its threads, over ``--seconds`` of wall
time, in % of one core) and its resident memory (``VmRSS`` at the end): first standing
still, then driving (goals sent one after another, the next as soon as one ends, for
the whole window). fake_hardware is the simulated world: shown, not counted in "the
four". Then, unless ``--latency-packets 0``, ``navkf_bench latency``'s p99 in the same
mode. Targets (doc/benchmarks.md#cpu): the four <= 20 % of one core driving
and <= 150 MB in one process, <= 30 % in separate processes; latency p99 <= 5 ms.
The machine's load average is printed with every figure: other work distorts them.
``--executor`` sets the nodes' ``NAVKF_EXECUTOR`` (rclpy's events or single-threaded
executor, navkf_ros/nodes/runner.py); the title says which one ran.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from typing import Dict, List, Optional, Sequence, Tuple

from action_msgs.msg import GoalStatus
from navkf_ros.bench.fake_system import add_domain_argument, FakeSystem
from navkf_ros.bench.latency import measure, percentile
from navkf_ros.installation import ONE_PROCESS, ROBOT_NODES, SYSTEM_NODES
from navkf_ros.nodes.runner import EXECUTOR_ENV, executor_kind
from navkf_ros.tools.send_goal import goal_message, goal_outcome
from navkf_ros.tools.supervisor import process_plan, resident_memory_kib

MODES = ('separate', 'single')
#: the goals driven in turn (x [m], y [m], heading [deg] in odom)
GOALS = ((1.5, 0.8, 30.0), (0.0, 0.0, 180.0))
TICKS_PER_S = os.sysconf('SC_CLK_TCK')
TARGET_CPU = {'separate': 30.0, 'single': 20.0}
TARGET_MB = 150.0


def cpu_seconds(pid: int) -> Optional[float]:
    """Return the CPU time (user + system, all threads) of a process in s; None if gone."""
    try:
        with open(f'/proc/{pid}/stat') as fh:
            fields = fh.read().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICKS_PER_S   # utime, stime (14, 15)


def cpu_percent(pids: Dict[str, int], seconds: float,
                during: Optional[threading.Event] = None) -> Dict[str, float]:
    """Return each process's CPU in % of one core over ``seconds`` of wall time from now."""
    start = {name: cpu_seconds(pid) for name, pid in pids.items()}
    t0 = time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - t0
    out = {}
    for name, pid in pids.items():
        end = cpu_seconds(pid)
        if start[name] is not None and end is not None:
            out[name] = 100.0 * (end - start[name]) / wall
    return out


class Figures:
    """One mode's figures: CPU standing and driving and memory per process."""

    def __init__(self, mode: str, processes: Sequence[str]) -> None:
        self.mode = mode
        self.processes = list(processes)
        self.standing: Dict[str, float] = {}
        self.driving: Dict[str, float] = {}
        self.memory_mb: Dict[str, float] = {}
        self.load: List[float] = []
        self.goals = 0
        self.latency_p99: Optional[float] = None
        self.latency_matched = 0

    def robot(self) -> List[str]:
        """Return the processes that run the robot's nodes (not the simulated world)."""
        return [p for p in self.processes if p != 'fake_hardware']

    def total(self, values: Dict[str, float]) -> float:
        """Return the sum over the robot's processes."""
        return sum(values.get(p, 0.0) for p in self.robot())


def measure_mode(mode: str, seconds: float, warmup_s: float,
                 domain_id: Optional[int]) -> Figures:
    """Bring the system up in ``mode`` and measure it standing, then driving."""
    single = mode == 'single'
    processes = [p.name for p in process_plan(SYSTEM_NODES, single)]
    figures = Figures(mode, processes)
    statuses: List[GoalStatus] = []
    lock = threading.Lock()

    def on_status(msg: GoalStatus) -> None:
        with lock:
            statuses.append(msg)

    print(f'cpu: {mode}: bringing up the system', file=sys.stderr, flush=True)
    with FakeSystem(domain_id=domain_id, single_process=single) as system:
        node = system.node
        node.create_subscription(GoalStatus, '/quadratic_controller/goal_status',
                                 on_status, 50)
        goal_pub = node.create_publisher(type(goal_message(0, 0, 0, 'odom')), '/goal_pose', 10)
        pids = {name: system.supervisor.pid(name) for name in processes}
        time.sleep(warmup_s)
        figures.load.append(os.getloadavg()[0])
        print(f'cpu: {mode}: standing {seconds:g} s', file=sys.stderr, flush=True)
        figures.standing = cpu_percent(pids, seconds)
        figures.load.append(os.getloadavg()[0])
        stop = threading.Event()

        def drive() -> None:
            index = 0
            while not stop.is_set():
                msg = goal_message(*GOALS[index % len(GOALS)], 'odom')
                msg.header.stamp = node.get_clock().now().to_msg()
                sent_ns = node.get_clock().now().nanoseconds
                goal_pub.publish(msg)
                index += 1
                while not stop.is_set():
                    with lock:
                        if goal_outcome(statuses, sent_ns) is not None:
                            break
                    time.sleep(0.05)
            figures.goals = index

        driver = threading.Thread(target=drive, daemon=True)
        driver.start()
        time.sleep(1.0)   # the first goal under way
        print(f'cpu: {mode}: driving {seconds:g} s', file=sys.stderr, flush=True)
        figures.driving = cpu_percent(pids, seconds)
        figures.load.append(os.getloadavg()[0])
        figures.memory_mb = {name: (resident_memory_kib(pid) or 0) / 1024.0
                             for name, pid in pids.items()}
        stop.set()
        driver.join(timeout=5.0)
        dead = [n for n, c in system.supervisor.exit_codes().items() if c is not None]
        if dead:
            raise RuntimeError(f'{", ".join(dead)} died during the measurement')
    return figures


def columns(figures: Figures) -> List[Tuple[str, str]]:
    """Return (column title, process) pairs: each robot node, or the one process."""
    if figures.mode == 'single':
        return [(f'{ONE_PROCESS} ({", ".join(ROBOT_NODES)})', ONE_PROCESS)]
    return [(p, p) for p in figures.robot()]


def print_table(figures: Figures, latency_packets: int) -> None:
    """Print one mode's table (as issue 27's) with its targets and load averages."""
    cols = columns(figures)
    head = ' | '.join(title for title, _ in cols)
    title = 'one process' if figures.mode == 'single' else 'separate processes'
    print(f'\n{title} (load average '
          f'{", ".join(f"{v:.2f}" for v in figures.load)}; {figures.goals} goals driven):\n')
    print(f'| | {head} | the four | fake_hardware (not counted) |')
    print('|---' * (len(cols) + 3) + '|')
    for label, values, unit in (('standing still', figures.standing, '%'),
                                ('driving a goal', figures.driving, '%'),
                                ('memory', figures.memory_mb, 'MB')):
        cells = ' | '.join(f'{values.get(p, float("nan")):.1f} {unit}' for _, p in cols)
        total = figures.total(values)
        extra = ' of one core' if unit == '%' else ''
        print(f'| {label} | {cells} | **{total:.1f} {unit}{extra}** | '
              f'{values.get("fake_hardware", float("nan")):.1f} {unit} |')
    driving, memory = figures.total(figures.driving), figures.total(figures.memory_mb)
    target_cpu = TARGET_CPU[figures.mode]
    verdict = (f'driving {driving:.1f} % (target <= {target_cpu:g} %): '
               f'{"met" if driving <= target_cpu else "NOT met"}')
    if figures.mode == 'single':
        verdict += (f'; memory {memory:.0f} MB (target <= {TARGET_MB:g} MB): '
                    f'{"met" if memory <= TARGET_MB else "NOT met"}')
    print(f'\n{verdict}')
    if latency_packets:
        if figures.latency_p99 is None:
            print('latency: no packet matched')
        else:
            print(f'latency (navkf_bench latency, {figures.latency_matched} packets): p99 '
                  f'{figures.latency_p99:.2f} ms (target <= 5 ms): '
                  f'{"met" if figures.latency_p99 <= 5.0 else "NOT met"}')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the benchmark's options."""
    parser.add_argument('--seconds', type=float, default=20.0,
                        help='length of each measurement, standing and driving (default 20)')
    parser.add_argument('--warmup', type=float, default=3.0,
                        help='seconds standing before the measurement (default 3)')
    parser.add_argument('--modes', default=','.join(MODES),
                        help='comma-separated modes to measure: separate, single '
                             '(default both)')
    parser.add_argument('--latency-packets', type=int, default=1000,
                        help='gyro packets of the latency run in each mode (0: none; '
                             'default 1000)')
    parser.add_argument('--executor', default=None,
                        help="the nodes' executor (NAVKF_EXECUTOR for them: auto, events, "
                             "single_threaded; default: this environment's, else auto)")
    add_domain_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Measure each mode and print its table."""
    modes = [m.strip() for m in args.modes.split(',') if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        print(f"cpu: unknown mode {bad[0] if bad else ''!r} (separate, single)",
              file=sys.stderr)
        return 2
    if args.executor is not None:
        os.environ[EXECUTOR_ENV] = args.executor   # the nodes' environment
    try:
        executor = executor_kind()
    except ValueError as exc:
        print(f'cpu: {exc}', file=sys.stderr)
        return 2
    results = []
    for mode in modes:
        figures = measure_mode(mode, args.seconds, args.warmup, args.domain_id)
        if args.latency_packets > 0:
            measured = measure(args.latency_packets, 1.0, args.domain_id, mode == 'single')
            exact = sorted(measured.matches.exact)
            figures.latency_matched = len(exact)
            figures.latency_p99 = percentile(exact, 0.99) if exact else None
        results.append(figures)
    print(f'\nCPU (/proc/<pid>/stat over {args.seconds:g} s, % of one core) and memory '
          f"(VmRSS) of the robot's nodes on the fake hardware, {os.cpu_count()} cores, "
          f"rclpy's {executor} executor:")
    for figures in results:
        print_table(figures, args.latency_packets)
    return 0
