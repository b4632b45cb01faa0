"""
The bridge's e-stop, mux and limits against the board emulator, on a simulated clock.

The real decisions (:class:`MotorBridgeLogic` with its :class:`CommandGate`) on the real
link and codec, the emulated ROSArduinoBridge firmware on the other end.
"""

import math

from navkf_ros.bench import cli
from navkf_ros.bench import estop as estop_bench
from navkf_ros.devices.bridge_results import Health
from navkf_ros.devices.command_gate import CommandGate
from navkf_ros.devices.command_mux import CommandMux, default_inputs
from navkf_ros.devices.emergency_stop import EmergencyStop
from navkf_ros.sim.simulator import MotorModel
import pytest
from test_motor_link import Bench, Bridge, K, reconnect

PERIOD_S = 1.0 / 30.0


class Driver:
    """Drive a bench's bridge as the node does: commands, control steps, ticks."""

    def __init__(self, heartbeat_s=0.0, start_latched=False, **settings):
        self.bench = Bench(latency_s=0.002)
        self.bridge = Bridge(self.bench, **settings)
        self.logic = self.bridge.logic
        s = self.logic.settings
        self.logic.gate = CommandGate(CommandMux(default_inputs(s.command_timeout)),
                                      EmergencyStop(heartbeat_s, start_latched, 0.0))
        self.logs = []
        self._next_s = 0.0
        self.bench.run(0.15)

    def run(self, duration_s, source=None, command=(0.0, 0.0)):
        """Run for a while; with ``source``, send ``command`` on it every control step."""
        bench, logic = self.bench, self.logic
        end = bench.t + duration_s
        while bench.t < end:
            if logic.link.ready and bench.t >= self._next_s:
                self._next_s = bench.t + PERIOD_S
                if source is not None:
                    self.logs.append(self.send(source, command))
                self.logs.append(logic.control_step(bench.t))
            bench.tick()
            assert bench.last_step.drop is None

    def send(self, source, command):
        """Send one command on an input ('cmd_vel'/'teleop' take (v, w))."""
        if source == 'wheel_commands':
            return self.logic.wheel_command(list(command), self.bench.t, source)
        return self.logic.twist_command(command[0], command[1], self.bench.t, source)

    def nonzero_m_after(self, t_s):
        """Return the m commands other than m 0 0 the board got after t_s."""
        return [c for c in self.bench.board.motor_commands if c[0] > t_s and c[1:] != (0, 0)]


@pytest.mark.timeout(60)
def test_a_stop_sends_m_0_0_at_once_and_no_source_moves_the_wheels():
    """Driving: the stop's m 0 0 goes out before the next control step; then nothing moves."""
    d = Driver()
    d.run(1.0, 'wheel_commands', (14.0, 14.0))
    assert d.bench.board.target_counts_per_frame[0] > 90
    t_stop = d.bench.t
    line = d.logic.emergency_stop(t_stop, '/button', from_topic=True)
    assert 'EMERGENCY STOP latched: topic by /button' in line.text
    for _ in range(10):               # 20 ms: well inside one control period
        d.bench.tick()
    assert d.bench.board.target_counts_per_frame == (0, 0)
    (first,) = [c for c in d.bench.board.motor_commands if c[0] > t_stop][:1]
    assert first[1:] == (0, 0) and first[0] - t_stop < 0.02
    # each source, tried in turn: every command refused, the wheels stay at rest
    for source, command in (('wheel_commands', (5.0, 5.0)), ('cmd_vel', (0.3, 0.0)),
                            ('teleop', (0.2, 1.0))):
        d.run(0.5, source, command)
        assert d.logs[-2] is not None and 'refused' in d.logs[-2].text
    d.run(0.5)
    assert d.nonzero_m_after(t_stop) == []
    assert max(map(abs, d.bench.board.plant.wheel_speeds_rad_s)) < 1e-9
    assert d.logic.gate.refused == {'teleop': 15, 'cmd_vel': 15, 'wheel_commands': 15}
    level, message, values = d.logic.diagnose(d.bench.t)
    assert level == Health.ERROR and message.startswith('EMERGENCY STOP: topic by /button')
    assert values['estop_by'] == '/button' and values['estop_latched_for_s'] > 1.9


