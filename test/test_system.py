"""
System tests: the five executables as processes over DDS, the drivers on ptys.

Each test brings up the fake-hardware system on its own ROS domain with its own device
links, sends a goal on ``goal_pose`` and checks the robot against ``ground_truth/odom``.
Every process and link is removed at the end, pass or fail.

Both process modes (the ``process_mode`` fixture, test ids ``[separate]`` and
``[single]``): the robot's nodes as separate processes and in one ``navkf_robot``
process (``--single-process``): the bring-up script's goal, the goal under corrupted
bytes, the start failure, the robot bring-up script and the crash of the process that
talks to the motors (motor_bridge, or navkf_robot with all of them), which must stop
the wheels by the board's auto-stop. One mode only where the other has no such case:
the kill of gyro_driver alone (in one process it is the crash of all, tested above) and
the lock against a second copy (taken before any node starts).
"""

import math
import os
import signal
import subprocess
import time

from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from harness import NodeProcess, ros_env, run_to_exit, wait_until
from nav_msgs.msg import Odometry
from navkf_ros.core.params_file import write_with_overrides
from navkf_ros.installation import params_file
from navkf_ros.nodes.qos import sensor_qos
from navkf_ros.tools.demo import sample_of
from navkf_ros.tools.supervisor import Supervisor
from process_modes import mode_flags
import pytest

pytestmark = [pytest.mark.slow(seconds=155), pytest.mark.system, pytest.mark.process]

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BRINGUP = os.path.join(REPO, 'scripts', 'bringup_fake.sh')
GOAL = (1.5, 0.8, 30.0)
# The robot stands this long after bring-up before the first goal, as a robot does: the
# ekf learns the gyro's bias while the wheels stand still (README, ekf_node).
STAND_S = 2.0


def system_params(scratch, **fake_hardware):
    """Write a params file whose device links live in ``scratch``."""
    gyro, motor = os.path.join(scratch, 'gyro'), os.path.join(scratch, 'motor')
    hw = {'gyro_port': gyro, 'motor_port': motor}
    hw.update(fake_hardware)
    return write_with_overrides(params_file(), os.path.join(scratch, 'params.yaml'), {
        'fake_hardware': hw,
        'gyro_driver': {'port': gyro},
        'motor_bridge': {'port': motor},
    })


def final_error(truth_msg, goal=GOAL):
    """Position [m] and heading [deg] error of the true pose against the goal."""
    x, y, yaw = sample_of(truth_msg)
    d_yaw = (yaw - math.radians(goal[2]) + math.pi) % (2 * math.pi) - math.pi
    return math.hypot(x - goal[0], y - goal[1]), abs(math.degrees(d_yaw))


def read_until_line(proc, text, timeout):
    """Read a process's output lines until one contains ``text``; fail on EOF or timeout."""
    lines = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    pytest.fail(f'no line with {text!r}:\n' + ''.join(lines))


def succeeded(statuses):
    """Tell whether a SUCCEEDED status was received."""
    return any(s.status == GoalStatus.STATUS_SUCCEEDED for s in statuses.messages)


def send_goal(domain_id, goal=GOAL, wait=True, timeout=90):
    """Run the send_goal tool; return its CompletedProcess."""
    args = [str(v) for v in goal] + (['--wait', '--timeout', str(timeout)] if wait else [])
    return run_to_exit('send_goal', args, domain_id=domain_id, timeout=timeout + 30)


@pytest.fixture
def system(ros, domain_id, scratch):
    """Start the five nodes from Python (so a test can kill one); stop all afterwards."""
    launcher_box = {}

    def start(single_process=False, **fake_hardware):
        params = system_params(scratch, **fake_hardware)
        launcher = Supervisor(params, os.path.join(scratch, 'logs'), env=ros_env(domain_id))
        launcher_box['l'] = launcher
        launcher.start_all(lambda topic: ros.node.count_publishers(topic) > 0,
                           timeout_s=40.0, single_process=single_process)
        time.sleep(STAND_S)
        return launcher
    try:
        yield start
    finally:
        if 'l' in launcher_box:
            launcher_box['l'].stop_all()


