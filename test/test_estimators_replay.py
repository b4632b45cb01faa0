"""Issue 13: rewind and replay, every message fused at once and still in stamp order."""

from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS, make_estimator
from navkf_ros.core.estimators.reorder import GYRO, RewindReplay, WHEELS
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
        self.rr = RewindReplay(self.apply, self.snapshot, self.restore, **kwargs)

    def apply(self, entry):
        if entry.kind is GYRO:
            for est in self.ests.values():
                est.update_gyro(entry.t_s, yaw_rad=entry.a, yaw_rate_rad_s=entry.b)
        else:
            entry.result = [est.update_wheels(entry.t_s, entry.a, entry.b)
                            for est in self.ests.values()]
        return True

    def snapshot(self):
        return [est.snapshot() for est in self.ests.values()]

    def restore(self, states):
        for est, state in zip(self.ests.values(), states):
            est.restore(state)


def world(key):
    """Simulate one run of a named robustness case."""
    return simulate_world(SCENARIOS_BY_KEY[key], 1, CONFIG)


@pytest.mark.parametrize('key', ['reordered', 'rates_10_30'])
def test_any_arrival_order_gives_what_the_stamp_order_buffer_gives(key):
    """Up to 0.2 s of jitter: every estimator ends exactly where the hold buffer ends."""
    w = world(key)
    ref = {m: make_estimator(m, CONFIG) for m in ESTIMATORS}
    for est in ref.values():
        est.reset(w.start, w.start_t_s)
    replay(ref, w.arrivals(0, 0.0), 'stamp')
    for order, jitter in ((0, 0.0), (1, 0.03), (2, 0.2)):
        messages = w.arrivals(order, jitter)
        if jitter:
            assert [m.t_s for m in messages] != sorted(m.t_s for m in messages)
        f = Fusion(w)
        for m in messages:
            assert f.rr.push(m.kind, m.t_s, m.a, m.b) is not None
        assert f.rr.late == 0 and f.rr.duplicates == 0
        for mode, est in f.ests.items():
            assert est.pose == ref[mode].pose, (mode, order)
            assert est.pose_covariance == ref[mode].pose_covariance, (mode, order)
            assert est.stats == ref[mode].stats, (mode, order)


def test_a_message_is_fused_at_once_and_the_history_stays_short():
    """The wheel reading just pushed is in the pose; the history keeps about history_s."""
    w = world('nominal')
    f = Fusion(w, modes=('ekf',), history_s=0.3)
    est = f.ests['ekf']
    sizes = []
    for m in w.arrivals(0, 0.0):
        entry = f.rr.push(m.kind, m.t_s, m.a, m.b, tag='x')
        assert entry is not None and entry.tag == 'x'
        if m.kind is WHEELS and entry.result[0]:
            assert est.t_s == m.t_s    # fused now, not held
        sizes.append(len(f.rr))
    assert f.rr.rewinds > 0            # wheel readings fused again after their gyro sample
    assert max(sizes) < 0.3 * 200 + 20  # 100 Hz gyro + 50 Hz wheels, and one snapshot step


def test_late_and_duplicate_messages_are_dropped_and_counted():
    """A message older than the history, or a stamp already in it, changes nothing."""
    w = world('nominal')
    f = Fusion(w, modes=('ekf',), history_s=0.2)
    messages = w.arrivals(0, 0.0)
    for m in messages:
        f.rr.push(m.kind, m.t_s, m.a, m.b)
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
        RewindReplay(f.apply, f.snapshot, f.restore, history_s=-1.0)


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
