"""The board link and the bridge's decisions against the emulator, on a simulated clock."""

import math

from navkf_ros.devices.motor_board import (
    InvalidCommandReply, MalformedReply, ROSArduinoBridgeProtocol)
from navkf_ros.devices.motor_bridge_logic import (
    BridgeSettings, Health, LogLevel, MotorBridgeLogic)
from navkf_ros.devices.motor_link import (
    LinkEventKind, LinkRequest, LostReason, MotorBoardLink)
from navkf_ros.sim.faults import ByteCorrupter
from navkf_ros.sim.motor_board_emulator import MotorBoardEmulator
from navkf_ros.sim.simulator import (
    MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator)
import pytest

TPR = 1320
PID_HZ = 30.0
DT = 0.002
#: counts per radian of wheel
K = TPR / (2 * math.pi)


class Bench:
    """A link wired to an emulated board, stepped on one simulated clock."""

    def __init__(self, latency_s=0.0, startup_delay_s=0.1, reply_timeout_s=0.05,
                 corrupt_rate=0.0, seed=0, board_options=None, min_counts=0, **link_options):
        self.proto = ROSArduinoBridgeProtocol(TPR, PID_HZ, min_counts=min_counts)
        plant = RobotSimulator(RobotGeometry(ticks_per_rev=TPR), MotorModel(),
                               OdometryErrorModel.ideal(), seed=2)
        self.board = MotorBoardEmulator(plant, TPR, PID_HZ, reply_latency_s=latency_s,
                                        **(board_options or {}))
        self.link = MotorBoardLink(self.proto, reply_timeout_s, startup_delay_s,
                                   **link_options)
        # line noise on the board's replies, as fake_hardware's motor_corrupt_rate
        self.corrupter = ByteCorrupter(corrupt_rate, seed)
        self.connected = True
        #: the motor bridge's decisions, when a Bridge drives this bench
        self.logic = None
        self.last_step = None
        self.t = 0.0
        self.events = []
        self.sent = []
        #: the board's true counts when it answered each e, by the time the e went out
        self.truth_at_e = {}
        self._received = b''
        self.link.on_port_opened(self.t)

    def tick(self):
        """Advance one DT: plant, link, board; return the link's events."""
        self.t += DT
        self.board.plant.advance(DT)
        if not self.connected:
            self.board.tick(self.t)
            return []
        if self.logic is None:
            out, events = self.link.step(self.t, self._received)
        else:
            self.last_step = self.logic.step(self.t, self._received)
            out, events = self.last_step.write, self.last_step.events
        self.events += events
        if out:
            self.sent.append(out)
            if out == b'e\r':
                self.truth_at_e[self.t] = self.board.encoder_counts
            self.board.feed(out, self.t)
        self._received = self.corrupter.apply(self.board.tick(self.t))
        return events

    def run(self, duration_s):
        """Step everything for duration_s; collect events and sent bytes."""
        for _ in range(int(round(duration_s / DT))):
            self.tick()

    def kinds(self, kind):
        """Events of one kind."""
        return [e for e in self.events if e.kind == kind]


def test_handshake_waits_for_startup_delay():
    """Nothing is sent before startup_delay; then b until answered, then ready."""
    bench = Bench(startup_delay_s=0.2)
    bench.run(0.19)
    assert bench.sent == []
    bench.run(0.05)
    assert bench.sent == [b'b\r']
    assert bench.link.ready
    (ready,) = bench.kinds(LinkEventKind.READY)
    assert ready.value == 57600


def test_handshake_retries_a_silent_board():
    """A board that does not answer yet is pinged again every reply timeout."""
    bench = Bench(startup_delay_s=0.0, reply_timeout_s=0.05)
    bench.board.no_reply = True
    bench.run(0.26)
    assert not bench.link.ready
    assert len(bench.kinds(LinkEventKind.TIMEOUT)) >= 4
    bench.board.no_reply = False
    bench.run(0.1)
    assert bench.link.ready


