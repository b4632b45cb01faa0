"""The self-test (navkf_ros.core.calibration.selftest) names each wiring fault (pure)."""

import math

from calibration_sim import GEOMETRY, make_sim
from navkf_ros.core.calibration.selftest import analyse, SelfTest
from navkf_ros.core.calibration.step_response import counts_per_frame
from navkf_ros.core.calibration.wiring_findings import FAULT, summary
from navkf_ros.core.kinematics import AngleUnwrapper, ticks_to_angle
from navkf_ros.devices.motor_board import FIRMWARE_MIN_COUNTS, ROSArduinoBridgeProtocol
from navkf_ros.sim.firmware_pid import PidWheelDrive
from navkf_ros.sim.gyro_model import GyroErrorModel, GyroSensorModel
from navkf_ros.sim.wiring_faults import WiredPlant, WiringFaults
import pytest

PID_RATE = 30.0
TPR = GEOMETRY.ticks_per_rev


def run_selftest(faults, sent=None):
    """
    Run the whole self-test on the firmware's PID through ``faults``; return it.

    ``sent`` maps a wheel command [rad/s] to the counts the bridge sends (default: plain
    rounding).
    """
    sent = sent or (lambda c: counts_per_frame(c, TPR, PID_RATE))
    sim = make_sim(e_d=1.002, e_b=1.01)
    plant = WiredPlant(sim, faults, TPR)
    drive = PidWheelDrive(plant)
    gyro = GyroSensorModel(GyroErrorModel(), seed=4)
    ladder = [ticks_to_angle(c, TPR) * PID_RATE for c in range(1, 6)]
    test = SelfTest(ladder_rad_s=ladder)
    unwrap = AngleUnwrapper()
    t, period = 0.0, 1.0 / PID_RATE
    while t < 300.0:
        left, right = plant.encoder_counts
        command = test.step(t, ticks_to_angle(left, TPR), ticks_to_angle(right, TPR))
        if command is None:
            break
        drive.set_targets(*(sent(c) for c in command))
        drive.frame()
        yaw0 = sim.pose.yaw
        sim.advance(period)
        t += period
        reading = gyro.sample(period, plant.gyro_rate((sim.pose.yaw - yaw0) / period))
        test.feed_gyro(t, unwrap.update(-reading.angle_rad), -reading.rate_rad_s)
    assert test.phase is None, 'the self-test did not end'
    return test, sim


def findings_of(faults):
    """Return (findings, the test, the simulator) of a self-test through ``faults``."""
    test, sim = run_selftest(faults)
    return analyse(test, GEOMETRY.wheel_radius_m, GEOMETRY.wheel_separation_m, TPR,
                   PID_RATE, gyro_invert=True), test, sim


def faults_text(findings):
    """Return the messages of the faults, one string."""
    return ' | '.join(f.message for f in findings if f.status == FAULT)


def test_a_correctly_wired_robot_passes_and_the_board_minimum_is_found():
    """No fault; the firmware's PID does not start a wheel below 3 counts per frame."""
    findings, _, _ = findings_of(WiringFaults())
    assert summary(findings) == 0, faults_text(findings)
    minimum = [f for f in findings if f.check.endswith('smallest command')]
    assert [f.params['/**']['board_min_counts'] for f in minimum] == [3, 3]
    assert {f.check for f in findings} >= {'gyro', 'encoders at rest', 'gyro sign',
                                           'turn ratio', 'left step', 'right step'}


def test_the_board_minimum_is_what_the_bridge_sent_not_what_was_asked():
    """
    The minimum written is what motor_bridge sent, not the ladder step asked for.

    Through the bridge's raise-or-zero rule (minimum 3) a ladder step of 2 counts is sent
    as 3 and moves the wheel: the minimum written is 3, and the finding says so (before,
    the self-test wrote 2 here, which the firmware does not start from rest).
    """
    codec = ROSArduinoBridgeProtocol(TPR, PID_RATE, FIRMWARE_MIN_COUNTS)
    test, _ = run_selftest(WiringFaults(), sent=codec.wheel_speed_to_counts_per_frame)
    findings = analyse(test, GEOMETRY.wheel_radius_m, GEOMETRY.wheel_separation_m, TPR,
                       PID_RATE, True, codec.wheel_speed_to_counts_per_frame,
                       FIRMWARE_MIN_COUNTS)
    minimum = [f for f in findings if f.check.endswith('smallest command')]
    assert [f.params['/**']['board_min_counts'] for f in minimum] == [3, 3]
    for finding in minimum:
        assert '2 counts per PID frame, sent as 3' in finding.message, finding.message
        assert 'board_min_counts 1 to measure below it' in finding.message, finding.message


