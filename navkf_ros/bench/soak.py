"""
Soak: random goals for M minutes through the fake-hardware system, with faults injected.

Brings up all five nodes, then sends random goals (in a 3 m x 3 m field, random
heading) one after another. Between goals it injects a fault, in turn: 1 % corrupted
bytes on both ports during the next goal, the gyro's port pulled for 1 s, the gyro
silent for 1 s, the motor board silent for 0.3 s, or nothing. It reports goals reached,
nodes that died (there should be none: nothing restarts them) and each node's resident
memory at the start and at the end. Target for 10 minutes: every goal reached, no node
dead, no node's memory grown by more than 10 MB.
"""

from __future__ import annotations

import argparse
import random
import sys
import threading
import time
from typing import Any, Dict, List, Optional
import uuid

from action_msgs.msg import GoalStatus
from navkf_ros.bench.fake_system import add_domain_argument, FakeSystem
from navkf_ros.installation import SYSTEM_NODES
from navkf_ros.tools.send_goal import goal_message, goal_outcome
from navkf_ros.tools.supervisor import resident_memory_kib
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

FAULTS = ('corrupt', 'gyro_unplugged', 'gyro_silent', 'motor_silent', 'none')
_OUTCOMES = {GoalStatus.STATUS_ABORTED: 'aborted', GoalStatus.STATUS_CANCELED: 'canceled',
             None: 'timeout'}


def _value(v: Any) -> ParameterValue:
    if isinstance(v, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(v))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the benchmark's options."""
    parser.add_argument('--minutes', type=float, default=10.0,
                        help='how long to run (default 10)')
    parser.add_argument('--seed', type=int, default=1, help='goal and fault sequence seed')
    parser.add_argument('--goal-timeout', type=float, default=90.0,
                        help='seconds a goal may take before it counts as missed')
    parser.add_argument('--keep-logs', action='store_true',
                        help="keep the nodes' logs (the folder is printed at the start)")
    add_domain_argument(parser)


def goal_id_of(statuses: List[GoalStatus], sent_ns: int) -> Optional[str]:
    """Return the id (as the controller logs it) of the goal sent at ``sent_ns``, or None."""
    for status in reversed(list(statuses)):
        stamp = status.goal_info.stamp
        if status.status == GoalStatus.STATUS_EXECUTING and \
                stamp.sec * 1_000_000_000 + stamp.nanosec >= sent_ns - 10**9:
            return str(uuid.UUID(bytes=bytes(status.goal_info.goal_id.uuid)))
    return None


def goal_end_reason(log_path: str, goal_id: Optional[str]) -> str:
    """Return the controller's last log line about a goal (why it ended), or ''."""
    if goal_id is None:
        return ''
    try:
        with open(log_path, 'r', errors='replace') as fh:
            lines = [line.strip() for line in fh if goal_id in line]
    except OSError:
        return ''
    return lines[-1].split(f'{goal_id}: ', 1)[-1] if lines else ''


