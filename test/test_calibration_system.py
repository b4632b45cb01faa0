"""
navkf_setup on fake_hardware: real processes, real ptys, real DDS (issue 14).

One simulated robot (fake_hardware, motor_bridge, gyro_driver) serves the whole module
on a ROS domain of its own: each test rewires it at run time (fake_hardware's
``wiring_*`` parameters, set by a parameter service call: the counts and the heading
carry on, see ``navkf_ros.sim.wiring_faults.WiredPlant.rewire``) and wires it back after.
The module runs twice: the robot's nodes as separate processes in the root namespace,
then in one ``navkf_robot`` process in the namespace ``/r1`` (``navkf_setup --namespace``).
"""

import os
import signal

from harness import claim_domain_id, NodeProcess, ros_args, RosTestContext, wait_until
from navkf_ros.core.params_file import load, namespaced_sections
from process_modes import PROCESS_MODES
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import yaml

pytestmark = [pytest.mark.slow(seconds=212), pytest.mark.system, pytest.mark.process]

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS = os.path.join(REPO, 'params', 'fake_hardware.yaml')
CORRECT = {'wiring_swap_motors': False, 'wiring_swap_encoders': False,
           'wiring_reverse_motor': '', 'wiring_reverse_encoder': '',
           'wiring_invert_gyro': False, 'wiring_ticks_per_rev': 0}


def params_file(scratch, namespace=''):
    """Write params/fake_hardware.yaml with the links in ``scratch``, sections in ``namespace``."""
    with open(PARAMS) as f:
        data = yaml.safe_load(f)
    gyro, motor = os.path.join(scratch, 'gyro'), os.path.join(scratch, 'motor')
    data['fake_hardware']['ros__parameters'].update(gyro_port=gyro, motor_port=motor)
    data['motor_bridge']['ros__parameters']['port'] = motor
    data['gyro_driver']['ros__parameters']['port'] = gyro
    if namespace:   # as the bring-up's --namespace writes them
        data = namespaced_sections(data, namespace)
    path = os.path.join(scratch, 'params.yaml')
    with open(path, 'w') as f:
        yaml.safe_dump(data, f)
    return path, gyro, motor


def _value(value):
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)


class Robot:
    """
    The module's simulated robot: its processes, domain, probe context and wiring.

    In the ``single`` process mode the robot is also in a namespace (``/r1``: its nodes,
    topics and params sections), and navkf_setup gets ``--namespace r1``.
    """

    def __init__(self, scratch, mode='separate'):
        self.domain_id, self._lock = claim_domain_id()
        self.procs = []
        self.ros = None
        self.namespace = '/r1' if mode == 'single' else ''
        #: what navkf_setup needs to find this robot
        self.setup_args = ['--namespace', 'r1'] if self.namespace else []
        remap = ['-r', f'__ns:={self.namespace}'] if self.namespace else []
        try:
            path, gyro, motor = params_file(scratch, self.namespace)
            self.ros = RosTestContext(self.domain_id)
            self.procs.append(NodeProcess('fake_hardware',
                                          ros_args(params_file=path) + remap,
                                          domain_id=self.domain_id))
            assert wait_until(lambda: os.path.exists(gyro) and os.path.exists(motor),
                              30.0), self.procs[0].output()
            if mode == 'single':   # both in one process, as --single-process has them
                self.procs.append(NodeProcess(
                    'navkf_robot', ['--nodes', 'motor_bridge,gyro_driver']
                    + ros_args(params_file=path) + remap, domain_id=self.domain_id))
            else:
                for name in ('motor_bridge', 'gyro_driver'):
                    self.procs.append(NodeProcess(name, ros_args(params_file=path),
                                                  domain_id=self.domain_id))
        except BaseException:
            self.close()
            raise

    def rewire(self, wiring):
        """Set fake_hardware's wiring parameters (one call: all at once)."""
        request = SetParameters.Request(parameters=[
            Parameter(name=k, value=_value(v)) for k, v in wiring.items()])
        response = self.ros.call(SetParameters,
                                 f'{self.namespace}/fake_hardware/set_parameters', request,
                                 10.0)
        assert all(r.successful for r in response.results), response.results

    def alive(self):
        """Tell whether every process still runs (a test must not kill the robot)."""
        return all(proc.poll() is None for proc in self.procs)

    def output(self):
        """Return what the processes printed, for a failure message."""
        return '\n'.join(proc.output()[-3000:] for proc in self.procs)

    def close(self):
        """Stop every process (the last started first), the context, free the domain."""
        for proc in reversed(self.procs):
            proc.stop()
        if self.ros is not None:
            self.ros.close()
        if self._lock is not None:
            self._lock.close()