def test_one_request_in_flight_and_encoders():
    """Motor command and encoder read go out one after the other, never overlapping."""
    bench = Bench(latency_s=0.01)
    bench.run(0.15)
    assert bench.link.ready
    bench.link.command_speeds(2 * math.pi, -math.pi)
    assert bench.link.request_encoders()
    assert not bench.link.request_encoders()    # already queued
    bench.run(0.1)
    assert bench.sent[-2:] == [b'm 44 -22\r', b'e\r']
    (enc,) = bench.kinds(LinkEventKind.ENCODERS)
    assert enc.value == (0, 0)
    assert enc.rtt_s == pytest.approx(0.01, abs=2 * DT)
    assert bench.link.stats.requests == bench.link.stats.replies == 3
    assert bench.board.target_counts_per_frame == (44, -22)


def test_coalescing_and_stop_priority():
    """The newest motor command replaces a queued one; a stop jumps the queue."""
    bench = Bench()
    bench.run(0.15)
    bench.link.request_encoders()
    bench.link.command_speeds(1.0, 1.0)
    bench.link.command_speeds(2.0, 2.0)
    bench.link.command_stop()
    bench.run(0.05)
    assert bench.sent[1:] == [b'm 0 0\r', b'e\r']


def test_timeout_then_recovery():
    """An unanswered request times out, is counted, and the next one goes out."""
    bench = Bench(reply_timeout_s=0.05)
    bench.run(0.15)
    bench.board.no_reply = True
    bench.link.request_encoders()
    bench.run(0.1)
    timeouts = bench.kinds(LinkEventKind.TIMEOUT)
    assert [e.request for e in timeouts] == [LinkRequest.READ_ENCODERS]
    assert bench.link.stats.consecutive_failures == 1
    bench.board.no_reply = False
    bench.link.request_encoders()
    bench.run(0.05)
    assert len(bench.kinds(LinkEventKind.ENCODERS)) == 1
    assert bench.link.stats.consecutive_failures == 0
    assert bench.link.stats.timeouts == 1


def test_garbage_reply_is_counted_and_retried():
    """A garbage reply is a MalformedReply error event; the request goes out again."""
    bench = Bench()
    bench.run(0.15)
    bench.board.inject_garbage(1)
    bench.link.request_encoders()
    bench.run(0.05)
    (err,) = bench.kinds(LinkEventKind.ERROR)
    assert isinstance(err.error, MalformedReply) and err.request == LinkRequest.READ_ENCODERS
    assert err.retrying
    assert bench.link.stats.malformed_replies == 1 and bench.link.stats.retries == 1
    assert bench.sent[-2:] == [b'e\r', b'e\r']
    (enc,) = bench.kinds(LinkEventKind.ENCODERS)
    assert enc.value == (0, 0)
    assert bench.link.stats.consecutive_failures == 0


def test_retries_are_bounded_and_do_not_lose_the_board():
    """Up to max_retries repeats, then the request is dropped; the board is still there."""
    bench = Bench(max_retries=2)
    bench.run(0.15)
    bench.board.inject_garbage(5)
    bench.link.request_encoders()
    bench.run(0.1)
    errors = bench.kinds(LinkEventKind.ERROR)
    assert [e.retrying for e in errors] == [True, True, False]
    assert bench.kinds(LinkEventKind.ENCODERS) == [] and bench.kinds(LinkEventKind.LOST) == []
    assert bench.link.ready and bench.link.stats.consecutive_timeouts == 0


def test_a_motor_command_with_a_garbled_ok_is_repeated_unless_a_newer_one_waits():
    """The m goes out again after a damaged OK; a newer queued m replaces the repeat."""
    bench = Bench()
    bench.run(0.15)
    bench.board.inject_garbage(1)
    bench.link.command_speeds(1.0, 1.0)
    bench.run(0.02)
    assert bench.sent[-2:] == [b'm 7 7\r', b'm 7 7\r']
    assert bench.board.target_counts_per_frame == (7, 7)

    link = ready_link()
    link.command_speeds(2.0, 2.0)
    assert link.step(0.02)[0] == b'm 14 14\r'
    link.command_speeds(3.0, 3.0)
    out, events = link.step(0.025, b'O\xcb\r\n')
    assert events[0].kind == LinkEventKind.ERROR and not events[0].retrying
    assert out == b'm 21 21\r'
    assert link.ready and link.stats.consecutive_timeouts == 0


