"""The sensor feed: its schedule, the sign convention, stamps, and what it refuses."""

import math

from navkf_ros.core.kinematics import inverse_kinematics
from navkf_ros.sim.gyro_model import GyroErrorModel, GyroSensorModel
from navkf_ros.sim.sensor_feed import SensorFeed
from navkf_ros.sim.simulator import MotorModel, OdometryErrorModel, RobotGeometry, RobotSimulator
import pytest

GEOMETRY = RobotGeometry()


class Recorder:
    """Records what an estimator would be given."""

    def __init__(self):
        self.calls = []

    def update_gyro(self, t_s, yaw_rad=None, yaw_rate_rad_s=None):
        self.calls.append(('gyro', round(t_s, 9), yaw_rad, yaw_rate_rad_s))

    def update_wheels(self, t_s, left_rad, right_rad):
        self.calls.append(('wheels', round(t_s, 9), left_rad, right_rad))

    def stamps(self, kind):
        return [c[1] for c in self.calls if c[0] == kind]


def ideal_sim(step_s=0.001):
    # Motors that follow at once: the wheel speed is the command from the first step.
    return RobotSimulator(GEOMETRY, MotorModel(time_constant_s=0.0, max_accel_rad_s2=math.inf),
                          OdometryErrorModel.ideal(), seed=0, step_s=step_s)


def test_gyro_every_period_wheels_from_their_offset():
    """Gyro from one period after the start, wheels from the offset, 7 ms apart."""
    rec = Recorder()
    feed = SensorFeed(ideal_sim(), [rec], GyroSensorModel(GyroErrorModel.ideal()),
                      wheel_offset_s=0.007)
    feed.run_until(0.05)
    assert rec.stamps('gyro') == [0.01, 0.02, 0.03, 0.04, 0.05]
    assert rec.stamps('wheels') == [0.007, 0.027, 0.047]


def test_the_gyro_comes_first_when_both_are_due_and_the_sim_stops_at_the_last_sample():
    """At a common time the gyro is fed first; the simulator is not run past the samples."""
    rec = Recorder()
    sim = ideal_sim(step_s=0.002)
    feed = SensorFeed(sim, [rec], GyroSensorModel(GyroErrorModel.ideal()))
    feed.run_until(0.0)
    assert [c[0] for c in rec.calls] == ['wheels']
    feed.run_until(0.025)
    assert [c[0] for c in rec.calls] == ['wheels', 'gyro', 'gyro', 'wheels']
    assert sim.time_s == pytest.approx(0.02)


def test_readings_are_rep103_and_the_wheel_stamps_can_be_late():
    """Turning counter-clockwise: a positive yaw (the device's negated), wheels stamped late."""
    rec = Recorder()
    rate_rec = Recorder()
    sim = ideal_sim()
    sim.set_wheel_targets(*inverse_kinematics(0.0, 1.0, GEOMETRY.wheel_radius_m,
                                              GEOMETRY.wheel_separation_m))
    feed = SensorFeed(sim, [rec], GyroSensorModel(GyroErrorModel.ideal()),
                      wheel_offset_s=0.02, wheel_stamp_delay_s=0.003)
    feed.run_until(1.0)
    yaw = [c[2] for c in rec.calls if c[0] == 'gyro']
    assert yaw[-1] == pytest.approx(sim.pose.yaw, abs=math.radians(0.02))
    assert sim.pose.yaw == pytest.approx(1.0, abs=0.01)
    assert rec.stamps('wheels')[:2] == [0.023, 0.043]
    last = [c for c in rec.calls if c[0] == 'wheels'][-1]
    assert last[3] - last[2] > 0.0   # the right wheel runs forward in a left turn

    turning = ideal_sim()
    turning.set_wheel_targets(*sim.wheel_targets_rad_s)
    SensorFeed(turning, [rate_rec], GyroSensorModel(GyroErrorModel.ideal()),
               gyro_input='rate').run_until(0.5)
    rates = [c[3] for c in rate_rec.calls if c[0] == 'gyro']
    assert all(c[2] is None for c in rate_rec.calls if c[0] == 'gyro')
    assert rates[-1] == pytest.approx(1.0, abs=0.01)


def test_without_a_gyro_only_the_wheels_are_fed_and_a_disturbance_reaches_them():
    """``sensor=None`` feeds the encoders alone; ``wheel_disturbance`` changes what is fed."""
    rec = Recorder()
    feed = SensorFeed(ideal_sim(), [rec], wheel_offset_s=0.02,
                      wheel_disturbance=lambda t, left, right: (left, right + 1.0))
    feed.run_until(0.1)
    assert rec.stamps('gyro') == []
    assert [c[3] for c in rec.calls] == [1.0] * 5


def test_on_wheels_is_called_after_the_estimators_with_the_sample():
    """The callback sees the time and the angles the estimators were given."""
    rec = Recorder()
    seen = []
    feed = SensorFeed(ideal_sim(), [rec], on_wheels=lambda t, left, right: seen.append(
        (round(t, 9), left, right, len(rec.calls))))
    feed.run_until(0.04)
    assert seen == [(0.0, 0.0, 0.0, 1), (0.02, 0.0, 0.0, 2), (0.04, 0.0, 0.0, 3)]


def test_bad_schedules_and_a_simulator_run_past_a_sample_are_refused():
    """Periods that are not whole steps, a bad gyro input, a skipped sample: ValueError."""
    with pytest.raises(ValueError, match='gyro_period_s'):
        SensorFeed(ideal_sim(step_s=0.002), [], gyro_period_s=0.005)
    with pytest.raises(ValueError, match='wheel_period_s'):
        SensorFeed(ideal_sim(), [], wheel_period_s=0.0)
    with pytest.raises(ValueError, match='wheel_offset_s'):
        SensorFeed(ideal_sim(), [], wheel_offset_s=-0.001)
    with pytest.raises(ValueError, match='gyro_input'):
        SensorFeed(ideal_sim(), [], gyro_input='angles')
    sim = ideal_sim()
    feed = SensorFeed(sim, [Recorder()], GyroSensorModel(GyroErrorModel.ideal()))
    sim.advance(0.05)
    with pytest.raises(ValueError, match='advanced past a sample'):
        feed.run_until(0.05)
