"""motor_bridge as a process, on a real pseudo-terminal with the board emulator, real DDS."""

import math
import os
import select
import signal
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from harness import (
    NodeProcess, ros_args, RosTestContext, run_to_exit, unique_domain_id, wait_until)
from navkf_ros.core.params_file import write_with_overrides
from navkf_ros.sim.faults import ByteCorrupter
from navkf_ros.sim.motor_board_emulator import MotorBoardEmulator
from navkf_ros.sim.pty_device import PtyDevice
from navkf_ros.sim.simulator import (
    MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator)
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = [pytest.mark.slow(seconds=59), pytest.mark.process]

# deliberately not the defaults, so that a bridge ignoring its parameters is caught
TPR = 2000
PID_HZ = 25.0
RADIUS = 0.04
SEPARATION = 0.2
PARAMS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'params')


class BoardOnPty:
    """The emulated board on the master side of a pty, pumped by a thread in real time."""

    def __init__(self, link_path, reply_latency_s=0.001):
        self.plant = RobotSimulator(RobotGeometry(RADIUS, SEPARATION, TPR), MotorModel(),
                                    OdometryErrorModel.ideal(), seed=0)
        self.board = MotorBoardEmulator(self.plant, TPR, PID_HZ, baud=57600,
                                        reply_latency_s=reply_latency_s, boot_s=0.0)
        self.pty = PtyDevice(link_path)
        #: line noise on the board's replies (rate 0 until a test sets it)
        self.corrupter = ByteCorrupter(0.0, seed=7)
        self.lock = threading.Lock()
        self._running = True
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        last = time.monotonic()
        while self._running:
            try:
                if self.pty.is_open:
                    select.select([self.pty.fileno()], [], [], 0.001)
                else:
                    time.sleep(0.001)
            except (OSError, ValueError):
                time.sleep(0.001)
            now = time.monotonic()
            with self.lock:
                self.plant.advance(now - last)
                data = self.pty.read() if self.pty.is_open else b''
                if data:
                    self.board.feed(data, now)
                out = self.corrupter.apply(self.board.tick(now))
                if out and self.pty.is_open:
                    self.pty.write(out)
            last = now

    def u_lines(self):
        """Every u the board received, in order."""
        with self.lock:
            return [line for _, line in self.board.history if line.startswith('u ')]

    def motor_commands(self):
        """Every valid m the board received, as (t, left, right)."""
        with self.lock:
            return self.board.motor_commands

    def last_m(self):
        """Return the latest (left, right) m arguments, or None."""
        cmds = self.motor_commands()
        return cmds[-1][1:] if cmds else None

    def close(self):
        """Stop the pump and remove the pty."""
        self._running = False
        self._thread.join(timeout=2.0)
        self.pty.close()


def m_args(wheel_rad_s):
    """Return the m argument the spec prescribes for a wheel speed."""
    x = wheel_rad_s / (2 * math.pi) * TPR / PID_HZ
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def bridge_params(port, **extra):
    """Parameters matching the emulated board, fast start for tests."""
    params = {'port': port, 'ticks_per_rev': TPR, 'pid_rate': PID_HZ, 'poll_rate': 25.0,
              'startup_delay': 0.2, 'reply_timeout': 0.05, 'command_timeout': 0.5,
              'max_wheel_speed': 12.0, 'max_wheel_accel': 1000.0,
              'wheel_radius': RADIUS, 'wheel_separation': SEPARATION,
              'left_wheel_joint': 'wheel_l', 'right_wheel_joint': 'wheel_r'}
    params.update(extra)
    return params


def close_rig(rig):
    """Stop a rig's bridge, probe and board (each attribute may be None), whatever fails."""
    try:
        if rig.node is not None:
            rig.node.stop()
    finally:
        try:
            if rig.ros is not None:
                rig.ros.close()
        finally:
            rig.dev.close()