def test_invalid_command_reply_event():
    """The board refusing a command surfaces as InvalidCommandReply."""
    proto = ROSArduinoBridgeProtocol(TPR, PID_HZ)
    link = MotorBoardLink(proto, 0.1, 0.0)
    link.on_port_opened(0.0)
    assert link.step(0.0) == (b'b\r', [])
    link.step(0.01, b'57600\r\n')
    link.request_encoders()
    out, _ = link.step(0.01)
    assert out == b'e\r'
    _, events = link.step(0.02, b'Invalid Command\r\n')
    assert isinstance(events[0].error, InvalidCommandReply)
    assert link.stats.invalid_command_replies == 1


def ready_link(reply_timeout_s=0.05, **options):
    """Return a link whose board answered the handshake at t = 0.01."""
    link = MotorBoardLink(ROSArduinoBridgeProtocol(TPR, PID_HZ), reply_timeout_s, 0.0,
                          **options)
    link.on_port_opened(0.0)
    link.step(0.0)
    link.step(0.01, b'57600\r\n')
    assert link.ready
    return link


def unanswered_reads(link, count, t=0.02):
    """Send ``count`` encoder reads that time out (reply_timeout 0.05); return the time."""
    for _ in range(count):
        link.request_encoders()
        link.step(t)
        t += 0.06
        link.step(t)
    return t


def test_late_reply_and_stray_bytes():
    """A reply after its timeout is an unexpected reply; a partial one is dropped."""
    link = ready_link()
    link.request_encoders()
    link.step(0.02)
    _, events = link.step(0.1)
    assert events[0].kind == LinkEventKind.TIMEOUT
    link.step(0.101, b'1 2')                   # too late and partial
    link.request_encoders()
    out, _ = link.step(0.11)                   # the partial line is dropped here
    assert out == b'e\r' and link.stats.stray_bytes == 3
    _, events = link.step(0.12, b'5 6\r\n')
    assert events[0].value == (5, 6)
    _, events = link.step(0.13, b'7 8\r\n')    # nobody asked
    assert events[0].kind == LinkEventKind.ERROR and link.stats.unexpected_replies == 1


def test_partial_reply_fails_soon_and_is_not_silence():
    """A reply whose line end was lost fails after partial_timeout, as an error, retried."""
    link = ready_link(reply_timeout_s=0.1, partial_timeout_s=0.02)
    link.request_encoders()
    link.step(0.02)
    assert link.step(0.025, b'12 3')[1] == []
    assert link.step(0.04, b'4\xf3')[1] == []     # the \r\n came out damaged
    out, events = link.step(0.061)
    assert [e.kind for e in events] == [LinkEventKind.ERROR] and events[0].retrying
    assert isinstance(events[0].error, MalformedReply)
    assert out == b'e\r'                          # the retry, well before reply_timeout
    stats = link.stats
    assert (stats.partial_replies, stats.timeouts, stats.consecutive_timeouts) == (1, 0, 0)
    assert link.step(0.07, b'12 34\r\n')[1][0].value == (12, 34)


def test_silent_board_is_stopped_and_pinged_after_max_silent_requests():
    """Only requests without a byte of reply count; then a stop and pings on the open port."""
    link = ready_link(max_silent=3, max_retries=0, silent_timeout_s=1.0)
    t = 0.02
    kinds = []
    for _ in range(3):
        link.request_encoders()
        link.command_speeds(5.0, 5.0)
        link.step(t)
        t += 0.06
        out, events = link.step(t)
        kinds += [e.kind for e in events]
    assert kinds == [LinkEventKind.TIMEOUT] * 3 + [LinkEventKind.SILENT]
    assert link.silent and not link.ready and not link.lost
    assert link.silent_since_s == pytest.approx(t)
    # what went out right at the silence: m 0 0 (a board that listens halts), not the
    # queued speeds
    assert out == b'm 0 0\r'
    link.request_encoders()
    link.command_speeds(5.0, 5.0)
    sent = []
    while t < 0.9:
        t += 0.01
        out, events = link.step(t)
        assert [e.kind for e in events] in ([], [LinkEventKind.TIMEOUT])
        if out:
            sent.append(out)
    # only pings, one per reply_timeout, never the queued speeds or encoder read
    assert set(sent) == {b'b\r'} and 12 <= len(sent) <= 17
    assert link.silent and not link.lost


