"""Issue 22: the cases built from real robots (MEMS gyro, grass, wall push), pure core."""

import math

from navkf_ros.bench import cli
from navkf_ros.bench.robustness import coverage_counts
from navkf_ros.core.estimators import EstimatorConfig, make_estimator
from navkf_ros.core.estimators.gyro_input import GyroInputChooser, has_orientation
from navkf_ros.core.estimators.gyro_track import GyroTrack
from navkf_ros.core.estimators.reorder import GYRO, WHEELS
from navkf_ros.core.estimators.standstill import StandstillDetector
from navkf_ros.sim.robustness_scenarios import SCENARIOS_BY_KEY, simulate_world
from navkf_ros.sim.sensor_feed import replay
import pytest

CONFIG = EstimatorConfig()


def final_errors(key, seed, names=('gyro', 'gyrodometry', 'kf', 'ekf')):
    """Run the estimators through one world; return their final errors and the EKF."""
    w = simulate_world(SCENARIOS_BY_KEY[key], seed, CONFIG)
    ests = {n: make_estimator(n, CONFIG) for n in names}
    for e in ests.values():
        e.reset(w.start, w.start_t_s)
    outs = replay(ests, w.arrivals(0))
    truth = w.truth[outs['ekf'][-1].t_s]
    err = {n: math.hypot(e.pose.x - truth.x, e.pose.y - truth.y) for n, e in ests.items()}
    return w, err, ests['ekf'], outs['ekf']


# ---------------------------------------------------------------- the worlds

def test_the_new_cases_are_what_their_names_say():
    """MEMS: rate only in 1/64 deg/s steps at 10 Hz; grass: short turns; pushes: spinning."""
    w = simulate_world(SCENARIOS_BY_KEY['mems_gyro'], 1, CONFIG)
    gyro = [m for m in w.messages if m.kind == GYRO]
    assert all(m.a is None and m.b is not None for m in gyro)   # no orientation
    lsb = math.radians(1.0 / 64.0)
    assert all(abs(m.b / lsb - round(m.b / lsb)) < 1e-6 for m in gyro)
    n_w = sum(m.kind == WHEELS for m in w.messages)
    assert len(gyro) == pytest.approx(n_w, rel=0.02)
    assert 0.02 <= abs(math.degrees(w.gyro.bias_rad_s)) <= 0.1

    g = simulate_world(SCENARIOS_BY_KEY['grass'], 1, CONFIG)
    assert 1.8 <= g.odometry.turn_scale <= 2.2
    assert 1.0 / 0.87 <= g.odometry.radius_scale <= 1.0 / 0.81 + 0.01
    end = g.truth[max(g.truth)]
    assert math.hypot(end.x - g.start.x, end.y - g.start.y) < 0.5   # back near its start

    p = simulate_world(SCENARIOS_BY_KEY['wall_push'], 1, CONFIG)
    wheel = [m for m in p.messages if m.kind == WHEELS]
    sep, r = CONFIG.wheel_separation_m, CONFIG.wheel_radius_m
    turn_enc = ((wheel[-1].b - wheel[-1].a) - (wheel[0].b - wheel[0].a)) * r / sep
    turn_true = p.truth[wheel[-1].t_s].yaw - p.start.yaw
    assert abs(turn_enc - turn_true) > 2.0   # the wheels turned radians the base did not


# ---------------------------------------------------------------- the targets' mechanisms

@pytest.mark.parametrize('key', ['mems_gyro', 'wall_push'])
def test_the_ekf_learns_a_mems_bias_at_rest_and_beats_the_raw_gyro(key):
    """0.02-0.1 deg/s of bias against a 30 deg/h prior: learned, not locked out."""
    w, err, ekf, outs = final_errors(key, 1)
    stats = ekf.stats
    assert stats['zupt_updates'] >= 1
    assert abs(stats['gyro_bias_rad_s'] - w.gyro.bias_rad_s) < 0.25 * abs(w.gyro.bias_rad_s)
    assert stats['bias_prior_widened'] >= 1        # 0.08 deg/s is beyond the prior's gate
    assert any(e.kind == 'standstill' and 'widened' in e.text for e in ekf.events)
    assert err['ekf'] <= 0.8 * min(err['gyro'], err['gyrodometry'], err['kf'])


def test_on_grass_the_ekf_follows_the_gyro_through_skidding_turns():
    """Wheels read half of every turn: the heading stays the gyro's, the turns are counted."""
    w, err, ekf, outs = final_errors('grass', 1)
    stats = ekf.stats
    assert stats['skid_windows'] >= 3 and stats['slip_intervals'] >= 1
    worst = max(abs(o.pose.yaw - w.truth[o.t_s].yaw) for o in outs)
    assert worst < math.radians(2.0)
    assert err['ekf'] <= 0.8 * min(err['gyro'], err['gyrodometry'], err['kf'])
    assert stats['wheelbase_scale'] < 0.8   # it learned that the wheels' turning reads short