class Rig:
    """A board on a pty, the bridge process, and a probe context with topics."""

    def __init__(self, tmp_dir, params_file=None, **params):
        self.domain = unique_domain_id()
        self.port = f'{tmp_dir}/motor'
        self.dev = BoardOnPty(self.port)
        self.ros = None
        self.node = None
        try:
            self.ros = RosTestContext(self.domain)
            self.states = self.ros.subscribe(JointState, 'joint_states')
            self.diags = self.ros.subscribe(DiagnosticArray, '/diagnostics')
            self.wheels = self.ros.publisher(Float64MultiArray, 'wheel_commands')
            stamped = params.get('cmd_vel_stamped', False)
            self.twist = self.ros.publisher(TwistStamped if stamped else Twist, 'cmd_vel')
            if params_file:
                # the file's values, except what must match the emulated board
                # (a node's own section in a file beats -p, so merge into a copy)
                params = dict({'port': self.port, 'ticks_per_rev': TPR, 'pid_rate': PID_HZ},
                              **params)
                merged = write_with_overrides(params_file, f'{tmp_dir}/params.yaml', {
                    'motor_bridge': params,
                    '/**': {'wheel_radius': RADIUS, 'wheel_separation': SEPARATION}})
                args = ros_args(params_file=merged)
            else:
                args = ros_args(bridge_params(self.port, **params))
            self.node = NodeProcess('motor_bridge', args, domain_id=self.domain)
            assert self.states.wait_for_count(3, 20.0), self.log()
            assert self.ros.wait_for_subscribers(self.wheels, 1, 10.0), self.log()
        except BaseException:
            self.close()
            raise

    def log(self):
        """Return the bridge's output, for assertion messages."""
        return self.node.output() if self.node else ''

    def drive(self, left, right, duration_s, period_s=0.05):
        """Publish wheel commands for a while, as a controller does; return the last time."""
        msg = Float64MultiArray(data=[float(left), float(right)])
        end = time.monotonic() + duration_s
        while True:
            sent = time.monotonic()
            self.wheels.publish(msg)
            time.sleep(period_s)
            if time.monotonic() >= end:
                return sent

    def diag_value(self, key):
        """Return the latest value of a diagnostic key of the bridge (None before any)."""
        for msg in reversed(self.diags.messages):
            for status in msg.status:
                if status.name.startswith('motor_bridge'):
                    for kv in status.values:
                        if kv.key == key:
                            return kv.value
        return None

    def close(self):
        """Stop everything, whatever state it is in."""
        close_rig(self)


@pytest.fixture(scope='module')
def rig(tmp_path_factory):
    """One bridge shared by the behaviour tests (each starts from stopped wheels)."""
    r = Rig(str(tmp_path_factory.mktemp('motor')))
    try:
        yield r
    finally:
        r.close()


def stopped(rig):
    """Wait until the bridge commands zero (after the command timeout) and the wheels rest."""
    return wait_until(lambda: rig.dev.last_m() == (0, 0), 3.0) and wait_until(
        lambda: max(abs(w) for w in rig.dev.plant.wheel_speeds_rad_s) < 1e-3, 3.0)


def _stamps(msgs):
    return [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs]


def reading_at_rest(rig):
    """
    Wait for the wheels to rest, then for a reading of them at rest; return it.

    By the stamp (the reply's arrival at the bridge): the newest message here may be
    an older reading still in delivery on a busy machine.
    """
    assert stopped(rig)
    t_rest = time.time() + 0.1   # replies asked for a little later than the stop
    found = {}

    def two_equal_readings():
        # The wheels coast a little after the stop (longer when the board emulator's
        # process waits for a CPU): at rest means two readings with the same counts.
        late = [m for m in list(rig.states.messages)
                if m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec > t_rest]
        for a, b in zip(late, late[1:]):
            if list(a.position) == list(b.position):
                found['reading'] = b
                return True
        return False
    assert wait_until(two_equal_readings, 5.0), rig.log()
    return found['reading']