def test_silent_board_answering_again_is_ready_at_once():
    """The first answered ping ends the silence: ready again, no start-up delay."""
    link = ready_link(max_silent=2, max_retries=0)
    t = unanswered_reads(link, 2)
    assert link.silent
    link.step(t)                                  # the stop
    t += 0.06
    out, _ = link.step(t)                         # its timeout, then a ping
    assert out == b'b\r'
    _, events = link.step(t + 0.003, b'57600\r\n')
    assert [e.kind for e in events] == [LinkEventKind.READY] and events[0].value == 57600
    assert link.ready and not link.silent and link.silent_since_s is None
    link.request_encoders()
    assert link.step(t + 0.004)[0] == b'e\r'
    # a new silence counts from zero again
    assert link.stats.consecutive_timeouts == 0


def test_silent_board_is_lost_after_silent_timeout():
    """Still no byte silent_timeout after the silence began: lost as silent, then quiet."""
    link = ready_link(max_silent=3, max_retries=0, silent_timeout_s=0.5)
    t = unanswered_reads(link, 3)
    silent_s = link.silent_since_s
    lost = []
    while not lost:
        t += 0.01
        lost = [e for e in link.step(t)[1] if e.kind == LinkEventKind.LOST]
    assert lost[0].value == LostReason.SILENT
    assert t - silent_s == pytest.approx(0.5, abs=0.011)
    assert link.lost and not link.silent and not link.ready
    link.request_encoders()
    assert link.step(t + 1.0) == (b'', [])       # nothing more until the port reopens
    link.on_port_opened(t + 1.0)
    assert not link.lost and not link.silent


def test_silent_board_answering_only_garbage_is_lost_as_garbled():
    """Bytes but no intelligible ping reply while silent: lost as garbled at the timeout."""
    link = ready_link(max_silent=1, max_retries=0, silent_timeout_s=0.3)
    link.request_encoders()
    link.step(0.02)
    link.step(0.08)
    assert link.silent
    t = 0.08
    lost = []
    while not lost and t < 1.0:
        t += 0.01
        out, events = link.step(t, b'\x9a\x07\r\n' if link.busy else b'')
        lost = [e for e in events if e.kind == LinkEventKind.LOST]
    assert lost and lost[0].value == LostReason.GARBLED


def test_damaged_replies_between_timeouts_keep_the_board():
    """Timeouts interrupted by damaged replies do not add up to a lost board."""
    link = ready_link(max_silent=3, max_retries=0)
    t = 0.02
    for _ in range(5):
        for reply in (None, None, b'\x9a\x07\r\n'):
            link.request_encoders()
            link.step(t)
            t += 0.06 if reply is None else 0.005
            _, events = link.step(t, reply or b'')
            assert LinkEventKind.LOST not in [e.kind for e in events]
    assert link.ready and link.stats.timeouts == 10 and link.stats.malformed_replies == 5


def test_board_answering_only_garbage_is_lost_eventually():
    """A board whose every reply is garbage (wrong baud rate) is lost after max_bad_replies."""
    bench = Bench(max_bad_replies=10)
    bench.run(0.15)
    bench.board.garbage_reply_rate = 1.0
    for _ in range(20):
        bench.link.request_encoders()
        bench.run(0.01)
    (lost,) = bench.kinds(LinkEventKind.LOST)
    assert lost.value == LostReason.GARBLED
    assert bench.link.stats.consecutive_failures == 10 and bench.link.stats.timeouts == 0


