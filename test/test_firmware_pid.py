"""The firmware PID model: integer arithmetic, deadband, clamp, reset, on a simulated robot."""

import math

from navkf_ros.sim.firmware_pid import c_div, FirmwarePid, PidWheelDrive
from navkf_ros.sim.simulator import RobotSimulator
import pytest

FRAME_S = 0.033   # PID_RATE 30: 1000 // 30 ms


def test_c_division_truncates_towards_zero():
    assert [c_div(a, 50) for a in (99, 40, -40, -99, 0)] == [1, 0, 0, -1, 0]
    assert c_div(7, -2) == -3
    with pytest.raises(ZeroDivisionError):
        c_div(1, 0)


def test_one_frame_follows_the_firmware_formula():
    pid = FirmwarePid()
    pid.reset(100)
    pid.target = 10
    assert pid.frame(100) == 4        # (20 * 10 - 12 * 0 + 0) / 50 = 4
    assert pid.frame(103) == 4 + 2    # moved 3: (20 * 7 - 12 * 3) / 50 = 104 / 50 = 2
    assert pid.prev_input == 3


def test_output_is_clamped_and_the_integral_frozen_while_clamped():
    pid = FirmwarePid(gains=(20, 0, 5, 1))
    pid.reset(0)
    pid.target = 100
    assert pid.frame(0) == 255
    assert pid._iterm == 0


@pytest.mark.parametrize('bad', [(20, 12, 0, 0), (20, 12, 0), (20.0, 12, 0, 50), (True, 1, 0, 1)])
def test_bad_gains_are_refused(bad):
    with pytest.raises(ValueError):
        FirmwarePid(gains=bad)


def _drive(left, right, seconds=2.0):
    sim = RobotSimulator()
    drive = PidWheelDrive(sim)
    drive.set_targets(left, right)
    for _ in range(int(seconds / FRAME_S)):
        sim.advance(FRAME_S)
        drive.frame()
    return sim, drive


def test_two_counts_per_frame_never_start_a_wheel_from_rest():
    sim, drive = _drive(2, 2)
    assert sim.encoder_counts == (0, 0)
    assert drive.pwm == (0, 0)


def test_three_counts_per_frame_move_the_wheels():
    sim, drive = _drive(3, 3)
    left, right = sim.encoder_counts
    assert left > 0 and right > 0
    assert drive.pwm[0] > 0


def test_a_running_wheel_settles_within_two_counts_of_its_target():
    sim, _ = _drive(20, -20, seconds=4.0)
    before = sim.encoder_counts
    frames = 30
    for _ in range(frames):
        sim.advance(FRAME_S)
    # plant speed held by the last PWM; counts per frame near the target
    moved = [(a - b) / frames for a, b in zip(sim.encoder_counts, before)]
    assert abs(moved[0] - 20) <= 2.5 and abs(moved[1] + 20) <= 2.5


def test_stop_resets_and_holds_the_motors():
    sim, drive = _drive(20, 20)
    drive.set_targets(0, 0)
    assert drive.pwm == (0, 0) and not drive.moving
    assert sim.wheel_targets_rad_s == (0.0, 0.0)
    assert math.isclose(drive.full_pwm_speed_rad_s, 20.0)
