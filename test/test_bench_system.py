"""The system benchmarks run end to end (a tiny workload; figures are not asserted)."""

import re

from harness import run_to_exit
from navkf_ros.bench.latency import match_latencies, packet_writes
from process_modes import mode_flags
import pytest

pytestmark = [pytest.mark.slow(seconds=171), pytest.mark.system, pytest.mark.process]


@pytest.mark.timeout(150)
def test_soak_command_runs_and_reports(domain_id):
    """
    A short soak drives a goal with a fault injected and reports its outcome and the table.

    Whether the goal is reached under 1 % corrupted bytes on a loaded machine is the
    soak's figure (the 10-minute target in doc/benchmarks.md), not this test's: it asserts
    that every goal gets an outcome, a missed goal its reason (from the controller's log),
    and that the exit status says whether all were reached.
    """
    result = run_to_exit('navkf_bench', ['soak', '--minutes', '0.1', '--goal-timeout', '60',
                                         '--domain-id', str(domain_id)],
                         domain_id=domain_id, timeout=140)
    text = result.stdout + result.stderr
    summary = re.search(r'Soak of 0.1 min: (\d+) of (\d+) goals reached; faults injected: '
                        r'corrupt 1', text)
    assert summary, text
    reached, sent = int(summary.group(1)), int(summary.group(2))
    goals = re.findall(r'soak: goal \d+: \(.*\), fault \w+: (reached|MISSED \((\w+): (.*)\)) '
                       r'in [0-9.]+ s', text)
    assert sent >= 1 and len(goals) == sent, text
    for outcome, kind, why in goals:
        assert outcome == 'reached' or (kind in ('aborted', 'canceled', 'timeout') and why), text
    assert sum(outcome == 'reached' for outcome, _, _ in goals) == reached, text
    assert '| fake_hardware |' in text and '| ekf_node |' in text, text
    assert 'Nodes that died (nothing restarts them): none' in text, text
    assert result.returncode == (0 if reached == sent else 1), text


@pytest.mark.timeout(120)
def test_latency_command_runs_and_reports(domain_id, process_mode):
    """A short latency run matches odometry to gyro packets and prints p50/p99/max."""
    result = run_to_exit('navkf_bench', ['latency', '--packets', '200', '--warmup', '1',
                                         '--domain-id', str(domain_id)]
                         + mode_flags(process_mode),
                         domain_id=domain_id, timeout=110)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text
    assert '| p50 [ms] | p99 [ms] | max [ms] |' in text, text
    assert '| callback entered -> odom published (fusion, message) |' in text, text
    # the driver-to-callback stage has figures with either executor (with message info
    # or without: rclpy's EventsExecutor gives none, and its three parts are n/a)
    assert re.search(r'\| \(driver read -> ekf_node callback entered: the three above\) '
                     r'\| [\d.]+ \|', text), text
    assert re.search(r'Slowest packets \(time into the recording\): [\d.]+ ms at [\d.]+ s',
                     text), text
    # How many match depends on the machine's load (see test_bunched_gyro_messages_...).
    found = re.search(r'\((\d+) packets matched of (\d+) written', text)
    assert found, text
    matched, written = int(found.group(1)), int(found.group(2))
    assert 1 <= matched <= written and written >= 200, text


@pytest.mark.timeout(200)
def test_cpu_command_measures_both_modes_and_prints_the_tables(domain_id):
    """A short cpu run: each mode's table (standing, driving, memory) and its latency."""
    result = run_to_exit('navkf_bench', ['cpu', '--seconds', '1', '--warmup', '0.5',
                                         '--latency-packets', '100',
                                         '--domain-id', str(domain_id)],
                         domain_id=domain_id, timeout=190)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text
    assert "rclpy's events executor:" in text, text
    assert '| | gyro_driver | motor_bridge | ekf_node | quadratic_controller | the four |' \
        in text, text
    assert '| | navkf_robot (gyro_driver, motor_bridge, ekf_node, quadratic_controller) | ' \
        'the four |' in text, text
    for label in ('standing still', 'driving a goal'):
        rows = re.findall(rf'\| {label} \|.*\*\*([\d.]+) % of one core\*\*', text)
        assert len(rows) == 2 and all(float(v) > 0.0 for v in rows), text
    memory = re.findall(r'\| memory \|.*\*\*([\d.]+) MB\*\*', text)
    assert len(memory) == 2 and all(float(v) > 20.0 for v in memory), text
    assert len(re.findall(r'latency \(navkf_bench latency, \d+ packets\): p99 [\d.]+ ms',
                          text)) == 2, text
    assert re.search(r'\d+ goals driven', text), text


