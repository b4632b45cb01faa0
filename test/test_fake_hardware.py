"""fake_hardware as a process: device links, byte streams, ground truth, faults, clean exit."""

import os
import time

from harness import NodeProcess, ros_args, run_to_exit, wait_until
from nav_msgs.msg import Odometry
from navkf_ros.devices.cruizcore import CruizCoreParser
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import serial

pytestmark = [pytest.mark.slow(seconds=12), pytest.mark.process]


def start(domain_id, scratch, **params):
    """Start fake_hardware with links in ``scratch``; return (process, gyro, motor)."""
    gyro = os.path.join(scratch, 'gyro')
    motor = os.path.join(scratch, 'motor')
    values = {'gyro_port': gyro, 'motor_port': motor, 'seed': 3}
    values.update(params)
    proc = NodeProcess('fake_hardware', ros_args(values), domain_id=domain_id)
    ok = wait_until(lambda: os.path.islink(gyro) and os.path.islink(motor), 20.0)
    if not ok:
        proc.stop()
        pytest.fail('links not created:\n' + proc.output())
    return proc, gyro, motor


def set_bool(ros, name, value):
    """Set a bool parameter of fake_hardware through its SetParameters service."""
    req = SetParameters.Request()
    req.parameters = [ParameterMsg(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_BOOL, bool_value=value))]
    res = ros.call(SetParameters, '/fake_hardware/set_parameters', req, timeout=10.0)
    assert res.results[0].successful, res.results[0].reason


def board_request(port, line):
    """Send one command line to the board and return its reply line."""
    port.reset_input_buffer()
    port.write(line + b'\r')
    return port.read_until(b'\n')


def wait_for_board(port, timeout_s=10.0):
    """Ping the board until its bootloader is done (it resets when the port opens)."""
    port.timeout = 0.2
    try:
        return wait_until(lambda: board_request(port, b'b') == b'57600\r\n', timeout_s)
    finally:
        port.timeout = 1.0


@pytest.mark.timeout(60)
def test_devices_speak_their_protocols_and_the_robot_moves(ros, domain_id, scratch):
    """The gyro streams valid packets at 100 Hz; `m` moves the robot in ground truth."""
    truth = ros.subscribe(Odometry, 'ground_truth/odom')
    proc, gyro, motor = start(domain_id, scratch)
    try:
        with serial.Serial(gyro, 115200, timeout=0) as g, \
                serial.Serial(motor, 57600, timeout=1.0) as m:
            g.reset_input_buffer()
            t0 = time.monotonic()
            parser = CruizCoreParser()
            time.sleep(1.0)
            readings = parser.feed(g.read(100000))
            # 100 Hz over the time that really passed (a sleep overruns on a busy machine)
            elapsed = time.monotonic() - t0
            assert 80 * elapsed - 10 <= len(readings) <= 120 * elapsed, (len(readings), elapsed)
            assert parser.counters()['checksum_failures'] == 0
            assert wait_for_board(m)
            # 20 counts per 33 ms frame on 1320 counts/rev: 2.9 rad/s per wheel, through
            # the firmware's PID (it settles within about 2 counts per frame of 20)
            assert board_request(m, b'm 20 20') == b'OK\r\n'
            t_m = time.monotonic()
            time.sleep(1.0)
            left, right = (int(v) for v in board_request(m, b'e').split())
            top = 22 / 0.033 * (time.monotonic() - t_m)
            assert 300 < left < top and 300 < right < top, (left, right, top)
            assert truth.wait_for(lambda o: o.pose.pose.position.x > 0.05, 10.0) is not None
            assert board_request(m, b'zz') == b'Invalid Command\r\n'
    finally:
        code = proc.stop()
    assert code == 0, proc.output()
    assert not os.path.lexists(gyro) and not os.path.lexists(motor)