@pytest.mark.timeout(180)
def test_bringup_script_goal_reached_by_ground_truth(ros, domain_id, scratch, process_mode):
    """The bring-up script starts everything; send_goal --wait returns on SUCCEEDED."""
    truth = ros.subscribe(Odometry, 'ground_truth/odom')
    statuses = ros.subscribe(GoalStatus, 'quadratic_controller/goal_status')
    params = system_params(scratch)
    bringup = subprocess.Popen(
        ['bash', BRINGUP, '--params', params, '--log-dir', os.path.join(scratch, 'logs')]
        + mode_flags(process_mode),
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=ros_env(domain_id), start_new_session=True)
    try:
        read_until_line(bringup, 'all nodes up', 90)
        time.sleep(STAND_S)
        result = send_goal(domain_id)
        assert result.returncode == 0, result.stdout + result.stderr
        assert 'SUCCEEDED' in result.stdout
        assert wait_until(lambda: succeeded(statuses), 5.0)
        time.sleep(0.5)
        pos_err, yaw_err = final_error(truth.last())
        assert pos_err < 0.05 and yaw_err < 2.0, (pos_err, yaw_err)
        bringup.send_signal(signal.SIGINT)
        assert bringup.wait(timeout=30) == 0
        assert not os.path.lexists(os.path.join(scratch, 'gyro'))
    finally:
        if bringup.poll() is None:
            os.killpg(bringup.pid, signal.SIGKILL)
            bringup.wait(timeout=10)
        _kill_group_leftovers(bringup.pid)


def _kill_group_leftovers(pgid):
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


@pytest.mark.timeout(180)
def test_goal_reached_with_one_percent_corrupted_bytes(ros, domain_id, system, process_mode):
    """1 % of the bytes on both ports corrupted: still SUCCEEDED, within 5 cm and 2 deg."""
    truth = ros.subscribe(Odometry, 'ground_truth/odom')
    statuses = ros.subscribe(GoalStatus, 'quadratic_controller/goal_status')
    launcher = system(single_process=process_mode == 'single', gyro_corrupt_rate=0.01,
                      motor_corrupt_rate=0.01)
    result = send_goal(domain_id)
    assert result.returncode == 0, result.stdout + result.stderr + launcher.tail('ekf_node')
    assert wait_until(lambda: succeeded(statuses), 5.0)
    time.sleep(0.5)
    pos_err, yaw_err = final_error(truth.last())
    assert pos_err < 0.05 and yaw_err < 2.0, (pos_err, yaw_err)
    assert all(code is None for code in launcher.exit_codes().values())


def _ekf_levels(diagnostics):
    levels = []
    for array in diagnostics.messages:
        for status in array.status:
            if status.name.startswith('ekf_node'):
                levels.append(status.level)
    return levels


