"""Issue 17: the robustness cases as pure tests of the core, the reorder buffer, the bench."""

import math

from navkf_ros.bench import cli
from navkf_ros.bench.robustness import chi2_band, max_jump_m
from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS, make_estimator
from navkf_ros.core.estimators.reorder import GYRO, StampOrderBuffer, WHEELS
from navkf_ros.sim.robustness_scenarios import RobustnessScenario, SCENARIOS_BY_KEY, simulate_world
from navkf_ros.sim.sensor_feed import replay
import pytest

CONFIG = EstimatorConfig()


def world(key, seed=1):
    """Simulate one run of a named case."""
    return simulate_world(SCENARIOS_BY_KEY[key], seed, CONFIG)


def run_ekf(w, order=0, jitter=0.0, how='stamp', config=CONFIG):
    """Run the EKF through one arrival order of a world; return it and its outputs."""
    est = make_estimator('ekf', config)
    est.reset(w.start, w.start_t_s)
    outs = replay({'ekf': est}, w.arrivals(order, jitter), how)['ekf']
    return est, outs


# ---------------------------------------------------------------- the reorder buffer

def test_buffer_releases_in_stamp_order_and_a_wheel_after_the_gyro_sample_past_it():
    """Whatever the arrival order, the released sequence is the same."""
    stamps = [(GYRO, 0.01 * i) for i in range(1, 30)]
    stamps += [(WHEELS, 0.007 + 0.02 * i) for i in range(14)]
    sequences = []
    for shuffle in (lambda s: sorted(s, key=lambda m: m[1]),
                    lambda s: sorted(s, key=lambda m: m[1] + (0.03 if m[0] == GYRO else 0.0)),
                    lambda s: sorted(s, key=lambda m: (m[1] + 0.013 * ((7 * int(m[1] * 1000))
                                                                       % 3)))):
        buf = StampOrderBuffer(delay_s=0.05)
        out = []
        for kind, t in shuffle(stamps):
            push = buf.push_gyro if kind == GYRO else buf.push_wheels
            out += push(t, 1.0, 2.0)
        out += buf.flush()
        sequences.append([(r.kind, r.t_s) for r in out])
        assert len(buf) == 0 and buf.late == 0
    assert sequences[0] == sequences[1] == sequences[2]
    seq = sequences[0]
    assert len(seq) == len(stamps)
    last_gyro = -1.0
    for kind, t in seq:
        if kind == GYRO:
            last_gyro = t
        elif t < 0.28:
            assert last_gyro >= t   # the gyro sample after the wheel stamp came first


def test_buffer_drops_late_and_duplicate_messages_and_does_not_wait_for_a_dead_gyro():
    """A message older than what was released is dropped; wheels flow without a gyro."""
    buf = StampOrderBuffer(delay_s=0.05, max_wheel_lag_s=0.1)
    released = []
    for i in range(1, 40):
        released += buf.push_wheels(0.02 * i, 0.0, 0.0)
    assert released and all(r.kind == WHEELS for r in released)
    assert released[-1].t_s >= 0.78 - 0.05 - 0.1 - 0.02   # one wheel period
    assert buf.push_wheels(released[-1].t_s, 0.0, 0.0) == [] and buf.duplicates == 1
    assert buf.push_wheels(0.1, 0.0, 0.0) == [] and buf.late == 1
    with pytest.raises(ValueError):
        StampOrderBuffer(delay_s=-1.0)


def test_arrival_order_within_the_tolerance_gives_the_same_end_point():
    """Messages reordered by up to 30 ms: through the buffer the EKF ends identically."""
    w = world('rates_10_30')
    ends = [run_ekf(w, order, jitter)[0].pose for order, jitter in ((0, 0.0), (1, 0.03),
                                                                    (2, 0.03))]
    assert ends[0] == ends[1] == ends[2]
    raw = w.arrivals(1, 0.03)
    assert [m.t_s for m in raw] != sorted(m.t_s for m in raw)   # it was reordered


# ---------------------------------------------------------------- the cases themselves

def test_cases_are_what_their_names_say():
    """Rates, a moving start, a skid-steer base, a slip, a stop and bumps are simulated."""
    w = world('rates_10_30')
    n_g = sum(m.kind == GYRO for m in w.messages)
    n_w = sum(m.kind == WHEELS for m in w.messages)
    assert n_g / n_w == pytest.approx(3.0, rel=0.02)
    late = w.arrivals(0)
    gyro_first = next(m for m in late if m.kind == GYRO)
    assert late.index(gyro_first) > 0          # the IMU is 25 ms late

    moving = world('moving_start')
    t = sorted(moving.truth)
    assert math.hypot(moving.truth[t[5]].x - moving.start.x,
                      moving.truth[t[5]].y - moving.start.y) > 0.02   # driving at once

    skid = world('skid_steer')
    wheel = [m for m in skid.messages if m.kind == WHEELS]
    sep = CONFIG.wheel_separation_m
    turn_enc = ((wheel[-1].b - wheel[-1].a) - (wheel[0].b - wheel[0].a)) \
        * CONFIG.wheel_radius_m / sep
    turn_true = skid.truth[wheel[-1].t_s].yaw - skid.start.yaw
    total_abs = sum(abs((b.b - b.a) - (a.b - a.a)) for a, b in zip(wheel, wheel[1:]))
    assert total_abs * CONFIG.wheel_radius_m / sep > 1.0
    assert abs(turn_enc) > abs(turn_true) * 1.05 or abs(turn_true) < 0.5

    slip = world('slip_first_second')
    first = [m for m in slip.messages if m.kind == WHEELS and m.t_s <= 1.2]
    rolled = (first[-1].a + first[-1].b - first[0].a - first[0].b) / 2 * CONFIG.wheel_radius_m
    assert abs(rolled) < 0.01
    assert abs(slip.truth[first[-1].t_s].yaw - slip.start.yaw) > math.radians(2.5)

    stop = world('long_stop')
    stamps = sorted(stop.truth)
    still = [b - a for a, b in zip(stamps, stamps[1:])
             if math.hypot(stop.truth[b].x - stop.truth[a].x,
                           stop.truth[b].y - stop.truth[a].y) < 1e-6]
    assert sum(still) > 9.0

    with pytest.raises(ValueError):
        RobustnessScenario('bad', 'negative latency', imu_latency_s=-0.01)