@pytest.mark.timeout(60)
def test_the_latch_survives_a_reconnect_and_a_board_reset():
    """A latched stop holds across a dropped port and a power-cycled board."""
    d = Driver()
    d.run(0.5, 'cmd_vel', (0.3, 0.0))
    d.logic.emergency_stop(d.bench.t, 'service ~/estop')
    t_stop = d.bench.t
    reconnect(d.bench, d.bridge, 0.3, power_cycle=True)
    d.run(2.0, 'cmd_vel', (0.3, 0.0))       # the board boots for 1 s
    assert d.logic.link.ready and d.logic.gate.latched
    assert d.nonzero_m_after(t_stop) == []
    assert max(map(abs, d.bench.board.plant.wheel_speeds_rad_s)) < 1e-9


@pytest.mark.timeout(60)
def test_release_without_a_new_command_leaves_the_robot_still():
    """Commands before the stop are not replayed; the first new one drives."""
    d = Driver()
    d.run(0.3, 'wheel_commands', (6.0, 6.0))
    d.logic.emergency_stop(d.bench.t, 'x')
    d.run(0.1)
    released, text = d.logic.release(d.bench.t, 'service ~/release')
    assert released, text
    t_release = d.bench.t
    d.run(1.0)
    assert d.nonzero_m_after(t_release) == []
    d.run(0.3, 'wheel_commands', (6.0, 6.0))
    assert d.nonzero_m_after(t_release)


@pytest.mark.timeout(60)
def test_release_refused_while_the_topic_holds_and_a_later_stop_wins():
    """The topic still true: release refused; after its false, released; a stop wins again."""
    d = Driver()
    d.logic.emergency_stop(d.bench.t, '/remote', from_topic=True)
    released, text = d.logic.release(d.bench.t, 'r')
    assert not released and 'still true' in text
    d.logic.emergency_stop(d.bench.t, '/remote', stop=False, from_topic=True)
    assert d.logic.gate.latched
    assert d.logic.release(d.bench.t, 'r')[0]
    d.logic.emergency_stop(d.bench.t, '/remote', from_topic=True)
    d.run(0.3, 'teleop', (0.3, 0.0))
    assert d.logic.gate.latched and d.nonzero_m_after(0.0) == []


@pytest.mark.timeout(60)
def test_dead_man_stops_a_driving_robot_within_its_timeout():
    """No estop false for heartbeat_timeout: the stop latches at the next control step."""
    d = Driver(heartbeat_s=0.3)
    t = d.bench.t
    while d.bench.t < t + 1.0:                      # heartbeat at 10 Hz while driving
        d.logic.emergency_stop(d.bench.t, '/button', stop=False, from_topic=True)
        d.run(0.1, 'cmd_vel', (0.3, 0.0))
    assert not d.logic.gate.latched and d.nonzero_m_after(t)
    t_last = d.bench.t
    d.logic.emergency_stop(t_last, '/button', stop=False, from_topic=True)
    d.run(0.6, 'cmd_vel', (0.3, 0.0))
    cause = d.logic.gate.estop.cause
    assert cause is not None and cause.source.value == 'heartbeat'
    assert 0.3 < cause.since_s - t_last <= 0.3 + PERIOD_S + 0.01
    assert d.nonzero_m_after(cause.since_s + 0.01) == []


@pytest.mark.timeout(60)
def test_start_latched_holds_until_released():
    """start_latched: no command moves the board before a release."""
    d = Driver(start_latched=True)
    d.run(0.5, 'cmd_vel', (0.3, 0.0))
    assert d.nonzero_m_after(0.0) == []
    assert d.logic.release(d.bench.t, 'r')[0]
    d.run(0.3, 'cmd_vel', (0.3, 0.0))
    assert d.nonzero_m_after(0.0)


