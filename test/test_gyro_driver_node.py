"""
gyro_driver over a real pseudo-terminal and real DDS, the emulator on the device side.

The emulator runs in a thread of the test process (stepped every ~2 ms on the monotonic
clock), writes the master end of a pty and reads what the driver sends; the driver runs
as its own process and opens the slave end through a symlink, as it would a ttyUSB.
"""

import math
import re
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from harness import NodeProcess, ros_args, run_to_exit, wait_until
from navkf_ros.devices.cruizcore import build_config
from navkf_ros.sim.cruizcore_emulator import CruizCoreEmulator
from navkf_ros.sim.gyro_model import GyroErrorModel
from navkf_ros.sim.pty_device import PtyDevice
import pytest
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

pytestmark = [pytest.mark.slow(seconds=37), pytest.mark.process]

DEG = math.pi / 180.0


class EmulatedGyro:
    """A CruizCore emulator serving a pty in a background thread, and the driver on it."""

    def __init__(self, link_path, emulator):
        self.link_path = link_path
        self.node = None
        self.device = PtyDevice(link_path)
        self.emulator = emulator
        self.rate_rad_s = 0.0  # true yaw rate (REP 103), may be changed at any time
        self.lock = threading.Lock()
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def now(self):
        """Return the emulator's time [s]."""
        return time.monotonic() - self._t0

    def _loop(self):
        while not self._stop.is_set():
            with self.lock:
                t = self.now()
                if self.device.is_open:
                    host = self.device.read()
                    if host:
                        self.emulator.feed(host, t)
                data = self.emulator.step(t, self.rate_rad_s)
                if self.device.is_open:
                    self.device.write(data)
            time.sleep(0.002)

    def start_driver(self, domain_id, **params):
        """Start gyro_driver on this device's port; return its process."""
        base = {'port': self.link_path}
        base.update(params)
        self.node = NodeProcess('gyro_driver', ros_args(base), domain_id=domain_id)
        return self.node

    def close(self):
        """Stop the driver (if started) and the thread, and remove the pty."""
        if self.node is not None:
            self.node.stop()
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.device.close()


@pytest.fixture
def gyro_link(scratch):
    """Return the symlink path the driver opens."""
    return f'{scratch}/gyro'


def _yaw(msg):
    return 2.0 * math.atan2(msg.orientation.z, msg.orientation.w)


