"""navkf_setup on fake_hardware: real processes, real ptys, real DDS (issue 14)."""

import os
import signal

from harness import NodeProcess, ros_args, wait_until
from navkf_ros.core.calibration.overlay import load_params_file
import pytest
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS = os.path.join(REPO, 'params', 'fake_hardware.yaml')


def params_file(scratch, **wiring):
    """Write params/fake_hardware.yaml with the links in ``scratch`` and ``wiring``."""
    with open(PARAMS) as f:
        data = yaml.safe_load(f)
    gyro, motor = os.path.join(scratch, 'gyro'), os.path.join(scratch, 'motor')
    data['fake_hardware']['ros__parameters'].update(gyro_port=gyro, motor_port=motor,
                                                    **wiring)
    data['motor_bridge']['ros__parameters']['port'] = motor
    data['gyro_driver']['ros__parameters']['port'] = gyro
    path = os.path.join(scratch, 'params.yaml')
    with open(path, 'w') as f:
        yaml.safe_dump(data, f)
    return path, gyro, motor


def start_robot(domain_id, scratch, **wiring):
    """Start fake_hardware (wired as given), motor_bridge and gyro_driver; return them."""
    path, gyro, motor = params_file(scratch, **wiring)
    procs = [NodeProcess('fake_hardware', ros_args(params_file=path), domain_id=domain_id)]
    try:
        assert wait_until(lambda: os.path.exists(gyro) and os.path.exists(motor), 30.0), \
            procs[0].output()
        procs.append(NodeProcess('motor_bridge', ros_args(params_file=path),
                                 domain_id=domain_id))
        procs.append(NodeProcess('gyro_driver', ros_args(params_file=path),
                                 domain_id=domain_id))
    except BaseException:
        stop_all(procs)
        raise
    return procs


def stop_all(procs):
    """Stop every process, the last started first."""
    for proc in reversed(procs):
        proc.stop()


def run_setup(domain_id, args, timeout):
    """Run navkf_setup to its end; return (exit code, output)."""
    tool = NodeProcess('navkf_setup', list(args), domain_id=domain_id)
    try:
        code = tool.wait(timeout=timeout)
    finally:
        tool.stop()
    return code, tool.output()


@pytest.mark.timeout(240)
def test_a_correct_robot_passes_the_selftest_and_the_spin_test_finds_its_wheelbase(
        domain_id, scratch):
    """Selftest exit 0 with its table; spin by the oracle: the wheelbase over the radius."""
    overlay = os.path.join(scratch, 'calibration.yaml')
    procs = start_robot(domain_id, scratch)
    try:
        code, out = run_setup(domain_id, ['selftest', '--yes', '--overlay', overlay,
                                          '--params', PARAMS], 150)
        assert code == 0, out
        assert 'selftest: nothing wrong' in out and 'gyro sign' in out, out
        code, out = run_setup(domain_id, ['spin', '--yes', '--oracle', '--turns', '3',
                                          '--still', '2', '--overlay', overlay,
                                          '--params', PARAMS], 150)
        assert code == 0, out
    finally:
        stop_all(procs)
    values = load_params_file(overlay)
    # fake_hardware's e_b 1.01 over its radius_scale 0.998 (params/fake_hardware.yaml).
    assert values['/**']['wheel_separation'] == pytest.approx(0.16 * 1.01 / 0.998, rel=2e-3)
    assert values['ekf_node']['wheelbase_scale_std'] == 0.0005
    assert 'board_min_counts' in values['/**']


@pytest.mark.timeout(200)
@pytest.mark.parametrize('wiring, fragment', [
    ({'wiring_swap_motors': True}, 'MOTORS are swapped'),
    ({'wiring_swap_encoders': True}, 'ENCODER cables are swapped'),
    ({'wiring_reverse_motor': 'left'}, 'left MOTOR is reversed'),
    ({'wiring_reverse_encoder': 'right'}, 'right ENCODER is reversed'),
    ({'wiring_invert_gyro': True}, 'gyro is inverted'),
    ({'wiring_ticks_per_rev': 2640}, 'ticks_per_rev 2640'),
])
def test_each_wiring_fault_fails_the_selftest_and_is_named(domain_id, scratch, wiring,
                                                           fragment):
    """fake_hardware wired wrong: exit 1, and the findings name the fault."""
    procs = start_robot(domain_id, scratch, **wiring)
    try:
        code, out = run_setup(domain_id, ['selftest', '--yes', '--no-write', '--rest', '2',
                                          '--ladder-max', '2'], 150)
    finally:
        stop_all(procs)
    assert code == 1, out
    assert fragment in out, out


@pytest.mark.timeout(150)
def test_ctrl_c_stops_the_wheels_and_exits_130(ros, domain_id, scratch):
    """SIGINT in the middle of a spin test: the wheels are stopped, the exit code is 130."""
    from nav_msgs.msg import Odometry
    from navkf_ros.nodes.common import sensor_qos
    truth = ros.subscribe(Odometry, 'ground_truth/odom', sensor_qos())
    procs = start_robot(domain_id, scratch)
    tool = None
    try:
        tool = NodeProcess('navkf_setup', ['spin', '--yes', '--oracle', '--still', '1',
                                           '--no-write'], domain_id=domain_id)
        # Turning: the truth's yaw rate is well above zero.
        assert truth.wait_for(lambda m: abs(m.twist.twist.angular.z) > 0.3, 60.0), \
            tool.output()
        tool.send_signal(signal.SIGINT)
        assert tool.wait(timeout=30.0) == 130, tool.output()
        assert 'wheels stopped' in tool.output()
        truth.clear()
        assert truth.wait_for(lambda m: abs(m.twist.twist.angular.z) < 1e-3, 10.0)
    finally:
        if tool is not None:
            tool.stop()
        stop_all(procs)


@pytest.mark.timeout(90)
def test_umbmark_from_an_ends_file_needs_no_robot_and_writes_the_overlay(domain_id, scratch):
    """--ends: E_d and E_b from recorded ends; a bad line is exit 2 naming the line."""
    from navkf_ros.core.calibration.umbmark import square_end_error
    ends = os.path.join(scratch, 'ends.txt')
    with open(ends, 'w') as f:
        for clockwise in (True, False):
            x, y = square_end_error(1.003, 1.01, 4.0, 0.16, clockwise)
            f.write(f"{'cw' if clockwise else 'ccw'} {x:.6f} {y:.6f}  # run 1\n")
    overlay = os.path.join(scratch, 'calibration.yaml')
    code, out = run_setup(domain_id, ['umbmark', '--ends', ends, '--overlay', overlay], 60)
    assert code == 0, out
    values = load_params_file(overlay)['/**']
    assert values['wheel_separation'] == pytest.approx(0.16 * 1.01, rel=1e-4)
    assert values['right_wheel_radius_multiplier'] / values['left_wheel_radius_multiplier'] \
        == pytest.approx(1.003, rel=1e-4)
    assert 'wheel_separation_multiplier 1.0100' in out, out
    with open(ends, 'a') as f:
        f.write('cw 0.1\n')
    code, out = run_setup(domain_id, ['umbmark', '--ends', ends, '--overlay', overlay], 60)
    assert code == 2 and 'ends.txt:3' in out, out