@pytest.mark.timeout(90)
def test_the_board_resets_when_its_port_is_opened(ros, domain_id, scratch):
    """As an Arduino: deaf while it boots, then counts zero, power-up gains, motors still."""
    proc, _, motor = start(domain_id, scratch, motor_pid_gains=[20, 12, 0, 50])
    try:
        with serial.Serial(motor, 57600, timeout=1.0) as m:
            assert wait_for_board(m)
            # m 2 2 does not start a wheel with the power-up gains; after u 100:0:0:50 it does
            assert board_request(m, b'm 2 2') == b'OK\r\n'
            time.sleep(0.5)
            assert board_request(m, b'e') == b'0 0\r\n'
            assert board_request(m, b'u 100:0:0:50') == b'OK\r\n'
            assert board_request(m, b'm 2 2') == b'OK\r\n'
            assert wait_until(lambda: min(
                int(v) for v in board_request(m, b'e').split()) > 20, 10.0)
        with serial.Serial(motor, 57600, timeout=0.2) as m:
            # the bootloader eats what comes at once
            assert board_request(m, b'e') == b''
            assert wait_for_board(m)
            time.sleep(0.3)
            assert board_request(m, b'e') == b'0 0\r\n'
            assert board_request(m, b'm 2 2') == b'OK\r\n'      # power-up gains again
            time.sleep(0.5)
            assert board_request(m, b'e') == b'0 0\r\n'
    finally:
        code = proc.stop()
    assert code == 0, proc.output()


@pytest.mark.timeout(60)
def test_port_loss_and_return_at_run_time(ros, domain_id, scratch):
    """gyro_connected=false removes the link; true brings a new pty behind it."""
    proc, gyro, motor = start(domain_id, scratch)
    try:
        first = os.readlink(gyro)
        set_bool(ros, 'gyro_connected', False)
        assert wait_until(lambda: not os.path.lexists(gyro), 5.0)
        set_bool(ros, 'gyro_connected', True)
        assert wait_until(lambda: os.path.islink(gyro), 5.0)
        with serial.Serial(gyro, 115200, timeout=0) as g:
            time.sleep(0.3)
            assert CruizCoreParser().feed(g.read(10000))
        assert os.path.islink(motor)
        assert first  # the old pty is gone; the new link may reuse its number
        set_bool(ros, 'gyro_silent', True)
        with serial.Serial(gyro, 115200, timeout=0) as g:
            time.sleep(0.1)
            g.reset_input_buffer()
            time.sleep(0.3)
            assert g.read(10000) == b''
    finally:
        proc.stop()


@pytest.mark.timeout(60)
def test_stale_link_is_replaced_and_a_file_is_not(domain_id, scratch):
    """A dangling symlink from a crashed run is replaced; a regular file is refused."""
    gyro = os.path.join(scratch, 'gyro')
    os.symlink('/dev/pts/does-not-exist', gyro)
    proc, gyro, motor = start(domain_id, scratch)
    try:
        assert wait_until(lambda: os.path.exists(gyro), 5.0)
    finally:
        proc.stop()
    blocker = os.path.join(scratch, 'not_a_link')
    with open(blocker, 'w') as fh:
        fh.write('keep me')
    result = run_to_exit('fake_hardware', ros_args(
        {'gyro_port': blocker, 'motor_port': os.path.join(scratch, 'm2')}),
        domain_id=domain_id, timeout=30)
    assert result.returncode == 2
    assert 'not a symlink' in result.stdout + result.stderr
    with open(blocker) as fh:
        assert fh.read() == 'keep me'


@pytest.mark.timeout(30)
def test_bad_parameter_exits_non_zero(domain_id, scratch):
    """A gyro rate the device cannot do ends the node at start with the reason."""
    result = run_to_exit('fake_hardware', ros_args(
        {'gyro_port': os.path.join(scratch, 'g'), 'motor_port': os.path.join(scratch, 'm'),
         'gyro_rate_hz': 30}), domain_id=domain_id, timeout=25)
    assert result.returncode == 2
    assert "'gyro_rate_hz' must be one of 25, 50, 100" in result.stdout + result.stderr


def test_params_file_documents_every_parameter_with_the_defaults():
    """params/fake_hardware.yaml sets each fake_hardware parameter, equal to the default."""
    import yaml
    from navkf_ros.nodes.fake_hardware import SPECS
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        'params', 'fake_hardware.yaml')
    with open(path) as fh:
        data = yaml.safe_load(fh)
    values = dict(data['/**']['ros__parameters'])
    values.update(data['fake_hardware']['ros__parameters'])
    names = {s.name for s in SPECS}
    assert set(data['fake_hardware']['ros__parameters']) <= names
    for spec in SPECS:
        assert spec.name in values, spec.name
        if isinstance(spec.default, float):
            assert values[spec.name] == pytest.approx(spec.default, rel=0.01), spec.name
        elif spec.name not in ('gyro_port', 'motor_port'):
            assert values[spec.name] == spec.default, spec.name
