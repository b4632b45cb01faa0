"""The ROSArduinoBridge board emulator: firmware behaviour on bytes, over the simulator."""

import math

from hypothesis import given, settings, strategies as st
from navkf_ros.devices.motor_board import MalformedReply, ROSArduinoBridgeProtocol
from navkf_ros.sim.motor_board_emulator import MotorBoardEmulator
from navkf_ros.sim.simulator import (
    MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator)
import pytest

TPR = 1320
PID_HZ = 30.0
FRAME_S = 0.033         # the firmware's PID_INTERVAL for PID_RATE 30: 1000 // 30 ms


def make_board(**kwargs):
    """Emulator over an ideal simulated robot (no odometry errors)."""
    plant = RobotSimulator(RobotGeometry(ticks_per_rev=TPR), MotorModel(),
                           OdometryErrorModel.ideal(), seed=1)
    return MotorBoardEmulator(plant, ticks_per_rev=TPR, pid_rate_hz=PID_HZ, **kwargs)


def run(board, duration_s, t0_s=0.0, dt_s=0.005):
    """Advance plant and board together, as the emulator's owner does; return the end time."""
    t = t0_s
    for _ in range(int(round(duration_s / dt_s))):
        board.plant.advance(dt_s)
        t += dt_s
        board.tick(t)
    return t


def ask(board, line, t_s):
    """Send one command line at t_s and return its reply line."""
    board.feed(line, t_s)
    return board.tick(t_s)


def test_m_sets_wheel_targets_from_next_pid_frame():
    """Ideal PID: m L R gives L * 2 pi / ticks_per_rev / 33 ms rad/s, from the next frame."""
    board = make_board(firmware_pid=False)
    board.tick(0.0)                     # first PID frame at t = 0
    assert ask(board, b'm 44 -22\r', 0.01) == b'OK\r\n'
    assert board.plant.wheel_targets_rad_s == (0.0, 0.0)
    board.tick(0.0329)
    assert board.plant.wheel_targets_rad_s == (0.0, 0.0)
    board.tick(FRAME_S)
    left, right = board.plant.wheel_targets_rad_s
    assert left == pytest.approx(44 / FRAME_S * 2 * math.pi / TPR)
    assert right == pytest.approx(-22 / FRAME_S * 2 * math.pi / TPR)
    assert board.target_counts_per_frame == (44, -22)
    assert board.motor_commands == [(0.01, 44, -22)]


def test_m_zero_stops_at_once():
    """A command m 0 0 stops without waiting for a frame."""
    board = make_board()
    board.tick(0.0)
    ask(board, b'm 10 10\r', 0.0)
    run(board, 0.5)
    assert board.plant.wheel_targets_rad_s != (0.0, 0.0)
    assert ask(board, b'm 0 0\r', 0.5) == b'OK\r\n'
    assert board.plant.wheel_targets_rad_s == (0.0, 0.0)


def test_wheel_speed_follows_the_quantised_target():
    """Ideal PID: counts per 33 ms frame on the encoders match the m argument after the lag."""
    board = make_board(firmware_pid=False)
    board.tick(0.0)
    ask(board, b'm 20 -35\r', 0.0)
    t = run(board, 1.0)
    start = board.plant.encoder_counts
    t = run(board, 1.0, t)
    end = board.plant.encoder_counts
    assert (end[0] - start[0]) * FRAME_S == pytest.approx(20, abs=0.1)
    assert (end[1] - start[1]) * FRAME_S == pytest.approx(-35, abs=0.1)


def test_pid_frames_are_whole_milliseconds():
    """PID_RATE 30 runs 1000 // 30 = 33 ms frames: 30.30 per second, not 30."""
    board = make_board()
    board.tick(0.0)
    run(board, 3.31, dt_s=0.001)
    assert board.frame_s == pytest.approx(0.033)
    assert board.pid_frames == 101           # frames at 0, 33 ms, ..., 3300 ms


def _moved_from_rest(board, line, seconds=2.0):
    """Send one m line to a board at rest, run it; return the counts moved (via e)."""
    proto = ROSArduinoBridgeProtocol(TPR, PID_HZ)
    board.tick(0.0)
    start = proto.parse_encoders(ask(board, b'e\r', 0.0))
    assert ask(board, line, 0.0) == b'OK\r\n'
    t = run(board, seconds)
    end = proto.parse_encoders(ask(board, b'e\r', t))
    return end[0] - start[0], end[1] - start[1]


def test_two_counts_per_frame_do_not_start_a_wheel_from_rest():
    """As on the firmware: m 2 2 changes no PWM (20 * 2 / 50 = 0), the wheels stay still."""
    board = make_board()
    assert _moved_from_rest(board, b'm 2 2\r') == (0, 0)
    assert board.pwm == (0, 0)
    assert board.target_counts_per_frame == (2, 2)


def test_three_counts_per_frame_do():
    """As on the firmware: m 3 3 (and m 3 4) move both wheels forward."""
    for line in (b'm 3 3\r', b'm 3 4\r', b'm -3 -3\r'):
        board = make_board()
        left, right = _moved_from_rest(board, line)
        sign = -1 if line.startswith(b'm -') else 1
        assert sign * left > 0 and sign * right > 0, line


