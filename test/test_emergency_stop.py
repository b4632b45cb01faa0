"""The e-stop latch and the command mux, pure: latch, re-arm, dead-man, priorities."""

import math

from navkf_ros.devices.command_gate import CommandGate, NO_SOURCE
from navkf_ros.devices.command_mux import CommandMux, default_inputs, MuxInput
from navkf_ros.devices.emergency_stop import EmergencyStop, StopSource
import pytest


def test_a_stop_latches_until_an_explicit_release():
    """The topic going back to false does not release; ~/release does."""
    estop = EmergencyStop()
    assert not estop.latched
    assert estop.on_topic(True, 1.0, '/button')
    assert estop.latched and estop.cause.source == StopSource.TOPIC
    assert estop.cause.who == '/button' and estop.cause.since_s == 1.0
    assert not estop.on_topic(True, 1.5, '/button')     # already latched: same cause
    assert estop.cause.since_s == 1.0
    estop.on_topic(False, 2.0, '/button')
    assert estop.latched
    released, text = estop.release(2.5)
    assert released and not estop.latched and 'topic by /button' in text
    assert estop.counters['stops'] == 1 and estop.counters['releases'] == 1


def test_release_is_refused_while_the_topic_still_says_stop():
    """A release while the last estop value is true is refused, and names why."""
    estop = EmergencyStop()
    estop.on_topic(True, 0.0, '/remote')
    released, text = estop.release(1.0)
    assert not released and estop.latched
    assert 'topic estop is still true (last from /remote)' in text
    assert estop.counters['releases_refused'] == 1


def test_a_service_stop_is_released_by_release_alone():
    """A ~/estop stop holds through nothing but itself: a release clears it."""
    estop = EmergencyStop()
    assert estop.request_stop(3.0, 'service /motor_bridge/estop (client /ui)')
    assert estop.cause.source == StopSource.SERVICE
    assert estop.release(4.0)[0]


def test_a_stop_after_a_release_wins():
    """Requests are taken in order: a stop right after a release latches again."""
    estop = EmergencyStop()
    estop.request_stop(0.0, 'a')
    assert estop.release(1.0)[0]
    assert estop.on_topic(True, 1.0, '/b')
    assert estop.latched and estop.cause.who == '/b'


def test_start_latched():
    """start_latched: latched before anything arrived, released by a release."""
    estop = EmergencyStop(start_latched=True, t_s=5.0)
    assert estop.latched and estop.cause.source == StopSource.START
    assert estop.release(6.0)[0]


def test_heartbeat_dead_man_switch():
    """With a heartbeat timeout the source must keep sending false, or the stop latches."""
    estop = EmergencyStop(heartbeat_timeout_s=0.5, t_s=10.0)
    assert not estop.check(10.4)                 # a first timeout of grace from start-up
    assert estop.check(10.51)
    assert estop.cause.source == StopSource.HEARTBEAT
    assert estop.counters['heartbeat_timeouts'] == 1
    released, text = estop.release(11.0)          # still no heartbeat: refused
    assert not released and 'no estop heartbeat' in text
    for t in (11.1, 11.3, 11.5):
        estop.on_topic(False, t, '/button')
    assert estop.release(11.6)[0]
    for t in (11.7, 11.9, 12.1):                  # kept alive
        estop.on_topic(False, t, '/button')
        assert not estop.check(t + 0.1)
    assert estop.check(12.7)                      # the button node died


def test_heartbeat_off_by_default():
    """No heartbeat timeout: silence never stops."""
    estop = EmergencyStop()
    assert not estop.check(1e6) and not estop.latched and not estop.heartbeat_enabled


def test_bad_heartbeat_timeout():
    """A negative or infinite timeout is refused, named."""
    for bad in (-1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match='heartbeat_timeout_s'):
            EmergencyStop(heartbeat_timeout_s=bad)