def test_no_reply_board_is_stopped_then_lost_as_silent():
    """A board that executes but never answers: stopped after three requests, lost later."""
    bench = Bench(silent_timeout_s=0.5)
    bench.run(0.15)
    bench.link.command_speeds(5.0, 5.0)
    bench.run(0.01)
    assert bench.board.target_counts_per_frame != (0, 0)
    bench.board.no_reply = True
    for _ in range(6):
        bench.link.command_speeds(5.0, 5.0)
        bench.link.request_encoders()
        bench.run(1 / 30)
    (silent,) = bench.kinds(LinkEventKind.SILENT)
    assert len([e for e in bench.kinds(LinkEventKind.TIMEOUT) if e.t_s <= silent.t_s]) == 3
    # the stop reached the board although it answers nothing
    assert bench.board.target_counts_per_frame == (0, 0)
    assert bench.kinds(LinkEventKind.LOST) == []
    bench.run(0.5)
    (lost,) = bench.kinds(LinkEventKind.LOST)
    assert lost.value == LostReason.SILENT and bench.kinds(LinkEventKind.ERROR) == []


def test_short_silence_is_ridden_out():
    """0.3 s without replies, max_silent 5 x 0.1 s: no silence, no stop, encoders resume."""
    bench = Bench(reply_timeout_s=0.1, max_silent=5)
    bench.run(0.15)
    bench.board.no_reply = True
    for step in range(30):
        if step == 9:                      # 0.3 s of silence
            bench.board.no_reply = False
        bench.link.command_speeds(5.0, 5.0)
        bench.link.request_encoders()
        bench.run(1 / 30)
    assert bench.kinds(LinkEventKind.SILENT) == [] and bench.kinds(LinkEventKind.LOST) == []
    # up to 4: the request on the wire when the silence ends got no reply either
    assert 1 <= len(bench.kinds(LinkEventKind.TIMEOUT)) <= 4
    assert bench.board.target_counts_per_frame != (0, 0)
    assert bench.kinds(LinkEventKind.ENCODERS)[-1].t_s > bench.t - 0.1


def test_closed_link_sends_nothing():
    """Before on_port_opened or after on_port_closed, step is a no-op."""
    link = MotorBoardLink(ROSArduinoBridgeProtocol(TPR), 0.1, 0.0)
    assert link.step(1.0) == (b'', [])
    link.on_port_opened(1.0)
    link.on_port_closed()
    link.request_encoders()
    assert link.step(2.0) == (b'', [])
    assert not link.is_open and not link.ready


def test_bad_construction():
    """Impossible timings are refused."""
    with pytest.raises(ValueError, match='reply_timeout'):
        MotorBoardLink(ROSArduinoBridgeProtocol(TPR), 0.0)