@pytest.fixture(scope='module', params=PROCESS_MODES)
def robot(tmp_path_factory, request):
    """Give the module's robot, once per process mode, wired correctly at each test."""
    shared = Robot(str(tmp_path_factory.mktemp('robot')), request.param)
    try:
        yield shared
    finally:
        shared.close()


@pytest.fixture
def wired(robot):
    """Give the robot; wire it back correctly after the test."""
    assert robot.alive(), robot.output()
    try:
        yield robot
    finally:
        if robot.alive():
            robot.rewire(CORRECT)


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
        wired, scratch):
    """Selftest exit 0 with its table; spin by the oracle: the wheelbase over the radius."""
    overlay = os.path.join(scratch, 'calibration.yaml')
    code, out = run_setup(wired.domain_id, ['selftest', '--yes', '--overlay', overlay,
                                            '--params', PARAMS, '--rest', '2',
                                            '--ladder-max', '4'] + wired.setup_args, 150)
    assert code == 0, out
    assert 'selftest: nothing wrong' in out and 'gyro sign' in out, out
    code, out = run_setup(wired.domain_id, ['spin', '--yes', '--oracle', '--turns', '1',
                                            '--yaw-rate', '1.2', '--still', '1',
                                            '--overlay', overlay,
                                            '--params', PARAMS] + wired.setup_args, 150)
    assert code == 0, out
    values = load(overlay)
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
def test_each_wiring_fault_fails_the_selftest_and_is_named(wired, wiring, fragment):
    """fake_hardware rewired wrong at run time: exit 1, and the findings name the fault."""
    wired.rewire(wiring)
    code, out = run_setup(wired.domain_id, ['selftest', '--yes', '--no-write', '--rest', '1',
                                            '--ladder-max', '0'] + wired.setup_args, 150)
    assert code == 1, out
    assert fragment in out, out


@pytest.mark.timeout(150)
def test_ctrl_c_stops_the_wheels_and_exits_130(wired):
    """SIGINT in the middle of a spin test: the wheels are stopped, the exit code is 130."""
    from nav_msgs.msg import Odometry
    from navkf_ros.nodes.qos import sensor_qos
    truth = wired.ros.subscribe(Odometry, f'{wired.namespace}/ground_truth/odom',
                                sensor_qos())
    tool = NodeProcess('navkf_setup', ['spin', '--yes', '--oracle', '--still', '1',
                                       '--no-write'] + wired.setup_args,
                       domain_id=wired.domain_id)
    try:
        # Turning: the truth's yaw rate is well above zero.
        assert truth.wait_for(lambda m: abs(m.twist.twist.angular.z) > 0.3, 60.0), \
            tool.output()
        tool.send_signal(signal.SIGINT)
        assert tool.wait(timeout=30.0) == 130, tool.output()
        assert 'wheels stopped' in tool.output()
        truth.clear()
        assert truth.wait_for(lambda m: abs(m.twist.twist.angular.z) < 1e-3, 10.0)
    finally:
        tool.stop()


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
    values = load(overlay)['/**']
    assert values['wheel_separation'] == pytest.approx(0.16 * 1.01, rel=1e-4)
    assert values['right_wheel_radius_multiplier'] / values['left_wheel_radius_multiplier'] \
        == pytest.approx(1.003, rel=1e-4)
    assert 'wheel_separation_multiplier 1.0100' in out, out
    assert 'get_parameters' not in out, out   # no node asked: no robot needed
    with open(ends, 'a') as f:
        f.write('cw 0.1\n')
    code, out = run_setup(domain_id, ['umbmark', '--ends', ends, '--overlay', overlay], 60)
    assert code == 2 and 'ends.txt:3' in out, out
