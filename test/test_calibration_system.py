"""navkf_setup on fake_hardware: real processes, real ptys, real DDS (issue 14)."""

import os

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
    assert 'board_min_counts' in values['motor_bridge']


@pytest.mark.timeout(200)
def test_a_reversed_encoder_fails_the_selftest_and_is_named(domain_id, scratch):
    """fake_hardware wired with the left encoder reversed: exit 1, the finding names it."""
    procs = start_robot(domain_id, scratch, wiring_reverse_encoder='left')
    try:
        code, out = run_setup(domain_id, ['selftest', '--yes', '--no-write',
                                          '--params', PARAMS], 150)
    finally:
        stop_all(procs)
    assert code == 1, out
    assert 'left ENCODER is reversed' in out, out