# ---------------------------------------------------------------- the mechanisms

def test_a_slipping_first_second_does_not_teach_a_bias_beyond_the_prior():
    """3 deg of yaw the wheels do not see, in the first second: the bias stays in 3 sigma."""
    w = world('slip_first_second')
    est = make_estimator('ekf', CONFIG)
    est.reset(w.start, w.start_t_s)
    early = [m for m in w.arrivals(0) if m.t_s < 3.0]
    replay({'ekf': est}, early)
    limit = 3.0 * CONFIG.gyro_bias_std_rad_s
    assert abs(est.stats['gyro_bias_rad_s'] - w.gyro.bias_rad_s) < limit
    est, _ = run_ekf(w)
    assert abs(est.stats['gyro_bias_rad_s'] - w.gyro.bias_rad_s) < limit


def test_a_zupt_does_not_move_the_position():
    """Through a 10 s stop the EKF's position stands still while ZUPTs update the bias."""
    w = world('long_stop')
    est, outs = run_ekf(w)
    assert est.stats['zupt_updates'] >= 2
    moved = 0.0
    still_s = 0.0
    for a, b in zip(outs, outs[1:]):
        qa, qb = w.truth[a.t_s], w.truth[b.t_s]
        still_s = still_s + b.t_s - a.t_s if math.hypot(qb.x - qa.x, qb.y - qa.y) < 1e-9 else 0.0
        if still_s > 1.0:   # past zupt_hold and the last window that was not a stop
            moved = max(moved, math.hypot(b.pose.x - a.pose.x, b.pose.y - a.pose.y))
    assert moved < 1e-9


@pytest.mark.parametrize('key', ['skid_moving_start', 'bumps', 'moving_start'])
def test_no_single_update_jumps_by_more_than_5_cm(key):
    """The pose changes by the true motion between outputs, within 5 cm at every update."""
    w = world(key)
    est, outs = run_ekf(w)
    assert max_jump_m(outs, w.truth) < 0.05
    with pytest.raises(ValueError):
        EstimatorConfig(ekf_max_jump_m=0.0)


def test_a_large_correction_is_spread_over_steps():
    """A correction above ekf_max_jump_m reaches the position over several steps."""
    est = make_estimator('ekf', EstimatorConfig(ekf_max_jump_m=0.001))
    est._apply_position(0.0035, 0.0)
    assert est.pose.x == pytest.approx(0.001)
    assert est.stats['spread_updates'] == 1
    for i in range(4):
        est.update_wheels(0.02 * i, 0.0, 0.0)
    assert est.pose.x == pytest.approx(0.0035)


@pytest.mark.parametrize('key', ['skid_moving_start', 'moving_start'])
def test_on_a_skid_steer_or_moving_start_the_ekf_does_not_fall_behind_the_gyro(key):
    """Two robots: the EKF's final position error within 1.5 x the raw gyro's."""
    for seed in (1, 2):
        w = world(key, seed)
        estimators = {name: make_estimator(name, CONFIG) for name in ('gyro', 'ekf')}
        for est in estimators.values():
            est.reset(w.start, w.start_t_s)
        outs = replay(estimators, w.arrivals(0))
        err = {}
        for name, est in estimators.items():
            truth = w.truth[outs[name][-1].t_s]
            err[name] = math.hypot(est.pose.x - truth.x, est.pose.y - truth.y)
        assert err['ekf'] <= 1.5 * err['gyro'] + 0.01, (seed, err)


# ---------------------------------------------------------------- the bench

def test_chi2_band_brackets_the_mean():
    """The band of a mean of chi-square values contains the dof and narrows with runs."""
    lo, hi = chi2_band(3, 100)
    assert lo < 3.0 < hi
    assert hi - lo < chi2_band(3, 10)[1] - chi2_band(3, 10)[0]
    assert chi2_band(1, 100) == pytest.approx((0.74, 1.30), abs=0.02)


@pytest.mark.timeout(300)
def test_robustness_bench_runs(capsys):
    """``navkf_bench robustness`` on a tiny workload prints the table, targets, NEES."""
    rc = cli.main(['robustness', '--seeds', '1', '--orders', '2', '--cases', 'nominal',
                   'bumps', '--nees-runs', '2', '--workers', '1'])
    out = capsys.readouterr().out
    assert rc == 0
    assert '| nominal |' in out and '| bumps |' in out
    for name in ESTIMATORS:
        assert name in out
    assert 'ekf jump' in out and 'spread across orders' in out
    assert 'NEES' in out and 'x, y, yaw' in out