def test_running_wheels_settle_near_the_target_and_lag_a_stop_command():
    """The PID holds a running wheel within about 2 counts per frame of its target."""
    board = make_board()
    board.tick(0.0)
    ask(board, b'm 30 -30\r', 0.0)
    t = run(board, 1.5)
    ask(board, b'm 30 -30\r', t)          # a host repeats its m within the 2 s auto-stop
    t = run(board, 0.5, t)
    start = board.plant.encoder_counts
    t = run(board, 1.0, t)
    end = board.plant.encoder_counts
    per_frame = [(e - s) * FRAME_S for e, s in zip(end, start)]
    assert abs(per_frame[0] - 30) < 2.5 and abs(per_frame[1] + 30) < 2.5
    # a lower target is followed only as fast as the error drives the PWM down
    pwm_before = board.pwm
    ask(board, b'm 5 -5\r', t)
    t = run(board, 2 * FRAME_S, t)
    assert 0 < pwm_before[0] - board.pwm[0] < pwm_before[0] - 5


def test_u_sets_the_gains_until_the_next_reset():
    """The gains of u Kp:Kd:Ki:Ko take effect; a power cycle goes back to the power-up gains."""
    board = make_board()
    board.tick(0.0)
    assert ask(board, b'u 60:0:0:50\r', 0.0) == b'OK\r\n'
    assert board.pid_gains == (60, 0, 0, 50)
    # with Kp 60, 1 count per frame of error moves the PWM (60 / 50 = 1)
    ask(board, b'm 1 1\r', 0.0)
    t = run(board, 2.0)
    assert min(board.plant.encoder_counts) > 0
    assert ask(board, b'u 1:1:1:0\r', t) == b'Invalid Command\r\n'   # would divide by 0
    board.power_cycle(t)
    assert board.pid_gains == (20, 12, 0, 50)
    t = run(board, 1.2, t)                  # the wheels coast to rest while it boots
    before = board.plant.encoder_counts
    ask(board, b'm 2 2\r', t)
    t = run(board, 2.0, t)
    assert board.plant.encoder_counts == before


def test_power_up_gains_are_a_parameter():
    """The firmware's compiled-in gains differ between robots."""
    board = make_board(pid_gains=(100, 0, 0, 50))
    assert board.pid_gains == (100, 0, 0, 50)
    left, right = _moved_from_rest(board, b'm 1 1\r')
    assert left > 0 and right > 0


def test_motors_held_stopped_until_the_first_m_after_a_reset():
    """Encoder reads and u after a reset move nothing; only an m does."""
    board = make_board(boot_s=0.0)
    board.tick(0.0)
    for i in range(20):
        ask(board, b'e\r', 0.1 * i)
        ask(board, b'u 20:12:0:50\r', 0.1 * i)
    run(board, 2.0)
    assert board.plant.encoder_counts == (0, 0) and board.pwm == (0, 0)


def test_e_replies_the_plant_counts():
    """The e command answers the plant's integer counts, left then right."""
    board = make_board()
    board.tick(0.0)
    ask(board, b'm 15 30\r', 0.0)
    t = run(board, 0.7)
    left, right = board.plant.encoder_counts
    assert left > 0 and right > left
    assert ask(board, b'e\r', t) == b'%d %d\r\n' % (left, right)


def test_e_wraps_at_32_bit():
    """Counters are C longs: past 2**31 - 1 they continue at -2**31."""
    board = make_board()
    board.set_counts(2**31 - 5, -2**31 + 3)
    board.tick(0.0)
    ask(board, b'm 30 -30\r', 0.0)
    t = run(board, 0.5)
    proto = ROSArduinoBridgeProtocol(TPR, PID_HZ)
    left, right = proto.parse_encoders(ask(board, b'e\r', t))
    plant_left, plant_right = board.plant.encoder_counts
    assert left == plant_left + 2**31 - 5 - 2**32
    assert right == plant_right - 2**31 + 3 + 2**32
    assert left < 0 < right


def test_r_resets_counts_and_stops():
    """r: counts restart from zero and the PID is reset (motors stop)."""
    board = make_board()
    board.tick(0.0)
    ask(board, b'm 30 30\r', 0.0)
    t = run(board, 0.5)
    assert ask(board, b'r\r', t) == b'OK\r\n'
    assert ask(board, b'e\r', t) == b'0 0\r\n'
    assert board.plant.wheel_targets_rad_s == (0.0, 0.0)


def test_b_u_and_chunked_input():
    """The b command answers the baud, u is accepted; bytes may arrive one at a time."""
    board = make_board(baud=115200)
    for byte in b'b\r':
        board.feed(bytes([byte]), 0.0)
    assert board.tick(0.0) == b'115200\r\n'
    assert ask(board, b'u 1:2:3:4\r', 0.0) == b'OK\r\n'
    assert board.pid_gains == (1, 2, 3, 4)
    # a host that terminates lines with CR LF is still understood
    assert ask(board, b'\nb\r', 0.0) == b'115200\r\n'


