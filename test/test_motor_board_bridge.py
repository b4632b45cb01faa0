"""The bridge and the board's own loop: u gains at every (re)start, the board minimum, stalls."""

import re

from navkf_ros.devices.board_commands import StallMonitor
from navkf_ros.devices.motor_bridge_logic import Health, LogLevel
import pytest
from test_motor_link import Bench, Bridge, reconnect

GAINS = (30, 12, 0, 50)           # not the firmware's default, so a forgotten u shows


def u_lines(bench):
    """Every u the board received, in order."""
    return [line for _, line in bench.board.history if line.startswith('u ')]


def make(bench, **settings):
    """Return a bridge on the bench's open port."""
    bridge = Bridge(bench, **settings)
    bridge.logic.on_port_opened(bench.t)
    return bridge


def first_moving_m(bench):
    """Index in the board's history of the first m that moves a wheel."""
    for i, (_, line) in enumerate(bench.board.history):
        if line.startswith('m ') and line != 'm 0 0':
            return i
    return None


def test_gains_go_out_at_connect_before_any_motion():
    """After the handshake: u with pid_gains, checked by its OK, then the motion."""
    bench = Bench(latency_s=0.002)
    bridge = make(bench, pid_gains=GAINS)
    bridge.run(0.15, 0.0, 0.0)
    bridge.run(1.0, 5.0, 5.0)
    assert u_lines(bench) == ['u 30:12:0:50']
    history = [line for _, line in bench.board.history]
    assert history.index('u 30:12:0:50') < first_moving_m(bench)
    assert bench.board.pid_gains == GAINS
    level, _, values = bridge.logic.diagnose(bench.t)
    assert level == Health.OK and values['pid_gains_acknowledged'] is True
    assert values['pid_gains'] == 'u 30:12:0:50'
    assert any('took the PID gains (u 30:12:0:50)' in x.text for x in bridge.logs)
    assert min(bench.board.encoder_counts) > 100


def test_gains_sent_again_after_a_reconnect_that_reset_the_board():
    """An Arduino resets when its port opens and forgets u: the bridge sends it again."""
    bench = Bench(latency_s=0.002)
    bridge = make(bench, pid_gains=GAINS)
    bench.run(0.15)
    bridge.run(1.0, 5.0, 5.0)
    reconnect(bench, bridge, 0.5, power_cycle=True)
    assert bench.board.pid_gains == (20, 12, 0, 50)
    bridge.run(3.0, 5.0, 5.0)                     # 1 s of bootloader, then the handshake
    assert u_lines(bench) == ['u 30:12:0:50'] * 2
    assert bench.board.pid_gains == GAINS and bridge.logic.gains.acknowledged


def test_gains_sent_again_when_the_counts_show_a_reset():
    """A board that reset on the open port (a brown-out) comes back with counts near 0."""
    bench = Bench(latency_s=0.002, board_options={'boot_s': 0.04})
    bridge = make(bench, pid_gains=GAINS)
    bench.run(0.15)
    bridge.run(2.0, 5.0, 5.0)
    bench.board.power_cycle(bench.t)
    bridge.run(2.0, 5.0, 5.0)
    assert len(u_lines(bench)) == 2, bridge.logs
    assert bench.board.pid_gains == GAINS and bridge.logic.gains.acknowledged


