"""Issue 13: rewind and replay, every message fused at once and still in stamp order."""

import math

from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS, make_estimator
from navkf_ros.core.estimators.reorder import EstimatorSet, GYRO, RewindReplay, WHEELS
from navkf_ros.core.kinematics import Pose2D
from navkf_ros.sim.robustness_scenarios import SCENARIOS_BY_KEY, simulate_world
from navkf_ros.sim.sensor_feed import replay
import pytest

CONFIG = EstimatorConfig()


class Fusion:
    """Every estimator behind one RewindReplay, as ekf_node has them."""

    def __init__(self, w, modes=ESTIMATORS, **kwargs):
        self.ests = {m: make_estimator(m, CONFIG) for m in modes}
        for est in self.ests.values():
            est.reset(w.start, w.start_t_s)
        self.set = EstimatorSet(self.ests)
        self.rr = RewindReplay(self.set.apply, self.set.snapshot, self.set.restore, **kwargs)


def world(key):
    """Simulate one run of a named robustness case."""
    return simulate_world(SCENARIOS_BY_KEY[key], 1, CONFIG)


#: the first seconds of a world: its 5 s still start and the first turns (CPU time)
PREFIX_S = 20.0


def prefix(w, messages):
    """Keep the messages stamped in the first PREFIX_S of the world, in arrival order."""
    return [m for m in messages if m.t_s < w.start_t_s + PREFIX_S]


@pytest.mark.parametrize('key', ['reordered', 'rates_10_30'])
def test_any_arrival_order_gives_what_the_stamp_order_buffer_gives(key):
    """Up to 0.2 s of jitter: every estimator ends exactly where the hold buffer ends."""
    w = world(key)
    ref = {m: make_estimator(m, CONFIG) for m in ESTIMATORS}
    for est in ref.values():
        est.reset(w.start, w.start_t_s)
    replay(ref, prefix(w, w.arrivals(0, 0.0)), 'stamp')
    for order, jitter in ((0, 0.0), (1, 0.03), (2, 0.2)):
        messages = prefix(w, w.arrivals(order, jitter))
        if jitter:
            assert [m.t_s for m in messages] != sorted(m.t_s for m in messages)
        f = Fusion(w)
        for m in messages:
            assert f.rr.push(m.kind, m.t_s, m.a, m.b) is not None
        f.rr.release()
        assert f.rr.late == 0 and f.rr.duplicates == 0
        for mode, est in f.ests.items():
            assert est.pose == ref[mode].pose, (mode, order)
            assert est.pose_covariance == ref[mode].pose_covariance, (mode, order)
            assert est.stats == ref[mode].stats, (mode, order)


@pytest.mark.parametrize('jitter', [0.0, 0.03])
def test_nothing_waits_but_a_wheel_reading_for_its_gyro_sample(jitter):
    """A gyro sample is fused at once, a wheel reading with the gyro sample after it."""
    w = world('reordered')
    f = Fusion(w, modes=('ekf',), history_s=0.3)
    est = f.ests['ekf']
    sizes = []
    wheels = []
    for m in w.arrivals(1, jitter):
        entry = f.rr.push(m.kind, m.t_s, m.a, m.b, tag='x')
        assert entry is not None and entry.tag == 'x'
        if m.kind is WHEELS:
            wheels.append(m.t_s)
            if f.rr.is_held(entry):
                assert est.t_s is None or est.t_s < m.t_s
                continue
        else:
            assert est._track.yaw_at(m.t_s, 0.0) is not None   # in the track now
        newest_gyro = max(e.t_s for e in f.rr._entries if e.kind is GYRO)
        assert f.rr.held == sum(t > newest_gyro for t in wheels)
        sizes.append(len(f.rr))
    assert max(sizes) < 0.3 * 200 + 20  # 100 Hz gyro + 50 Hz wheels, and one snapshot step
    assert f.rr.late == 0 and f.rr.refused == 0


def test_a_held_wheel_reading_is_released_on_request():
    """Without a gyro sample after it, release() fuses the wheel reading (gyro silent)."""
    w = world('nominal')
    f = Fusion(w, modes=('ekf',))
    messages = [m for m in w.arrivals(0, 0.0) if m.t_s < w.start_t_s + 1.0]
    for m in messages:
        f.rr.push(m.kind, m.t_s, m.a, m.b)
    last = max(m.t_s for m in messages if m.kind is WHEELS)
    entry = f.rr.push(WHEELS, last + 0.5, 0.0, 0.0)   # long after the last gyro sample
    assert f.rr.is_held(entry) and f.rr.held == 1
    assert f.rr.release() == [entry] and f.rr.held == 0
    assert f.ests['ekf'].t_s == last + 0.5
    assert f.rr.push(WHEELS, last + 0.6, 0.0, 0.0, hold=False) is not None
    assert f.ests['ekf'].t_s == last + 0.6