class Bridge:
    """The motor bridge's real decisions on a bench's link, driven as the node drives them."""

    def __init__(self, bench, poll_hz=30.0, speed_limit_rad_s=30.0, **settings_options):
        self.bench = bench
        self.period_s = 1.0 / poll_hz
        link = bench.link
        values = {
            'port': 'bench', 'baud': 57600, 'wheel_radius': 0.033, 'wheel_separation': 0.16,
            'wheel_speed_limit': speed_limit_rad_s, 'max_wheel_speed': 15.0,
            'max_wheel_accel': 1e6, 'command_timeout': 1.0, 'poll_rate': poll_hz,
            'startup_delay': link.startup_delay_s, 'reply_timeout': link.reply_timeout_s,
            'silence_tolerance': link.max_silent * link.reply_timeout_s,
            'silent_timeout': link.silent_timeout_s}
        values.update(settings_options)
        settings = BridgeSettings(**values)
        self.logic = MotorBridgeLogic(bench.proto, settings, link=link)
        self.tracker = self.logic.tracker
        bench.logic = self.logic
        self.states = []
        self.logs = []
        self.accepted = []        # (published counts, true counts) of every reading taken
        self._next_s = bench.t

    def run(self, duration_s, left_rad_s, right_rad_s):
        """Command these wheel speeds for a while at the control rate."""
        bench = self.bench
        end = bench.t + duration_s
        while bench.t < end:
            if self.logic.link.ready and bench.t >= self._next_s:
                self._next_s += self.period_s
                assert self.logic.wheel_command([left_rad_s, right_rad_s], bench.t) is None
                self.logic.control_step(bench.t)
            bench.tick()
            step = bench.last_step
            assert step.drop is None
            replies = {e.t_s: e for e in step.events if e.kind == LinkEventKind.ENCODERS}
            for state in step.joint_states:
                event = replies[state.t_s]
                self.accepted.append(((round(state.left_rad * K), round(state.right_rad * K)),
                                      bench.truth_at_e[event.t_s - event.rtt_s]))
            self.states += step.joint_states
            self.logs += step.logs

    def angle_counts(self):
        """Return the last published wheel angles in counts."""
        return (round(self.states[-1].left_rad * K), round(self.states[-1].right_rad * K))


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_a_minute_of_one_percent_corrupted_bytes(seed):
    """
    Replies with 1 % of their bytes flipped: no lost board, no gap, no count jump published.

    About one encoder reply in seven comes back damaged, and a digit turned into another
    digit still parses: the bridge must retry, keep joint states coming at the poll rate
    and end on the board's exact count.
    """
    bench = Bench(latency_s=0.002, reply_timeout_s=0.1, corrupt_rate=0.01, seed=seed)
    bridge = Bridge(bench)
    bench.run(0.15)
    for left, right in [(9, 9), (9, -9), (-6, -8), (12, 4), (1, -1), (-12, -12), (3, 14),
                        (14, 14), (-9, 9), (5, -13), (10, 10), (-3, -3)]:
        bridge.run(5.0, left, right)
    bridge.run(2.0, 0.0, 0.0)
    link, tracker = bench.link, bridge.tracker
    # the noise was there and did its damage
    assert bench.corrupter.corrupted > 250
    assert link.stats.malformed_replies > 200 and link.stats.retries > 200
    # ... but the board was never lost and never stopped
    assert bench.kinds(LinkEventKind.LOST) == [] and bench.kinds(LinkEventKind.TIMEOUT) == []
    assert link.ready and bridge.logic.refused_speed_stops == 0 and tracker.stats.jumps == 0
    # (the stop that every handshake ends with aside)
    start_s = next(c[0] for c in bench.board.motor_commands if c[1:] != (0, 0))
    assert not any(c[1:] == (0, 0) for c in bench.board.motor_commands
                   if start_s < c[0] < 60.0)
    # joint states at the poll rate, never more than three periods apart
    gaps = [b.t_s - a.t_s for a, b in zip(bridge.states, bridge.states[1:])]
    assert len(bridge.states) > 0.95 * 62.0 * 30.0
    assert max(gaps) <= 3 * bridge.period_s + DT
    # no reading taken was further off the board's count than a wheel at the speed
    # limit turns in one poll period (a damaged digit jumps by thousands)
    bound = 30.0 * K * (bridge.period_s + 0.01)
    assert max(max(abs(r - t) for r, t in zip(raw, true))
               for raw, true in bridge.accepted) < bound
    # and the wheel angles end on the board's count
    assert bridge.angle_counts() == bench.board.encoder_counts
    assert bench.board.encoder_counts[0] != 0


def reconnect(bench, bridge, gap_s, power_cycle=False):
    """Lose the port for gap_s (the wheels run on), then open it again."""
    bridge.logic.on_port_closed()
    bench.connected = False
    bench.run(gap_s)
    if power_cycle:
        bench.board.power_cycle(bench.t)
    bench.connected = True
    bridge.logic.on_port_opened(bench.t)


def test_reconnect_without_a_board_reset_keeps_the_motion():
    """The wheels turned while the port was gone: the angles include that turning."""
    bench = Bench(latency_s=0.002)
    bridge = Bridge(bench)
    bench.run(0.15)
    bridge.run(2.0, 8.0, 6.0)
    before = bridge.angle_counts()
    # the board holds its last m for its 2 s auto-stop, then stops
    reconnect(bench, bridge, 3.0)
    bridge.run(1.0, 0.0, 0.0)
    assert bench.board.auto_stops == 1
    turned = [a - b for a, b in zip(bridge.angle_counts(), before)]
    assert min(turned) > 1000                    # 8 and 6 rad/s for over 2 s
    assert bridge.angle_counts() == bench.board.encoder_counts
    assert bridge.tracker.stats.continued == 1 and bridge.tracker.stats.resets == 0