def test_a_board_that_does_not_ok_the_gains_is_held_stopped_and_an_error():
    """No OK to u (its replies garbled, retries too): m 0 0 only, ERROR, u again after 1 s."""
    bench = Bench(latency_s=0.0)
    bridge = make(bench, pid_gains=GAINS)
    logic = bridge.logic
    while not logic.link.ready:
        bench.tick()
    bench.board.garbage_reply_rate = 1.0          # every reply to u and its two retries
    logs = []
    for _ in range(25):
        bench.tick()
        logs += bench.last_step.logs
    bench.board.garbage_reply_rate = 0.0
    assert logic.gains.failures == 1 and not logic.gains.acknowledged
    start = len(bench.board.history)
    bridge.run(0.6, 5.0, 5.0)
    motion = [line for _, line in list(bench.board.history)[start:] if line.startswith('m ')]
    assert motion and set(motion) == {'m 0 0'}
    level, message, values = logic.diagnose(bench.t)
    assert level == Health.ERROR and 'u 30:12:0:50' in message and 'held stopped' in message
    assert values['pid_gains_acknowledged'] is False
    assert any(x.level == LogLevel.ERROR and 'did not answer OK to u 30:12:0:50' in x.text
               for x in logs)
    bridge.run(1.5, 5.0, 5.0)                     # the u goes out again and is taken
    assert logic.gains.acknowledged and bench.board.pid_gains == GAINS
    assert bench.board.target_counts_per_frame != (0, 0)
    assert logic.diagnose(bench.t)[0] == Health.OK


@pytest.mark.parametrize('counts, sent', [
    ((2.0, 2.0), (3, 3)), ((2.0, 10.0), (3, 10)), ((1.2, 10.0), (0, 10)),
    ((-1.6, 1.6), (-3, 3)), ((5.0, -4.0), (5, -4))])
def test_targets_below_the_board_minimum_never_stand(counts, sent):
    """Below board_min_counts: raised to it from half of it on, else 0; and the wheels move."""
    bench = Bench(latency_s=0.002, min_counts=3)
    bridge = make(bench, board_min_counts=3)
    bench.run(0.15)
    speeds = [bench.proto.counts_per_frame_to_wheel_speed(c) for c in counts]
    bridge.run(1.5, *speeds)
    assert bench.board.motor_commands[-1][1:] == sent
    moved = bench.board.encoder_counts
    for wheel, target in zip(moved, sent):
        assert (wheel > 10 if target > 0 else wheel < -10 if target < 0 else abs(wheel) < 3)


def test_a_wheel_that_does_not_move_is_a_warning_with_the_counts():
    """Gains that cannot drive it: WARN naming command and motion; cleared when it moves."""
    bench = Bench(latency_s=0.002)
    bridge = make(bench, pid_gains=(0, 0, 0, 50), stall_window=0.5)
    bench.run(0.15)
    bridge.run(1.5, 5.0, 5.0)
    level, message, values = bridge.logic.diagnose(bench.t)
    assert level == Health.WARN
    assert re.search(r'left wheel commanded 35 counts/frame moved 0 counts in 0\.\d s', message)
    assert 'right wheel commanded 35' in message
    assert values['wheel_stalls'] == 2 and values['stalled_wheels'] == message.split(': ')[1]
    assert [x.level for x in bridge.logs if 'wheel not moving' in x.text] == [LogLevel.WARNING]
    bench.board.drive.set_gains((20, 12, 0, 50))  # someone fixed the board
    bridge.run(1.5, 5.0, 5.0)
    level, message, values = bridge.logic.diagnose(bench.t)
    assert level == Health.OK and values['stalled_wheels'] == 'none'


def test_stall_monitor_rules():
    """The window, a direction change, a zero command, wrong-way motion, the 32-bit wrap."""
    monitor = StallMonitor(1.0)
    for i in range(12):
        monitor.update(0.1 * i, (0, 5 * i), (4, 4))
    assert str(monitor.stalled[0]).startswith('left wheel commanded 4 counts/frame moved 0')
    assert monitor.stalled[1] is None
    monitor.update(1.2, (0, 60), (0, 4))          # a zero command clears
    assert monitor.stalled[0] is None
    monitor = StallMonitor(1.0)
    for i in range(12):                           # runs backwards: commanded -3, moved +
        monitor.update(0.1 * i, (10 * i, 2**31 - 1 - 100 + 30 * i), (-3, 3))
    assert monitor.stalled[0] is not None and monitor.stalled[1] is None
    with pytest.raises(ValueError, match='stall_window'):
        StallMonitor(0.0)