def test_late_and_duplicate_messages_are_dropped_and_counted():
    """A message older than the history, or a stamp already in it, changes nothing."""
    w = world('nominal')
    f = Fusion(w, modes=('ekf',), history_s=0.2)
    messages = w.arrivals(0, 0.0)
    for m in messages:
        f.rr.push(m.kind, m.t_s, m.a, m.b)
    f.rr.release()
    est = f.ests['ekf']
    pose, stats = est.pose, est.stats
    last_wheel = [m for m in messages if m.kind is WHEELS][-1]
    assert f.rr.push(WHEELS, last_wheel.t_s, 99.0, -99.0) is None and f.rr.duplicates == 1
    assert f.rr.push(WHEELS, last_wheel.t_s - 1.0, 99.0, -99.0) is None and f.rr.late == 1
    assert f.rr.push(GYRO, last_wheel.t_s - 1.0, 1.0, 1.0) is None and f.rr.late == 2
    assert est.pose == pose and est.stats == stats
    with pytest.raises(ValueError):
        f.rr.push(GYRO, float('nan'), 0.0, 0.0)
    with pytest.raises(ValueError):
        RewindReplay(f.set.apply, f.set.snapshot, f.set.restore, history_s=-1.0)


def test_a_set_pose_is_not_undone_by_a_late_message():
    """After barrier() a message older than the newest fused one is dropped, not replayed."""
    w = world('nominal')
    messages = [m for m in w.arrivals(0, 0.0) if m.t_s < w.start_t_s + 8.0]
    last = messages[-1]
    late = next(m for m in reversed(messages[:-1]) if m.kind is not last.kind)
    ends = {}
    for barrier in (False, True):
        f = Fusion(w, modes=('ekf',))
        for m in messages:
            if m is not late:
                f.rr.push(m.kind, m.t_s, m.a, m.b)
        est = f.ests['ekf']
        est.set_pose(Pose2D(2.0, 3.0, 1.0))
        if barrier:
            f.rr.barrier()
        entry = f.rr.push(late.kind, late.t_s, late.a, late.b)
        ends[barrier] = (est.pose, entry, f.rr.late)
    undone, _entry, _late = ends[False]
    assert math.hypot(undone.x - 2.0, undone.y - 3.0) > 1.0   # the rewind lost the pose
    kept, entry, late_count = ends[True]
    assert (kept.x, kept.y, kept.yaw) == (2.0, 3.0, 1.0)
    assert entry is None and late_count == 1
    # the messages after it are fused as before, on from the pose set
    after = [m for m in w.arrivals(0, 0.0) if last.t_s < m.t_s < last.t_s + 1.0]
    for m in after:
        f.rr.push(m.kind, m.t_s, m.a, m.b)
    f.rr.release()
    assert est.t_s == max(m.t_s for m in after if m.kind is WHEELS)
    assert math.hypot(est.pose.x - 2.0, est.pose.y - 3.0) < 1.0


def test_snapshot_and_restore_give_back_the_whole_state():
    """After a restore the estimator goes on exactly as one that never moved on."""
    w = world('nominal')
    messages = w.arrivals(0, 0.0)
    half = len(messages) // 2
    for mode in ESTIMATORS:
        a, b = make_estimator(mode, CONFIG), make_estimator(mode, CONFIG)
        for est in (a, b):
            est.reset(w.start, w.start_t_s)
        for est in (a, b):
            for m in messages[:half]:
                feed(est, m)
        state = a.snapshot()
        for m in messages[half:half + 40]:
            feed(a, m)
        assert a.pose != b.pose
        a.restore(state)
        for est in (a, b):
            for m in messages[half:]:
                feed(est, m)
        assert a.pose == b.pose and a.stats == b.stats, mode


def feed(est, m):
    """Hand one message to an estimator."""
    if m.kind is GYRO:
        est.update_gyro(m.t_s, yaw_rad=m.a, yaw_rate_rad_s=m.b)
    else:
        est.update_wheels(m.t_s, m.a, m.b)