def run(args: argparse.Namespace) -> int:
    """Run the soak and print the table."""
    rng = random.Random(args.seed)
    statuses: List[GoalStatus] = []
    lock = threading.Lock()

    def on_status(msg: GoalStatus) -> None:
        with lock:
            statuses.append(msg)

    print(f'soak: bringing up the system for {args.minutes:g} min', file=sys.stderr,
          flush=True)
    reached = missed = 0
    faults_done: Dict[str, int] = dict.fromkeys(FAULTS, 0)
    with FakeSystem(domain_id=args.domain_id, keep_logs=args.keep_logs) as system:
        if args.keep_logs:
            print(f"soak: the nodes' logs go to {system.supervisor.log_dir}", file=sys.stderr,
                  flush=True)
        node = system.node
        node.create_subscription(GoalStatus, '/quadratic_controller/goal_status',
                                 on_status, 50)
        goal_pub = node.create_publisher(type(goal_message(0, 0, 0, 'odom')),
                                         '/goal_pose', 10)
        param_client = node.create_client(SetParameters, '/fake_hardware/set_parameters')
        param_client.wait_for_service(timeout_sec=10.0)

        def set_params(**values: Any) -> None:
            req = SetParameters.Request()
            req.parameters = [Parameter(name=k, value=_value(v)) for k, v in values.items()]
            future = param_client.call_async(req)
            deadline = time.monotonic() + 5.0
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)

        time.sleep(2.0)
        memory_start = {n: resident_memory_kib(system.supervisor.pid(n)) for n in SYSTEM_NODES}
        end = time.monotonic() + 60.0 * args.minutes
        index = 0
        while time.monotonic() < end:
            fault = FAULTS[index % len(FAULTS)]
            index += 1
            x, y = rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)
            yaw_deg = rng.uniform(-180.0, 180.0)
            msg = goal_message(x, y, yaw_deg, 'odom')
            sent_ns = node.get_clock().now().nanoseconds
            msg.header.stamp = node.get_clock().now().to_msg()
            if fault == 'corrupt':
                set_params(gyro_corrupt_rate=0.01, motor_corrupt_rate=0.01)
            goal_pub.publish(msg)
            started = time.monotonic()
            time.sleep(1.0)
            if fault == 'gyro_unplugged':
                set_params(gyro_connected=False)
                time.sleep(1.0)
                set_params(gyro_connected=True)
            elif fault == 'gyro_silent':
                set_params(gyro_silent=True)
                time.sleep(1.0)
                set_params(gyro_silent=False)
            elif fault == 'motor_silent':
                set_params(motor_silent=True)
                time.sleep(0.3)
                set_params(motor_silent=False)
            faults_done[fault] += 1
            outcome = None
            while time.monotonic() - started < args.goal_timeout:
                with lock:
                    outcome = goal_outcome(statuses, sent_ns)
                if outcome is not None:
                    break
                time.sleep(0.05)
            if fault == 'corrupt':
                set_params(gyro_corrupt_rate=0.0, motor_corrupt_rate=0.0)
            elapsed_s = time.monotonic() - started
            if outcome == GoalStatus.STATUS_SUCCEEDED:
                reached += 1
                result = 'reached'
            else:
                missed += 1
                with lock:
                    goal_id = goal_id_of(statuses, sent_ns)
                why = goal_end_reason(system.supervisor.log_path('quadratic_controller'),
                                      goal_id) if outcome is not None else 'no outcome'
                result = f'MISSED ({_OUTCOMES.get(outcome, outcome)}: {why})'
            print(f'soak: goal {index}: ({x:+.2f}, {y:+.2f}, {yaw_deg:+.0f} deg), fault '
                  f'{fault}: {result} in {elapsed_s:.1f} s', file=sys.stderr, flush=True)
        memory_end = {n: resident_memory_kib(system.supervisor.pid(n)) for n in SYSTEM_NODES}
        codes = system.supervisor.exit_codes()
    dead = [n for n, c in codes.items() if c is not None]
    print(f'\nSoak of {args.minutes:g} min: {reached} of {reached + missed} goals reached; '
          f'faults injected: ' + ', '.join(f'{k} {v}' for k, v in faults_done.items()))
    print(f'Nodes that died (nothing restarts them): {", ".join(dead) if dead else "none"}\n')
    print('| node | RSS start [MiB] | RSS end [MiB] | growth [MiB] |')
    print('|---|---|---|---|')
    worst = 0.0
    for name in SYSTEM_NODES:
        a, b = memory_start.get(name), memory_end.get(name)
        if a is None or b is None:
            print(f'| {name} | {_mib(a)} | {_mib(b)} | - |')
            continue
        growth = (b - a) / 1024.0
        worst = max(worst, growth)
        print(f'| {name} | {a / 1024.0:.1f} | {b / 1024.0:.1f} | {growth:+.1f} |')
    ok = missed == 0 and not dead and worst <= 10.0 and reached > 0
    return 0 if ok else 1


def _mib(kib: Any) -> str:
    return '-' if kib is None else f'{kib / 1024.0:.1f}'