def test_bunched_gyro_messages_are_bounded_not_matched_to_a_wheel_odom():
    """Gyro messages queued behind a newer wheel reading get the next gyro odom as a bound."""
    ms = 1_000_000
    packets = [0, 10 * ms, 20 * ms, 30 * ms]
    imus = [p + 1 * ms for p in packets]                # the driver's stamps
    odoms = [(1 * ms, 3 * ms),                          # gyro odom of packet 0
             (25 * ms, 40 * ms),                        # a wheel reading, first in a bunch
             (31 * ms, 42 * ms)]                        # gyro odom of packet 3
    matches = match_latencies(packets, imus, odoms)
    assert matches.exact == [3.0, 12.0]
    # Packets 1 and 2 (imu stamps 11, 21 ms) are in the odom stamped 31 ms, not in 25's.
    assert matches.bounded == [32.0, 22.0]


def test_packets_read_together_are_matched_to_their_own_writes():
    """Two packets written in one burst, read together: the back-dated stamp is the first."""
    ms = 1_000_000
    packets = [0, 10 * ms, 25 * ms, 25 * ms + 1000]    # the last two in one burst
    a, b, c = 1 * ms, 11 * ms + 300_000, 26 * ms + 200_000
    imus = [a, b, c - 10 * ms, c]                      # the driver: one read, back-dated
    assert packet_writes(packets, imus, 10 * ms) == {
        a: 0, b: 10 * ms, c - 10 * ms: 25 * ms, c: 25 * ms + 1000}
    # Without the period the back-dated stamp would be matched to the packet at 10 ms.
    assert packet_writes(packets, imus)[c - 10 * ms] == 10 * ms
    odoms = [(c - 10 * ms, 28 * ms), (c, 28 * ms)]
    assert match_latencies(packets, imus, odoms, 10 * ms).exact == [3.0, 2.999]


@pytest.mark.timeout(240)
def test_calibration_command_runs_and_prints_the_figures(domain_id):
    """
    A tiny calibration bench: umbmark on a 0.2 m square, two short demo runs (encoder).

    The figures are printed, not asserted (doc/calibration.md#figures has the real run);
    the overlay made is the one the demo runs get.
    """
    result = run_to_exit('navkf_bench', ['calibration', '--goal', '0.4', '0.2', '0',
                                         '--modes', 'encoder', '--turns', '0', '--side',
                                         '0.2', '--umbmark-speed', '0.2', '--timeout', '60',
                                         '--stand', '1',
                                         '--domain-id', str(domain_id)],
                         domain_id=domain_id, timeout=230)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text
    assert 'navkf_setup umbmark --side 0.2 --runs 1 --speed 0.2 --yes --oracle: exit 0' \
        in text, text
    assert 'right_wheel_radius_multiplier:' in text, text
    assert re.search(r'\| encoder \| [0-9.]+ \([0-9.]+\) \| [0-9.]+ \([0-9.]+\) \| '
                     r'([0-9.]+x|inf) \|', text), text


@pytest.mark.timeout(60)
def test_cpu_command_refuses_an_unknown_executor(domain_id):
    """--executor with a value NAVKF_EXECUTOR does not have: exit 2 before any bring-up."""
    result = run_to_exit('navkf_bench', ['cpu', '--executor', 'multi', '--domain-id',
                                         str(domain_id)], domain_id=domain_id, timeout=50)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "NAVKF_EXECUTOR='multi': use one of auto, events, single_threaded" in result.stderr
    assert 'bringing up' not in result.stderr