@pytest.mark.parametrize('line', [
    b'x', b'', b'E', b'ex', b'm', b'm 1', b'm 1 2 3', b'm a b', b'm 1.5 2', b'm  1 2',
    b'm 40000 0', b'u 1:2:3', b'o 100 100', b'\xff\xfe', b'e' * 100])
def test_anything_else_is_invalid_command(line):
    """Malformed lines get Invalid Command and change nothing."""
    board = make_board()
    board.tick(0.0)
    assert ask(board, line + b'\r', 0.0) == b'Invalid Command\r\n'
    assert board.target_counts_per_frame == (0, 0)
    assert board.invalid_commands == 1


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=80))
def test_arbitrary_bytes_one_reply_per_line(data):
    """Whatever arrives, every CR-terminated line gets exactly one reply line."""
    board = make_board()
    board.tick(0.0)
    board.feed(data, 0.0)
    out = board.tick(0.0)
    assert out.count(b'\r\n') == data.count(b'\r')
    assert board.replies_sent == data.count(b'\r')


def test_auto_stop_after_2000_ms_without_m():
    """No m for 2 s stops the motors; any m restarts the timer."""
    board = make_board()
    board.tick(0.0)
    ask(board, b'm 10 10\r', 0.0)
    t = run(board, 1.5)
    ask(board, b'm 10 10\r', t)              # keeps it alive
    t = run(board, 1.9, t)
    assert board.plant.wheel_targets_rad_s != (0.0, 0.0)
    assert board.auto_stops == 0
    t = run(board, 0.2, t)
    assert board.plant.wheel_targets_rad_s == (0.0, 0.0)
    assert board.auto_stops == 1
    t = run(board, 0.5, t)
    assert board.plant.wheel_speeds_rad_s == (pytest.approx(0.0, abs=1e-3),) * 2


def test_reply_latency():
    """Replies come out reply_latency_s after the command line, in order."""
    board = make_board(reply_latency_s=0.02)
    board.feed(b'b\re\r', 1.0)
    assert board.tick(1.01) == b''
    assert board.tick(1.02) == b'57600\r\n0 0\r\n'


def test_no_reply_fault_still_executes():
    """A dead TX line: the board obeys but answers nothing."""
    board = make_board()
    board.no_reply = True
    board.tick(0.0)
    assert ask(board, b'm 10 10\r', 0.0) == b''
    board.tick(1.0 / PID_HZ)
    assert board.plant.wheel_targets_rad_s != (0.0, 0.0)
    board.no_reply = False
    assert ask(board, b'b\r', 0.1) == b'57600\r\n'


def test_garbage_replies_are_rejected_by_the_codec():
    """Injected garbage replaces a reply with a line no parser accepts."""
    proto = ROSArduinoBridgeProtocol(TPR, PID_HZ)
    board = make_board(seed=3)
    board.inject_garbage(2)
    for _ in range(2):
        reply = ask(board, b'e\r', 0.0)
        assert reply.endswith(b'\r\n')
        with pytest.raises(MalformedReply):
            proto.parse_encoders(reply)
    assert ask(board, b'e\r', 0.0) == b'0 0\r\n'
    assert board.garbage_replies_sent == 2


def test_random_garbage_and_drops_are_seeded():
    """Rates apply per reply, reproducibly for a seed."""
    outs = []
    for _ in range(2):
        board = make_board(seed=7)
        board.garbage_reply_rate = 0.3
        board.drop_reply_rate = 0.2
        outs.append(b''.join(ask(board, b'b\r', 0.0) for _ in range(200)))
        assert 20 < board.garbage_replies_sent < 100
        assert 10 < board.replies_dropped < 70
    assert outs[0] == outs[1]


def test_power_cycle():
    """A reset board forgets its counts and targets and is deaf while it boots (1 s)."""
    board = make_board()
    board.tick(0.0)
    ask(board, b'm 30 30\r', 0.0)
    t = run(board, 0.5)
    board.power_cycle(t)
    assert board.plant.wheel_targets_rad_s == (0.0, 0.0)
    assert ask(board, b'e\r', t + 0.1) == b''
    assert ask(board, b'm 30 30\r', t + 0.9) == b''
    assert board.target_counts_per_frame == (0, 0)
    assert ask(board, b'e\r', t + 1.01) == b'0 0\r\n'


def test_bad_construction():
    """Impossible settings are refused with the parameter's name."""
    plant = RobotSimulator()
    with pytest.raises(ValueError, match='ticks_per_rev'):
        MotorBoardEmulator(plant, ticks_per_rev=0)
    with pytest.raises(ValueError, match='pid_rate'):
        MotorBoardEmulator(plant, ticks_per_rev=100, pid_rate_hz=-1.0)
    with pytest.raises(ValueError, match='reply_latency'):
        MotorBoardEmulator(plant, ticks_per_rev=100, reply_latency_s=math.nan)