def _stamp_s(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _gyro_status(collector):
    last = collector.last()
    if last is None:
        return None
    for status in last.status:
        if status.name.endswith(': gyro'):
            return status
    return None


def _has_level(array, level):
    return any(s.name.endswith(': gyro') and s.level == level for s in array.status)


def _values(status):
    return {kv.key: kv.value for kv in status.values}


@pytest.mark.timeout(60)
def test_values_units_sign_wrap_reset_and_start_commands(ros, gyro_link):
    """
    An ideal gyro: start-up commands, ~/reset, then a 90 deg/s counter-clockwise turn.

    Checks that configure_device and reset_on_start reached the device; that ~/reset
    reaches it and the yaw restarts from zero; both messages' values, units, sign and
    frame; and yaw continuity across the device's +/-180 deg wrap.
    """
    gyro = EmulatedGyro(gyro_link, CruizCoreEmulator(GyroErrorModel.ideal(), reset_pause_s=0.3))
    raw = ros.subscribe(Imu, 'imu/data_raw')
    data = ros.subscribe(Imu, 'imu/data')
    try:
        gyro.rate_rad_s = 30.0 * DEG
        node = gyro.start_driver(ros.domain_id, configure_device=True, reset_on_start=True,
                                 yaw_rate_variance=2.5e-7, yaw_variance=1e-3)
        assert data.wait_for_count(1, 20.0), node.output()
        with gyro.lock:
            bodies = [body for _, body in gyro.emulator.commands]
        assert bodies[:2] == ['MIA,I,B,115200,R,100,D,Y,N', 'MIB,RESET'], bodies

        # Turn a little, stand still, reset: the device sees it, the yaw restarts at 0.
        assert data.wait_for(lambda msg: abs(_yaw(msg)) > 5 * DEG, 10.0) is not None
        gyro.rate_rad_s = 0.0
        response = ros.call(Trigger, '/gyro_driver/reset', timeout=10.0)
        assert response.success, response.message
        assert wait_until(lambda: gyro.emulator.resets == 2, 5.0)
        assert data.wait_for(lambda msg: abs(_yaw(msg)) < 1e-9, 5.0) is not None
        data.clear()
        assert data.wait_for_count(20, 5.0)
        assert all(abs(_yaw(msg)) < 1e-9 for msg in data.messages)

        # 3 s at 90 deg/s from zero: the device angle wraps at 180 deg; the yaw must not.
        gyro.rate_rad_s = 90.0 * DEG
        data.clear()
        raw.clear()
        assert data.wait_for_count(300, 10.0)
        msgs = data.messages[:300]  # 3 s: less than a full turn, so 2*atan2 stays unique
        yaws = [_yaw(m) for m in msgs]
        steps = [b - a for a, b in zip(yaws, yaws[1:])]
        assert yaws[0] < 20 * DEG and yaws[-1] > 190 * DEG, (yaws[0], yaws[-1])
        assert all(0.0 <= s < 2.0 * DEG for s in steps), max(steps, key=abs)
        assert sum(1 for s in steps if s > 0.0) > 250
        stamps = [_stamp_s(m) for m in msgs]
        assert all(b > a for a, b in zip(stamps, stamps[1:]))
        now_s = ros.node.get_clock().now().nanoseconds * 1e-9
        # stamped with the system time of the read (not the device's time); the bound
        # allows for delivery to this process up to seconds late on a busy machine
        assert abs(stamps[-1] - now_s) < 5.0

        m = msgs[-1]
        assert m.header.frame_id == 'imu_link'
        assert m.angular_velocity.z == pytest.approx(math.pi / 2, abs=1e-12)  # rad/s, CCW +
        assert m.orientation_covariance[8] == pytest.approx(1e-3)
        assert m.orientation_covariance[0] > 0.0
        assert m.linear_acceleration_covariance[0] == -1.0
        assert m.angular_velocity_covariance[8] == pytest.approx(2.5e-7)
        assert m.orientation.x == 0.0 and m.orientation.y == 0.0

        r = raw.last()
        assert r.header.frame_id == 'imu_link'
        assert r.angular_velocity.z == pytest.approx(math.pi / 2, abs=1e-12)
        assert r.orientation_covariance[0] == -1.0
        assert r.linear_acceleration_covariance[0] == -1.0
        assert r.angular_velocity_covariance[8] == pytest.approx(2.5e-7)
    finally:
        gyro.close()


def _driver_publishing(ros, gyro_link, emulator):
    """Serve ``emulator``, start the driver with its defaults, wait for its first imu/data."""
    gyro = EmulatedGyro(gyro_link, emulator)
    try:
        data = ros.subscribe(Imu, 'imu/data')
        diag = ros.subscribe(DiagnosticArray, '/diagnostics')
        node = gyro.start_driver(ros.domain_id)
        assert data.wait_for_count(1, 20.0), node.output()
    except BaseException:
        gyro.close()
        raise
    return gyro, data, diag, node


@pytest.mark.timeout(90)
def test_int16_wrapping_device_gives_no_64_deg_jump(ros, gyro_link):
    """
    A unit whose angle wraps at the int16 limit (+/-327.68 deg), default parameters.

    Turning 1000 deg clockwise crosses the int16 wrap; the published yaw must follow the
    device's own integrated angle (no 720 - 655.36 = 64.64 deg jump) and the diagnostics
    must name the detected period.
    """
    emulator = CruizCoreEmulator(GyroErrorModel.ideal(), wrap_mode='int16')
    gyro, data, diag, node = _driver_publishing(ros, gyro_link, emulator)
    try:
        with gyro.lock:
            start = emulator.sensor.internal_angle_rad
            gyro.rate_rad_s = -200.0 * DEG
        assert wait_until(lambda: emulator.sensor.internal_angle_rad < start - 1000 * DEG,
                          30.0)
        with gyro.lock:
            gyro.rate_rad_s = 0.0
            truth = emulator.sensor.internal_angle_rad
            stopped_s = time.time()
        # A message read 0.5 s after the stop, by the driver's stamp: on a busy machine the
        # packets of the turn can reach this process late (0.9 s behind seen).
        after = data.wait_for(lambda m: _stamp_s(m) > stopped_s + 0.5, 20.0)
        assert after is not None, node.output()
        error = math.remainder(_yaw(after) - truth, 2.0 * math.pi)
        assert abs(error) < 0.5 * DEG, error / DEG
        status = diag.wait_for(
            lambda a: any(s.name.endswith(': gyro') and
                          _values(s).get('angle_wrap_period_deg', '').startswith('655.36')
                          for s in a.status), 10.0)
        assert status is not None, node.output()
        values = _values(_gyro_status(diag))
        assert int(values['angle_wraps']) >= 1
        assert int(values['unexplained_angle_jumps']) == 0
        assert 'wraps with a period of 655.36 deg' in node.output()
    finally:
        gyro.close()


@pytest.mark.timeout(90)
def test_an_angle_jump_the_rate_does_not_explain_is_a_warn_and_the_yaw_goes_on(
        ros, gyro_link):
    """
    The unit restarts its angle at zero by itself at about 150 deg (a brown-out, say).

    The -150 deg step agrees with no wrap and not with the rate: the yaw must not jump
    (it follows the rate over the step), and the diagnostics must WARN naming the jump.
    """
    emulator = CruizCoreEmulator(GyroErrorModel.ideal())
    gyro, data, diag, node = _driver_publishing(ros, gyro_link, emulator)
    try:
        gyro.rate_rad_s = 60.0 * DEG
        assert wait_until(lambda: emulator.sensor.internal_angle_rad > 150 * DEG, 20.0)
        data.clear()
        with gyro.lock:
            emulator.sensor.reset_angle()
        assert data.wait_for_count(100, 10.0)
        yaws = [_yaw(m) for m in data.messages]
        steps = [math.remainder(b - a, 2.0 * math.pi) for a, b in zip(yaws, yaws[1:])]
        assert max(abs(s) for s in steps) < 5 * DEG, max(steps, key=abs) / DEG
        status = diag.wait_for(
            lambda a: any(s.name.endswith(': gyro') and s.level == DiagnosticStatus.WARN and
                          'not explained by the rate' in s.message for s in a.status), 10.0)
        assert status is not None, node.output()
        assert int(_values(_gyro_status(diag))['unexplained_angle_jumps']) == 1
        assert 'not explained by the rate' in node.output()
    finally:
        gyro.close()


@pytest.mark.timeout(60)
def test_one_percent_corrupted_bytes(ros, gyro_link):
    """
    1 % of the bytes corrupted: every packet the corruption missed still gets through.

    With 1 % of bytes hit, 1 - 0.99**8 = 7.7 % of the packets carry a bad byte and
    cannot be recovered by any parser; the requirement is read as ">= 97 % of the
    packets the corruption did not touch" (it also implies >= 89 % of all packets).
    Failures must be counted in the diagnostics.
    """
    emulator = CruizCoreEmulator(GyroErrorModel(), corrupt_rate=0.01, seed=4)
    gyro = EmulatedGyro(gyro_link, emulator)
    raw = ros.subscribe(Imu, 'imu/data_raw')
    diag = ros.subscribe(DiagnosticArray, '/diagnostics')
    try:
        gyro.rate_rad_s = 20.0 * DEG
        # Also covers the poll-only read path (no wake thread).
        node = gyro.start_driver(ros.domain_id, wake_on_data=False, read_rate=200.0)
        assert raw.wait_for_count(20, 20.0), node.output()

        def mark():
            # A short silence (shorter than reopen_timeout) between the packets counted;
            # the messages are counted by the driver's stamps (its read times), not by
            # when they arrive here (late on a busy machine).
            with gyro.lock:
                emulator.silent = True
                counts = emulator.packets_sent, emulator.packets_hit, time.time()
            time.sleep(0.5)
            with gyro.lock:
                emulator.silent = False
            return counts

        sent0, hit0, t0 = mark()
        time.sleep(3.0)
        sent1, hit1, t1 = mark()
        # delivery keeps the order: once a message read after the second silence is here,
        # every message of the packets counted is
        assert raw.wait_for(lambda m: _stamp_s(m) > t1 + 0.5, 10.0) is not None
        received = sum(1 for m in raw.messages if t0 + 0.25 < _stamp_s(m) < t1 + 0.25)
        sent, intact = sent1 - sent0, (sent1 - sent0) - (hit1 - hit0)
        assert sent >= 250
        assert received >= 0.97 * intact, (sent, intact, received)
        assert received <= sent
        assert received >= 0.89 * sent
        status = diag.wait_for(
            lambda a: any(s.name.endswith(': gyro') and int(_values(s)['checksum_failures'])
                          > 0 for s in a.status), 5.0)
        assert status is not None
        values = _values(_gyro_status(diag))
        assert int(values['checksum_failures']) > 0
        assert int(values['bytes_skipped']) > 0
        assert int(values['resyncs']) > 0
        for msg in raw.messages:  # nothing corrupt was published
            assert msg.angular_velocity.z == pytest.approx(20.0 * DEG, abs=1.0 * DEG)
    finally:
        gyro.close()


@pytest.mark.timeout(60)
def test_port_vanishes_and_comes_back_then_device_goes_silent(ros, gyro_link):
    """
    Lose the port, get it back, then lose the data: the driver recovers each time.

    The pty disappears and a new one appears behind the same symlink; later the
    device stops sending for a while. Both times the driver logs the problem once,
    reports it in the diagnostics and resumes publishing within 2 s by itself.
    """
    gyro = EmulatedGyro(gyro_link, CruizCoreEmulator(GyroErrorModel.ideal()))
    raw = ros.subscribe(Imu, 'imu/data_raw')
    diag = ros.subscribe(DiagnosticArray, '/diagnostics')
    try:
        node = gyro.start_driver(ros.domain_id)
        assert raw.wait_for_count(10, 20.0), node.output()
        status = diag.wait_for(lambda a: _has_level(a, DiagnosticStatus.OK), 5.0)
        assert status is not None, node.output()

        # By the driver's stamps (its read times), not the delivery here: on a busy machine
        # messages read before the port went can still arrive after.
        with gyro.lock:
            gyro.device.vanish()
            t_gone = time.time()
        time.sleep(1.5)  # several retry periods without a port
        assert not [_stamp_s(m) - t_gone for m in raw.messages if _stamp_s(m) > t_gone + 0.1]
        diag.clear()
        assert diag.wait_for(lambda a: _has_level(a, DiagnosticStatus.ERROR), 3.0) is not None
        with gyro.lock:
            gyro.device.reappear()
        t_back = time.time()
        first = raw.wait_for(lambda m: _stamp_s(m) > t_gone + 0.1, 5.0)
        assert first is not None and _stamp_s(first) - t_back < 2.0
        assert wait_until(lambda: int(_values(_gyro_status(diag)).get('reconnects', 0)) >= 1,
                          5.0)

        # Silence: the port stays, the bytes stop.
        with gyro.lock:
            gyro.emulator.silent = True
            t_silent = time.time()
        time.sleep(0.1)
        diag.clear()
        assert diag.wait_for(lambda a: _has_level(a, DiagnosticStatus.ERROR), 3.0) is not None
        time.sleep(1.0)
        raw.clear()
        with gyro.lock:
            gyro.emulator.silent = False
        t_back = time.time()
        first = raw.wait_for(lambda m: _stamp_s(m) > t_silent + 0.5, 5.0)
        assert first is not None and _stamp_s(first) - t_back < 2.0

        # Half the expected rate (the device switched to 50 Hz): a WARN, still publishing.
        with gyro.lock:
            gyro.emulator.feed(build_config(rate_hz=50), gyro.now())
        assert gyro.emulator.rate_hz == 50
        diag.clear()
        status = diag.wait_for(lambda a: _has_level(a, DiagnosticStatus.WARN), 4.0)
        assert status is not None
        assert float(_values(_gyro_status(diag))['packet_rate_hz']) < 80.0

        out = node.output()
        warnings = [line for line in out.splitlines() if '[WARN]' in line]
        # One warning per episode (lost port, silence), not one per retry.
        assert len([w for w in warnings if 'retrying' in w]) == 2, out
        assert len(re.findall(r'receiving from .* again', out)) == 2, out
    finally:
        gyro.close()


@pytest.mark.timeout(60)
@pytest.mark.parametrize('params, fragment', [
    ({'port': ''}, "'port'"),
    ({'baud': 12345}, "'baud' must be one of"),
    ({'rate_hz': 30}, "'rate_hz' must be one of 25, 50, 100"),
    ({'angle_wrap_deg': 0.5}, "'angle_wrap_deg': must be 0 (automatic) or >= 1"),
])
def test_bad_parameter_exits_non_zero_with_the_message(domain_id, params, fragment):
    """A bad parameter ends the driver at start with exit code 2 and a clear message."""
    args = {'port': '/nonexistent/gyro'}
    args.update(params)
    proc = run_to_exit('gyro_driver', ros_args(args), domain_id=domain_id, timeout=30.0)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert fragment in proc.stderr