@pytest.mark.timeout(180)
def test_gyro_driver_killed_ekf_falls_back_and_robot_arrives(ros, domain_id, system):
    """Without the gyro the ekf warns and runs on encoders; the goal is still reached."""
    truth = ros.subscribe(Odometry, 'ground_truth/odom')
    odom = ros.subscribe(Odometry, 'odom', sensor_qos(1000))
    diagnostics = ros.subscribe(DiagnosticArray, '/diagnostics')
    # An exact odometry world (no E_d, E_b or radius error): what this test checks is the
    # fall-back (the WARN, no jump, the goal reached on encoders alone), not how much of
    # the wheels' calibration the ekf learned from the gyro in the first 0.3 m. With the
    # fake robot's E_d 1.003 and E_b 1.01 that part turned the encoders' heading by
    # 2-3 deg over the remaining 1.8 m, 4-7 cm at the goal, depending on how far the
    # robot had got when the ekf saw the kill: a figure of the load, not of the fall-back.
    launcher = system(e_d=1.0, e_b=1.0, radius_scale=1.0)
    goal = (2.0, -0.5, -20.0)
    sender = NodeProcess('send_goal', [str(v) for v in goal] + ['--wait', '--timeout', '90'],
                         domain_id=domain_id)
    try:
        assert truth.wait_for(lambda m: math.hypot(*sample_of(m)[:2]) > 0.3, 30.0)
        launcher.kill('gyro_driver', signal.SIGKILL)
        at_kill = (sample_of(truth.last()), sample_of(odom.last()) if odom.last() else None)
        diagnostics.clear()
        assert wait_until(lambda: DiagnosticStatus.WARN in _ekf_levels(diagnostics), 10.0), \
            launcher.tail('ekf_node')
        assert sender.wait(timeout=120) == 0, sender.output() + launcher.tail('ekf_node')
    finally:
        sender.stop()
    time.sleep(0.5)
    pos_err, yaw_err = final_error(truth.last(), goal)
    # Left on encoders alone: their counts' quantisation, the gyro's errors while it was
    # fused (0.5 % scale, 5 deg/h) and the controller's tolerances (5 mm, 0.29 deg): under
    # 1 cm and 0.5 deg. A jump or a wrong heading at the fall-back shows as more.
    # On failure, say where the error came from: (true, estimated) x, y, yaw at the kill
    # and at the end.
    assert pos_err < 0.03 and yaw_err < 1.5, (
        f'error {pos_err:.4f} m, {yaw_err:.2f} deg; at the kill (truth, odom) {at_kill}; '
        f'at the end truth {sample_of(truth.last())}, odom {sample_of(odom.last())}')
    codes = launcher.exit_codes()
    assert codes.pop('gyro_driver') is not None
    assert all(code is None for code in codes.values()), codes


@pytest.mark.timeout(180)
def test_motor_bridge_killed_wheels_stop_by_auto_stop(ros, domain_id, system, process_mode):
    """
    A dead bridge sends nothing; the firmware's 2 s auto-stop halts the wheels.

    In one process a crash takes every robot node with it: the same auto-stop halts them.
    """
    truth = ros.subscribe(Odometry, 'ground_truth/odom')
    launcher = system(single_process=process_mode == 'single')
    process = 'navkf_robot' if process_mode == 'single' else 'motor_bridge'
    result = send_goal(domain_id, goal=(5.0, 0.0, 0.0), wait=False, timeout=10)
    assert result.returncode == 0, result.stdout + result.stderr
    assert truth.wait_for(lambda m: m.twist.twist.linear.x > 0.1, 30.0) is not None
    killed = time.time()   # the wall clock fake_hardware stamps ground truth with
    launcher.kill(process, signal.SIGKILL)
    truth.clear()
    stopped = truth.wait_for(lambda m: abs(m.twist.twist.linear.x) < 1e-3, 10.0)
    assert stopped is not None, 'the wheels never stopped'
    # By the stamp, not the arrival here: delivery on a busy machine does not count.
    stop_delay = stopped.header.stamp.sec + 1e-9 * stopped.header.stamp.nanosec - killed
    # Auto-stop after 2.0 s without `m`, plus the motors' deceleration.
    assert stop_delay < 2.0 + 0.6, stop_delay
    time.sleep(1.0)
    codes = launcher.exit_codes()
    assert codes.pop(process) is not None
    assert all(code is None for code in codes.values()), codes


@pytest.mark.timeout(120)
def test_bringup_script_exits_non_zero_naming_the_node_that_died(domain_id, scratch,
                                                                 process_mode):
    """A node that dies at start (an empty gyro port) stops the bring-up, named."""
    params = write_with_overrides(system_params(scratch), os.path.join(scratch, 'bad.yaml'),
                                  {'gyro_driver': {'port': ''}})
    result = subprocess.run(
        ['bash', BRINGUP, '--params', params, '--log-dir', os.path.join(scratch, 'logs')]
        + mode_flags(process_mode),
        capture_output=True, text=True, env=ros_env(domain_id), timeout=100,
        start_new_session=True)
    assert result.returncode != 0
    # in one process the process is named, and the log tail it prints names the node
    died = 'gyro_driver' if process_mode == 'separate' else 'navkf_robot'
    assert f'{died} died at start' in result.stderr, result.stdout + result.stderr
    if process_mode == 'single':
        assert "gyro_driver: bad parameter: parameter 'port'" in result.stderr, result.stderr
    # The fake hardware it had started is stopped again and its links are gone.
    assert wait_until(lambda: not os.path.lexists(os.path.join(scratch, 'gyro')), 10.0)