@pytest.mark.timeout(60)
def test_wheel_command_gives_spec_m_arguments(rig):
    """[left, right] rad/s -> m round(w / 2pi * ticks_per_rev / pid_rate), every step."""
    assert stopped(rig)
    n0 = len(rig.dev.motor_commands())
    rig.drive(3.0, -1.5, 0.6)
    expected = (m_args(3.0), m_args(-1.5))
    assert expected == (38, -19)
    cmds = rig.dev.motor_commands()[n0:]
    assert rig.dev.last_m() == expected, rig.log()
    # m goes out at every control step (25 Hz) while commands flow
    moving = [c for c in cmds if c[1:] == expected]
    assert len(moving) >= 8
    # far more often than the firmware's 2 s auto-stop
    gaps = [b[0] - a[0] for a, b in zip(moving, moving[1:])]
    assert max(gaps) < 0.5


@pytest.mark.timeout(60)
def test_joint_states_match_the_board(rig):
    """Positions are the board's counts in rad, velocities the wheels' speeds."""
    assert stopped(rig)
    rig.states.clear()
    rig.drive(4.0, 2.0, 1.2)
    msgs = rig.states.messages
    assert len(msgs) >= 15
    assert all(list(m.name) == ['wheel_l', 'wheel_r'] for m in msgs)
    quantised = (m_args(4.0) * PID_HZ * 2 * math.pi / TPR,
                 m_args(2.0) * PID_HZ * 2 * math.pi / TPR)
    late = msgs[len(msgs) // 2:]
    for i in (0, 1):
        speeds = sorted(m.velocity[i] for m in late)
        assert speeds[len(speeds) // 2] == pytest.approx(quantised[i], rel=0.05)
    # at rest, the last position is exactly the board's count
    last = reading_at_rest(rig)
    with rig.dev.lock:
        counts = rig.dev.board.encoder_counts
    for i in (0, 1):
        assert last.position[i] == pytest.approx(counts[i] * 2 * math.pi / TPR, abs=1e-9)
        assert last.velocity[i] == pytest.approx(0.0, abs=1e-9)
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs]
    assert stamps == sorted(stamps) and stamps[-1] > stamps[0]


@pytest.mark.timeout(60)
def test_cmd_vel_gives_wheel_speeds(rig):
    """Twist -> inverse kinematics with wheel_radius and wheel_separation."""
    assert stopped(rig)
    msg = Twist()
    msg.linear.x = 0.1
    msg.angular.z = 0.5
    end = time.monotonic() + 0.6
    while time.monotonic() < end:
        rig.twist.publish(msg)
        time.sleep(0.05)
    left = (0.1 - 0.5 * SEPARATION / 2) / RADIUS
    right = (0.1 + 0.5 * SEPARATION / 2) / RADIUS
    assert rig.dev.last_m() == (m_args(left), m_args(right)), rig.log()


@pytest.mark.timeout(60)
def test_command_timeout_stops_the_wheels(rig):
    """No command for command_timeout -> m 0 0, while m keeps flowing (no auto-stop)."""
    assert stopped(rig)
    t_last_cmd = rig.drive(3.0, 3.0, 0.4)
    assert rig.dev.last_m() == (m_args(3.0),) * 2
    assert wait_until(lambda: rig.dev.last_m() == (0, 0), 2.0)
    stop_t = next(t for t, left, right in rig.dev.motor_commands()
                  if t > t_last_cmd and (left, right) == (0, 0))
    # not before command_timeout (0.5 s), and long before the board's own auto-stop
    assert 0.5 <= stop_t - t_last_cmd < 1.5
    with rig.dev.lock:
        assert rig.dev.board.auto_stops == 0
    assert stopped(rig)


@pytest.mark.timeout(60)
def test_nan_and_wrong_size_commands_stop(rig):
    """A NaN or wrongly sized command stops the wheels at once and is counted."""
    assert stopped(rig)
    for bad in ([math.nan, 1.0], [1.0, 2.0, 3.0], [math.inf, 0.0]):
        rig.drive(3.0, 3.0, 0.3)
        assert rig.dev.last_m() == (m_args(3.0),) * 2
        t_bad = time.monotonic()
        rig.wheels.publish(Float64MultiArray(data=bad))
        assert wait_until(lambda: rig.dev.last_m() == (0, 0), 1.0), bad
        stop_t = next(t for t, left, right in rig.dev.motor_commands()
                      if t > t_bad and (left, right) == (0, 0))
        # at once, well before the 0.5 s command timeout would have stopped it
        assert stop_t - t_bad < 0.3, bad
        time.sleep(0.2)
        assert all(c[1:] == (0, 0) for c in rig.dev.motor_commands() if c[0] >= stop_t)
        assert stopped(rig)
    assert wait_until(lambda: rig.diag_value('rejected_commands') == '3', 3.0)
    assert 'rejected wheel command' in rig.log()


@pytest.mark.timeout(60)
def test_garbage_reply_counted_and_survived(rig):
    """A garbage reply is counted in diagnostics; joint states keep coming."""
    with rig.dev.lock:
        rig.dev.board.inject_garbage(1)
    assert wait_until(lambda: rig.diag_value('malformed_replies') not in (None, '0'), 4.0)
    n = len(rig.states)
    assert rig.states.wait_for_count(n + 10, 3.0)
    assert rig.node.poll() is None


@pytest.mark.timeout(60)
def test_corrupted_reply_bytes_do_not_lose_the_board(rig):
    """2 % of the reply bytes damaged: counted and retried, no reconnect, exact angles."""
    assert stopped(rig)
    assert wait_until(lambda: rig.diag_value('reconnects') is not None, 3.0)
    reconnects = rig.diag_value('reconnects')
    with rig.dev.lock:
        rig.dev.corrupter.rate = 0.02
    try:
        rig.drive(4.0, -3.0, 5.0)
        assert stopped(rig)
    finally:
        with rig.dev.lock:
            rig.dev.corrupter.rate = 0.0
    n = len(rig.states)
    assert rig.states.wait_for_count(n + 5, 3.0)
    last = reading_at_rest(rig)
    with rig.dev.lock:
        counts = rig.dev.board.encoder_counts
        damaged = rig.dev.corrupter.corrupted
    assert damaged > 15                 # about 40 expected: 2 % of ~2000 reply bytes
    # nothing the board turned was lost or invented on the way
    for i in (0, 1):
        assert last.position[i] == pytest.approx(counts[i] * 2 * math.pi / TPR, abs=1e-9)
    assert wait_until(lambda: int(rig.diag_value('retries')) > 10, 3.0)
    assert int(rig.diag_value('malformed_replies')) > 10
    assert rig.diag_value('reconnects') == reconnects
    assert rig.diag_value('silent_board') == '0'
    assert rig.node.poll() is None


@pytest.mark.timeout(60)
def test_diagnostics_report(rig):
    """Round-trip time, counters and commanded vs measured speed are on /diagnostics."""
    assert wait_until(lambda: rig.diag_value('round_trip_mean_ms') is not None, 3.0)
    for key in ('timeouts', 'errors', 'reconnects', 'commanded_left_rad_s',
                'measured_left_rad_s', 'requests', 'replies'):
        assert rig.diag_value(key) is not None, key
    assert 0.0 < float(rig.diag_value('round_trip_mean_ms')) < 100.0


@pytest.mark.timeout(60)
@pytest.mark.parametrize('sig, params_file', [(signal.SIGTERM, 'robot.yaml'),
                                              (signal.SIGINT, 'fake_hardware.yaml')])
def test_shutdown_sends_stop(tmp_path, sig, params_file):
    """SIGTERM and SIGINT both end the node after it wrote m 0 0 (params files load)."""
    rig = Rig(str(tmp_path), params_file=os.path.join(PARAMS_DIR, params_file))
    try:
        rig.drive(3.0, 3.0, 0.3)
        assert rig.dev.last_m() == (m_args(3.0),) * 2
        t_sig = time.monotonic()
        rig.node.send_signal(sig)
        assert rig.node.wait(10.0) == 0, rig.log()
        assert wait_until(lambda: rig.dev.last_m() == (0, 0), 1.0), rig.log()
        assert rig.dev.motor_commands()[-1][0] > t_sig
        assert 'stopping the motors' in rig.log()
    finally:
        rig.close()


def drive_through_silence(rig, left, right, before_s, silence_s, after_s, period_s=0.05):
    """
    Publish wheel commands throughout while the board answers nothing for silence_s.

    Returns the (start, end) of the silence on the monotonic clock.
    """
    msg = Float64MultiArray(data=[float(left), float(right)])
    marks = {}
    t0 = time.monotonic()
    while True:
        now = time.monotonic()
        if 'on' not in marks and now - t0 >= before_s:
            with rig.dev.lock:
                rig.dev.board.no_reply = True
            marks['on'] = time.monotonic()
        if 'on' in marks and 'off' not in marks and now - marks['on'] >= silence_s:
            with rig.dev.lock:
                rig.dev.board.no_reply = False
            marks['off'] = time.monotonic()
        if 'off' in marks and now - marks['off'] >= after_s:
            return marks['on'], marks['off']
        rig.wheels.publish(msg)
        time.sleep(period_s)


def arrivals(collector):
    """Return (arrival time, message) pairs of a collector, oldest first."""
    times = collector.arrival_times
    return list(zip(times, collector.messages[:len(times)]))


def bridge_statuses(rig, since_s):
    """Bridge DiagnosticStatus entries received after since_s (monotonic), oldest first."""
    out = []
    for t, msg in arrivals(rig.diags):
        if t >= since_s:
            out += [st for st in msg.status if st.name.startswith('motor_bridge')]
    return out


@pytest.fixture(scope='module')
def silence_rig(tmp_path_factory):
    """Run a bridge that stops a board silent for 0.3 s and keeps pinging it for 3 s."""
    r = Rig(str(tmp_path_factory.mktemp('silence')), silence_tolerance=0.3,
            silent_timeout=3.0)
    try:
        yield r
    finally:
        r.close()


@pytest.mark.timeout(60)
def test_short_silence_is_ridden_out_without_a_stop(silence_rig):
    """A board silent for less than silence_tolerance: the wheels keep their commands."""
    rig = silence_rig
    assert stopped(rig)
    assert wait_until(lambda: rig.diag_value('reconnects') is not None, 3.0)
    keys = ('reconnects', 'silences_ridden_out', 'silent_board')
    counters = {k: rig.diag_value(k) for k in keys}
    on, off = drive_through_silence(rig, 3.0, 3.0, 0.5, 0.15, 0.5)
    back = [m for t, m in arrivals(rig.states) if off < t < off + 0.5]
    moving = (m_args(3.0),) * 2
    # the board got the moving command and never a stop while it was silent
    during = [c[1:] for c in rig.dev.motor_commands() if on <= c[0] <= off + 0.05]
    assert during and all(c == moving for c in during), rig.log()
    assert rig.dev.last_m() == moving
    assert back, rig.log()                    # joint states came back at once
    assert stopped(rig)
    time.sleep(0.3)
    for key, value in counters.items():
        assert rig.diag_value(key) == value, (key, rig.log())
    at_rest = reading_at_rest(rig).position
    with rig.dev.lock:
        counts = rig.dev.board.encoder_counts
    for i in (0, 1):
        assert at_rest[i] == pytest.approx(counts[i] * 2 * math.pi / TPR, abs=1e-9)
    assert 'not answering' not in rig.log()


@pytest.mark.timeout(60)
def test_longer_silence_stops_pings_and_resumes_on_the_open_port(silence_rig):
    """Silent past the tolerance: m 0 0, ERROR in diagnostics; back without a reconnect."""
    rig = silence_rig
    assert stopped(rig)
    assert wait_until(lambda: rig.diag_value('reconnects') is not None, 3.0)
    reconnects = rig.diag_value('reconnects')
    ridden_out = int(rig.diag_value('silences_ridden_out'))
    on, off = drive_through_silence(rig, 3.0, 3.0, 0.5, 1.6, 1.0)
    commands = rig.dev.motor_commands()
    # stopped during the silence, within the tolerance plus a reply timeout or two
    stop_t = next(t for t, left, right in commands if t > on and (left, right) == (0, 0))
    assert 0.3 <= stop_t - on < 0.6, rig.log()
    # ... and driving again with the commands after the board answered
    assert any(t > off and (left, right) == (m_args(3.0),) * 2
               for t, left, right in commands), rig.log()
    levels = [(st.level, st.message, {kv.key: kv.value for kv in st.values}.get('state'))
              for st in bridge_statuses(rig, on + 0.5)]
    assert any(level == DiagnosticStatus.ERROR and 'not answering' in message
               and state == 'silent' for level, message, state in levels), levels
    assert stopped(rig)
    assert wait_until(lambda: rig.diag_value('silences_ridden_out') == str(ridden_out + 1),
                      3.0), rig.log()
    assert rig.diag_value('reconnects') == reconnects      # the port was not reopened
    assert rig.diag_value('state') == 'ready'
    time.sleep(0.3)
    at_rest = reading_at_rest(rig).position
    with rig.dev.lock:
        counts = rig.dev.board.encoder_counts
    for i in (0, 1):
        assert at_rest[i] == pytest.approx(counts[i] * 2 * math.pi / TPR, abs=1e-9)
    assert 'answers again after' in rig.log()
    assert rig.node.poll() is None


@pytest.mark.timeout(60)
def test_port_loss_and_silent_board_are_survived(tmp_path):
    """The port vanishing, then the board going silent: stop publishing, resume after."""
    rig = Rig(str(tmp_path), cmd_vel_stamped=True, silence_tolerance=0.2, silent_timeout=0.3,
              pid_gains=[30, 12, 0, 50])
    try:
        # TwistStamped on cmd_vel when cmd_vel_stamped
        msg = TwistStamped()
        msg.twist.linear.x = 0.1
        for _ in range(6):
            rig.twist.publish(msg)
            time.sleep(0.05)
        assert rig.dev.last_m() == (m_args(0.1 / RADIUS),) * 2, rig.log()
        before = reading_at_rest(rig).position

        # By the bridge's stamps (its read times), not the arrivals here: on a busy machine
        # states read before the port went can still arrive after.
        with rig.dev.lock:
            rig.dev.pty.vanish()
            t_gone = time.time()
        time.sleep(1.0)
        late = [t - t_gone for t in _stamps(rig.states.messages) if t > t_gone + 0.3]
        assert len(late) <= 1, late              # no stale states while the port is gone
        assert wait_until(lambda: rig.diag_value('state') == 'disconnected', 3.0)
        with rig.dev.lock:
            # the Arduino resets when it is plugged in again: counts start from zero
            rig.dev.board.power_cycle(time.monotonic())
            rig.dev.pty.reappear()
        n = len(rig.states)
        assert rig.states.wait_for_count(n + 5, 8.0), rig.log()
        assert wait_until(lambda: rig.diag_value('reconnects') == '1', 3.0)
        after = rig.states.last().position
        # angles continue where they were, not from the reset board's zero
        assert list(after) == pytest.approx(list(before), abs=1e-9)
        assert 'the board reset its encoder counts' in rig.log()
        # the reset board forgot u: the bridge sent it again, and the board took it
        assert len(rig.dev.u_lines()) == 2
        with rig.dev.lock:
            assert rig.dev.board.pid_gains == (30, 12, 0, 50)

        rig.drive(3.0, 3.0, 0.4)
        rest = reading_at_rest(rig).position
        with rig.dev.lock:
            rest_counts = rig.dev.board.encoder_counts
        with rig.dev.lock:
            rig.dev.board.no_reply = True
            t_quiet = time.time()
        time.sleep(1.0)
        late = [t - t_quiet for t in _stamps(rig.states.messages) if t > t_quiet + 0.5]
        assert not late, late
        # the wheels turn while nobody listens (pushed; the board does not reset)
        with rig.dev.lock:
            rig.dev.plant.set_wheel_targets(3.0, 2.0)
        time.sleep(0.4)
        with rig.dev.lock:
            rig.dev.plant.set_wheel_targets(0.0, 0.0)
        assert wait_until(
            lambda: max(abs(w) for w in rig.dev.plant.wheel_speeds_rad_s) < 1e-3, 3.0)
        with rig.dev.lock:
            pushed = [a - b for a, b in zip(rig.dev.board.encoder_counts, rest_counts)]
            rig.dev.board.no_reply = False
        assert min(pushed) > 100
        assert rig.states.wait_for_count(n + 5, 8.0), rig.log()
        assert wait_until(lambda: rig.diag_value('reconnects') == '2', 3.0)
        # the turning during the break is in the angles, to a count at each end: "at rest"
        # is below 1e-3 rad/s and the motor model's speed decays exponentially, so a
        # wheel can still cross a count between a reading of the bridge and the board's
        # counts read here (one count more, once in a fresh run); a lost break would be
        # more than 100 counts off
        after = rig.states.last().position
        count = 2 * math.pi / TPR
        for i in (0, 1):
            assert after[i] - rest[i] == pytest.approx(pushed[i] * count,
                                                       abs=2 * count + 1e-9)
        assert rig.node.poll() is None
        assert 'board stopped answering' in rig.log()
        assert 'encoder counts went on across' in rig.log()
        # after a silence the board may have reset: u once more
        assert rig.dev.u_lines() == ['u 30:12:0:50'] * 3
    finally:
        rig.close()


@pytest.mark.timeout(60)
def test_gains_at_connect_and_a_wheel_that_does_not_move(tmp_path):
    """pid_gains go out with u before any motion; gains that cannot drive it: WARN."""
    rig = Rig(str(tmp_path), pid_gains=[0, 0, 0, 50], stall_window=0.5)
    try:
        assert rig.dev.u_lines() == ['u 0:0:0:50']
        with rig.dev.lock:
            history = [line for _, line in rig.dev.board.history]
        assert all(line == 'm 0 0' for line in history[:history.index('u 0:0:0:50')]
                   if line.startswith('m '))
        assert wait_until(lambda: rig.diag_value('pid_gains_acknowledged') == 'True', 5.0)
        stalled = []

        def warned():
            rig.drive(3.0, 3.0, 0.2)
            for msg in reversed(rig.diags.messages):
                for status in msg.status:
                    if status.name.startswith('motor_bridge') and \
                            status.level == DiagnosticStatus.WARN and \
                            'wheel not moving' in status.message:
                        stalled.append(status.message)
                        return True
            return False

        assert wait_until(warned, 15.0), rig.log()
        expected = f'left wheel commanded {m_args(3.0)} counts/frame moved 0 counts'
        assert expected in stalled[0]
        assert 'wheel not moving' in rig.log()
        with rig.dev.lock:
            rig.dev.board.drive.set_gains((20, 12, 0, 50))   # the board can drive it now
        assert wait_until(lambda: rig.drive(3.0, 3.0, 0.2) and
                          rig.diag_value('stalled_wheels') == 'none', 15.0), rig.log()
    finally:
        rig.close()


@pytest.mark.timeout(30)
@pytest.mark.parametrize('param, value', [
    ('ticks_per_rev', 0), ('poll_rate', -5.0), ('port', ''), ('max_wheel_speed', 1e9),
    ('wheel_speed_limit', 10.0), ('pid_gains', [20, 12, 0]), ('pid_gains', [20, 12, 0, 0]),
    ('board_min_counts', -1), ('stall_window', 0.0)])
def test_bad_parameter_exits_with_message(param, value):
    """A bad parameter ends the node at start with its name and a non-zero exit."""
    proc = run_to_exit('motor_bridge', ros_args({param: value}), domain_id=unique_domain_id(),
                       timeout=20.0)
    assert proc.returncode == 2
    assert param in proc.stdout + proc.stderr