@pytest.mark.parametrize('faults, fragment', [
    (WiringFaults(swap_motors=True), 'MOTORS are swapped'),
    (WiringFaults(swap_encoders=True), 'ENCODER cables are swapped'),
    (WiringFaults(reverse_motor='left'), 'left MOTOR is reversed'),
    (WiringFaults(reverse_motor='right'), 'right MOTOR is reversed'),
    (WiringFaults(reverse_encoder='left'), 'left ENCODER is reversed'),
    (WiringFaults(reverse_encoder='right'), 'right ENCODER is reversed'),
    (WiringFaults(invert_gyro=True), 'gyro is inverted'),
    (WiringFaults(true_ticks_per_rev=2 * TPR), 'ticks_per_rev 2640'),
])
def test_each_wiring_fault_is_named(faults, fragment):
    """Each single wiring fault fails the self-test with a finding that names it."""
    findings, _, _ = findings_of(faults)
    assert summary(findings) == 1
    assert fragment in faults_text(findings)


@pytest.mark.parametrize('faults', [WiringFaults(reverse_encoder='left'),
                                    WiringFaults(reverse_motor='right')])
def test_a_runaway_wheel_is_stopped_at_once_and_nothing_else_runs(faults):
    """The firmware's PID runs away on a reversed wheel: stopped within a few frames."""
    _, test, _ = findings_of(faults)
    runaway = [p for p in test.phases if p.runaway]
    assert len(runaway) == 1
    assert runaway[0].stopped_at_s < 0.5
    after = test.phases[test.phases.index(runaway[0]) + 1:]
    assert after and all(p.skipped for p in after)


def test_the_gyro_invert_fix_is_the_opposite_of_the_current_setting():
    """An inverted gyro: the finding sets gyro_driver invert to the other value."""
    findings, _, _ = findings_of(WiringFaults(invert_gyro=True))
    fix = [f.params for f in findings if f.check == 'gyro sign'][0]
    assert fix == {'gyro_driver': {'invert': False}}
    assert math.isfinite(len(findings))


@pytest.mark.parametrize('faults', [
    WiringFaults(swap_encoders=True), WiringFaults(reverse_encoder='left'),
    WiringFaults(true_ticks_per_rev=2 * TPR), WiringFaults(invert_gyro=True),
    WiringFaults(swap_motors=True, reverse_motor='right')])
def test_rewiring_at_run_time_carries_the_counts_and_heading_on(faults):
    """rewire(): no jump in the counts or the gyro's heading; from then on, wired anew."""
    sim = make_sim()
    plant = WiredPlant(sim, WiringFaults(), TPR)
    plant.set_wheel_targets(3.0, 5.0)
    sim.advance(2.0)
    counts, heading = plant.encoder_counts, plant.gyro_yaw(sim.gyro_truth.yaw_rad)
    plant.rewire(faults)
    assert plant.encoder_counts == counts
    assert plant.gyro_yaw(sim.gyro_truth.yaw_rad) == pytest.approx(heading, abs=1e-12)
    # Now wired as a fresh WiredPlant with these faults: the same changes from here.
    fresh = WiredPlant(sim, faults, TPR)
    before_fresh, before = fresh.encoder_counts, plant.encoder_counts
    yaw_fresh = fresh.gyro_yaw(sim.gyro_truth.yaw_rad)
    plant.set_wheel_targets(3.0, 5.0)
    sim.advance(1.0)
    assert [a - b for a, b in zip(plant.encoder_counts, before)] == \
        [a - b for a, b in zip(fresh.encoder_counts, before_fresh)]
    assert plant.gyro_yaw(sim.gyro_truth.yaw_rad) - heading == pytest.approx(
        fresh.gyro_yaw(sim.gyro_truth.yaw_rad) - yaw_fresh, abs=1e-12)
    plant.rewire(WiringFaults())
    assert plant.faults == WiringFaults() and plant.ticks_per_rev == TPR