def test_wall_pushes_are_slip_intervals_and_a_run_of_rejections_widens_with_a_warning():
    """Wheels spinning in place against a wall: rejected, counted, never a silent lock-out."""
    w, err, ekf, outs = final_errors('wall_push', 2, names=('gyro', 'ekf'))
    stats = ekf.stats
    assert stats['slip_intervals'] >= 3
    assert stats['comparisons_rejected'] >= 5 and stats['calibration_widened'] >= 1
    assert any(e.kind == 'heading comparison' for e in ekf.events)
    seqs = [e.seq for e in ekf.events]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    assert abs(ekf.pose.yaw - w.truth[outs[-1].t_s].yaw) < math.radians(2.0)
    inside, samples = coverage_counts(outs, w.truth)
    assert inside >= 0.9 * samples


def test_standstill_needs_a_quiet_gyro_and_learns_a_noisier_one():
    """Wheels at rest and a gyro that turns is not a standstill; a noisy part is learned."""
    import random
    rng = random.Random(4)
    arw = 1e-4
    det = StandstillDetector(0.5, arw * arw)
    dt = 0.1
    still = [det.update(0.1 * (k + 1), dt, rng.gauss(0.0, 3.0 * arw) * math.sqrt(dt), 0.0)
             for k in range(30)]
    assert not any(still[:4]) and all(still[10:])
    assert det.learned_arw2 == pytest.approx(9.0 * arw * arw, rel=0.5)
    pushed = [det.update(3.0 + 0.1 * k, dt, 0.02 * math.sin(k) * dt, 0.0) for k in range(10)]
    assert not any(pushed[5:]) and det.rejected_by_scatter > 0
    assert not det.update(0.0, dt, 0.0, 0.0)      # the wheels move


# ---------------------------------------------------------------- gyro_input auto

def test_gyro_input_auto_takes_the_orientation_when_there_is_one():
    """One rule: imu/data if it has a publisher, its orientation if present, else the rate."""
    assert has_orientation((0.0, 0.0, 0.1, 0.99), 0.01)
    assert not has_orientation((0.0, 0.0, 0.0, 0.0), 0.0)
    assert not has_orientation((0.0, 0.0, 0.0, 1.0), -1.0)
    early = GyroInputChooser('auto')    # no graph yet: the first topic heard, only it
    assert early.take('imu/data_raw', False) == 'rate'
    assert early.take('imu/data', True) is None
    early.set_publishers(1, 1)
    assert early.take('imu/data', True) == 'angle' and early.take('imu/data_raw', False) is None
    c = GyroInputChooser('auto')
    c.set_publishers(1, 1)
    assert c.take('imu/data_raw', False) is None     # the other topic: fused once
    assert c.take('imu/data', True) == 'angle' and c.changed
    c.acknowledge()
    assert c.take('imu/data', False) == 'rate' and c.changed
    assert 'angular_velocity.z of imu/data' in c.describe()
    c.set_publishers(0, 1)
    assert c.take('imu/data_raw', False) == 'rate'
    assert GyroInputChooser('angle').take('imu/data', False) is None
    # the topics a node subscribes to: all of the setting's until one has a publisher,
    # then only the one taken (a driver publishing both is received once)
    listen = GyroInputChooser('auto')
    assert listen.listened() == ('imu/data', 'imu/data_raw')
    listen.set_publishers(1, 1)
    assert listen.listened() == ('imu/data',)
    listen.set_publishers(0, 1)
    assert listen.listened() == ('imu/data_raw',)
    listen.set_publishers(0, 0)
    assert listen.listened() == ('imu/data', 'imu/data_raw')
    assert GyroInputChooser('rate').listened() == ('imu/data_raw',)
    assert GyroInputChooser('rate').take('imu/data_raw', True) == 'rate'
    with pytest.raises(ValueError):
        GyroInputChooser('both')

    track = GyroTrack('auto', 0.2)
    track.add(0.0, yaw_rad=0.1)
    track.add(0.01, yaw_rad=0.2)
    assert track.kind == 'angle' and track.yaw_at(0.01, 0.0) == pytest.approx(0.2)
    segment = track.segment
    track.add(0.02, yaw_rate_rad_s=1.0)     # a change of kind starts a new segment
    assert track.kind == 'rate' and track.segment == segment + 1


@pytest.mark.timeout(120)
def test_robustness_bench_runs_the_new_cases(capsys):
    """The bench on a short variant: the new cases, their targets and coverage printed."""
    rc = cli.main(['robustness', '--seeds', '1', '--orders', '1', '--cases', 'mems_gyro',
                   'wall_push', '--nees-runs', '0', '--workers', '1'])
    out = capsys.readouterr().out
    assert rc == 0
    assert '| mems_gyro |' in out and '| wall_push |' in out
    assert '0.8 x best of' in out and '95 % ellipse >= 90 %' in out
    assert 'What the EKF learned' in out and 'bias prior widened' in out


def test_a_stops_first_moment_does_not_widen_the_bias_prior():
    """table2 sim2, seed 1015: a 20 ms standstill's angle steps once turned the EKF 64 deg."""
    from navkf_ros.bench.table2.runs import calibrate, simulate_run
    from navkf_ros.bench.table2.scenarios import SCENARIOS
    from navkf_ros.sim.error_models import ErrorModel
    model = ErrorModel()
    config, spin = calibrate(model, model.estimator_config(gyro_input='angle'), 1)
    run = simulate_run(SCENARIOS[1], 1015, model, config, separation_m=spin.separation_m)
    assert run.position_error_m['ekf'] < 1.2 * run.position_error_m['perfect']
    assert run.heading_error_rad['ekf'] < math.radians(0.2)