@pytest.mark.timeout(120)
def test_bringup_script_refuses_a_second_copy(domain_id, scratch):
    """Two bring-ups on one ROS domain would fight over the robot: the second refuses."""
    params = system_params(scratch)
    first = subprocess.Popen(
        ['bash', BRINGUP, '--params', params, '--log-dir', os.path.join(scratch, 'l1'),
         '--no-controller'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=ros_env(domain_id), start_new_session=True)
    try:
        assert wait_until(lambda: os.path.islink(os.path.join(scratch, 'gyro')), 30.0)
        second = subprocess.run(
            ['bash', BRINGUP, '--params', params, '--log-dir', os.path.join(scratch, 'l2')],
            capture_output=True, text=True, env=ros_env(domain_id), timeout=30)
        assert second.returncode == 1
        assert 'another bring-up' in second.stderr
    finally:
        first.send_signal(signal.SIGINT)
        try:
            first.wait(timeout=30)
        except subprocess.TimeoutExpired:
            pass
        _kill_group_leftovers(first.pid)


@pytest.mark.timeout(120)
def test_robot_bringup_script_with_port_overrides(domain_id, scratch, process_mode):
    """bringup_robot.sh with --gyro-port/--motor-port runs on the fake, in either mode."""
    hw = NodeProcess('fake_hardware', ['--ros-args', '-p', 'gyro_port:=' + os.path.join(
        scratch, 'g'), '-p', 'motor_port:=' + os.path.join(scratch, 'm')],
        domain_id=domain_id)
    script = os.path.join(REPO, 'scripts', 'bringup_robot.sh')
    bringup = None
    try:
        assert wait_until(lambda: os.path.islink(os.path.join(scratch, 'm')), 20.0)
        bringup = subprocess.Popen(
            ['bash', script, '--params', os.path.join(REPO, 'params', 'robot.yaml'),
             '--gyro-port', os.path.join(scratch, 'g'),
             '--motor-port', os.path.join(scratch, 'm'), '--no-controller',
             '--log-dir', os.path.join(scratch, 'logs')] + mode_flags(process_mode),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=ros_env(domain_id), start_new_session=True)
        lines = read_until_line(bringup, 'all nodes up', 80)
        if process_mode == 'single':
            # one process of the three robot nodes (no controller), up when each one is
            up = [line for line in lines if 'navkf_robot is up' in line]
            assert up and all(t in up[0] for t in ('imu/data', 'joint_states', 'odom')), lines
        else:
            for node in ('gyro_driver', 'motor_bridge', 'ekf_node'):
                assert any(f'{node} is up' in line for line in lines), lines
        assert not any('quadratic_controller' in line for line in lines), lines
        bringup.send_signal(signal.SIGINT)
        assert bringup.wait(timeout=30) == 0
    finally:
        if bringup is not None:
            if bringup.poll() is None:
                bringup.kill()
                bringup.wait(timeout=10)
            _kill_group_leftovers(bringup.pid)
        hw.stop()


@pytest.mark.timeout(30)
def test_bringup_scripts_have_help():
    """--help prints the usage and exits 0, for every bring-up script."""
    for name in ('bringup_fake.sh', 'bringup_robot.sh', 'demo.sh', 'dev_env.sh',
                 'run_tests.sh'):
        result = subprocess.run(['bash', os.path.join(REPO, 'scripts', name), '--help'],
                                capture_output=True, text=True, timeout=10)
        assert result.returncode == 0, name
        assert 'bash scripts/' in result.stdout or '--' in result.stdout, name