def test_mux_priority_takeover_and_release_after_timeout():
    """A higher-priority input takes over with its first message, lets go after its timeout."""
    mux = CommandMux([MuxInput('nav', 10, 0.5), MuxInput('joy', 100, 0.2)])
    assert mux.select(0.0) is None
    mux.offer('nav', 'go', 0.0)
    assert mux.select(0.1) == ('nav', 'go')
    mux.offer('joy', 'stop', 0.15)
    assert mux.select(0.15) == ('joy', 'stop')
    mux.offer('nav', 'go2', 0.3)
    assert mux.select(0.3) == ('joy', 'stop')      # joy still live (0.15 s old)
    assert mux.select(0.36) == ('nav', 'go2')      # joy 0.21 s old: timed out
    assert mux.select(0.81) is None                # nav too
    assert mux.received == {'nav': 2, 'joy': 1}


def test_mux_refuses_ambiguous_inputs():
    """Empty, duplicate names, equal priorities, bad timeouts and priorities are refused."""
    with pytest.raises(ValueError, match='at least one'):
        CommandMux([])
    with pytest.raises(ValueError, match='named'):
        CommandMux([MuxInput('a', 1, 1.0), MuxInput('a', 2, 1.0)])
    with pytest.raises(ValueError, match='same priority'):
        CommandMux([MuxInput('a', 1, 1.0), MuxInput('b', 1, 1.0)])
    for bad in ({'priority': 256}, {'priority': -1}, {'priority': 1.5},
                {'timeout_s': 0.0}, {'timeout_s': math.inf}, {'name': 'a b'}):
        args = {'name': 'a', 'priority': 1, 'timeout_s': 1.0}
        args.update(bad)
        with pytest.raises(ValueError):
            MuxInput(**args)
    with pytest.raises(KeyError):
        CommandMux([MuxInput('a', 1, 1.0)]).offer('b', 0, 0.0)


def test_default_inputs_teleop_over_cmd_vel_over_wheel_commands():
    """The defaults: teleop > cmd_vel > wheel_commands, all with the given timeout."""
    mux = CommandMux(default_inputs(0.5))
    assert [i.name for i in mux.inputs] == ['teleop', 'cmd_vel', 'wheel_commands']
    assert {i.timeout_s for i in mux.inputs} == {0.5}


def test_gate_refuses_every_input_while_latched_and_forgets_old_commands():
    """Latched: nothing selected, every offer refused and counted; release replays nothing."""
    gate = CommandGate(CommandMux(default_inputs(0.5)), EmergencyStop())
    assert gate.offer('cmd_vel', (1.0, 1.0), 0.0) is None
    assert gate.select(0.0) == ('cmd_vel', (1.0, 1.0)) and gate.active == 'cmd_vel'
    line = gate.stopped(gate.estop.request_stop(0.1, 'test'), 0.1)
    assert line is not None and 'EMERGENCY STOP latched: service by test' in line.text
    assert gate.select(0.1) is None and gate.active == NO_SOURCE
    for name in ('teleop', 'cmd_vel', 'wheel_commands'):
        refused = gate.offer(name, (2.0, 2.0), 0.2)
        assert refused is not None and 'refused' in refused.text
    assert gate.select(0.2) is None
    assert gate.refused == {'teleop': 1, 'cmd_vel': 1, 'wheel_commands': 1}
    assert gate.release(0.3, 'test')[0]
    # the command sent before the stop is 0.3 s old, inside its timeout: not replayed
    assert gate.select(0.3) is None
    gate.offer('wheel_commands', (0.5, 0.5), 0.4)
    assert gate.select(0.4) == ('wheel_commands', (0.5, 0.5))
    values = gate.values(0.4)
    assert values['estop_latched'] is False and values['estop_stops'] == 1
    assert values['input_teleop_refused_while_stopped'] == 1


def test_gate_dead_man_latches_on_check():
    """The gate's check latches a stale heartbeat and forgets the inputs."""
    gate = CommandGate(CommandMux(default_inputs(5.0)), EmergencyStop(0.3, t_s=0.0))
    gate.estop.on_topic(False, 0.0, '/b')
    gate.offer('cmd_vel', (1.0, 1.0), 0.2)
    assert gate.check(0.2) is None
    line = gate.check(0.31)
    assert line is not None and 'heartbeat' in line.text
    assert gate.select(0.31) is None and gate.latched