@pytest.mark.timeout(60)
def test_higher_priority_takes_over_at_once_and_lets_go_after_its_timeout():
    """Teleop over wheel_commands: its command at the next step, back after its timeout."""
    d = Driver(command_timeout=0.3)
    d.run(0.5, 'wheel_commands', (6.0, 6.0))
    d.send('teleop', (0.0, 0.0))
    d.run(PERIOD_S + 0.005)
    assert d.logic.gate.active == 'teleop'
    assert d.bench.board.target_counts_per_frame == (0, 0)
    t_teleop = d.bench.t
    d.run(0.6, 'wheel_commands', (6.0, 6.0))
    assert d.logic.gate.active == 'wheel_commands'
    back = [c[0] for c in d.nonzero_m_after(t_teleop)]
    assert back and 0.3 - PERIOD_S - 0.01 < back[0] - t_teleop < 0.3 + 2 * PERIOD_S


@pytest.mark.timeout(60)
@pytest.mark.parametrize('max_speed', [15.0, 7.3, 2.0])
def test_no_source_commands_past_max_wheel_speed(max_speed):
    """Any command, any source: the m counts never exceed max_wheel_speed (rounding too)."""
    d = Driver(max_wheel_speed=max_speed)
    limit_counts = max_speed / (2 * math.pi) * d.bench.proto.ticks_per_rev * \
        d.bench.proto.frame_s
    for source, command in (('wheel_commands', (1e4, -1e4)), ('cmd_vel', (50.0, 0.0)),
                            ('teleop', (0.0, 300.0)), ('wheel_commands', (max_speed,) * 2)):
        d.run(0.3, source, command)
    peak = max(max(abs(c[1]), abs(c[2])) for c in d.bench.board.motor_commands)
    assert 0 < peak <= limit_counts
    assert peak == math.floor(limit_counts)


@pytest.mark.timeout(60)
def test_a_pushed_stopped_robot_is_reported_moving():
    """Latched, the wheels turned from outside: diagnostics say the wheels turn."""
    d = Driver()
    d.logic.emergency_stop(d.bench.t, '/button', from_topic=True)
    d.run(0.3)
    assert 'turning while stopped' not in d.logic.diagnose(d.bench.t)[1]
    d.bench.board.plant.set_push(4.0, 4.0)
    d.run(0.5)
    level, message, _ = d.logic.diagnose(d.bench.t)
    assert level == Health.ERROR and 'wheels turning while stopped' in message
    assert d.bridge.tracker is d.logic.tracker
    assert d.logic.measured[0] == pytest.approx(4.0, abs=12.0 / K * 30)


@pytest.mark.timeout(60)
@pytest.mark.parametrize('wheel_rad_s', [5.0, 15.0])
def test_stopping_time_and_distance_on_the_simulated_clock(wheel_rad_s):
    """navkf_bench estop's measurement: at rest within the motors' deceleration."""
    motor = MotorModel()
    fig = estop_bench.measure_stop(wheel_rad_s, motor=motor)
    assert fig.wheel_speed_rad_s > 0.9 * wheel_rad_s     # the firmware's PID settles near
    # m 0 0 goes out at once: only the motors' braking and their lag's tail remain
    tail_s = 6.0 * motor.time_constant_s
    assert 0.95 * fig.brake_distance_m < fig.distance_m < \
        fig.brake_distance_m + fig.speed_m_s * (tail_s + 0.02)
    assert 0.95 * fig.brake_time_s < fig.time_s < fig.brake_time_s + tail_s + 0.02


@pytest.mark.timeout(60)
def test_the_estop_benchmark_command_runs_and_prints_its_figures(capsys):
    """navkf_bench estop, a short variant: one speed and the dead-man line."""
    assert cli.main(['estop', '--speeds', '10', '--heartbeat', '0.3']) == 0
    out = capsys.readouterr().out
    assert 'to rest ms' in out and 'dead-man: heartbeat timeout 0.3 s' in out
    delay_ms = float(out.split('first m 0 0 ')[1].split(' ms')[0])
    assert 300 <= delay_ms <= 300 + 1000 / 30 + 5        # within one control period