def test_reconnect_after_a_board_reset_carries_on_from_the_last_angles():
    """An Arduino resets when the port opens: the break's motion is lost, no jump."""
    bench = Bench(latency_s=0.002)
    bridge = Bridge(bench)
    bench.run(0.15)
    bridge.run(2.0, 8.0, 6.0)
    bridge.run(0.5, 0.0, 0.0)
    before = bridge.angle_counts()
    reconnect(bench, bridge, 1.0, power_cycle=True)
    bridge.run(1.5, 0.0, 0.0)
    assert bench.board.encoder_counts == (0, 0)
    assert bridge.angle_counts() == before
    assert bridge.tracker.stats.resets == 1
    # the bridge took the tracker's note of the reset and logged it
    (note,) = [line for line in bridge.logs if 'encoder counts' in line.text]
    assert note.level == LogLevel.WARNING and 'reset its encoder counts' in note.text


def test_bridge_stops_on_bad_input_and_on_command_timeout():
    """A malformed command stops at once; no command for command_timeout stops too."""
    bench = Bench()
    bridge = Bridge(bench)
    bench.run(0.15)
    logic = bridge.logic
    line = logic.wheel_command([1.0], bench.t)
    assert line.level == LogLevel.WARNING and 'expected [left, right]' in line.text
    assert logic.wheel_command([math.nan, 0.0], bench.t) is not None
    assert logic.counters['rejected_commands'] == 2
    assert logic.wheel_command([4.0, 4.0], bench.t) is None
    logic.control_step(bench.t)
    bench.run(0.05)
    assert bench.board.target_counts_per_frame == (28, 28)
    t_end = bench.t + 1.5
    lines = []
    while bench.t < t_end:
        lines.append(logic.control_step(bench.t))
        bench.run(1 / 30)
    assert [x.text for x in lines if x] == ['no wheel command for 1.0 s: stopping']
    assert logic.counters['command_timeouts'] == 1
    assert bench.board.target_counts_per_frame == (0, 0)


def test_cmd_vel_takes_each_wheels_radius_multiplier():
    """cmd_vel to wheel speeds with per-wheel radii: the smaller wheel turns faster."""
    bench = Bench()
    bridge = Bridge(bench, left_wheel_radius_multiplier=0.9, right_wheel_radius_multiplier=1.1)
    bench.run(0.15)
    logic = bridge.logic
    assert logic.twist_command(0.2, 0.0, bench.t) is None
    logic.control_step(bench.t)
    bench.run(0.05)
    counts = [round(0.2 / (0.033 * k) / (2 * math.pi) * TPR * 0.033) for k in (0.9, 1.1)]
    assert counts == [47, 38]
    assert bench.board.target_counts_per_frame == tuple(counts)


def test_bridge_drops_a_silent_board_and_says_so():
    """Silent: diagnostics ERROR on the open port; then lost: drop the port with a stop."""
    bench = Bench(silent_timeout_s=0.3)
    bridge = Bridge(bench)
    bench.run(0.15)
    logic = bridge.logic
    assert logic.diagnose(bench.t)[0] == Health.ERROR        # the port was never opened
    logic.on_port_opened(bench.t)
    bench.run(0.15)
    level, _, values = logic.diagnose(bench.t)
    assert level == Health.OK and values['state'] == 'ready'
    bench.board.no_reply = True
    drop = None
    while drop is None and bench.t < 3.0:
        logic.control_step(bench.t)
        for _ in range(16):
            bench.tick()
            drop = drop or bench.last_step.drop
        if logic.link.silent:
            level, message, values = logic.diagnose(bench.t)
            assert level == Health.ERROR and values['state'] == 'silent'
            assert 'pinging it on the open port' in message
    assert drop.send_stop and 'board stopped answering' in drop.problem
    assert logic.counters['silent_board'] == 1
    logic.on_port_closed()
    line = logic.schedule_reopen(bench.t, drop.problem)
    assert line.level == LogLevel.ERROR and 'retrying in 0.5 s' in line.text
    level, message, values = logic.diagnose(bench.t)
    assert level == Health.ERROR and message.startswith('disconnected: board stopped')
