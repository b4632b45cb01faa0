"""ekf_node as a process over real DDS, fed synthetic joint_states and imu streams."""

import math
import os
import signal
import time

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped
from harness import NodeProcess, ros_args, run_to_exit, wait_until
from nav_msgs.msg import Odometry
from navkf_ros.core.estimators import EstimatorConfig
from navkf_ros.nodes.ekf_parameters import (
    CONFIG_PARAMETERS, CONFIG_TABLE, estimator_config, parse_config_table, SPECS)
from navkf_ros.nodes.parameters import validate_value
import pytest
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger
import yaml

pytestmark = [pytest.mark.slow(seconds=48), pytest.mark.process]

# Deliberately not the defaults, so that a node ignoring its parameters is caught.
RADIUS = 0.05
SEPARATION = 0.3
BASE = {'wheel_radius': RADIUS, 'wheel_separation': SEPARATION,
        'left_wheel_joint': 'wl', 'right_wheel_joint': 'wr', 'odom_frame': 'odom_t',
        'base_frame': 'base_t', 'diagnostics_period': 0.2, 'publish_tf': False,
        'publish_rate': 0.0}   # odom at every input: the tests look for it at given stamps
PARAMS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'params')
DT = 0.02
T0 = 100.0   # stamps are synthetic: the node must go by them, not by the wall clock


def stamp(t):
    """Seconds to a builtin_interfaces/Time."""
    sec = int(math.floor(t))
    return TimeMsg(sec=sec, nanosec=int(round((t - sec) * 1e9)))


class Robot:
    """Synthetic encoder and gyro streams of a robot driving constant twists."""

    def __init__(self, ros, gyro_topic='imu/data'):
        self.ros = ros
        self.joints = ros.publisher(JointState, 'joint_states', 50)
        self.imu = ros.publisher(Imu, gyro_topic, 50)
        self.gyro_topic = gyro_topic
        self.t = T0
        self.left = self.right = 0.0
        self.yaw = 0.0          # true yaw (the encoders agree with it)
        self.gyro_extra = 0.0   # what the gyro reads on top of the truth
        self._odom = ros.subscribe(Odometry, 'odom')   # for the flow control in drive()

    def wait_connected(self):
        assert self.ros.wait_for_subscribers(self.joints, 1, 15.0)
        assert self.ros.wait_for_subscribers(self.imu, 1, 15.0)

    def send_joints(self, t, left, right, names=('wl', 'wr')):
        msg = JointState()
        msg.header.stamp = stamp(t)
        msg.name = list(names)
        msg.position = [left, right]
        self.joints.publish(msg)

    def send_gyro(self, t, yaw, rate):
        msg = Imu()
        msg.header.stamp = stamp(t)
        msg.header.frame_id = 'imu_link'
        msg.orientation.z = math.sin(0.5 * yaw)
        msg.orientation.w = math.cos(0.5 * yaw)
        msg.angular_velocity.z = rate
        if self.gyro_topic == 'imu/data_raw':
            msg.orientation_covariance[0] = -1.0
        self.imu.publish(msg)

    def _caught_up(self, t):
        last = self._odom.last()
        return last is not None and \
            last.header.stamp.sec + 1e-9 * last.header.stamp.nanosec >= t - 1e-6

    def drive(self, v, w, seconds, gyro=True, gyro_rate_extra=0.0, ordered=False, paced=True):
        """
        Publish ``seconds`` of stamps (at 4x real time) driving at (v, w).

        Never more than 5 wheel readings ahead of the node's odom (waited for up to
        1 s): on a busy machine the node falls behind 4x real time, and its queues
        (50 deep) would drop messages, or the gyro would lag past gyro_timeout.
        ``ordered``: each wheel reading only after the node published odom at the gyro
        sample of the same time (publish_on_gyro), so that the node never takes the
        two topics out of order (as it may when messages bunch up). ``paced=False``:
        all at once, without the waits (for a node that is stopped).
        """
        wl = (v - 0.5 * w * SEPARATION) / RADIUS
        wr = (v + 0.5 * w * SEPARATION) / RADIUS
        sent = []
        for _ in range(int(round(seconds / DT))):
            if paced and len(sent) >= 5:
                wait_until(lambda: self._caught_up(sent[-5]), 1.0)
            for _half in range(2):
                self.t += 0.5 * DT
                self.yaw += w * 0.5 * DT
                self.gyro_extra += gyro_rate_extra * 0.5 * DT
                if gyro:
                    self.send_gyro(self.t, self.yaw + self.gyro_extra, w + gyro_rate_extra)
            if ordered and gyro:
                wait_until(lambda: self._caught_up(self.t), 1.0)
            self.left += wl * DT
            self.right += wr * DT
            self.send_joints(self.t, self.left, self.right)
            sent.append(self.t)
            if paced:
                time.sleep(0.005)


#: with a single odometry at a stamp, the node is taken as done with it after this long
#: without any odometry [s]
QUIET_S = 1.0


def odom_at(collector, t, timeout=10.0):
    """
    Return the node's final odometry stamped ``t`` (None on timeout).

    With publish_on_gyro the node publishes at a gyro sample's stamp first and, once the
    wheel reading of the same stamp is fused, again at that stamp (the better pose; at
    most these two). A node behind the stream (a busy machine) publishes the first of
    the two while its wheels are still stamps behind, so the second is waited for: until
    it arrives, or for QUIET_S without any odometry (a stamp that gets only one).
    """
    target = stamp(t)
    if collector.wait_for(lambda m: m.header.stamp == target, timeout) is None:
        return None

    def at_t():
        return [m for m in collector.messages if m.header.stamp == target]

    deadline = time.monotonic() + timeout
    while len(at_t()) < 2 and time.monotonic() < deadline:
        arrivals = collector.arrival_times
        if time.monotonic() - arrivals[-1] >= QUIET_S:
            break
        time.sleep(0.02)
    return at_t()[-1]


def yaw_of(msg):
    q = msg.pose.pose.orientation
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def diag_values(collector, task, predicate=lambda s: True, timeout=10.0):
    """Key/values of the newest '<node>: <task>' status satisfying ``predicate``."""
    found = {}

    def check():
        for msg in reversed(collector.messages):
            for s in msg.status:
                if s.name == f'ekf_node: {task}':
                    values = {kv.key: kv.value for kv in s.values}
                    if predicate((s, values)):
                        found['status'] = (s, values)
                        return True
        return False
    assert wait_until(check, timeout), f'no {task} status as expected'
    return found['status']


def newest_status_after(collector, task, after_ns, timeout=10.0):
    """Key/values of the first '<node>: <task>' status in a message stamped after after_ns."""
    found = {}

    def check():
        for msg in collector.messages:
            stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if stamp_ns <= after_ns:
                continue
            for s in msg.status:
                if s.name == f'ekf_node: {task}':
                    found['values'] = {kv.key: kv.value for kv in s.values}
                    return True
        return False
    assert wait_until(check, timeout), f'no {task} status after the messages were sent'
    return found['values']


def start(ros, **params):
    merged = dict(BASE)
    merged.update(params)
    return NodeProcess('ekf_node', ros_args(merged), ros.domain_id)


@pytest.mark.timeout(90)
def test_odometry_covariance_comparison_set_pose_and_reset(ros):
    """Values, frames and 6x6 covariances; comparison topics; set_pose; ~/reset."""
    odom = ros.subscribe(Odometry, 'odom', 200)
    others = {m: ros.subscribe(Odometry, f'odom/{m}', 200)
              for m in ('encoder', 'gyro', 'gyrodometry', 'kf')}
    node = start(ros, mode='ekf', publish_comparison=True)
    try:
        robot = Robot(ros)
        robot.wait_connected()
        robot.drive(0.0, 0.0, 1.0)
        robot.drive(0.25, 0.0, 2.0)            # 0.5 m straight
        robot.drive(0.0, 0.0, 0.4)
        last = odom_at(odom, robot.t)
        assert last is not None, node.output()
        assert last.header.frame_id == 'odom_t' and last.child_frame_id == 'base_t'
        assert last.pose.pose.position.x == pytest.approx(0.5, abs=0.003)
        assert abs(last.pose.pose.position.y) < 0.003 and abs(yaw_of(last)) < 1e-3
        cov = list(last.pose.covariance)
        assert cov[0] > 0.0 and cov[35] > 0.0 and cov[14] == 1e6 and cov[21] == 1e6
        for i in range(6):
            for j in range(6):
                assert cov[6 * i + j] == pytest.approx(cov[6 * j + i])
        twist_cov = list(last.twist.covariance)
        assert twist_cov[0] > 0.0 and twist_cov[35] > 0.0 and twist_cov[7] == 1e6

        # The gyro now reads an extra 0.2 rad/s that the encoders do not see. (Ordered:
        # a gyro sample taken after a newer wheel reading, as the executor may do with
        # two topics on a busy machine, moves the gyro heading by up to 0.02 rad.)
        robot.drive(0.25, 0.0, 1.0, gyro_rate_extra=0.2, ordered=True)
        t_cmp = robot.t
        enc = odom_at(others['encoder'], t_cmp)
        gyro = odom_at(others['gyro'], t_cmp)
        kf = odom_at(others['kf'], t_cmp)
        assert enc is not None and gyro is not None and kf is not None
        assert abs(yaw_of(enc)) < 1e-3                      # encoders only
        assert yaw_of(gyro) == pytest.approx(0.2, abs=0.01)  # gyro heading
        assert 0.02 < yaw_of(kf) < 0.18                      # the paper's filter splits
        assert odom_at(others['gyrodometry'], t_cmp) is not None
        assert len(ros.node.get_publishers_info_by_topic('odom/ekf')) == 0

        setp = ros.publisher(PoseWithCovarianceStamped, 'set_pose', 10)
        assert ros.wait_for_subscribers(setp, 1, 10.0)
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = 'map'                           # wrong frame: ignored
        msg.pose.pose.position.x = 9.0
        setp.publish(msg)
        msg.header.frame_id = 'odom_t'
        msg.pose.pose.position.x = 2.0
        msg.pose.pose.position.y = 3.0
        msg.pose.pose.orientation.z = math.sin(0.5)
        msg.pose.pose.orientation.w = math.cos(0.5)
        msg.pose.covariance[0] = 0.04
        msg.pose.covariance[7] = 0.04
        msg.pose.covariance[35] = 0.01
        setp.publish(msg)
        time.sleep(0.5)
        robot.drive(0.0, 0.0, 0.2)
        moved = odom_at(odom, robot.t)
        assert moved.pose.pose.position.x == pytest.approx(2.0, abs=1e-6)
        assert moved.pose.pose.position.y == pytest.approx(3.0, abs=1e-6)
        assert yaw_of(moved) == pytest.approx(1.0, abs=1e-3)
        assert moved.pose.covariance[0] == pytest.approx(0.04, rel=0.01)
        assert odom_at(others['encoder'], robot.t).pose.pose.position.x == pytest.approx(2.0)

        response = ros.call(Trigger, '/ekf_node/reset', timeout=10.0)
        assert response.success
        robot.drive(0.25, 0.0, 0.4)
        after = odom_at(odom, robot.t)
        assert after.pose.pose.position.x == pytest.approx(0.25 * 0.38, abs=0.01)
        assert abs(after.pose.pose.position.y) < 0.003
        assert 'tf2_msgs' not in node.output()   # publish_tf false: no complaint
    finally:
        node.stop()


@pytest.mark.timeout(90)
def test_stamps_duplicates_out_of_order_nan_and_time_jump(ros):
    """Bad stamps and values are dropped and counted; a jump back in time resets."""
    odom = ros.subscribe(Odometry, 'odom', 200)
    diag = ros.subscribe(DiagnosticArray, '/diagnostics', 100)
    node = start(ros, mode='ekf', publish_tf=True)
    try:
        robot = Robot(ros)
        robot.wait_connected()
        robot.drive(0.0, 0.0, 0.6)
        robot.drive(0.25, 0.0, 2.0)
        t_good = robot.t
        assert odom_at(odom, t_good) is not None
        # A duplicate, a late message and NaN angles, each with wild wheel angles.
        robot.send_joints(t_good, 50.0, 50.0)
        robot.send_joints(t_good - 0.7, 80.0, -80.0)   # older than the 0.5 s history
        robot.send_joints(t_good + 0.01, float('nan'), 1.0)
        robot.send_gyro(t_good + 0.005, float('nan'), 0.0)
        robot.send_joints(t_good + 0.015, robot.left, robot.right, names=('a', 'b'))
        robot.send_joints(t_good + 0.018, robot.left + 40.0, robot.right)   # a bad digit
        robot.drive(0.0, 0.0, 0.4)
        last = odom_at(odom, robot.t)
        assert last.pose.pose.position.x == pytest.approx(0.5, abs=0.003)
        assert abs(yaw_of(last)) < 1e-3
        _, values = diag_values(diag, 'inputs', lambda sv: int(sv[1]['not_finite']) >= 2)
        assert int(values['duplicates']) >= 1
        assert int(values['out_of_order']) >= 1
        assert int(values['missing_joints']) >= 1
        _, est = diag_values(diag, 'estimator', lambda sv: int(sv[1]['wheel_outliers']) >= 1)
        assert 'gyro_bias_deg_h' in est and 'gated' in est and 'gyro_scale' in est

        # A restarted simulation: stamps and wheel angles start again from zero.
        robot.t = 1.0
        robot.left = robot.right = robot.yaw = 0.0
        robot.drive(0.0, 0.0, 0.2)
        robot.drive(0.25, 0.0, 0.8)
        restarted = odom_at(odom, robot.t)
        assert restarted is not None
        assert restarted.pose.pose.position.x == pytest.approx(0.2, abs=0.01)
        _, values = diag_values(diag, 'inputs', lambda sv: int(sv[1]['time_jumps']) >= 1)
        out = node.output()
        assert 'time jumped back' in out
    finally:
        node.stop()


@pytest.mark.timeout(90)
def test_gyro_dropout_falls_back_and_recovers_rate_input(ros):
    """gyro_input 'rate' on imu/data_raw: a gyro gap WARNs and falls back, then recovers."""
    odom = ros.subscribe(Odometry, 'odom', 200)
    diag = ros.subscribe(DiagnosticArray, '/diagnostics', 100)
    node = start(ros, mode='gyro', gyro_input='rate', gyro_timeout=0.15)
    try:
        robot = Robot(ros, gyro_topic='imu/data_raw')
        robot.wait_connected()
        robot.drive(0.0, 0.3, 1.0)
        diag_values(diag, 'inputs', lambda sv: sv[1]['gyro_in_use'] == 'True')
        # Measured from here: where the odometry started (the first wheel reading or a
        # gyro sample before it, as the two topics arrive) is not what this test is about.
        yaw_before, true_before = yaw_of(odom_at(odom, robot.t)), robot.yaw
        # The gyro goes silent; the encoders carry on (and see a 0.5 rad/s turn).
        robot.drive(0.0, 0.5, 1.0, gyro=False)
        status, values = diag_values(
            diag, 'inputs', lambda sv: sv[1]['gyro_in_use'] == 'False')
        assert status.level == DiagnosticStatus.WARN and 'gyro lost' in status.message
        yaw_gap = yaw_of(odom_at(odom, robot.t))
        # Until gyro_timeout the gyro's last rate (0.3) was extrapolated: 0.2 x 0.15 s.
        assert yaw_gap - yaw_before == pytest.approx(robot.yaw - true_before,
                                                     abs=0.2 * 0.15 + 0.01)
        # The gyro returns, reading a turn the encoders do not see.
        robot.drive(0.0, 0.0, 1.0, gyro_rate_extra=0.3)
        status, _ = diag_values(diag, 'inputs', lambda sv: sv[1]['gyro_in_use'] == 'True')
        assert status.level == DiagnosticStatus.OK
        back = odom_at(odom, robot.t)
        assert yaw_of(back) - yaw_gap == pytest.approx(0.3, abs=0.03)
        out = node.output()
        assert 'gyro lost' in out and 'gyro back' in out
    finally:
        node.stop()


@pytest.mark.timeout(90)
def test_gyro_input_auto_takes_the_rate_of_imu_data_raw_and_says_so(ros):
    """The default 'auto': only imu/data_raw publishes, its rate is taken, logged, diagnosed."""
    odom = ros.subscribe(Odometry, 'odom', 200)
    diag = ros.subscribe(DiagnosticArray, '/diagnostics', 100)
    node = start(ros, mode='ekf')
    try:
        robot = Robot(ros, gyro_topic='imu/data_raw')
        robot.wait_connected()
        robot.drive(0.0, 0.0, 1.5)
        robot.drive(0.0, 0.5, 1.0, gyro_rate_extra=0.3)   # a turn the wheels do not see
        _, values = diag_values(diag, 'inputs', lambda sv: 'imu/data_raw' in sv[1]['gyro_input'])
        assert 'angular_velocity.z of imu/data_raw (rate)' in values['gyro_input']
        assert values['gyro_in_use'] == 'True'
        # The heading followed the gyro (0.8 rad), not the wheels (0.5 rad).
        assert yaw_of(odom_at(odom, robot.t)) == pytest.approx(0.8, abs=0.05)
        _, est = diag_values(diag, 'estimator', lambda sv: 'slip_intervals' in sv[1])
        for key in ('gyro_bias_deg_h', 'gyro_scale', 'wheel_diameter_ratio', 'wheelbase_scale',
                    'comparisons_accepted', 'comparisons_rejected', 'zupt_updates',
                    'bias_prior_widened'):
            assert key in est, key
        assert 'gyro_input auto: angular_velocity.z of imu/data_raw' in node.output()
    finally:
        node.stop()


@pytest.mark.timeout(90)
def test_gyro_input_auto_subscribes_only_to_the_topic_it_takes(ros):
    """Publishers on both IMU topics: imu/data_raw's subscription goes, then comes back."""
    odom = ros.subscribe(Odometry, 'odom', 200)
    node = start(ros, mode='ekf')
    try:
        robot = Robot(ros, gyro_topic='imu/data_raw')
        data = ros.publisher(Imu, 'imu/data', 50)
        # auto takes imu/data: after a graph check the node no longer receives data_raw
        assert wait_until(lambda: data.get_subscription_count() == 1
                          and robot.imu.get_subscription_count() == 0, 20.0), node.output()
        ros.node.destroy_publisher(data)      # the orientation's source goes
        assert wait_until(lambda: robot.imu.get_subscription_count() == 1, 20.0), \
            node.output()
        robot.wait_connected()
        robot.drive(0.0, 0.0, 1.5)
        robot.drive(0.0, 0.5, 1.0, gyro_rate_extra=0.3)   # a turn the wheels do not see
        # the rate of imu/data_raw is fused again: the heading followed the gyro
        assert yaw_of(odom_at(odom, robot.t)) == pytest.approx(0.8, abs=0.05)
    finally:
        node.stop()


@pytest.mark.timeout(60)
@pytest.mark.parametrize('params, fragment', [
    ({'mode': 'particle'}, "'mode' must be one of"),
    ({'gyro_timeout': -1.0}, "'gyro_timeout'"),
    ({'wheelbase_scale_std': float('nan')}, "'wheelbase_scale_std'"),
    ({'gyro_input': 'both'}, "'gyro_input' must be one of"),
    ({'compare_window': 2.0, 'compare_window_max': 1.0}, 'compare_window_max ('),
])
def test_bad_parameter_exits_non_zero(domain_id, params, fragment):
    """A bad parameter ends the node at once with exit code 2 and a clear message."""
    proc = run_to_exit('ekf_node', ros_args(params), domain_id, timeout=30.0)
    assert proc.returncode == 2
    assert fragment in proc.stderr + proc.stdout


def test_each_estimator_parameter_sets_its_own_config_field():
    """The table maps every parameter to a distinct field; defaults are the config's."""
    fields = [row.field for row in CONFIG_PARAMETERS]
    assert len(fields) == len(set(fields))
    defaults = {spec.name: spec.default for spec in SPECS}
    assert estimator_config(defaults) == EstimatorConfig()
    for row in CONFIG_PARAMETERS:
        assert row.spec in SPECS
        assert row.spec.default == getattr(EstimatorConfig(), row.field), row.spec.name
        if isinstance(row.spec.default, str):
            continue
        value = row.spec.default + 1 if isinstance(row.spec.default, int) else \
            min(row.spec.default * 1.5 + 0.001, row.spec.max_value)
        config = estimator_config(dict(defaults, **{row.spec.name: value}))
        assert getattr(config, row.field) == value, row.spec.name


def test_config_table_rows_parse_to_their_specs():
    """A row's unit, range and description lines become the declared parameter's."""
    specs = {row.spec.name: (row.field, row.spec) for row in CONFIG_PARAMETERS}
    field, spec = specs['compare_window_max']
    assert field == 'ekf_max_window_s' and spec.unit == 's'
    assert (spec.min_value, spec.max_value, spec.exclusive_min) == (0.0, 60.0, True)
    assert spec.description.endswith('at most this long (>= compare_window)')
    assert specs['gyro_input'][1].choices == ['auto', 'angle', 'rate']
    assert specs['slip_variance'][1].exclusive_min is False
    assert specs['gate_chi2'][1].unit == ''
    assert len(specs) == len(CONFIG_TABLE.strip().splitlines()[1:]) - sum(
        line.startswith(' ') for line in CONFIG_TABLE.splitlines())


@pytest.mark.parametrize('table, fragment', [
    ('h\nzupt_hold  zupt_hold_s  s  [0, 60]\n', 'no description'),
    ('h\nzupt_hold  no_such_field  s  [0, 60]\n    x\n', 'no EstimatorConfig field'),
    ('h\nzupt_hold  zupt_hold_s  s  0..60\n    x\n', 'not understood'),
    ('h\n    x\n', 'description without a row'),
    ('h\nwheel_radius  wheel_radius_m  s\n', 'malformed'),
])
def test_config_table_rejects_a_malformed_row(table, fragment):
    """A typo in the table fails at import with the row, not as a wrong parameter."""
    with pytest.raises(ValueError, match=fragment):
        parse_config_table(table)


def test_config_errors_name_the_parameters():
    """A combination EstimatorConfig rejects is reported by the parameters' names."""
    params = dict({spec.name: spec.default for spec in SPECS}, compare_window=2.0,
                  compare_window_max=1.0)
    with pytest.raises(ValueError, match='compare_window_max') as info:
        estimator_config(params)
    assert 'ekf_' not in str(info.value)


@pytest.mark.parametrize('name, overrides', [
    ('robot.yaml', {}), ('fake_hardware.yaml', {'publish_comparison': True})])
def test_params_files_carry_every_parameter(name, overrides):
    """Both params files set every ekf_node parameter: valid, the defaults but overrides."""
    with open(os.path.join(PARAMS_DIR, name)) as fh:
        data = yaml.safe_load(fh)
    shared = data['/**']['ros__parameters']
    own = data['ekf_node']['ros__parameters']
    for spec in SPECS:
        value = own[spec.name] if spec.name in own else shared[spec.name]
        validate_value(spec, value)
        assert value == overrides.get(spec.name, spec.default), spec.name
    assert set(own) <= {spec.name for spec in SPECS}


@pytest.mark.timeout(90)
@pytest.mark.parametrize('on_gyro', [True, False])
def test_odometry_at_gyro_samples_never_goes_back_in_time(ros, on_gyro):
    """publish_on_gyro adds odom at the gyro-only stamps; stamps never decrease."""
    odom = ros.subscribe(Odometry, 'odom', 500)
    node = start(ros, mode='ekf', publish_on_gyro=on_gyro)
    try:
        robot = Robot(ros)
        robot.wait_connected()
        robot.drive(0.2, 0.5, 0.5)
        first = robot.t
        robot.drive(0.2, 0.5, 1.0)   # 50 wheel readings, 100 gyro samples
        assert odom_at(odom, robot.t) is not None, node.output()
        # Gyro samples after the last wheel reading: each one has its odom when
        # publish_on_gyro (none can come after a newer wheel reading: there is none).
        t_wheel = robot.t
        gyro_only = [t_wheel + 0.004 * k for k in (1, 2, 3)]
        for t in gyro_only:
            robot.send_gyro(t, robot.yaw + 0.5 * (t - t_wheel), 0.5)
        if on_gyro:
            assert all(odom_at(odom, t) is not None for t in gyro_only), node.output()
        else:
            robot.send_joints(gyro_only[-1] + 0.004, robot.left, robot.right)
            assert odom_at(odom, gyro_only[-1] + 0.004) is not None, node.output()
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                  for m in odom.messages]
        assert all(b >= a for a, b in zip(stamps, stamps[1:]))
        recent = [m for m in odom.messages
                  if m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec > first + 1e-4]
        distinct = len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in recent})
        if on_gyro:
            # During the drive one per gyro sample, except samples that arrive after a
            # newer wheel reading (two topics: the executor may take them in either
            # order): how many depends on the machine's load, so not asserted.
            assert distinct >= 45 + len(gyro_only), distinct
            x = [m.pose.pose.position.x for m in recent]
            assert all(b >= a - 1e-9 for a, b in zip(x, x[1:]))   # carried forward
        else:
            assert 45 <= distinct <= 52, distinct   # one per wheel reading
    finally:
        node.stop()


@pytest.mark.timeout(90)
def test_publish_rate_publishes_the_first_input_of_each_slot(ros):
    """publish_rate 25: one odom per 40 ms of stamps, however many inputs; all fused."""
    odom = ros.subscribe(Odometry, 'odom', 500)
    node = start(ros, mode='ekf', publish_rate=25.0)
    try:
        robot = Robot(ros)
        robot.wait_connected()
        robot.drive(0.2, 0.0, 0.4)
        first = robot.t
        robot.drive(0.2, 0.0, 2.0)   # 100 wheel readings and 200 gyro samples
        assert wait_until(lambda: odom.last() is not None and odom.last().header.stamp.sec
                          + 1e-9 * odom.last().header.stamp.nanosec > robot.t - 0.045,
                          10.0), node.output()
        recent = [m for m in odom.messages
                  if m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec > first + 1e-4]
        slots = [math.floor((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec) * 25.0)
                 for m in recent]
        assert len(slots) == len(set(slots)), slots   # at most one per slot
        assert 45 <= len(slots) <= 51, len(slots)      # and one in (nearly) every slot
        # The inputs between are fused: from the first to the last odom, the distance
        # driven between their stamps.
        a, b = recent[0], recent[-1]
        dx = b.pose.pose.position.x - a.pose.pose.position.x
        dt = (b.header.stamp.sec - a.header.stamp.sec) + 1e-9 * (
            b.header.stamp.nanosec - a.header.stamp.nanosec)
        assert abs(dx - 0.2 * dt) < 0.005, (dx, dt)
    finally:
        node.stop()


@pytest.mark.timeout(90)
def test_messages_out_of_stamp_order_are_fused_in_stamp_order(ros):
    """A late IMU and swapped joint_states (within the history) are reordered, not dropped."""
    odom = ros.subscribe(Odometry, 'odom', 200)
    diag = ros.subscribe(DiagnosticArray, '/diagnostics', 100)
    node = start(ros, mode='ekf', publish_on_gyro=False)
    try:
        robot = Robot(ros)
        robot.wait_connected()
        robot.drive(0.0, 0.0, 0.6)
        v = 0.25
        stream = []
        for k in range(50):   # 1 s straight: wheels at 50 Hz, gyro at 100 Hz
            for half in (1, 2):
                t = robot.t + (2 * k + half) * 0.5 * DT
                stream.append((t + 0.03, 'gyro', t))   # the IMU arrives 30 ms late
            t = robot.t + (k + 1) * DT
            # Every other wheel reading arrives after the next one.
            stream.append((t + (0.025 if k % 2 else 0.0), 'wheels', t))
        start_t, start_x = robot.t, robot.left
        for _, kind, t in sorted(stream):
            if kind == 'gyro':
                robot.send_gyro(t, 0.0, 0.0)
            else:
                angle = start_x + v * (t - start_t) / RADIUS
                robot.send_joints(t, angle, angle)
            time.sleep(0.003)
        robot.t = start_t + 50 * DT
        sent_ns = time.time_ns()
        last = odom_at(odom, robot.t)
        assert last is not None, node.output()
        assert last.pose.pose.position.x == pytest.approx(v * 50 * DT, abs=0.002)
        # The first inputs status stamped after the last message was sent and fused (a
        # count of messages received would depend on what a loaded machine lets through
        # the best-effort subscription).
        values = newest_status_after(diag, 'inputs', sent_ns + 200_000_000)
        assert int(values['out_of_order']) == 0
        assert int(values['duplicates']) == 0
    finally:
        node.stop()


@pytest.mark.timeout(90)
def test_the_calibration_overlay_sets_the_wheel_radii_and_the_wheelbase_prior(ros, scratch):
    """
    The overlay as a second params file: its radius multipliers move the odometry.

    Equal wheel angles (0.5 m at the nominal radius) with the right wheel 2 % larger by
    the overlay: the encoder odometry goes 0.505 m and turns (0.51 - 0.5) / 0.3 rad; the
    overlay's ekf_node block outranks the first file's (wheelbase_scale_std).
    """
    from rcl_interfaces.srv import GetParameters
    base = os.path.join(scratch, 'robot.yaml')
    overlay = os.path.join(scratch, 'calibration.yaml')
    with open(base, 'w') as f:
        yaml.safe_dump({'/**': {'ros__parameters': {'wheel_radius': RADIUS,
                                                    'wheel_separation': SEPARATION}},
                        'ekf_node': {'ros__parameters': dict(
                            BASE, mode='encoder', wheelbase_scale_std=0.02)}}, f)
    with open(overlay, 'w') as f:
        yaml.safe_dump({'/**': {'ros__parameters': {'left_wheel_radius_multiplier': 1.0,
                                                    'right_wheel_radius_multiplier': 1.02}},
                        'ekf_node': {'ros__parameters': {'wheelbase_scale_std': 0.0005}}}, f)
    odom = ros.subscribe(Odometry, 'odom', 200)
    node = NodeProcess('ekf_node', ['--ros-args', '--params-file', base, '--params-file',
                                    overlay], ros.domain_id)
    try:
        robot = Robot(ros)
        robot.wait_connected()
        robot.drive(0.0, 0.0, 0.4)
        robot.drive(0.25, 0.0, 2.0)            # both wheels 10 rad
        robot.drive(0.0, 0.0, 0.4)
        last = odom_at(odom, robot.t)
        assert last is not None, node.output()
        assert last.pose.pose.position.x == pytest.approx(0.505, abs=1e-3)
        assert yaw_of(last) == pytest.approx(0.01 / SEPARATION, rel=1e-3)
        request = GetParameters.Request(names=['wheelbase_scale_std',
                                               'right_wheel_radius_multiplier'])
        values = ros.call(GetParameters, '/ekf_node/get_parameters', request, 10.0).values
        assert [v.double_value for v in values] == [0.0005, 1.02]
    finally:
        node.stop()


@pytest.mark.timeout(90)
def test_a_node_that_fell_behind_takes_the_queued_gyro_before_each_wheel_reading(ros):
    """
    Stopped while 0.4 s of both inputs queue up: it takes the gyro first, stays on it.

    SIGSTOP, then SIGCONT: the node takes the queued gyro samples ahead of the wheel
    readings, so that the gyro does not fall behind the wheels (the executor alone takes
    one of each per wait), and the gyro stays in use throughout.
    """
    odom = ros.subscribe(Odometry, 'odom', 200)
    diag = ros.subscribe(DiagnosticArray, '/diagnostics', 100)
    node = start(ros, mode='gyro', publish_comparison=False)
    try:
        robot = Robot(ros)
        robot.wait_connected()
        robot.drive(0.0, 0.4, 0.5)
        before = odom_at(odom, robot.t)
        assert before is not None
        yaw_before, true_before = yaw_of(before), robot.yaw
        node.send_signal(signal.SIGSTOP)
        try:
            # 20 wheel readings, 40 gyro samples: inside both queues (50 deep)
            robot.drive(0.0, 0.4, 0.4, paced=False)
            time.sleep(0.3)   # let the messages reach the stopped node's sockets
        finally:
            node.send_signal(signal.SIGCONT)
        # Odometry never goes back in time: what was published at the queued gyro
        # samples' stamps stays; the readings after the stall carry the whole turn.
        robot.drive(0.0, 0.4, 0.2)
        last = odom_at(odom, robot.t)
        assert last is not None
        assert yaw_of(last) - yaw_before == pytest.approx(robot.yaw - true_before, abs=0.01)
        _, values = diag_values(
            diag, 'inputs', lambda sv: int(sv[1]['gyro_taken_before_wheels']) > 0)
        assert values['gyro_in_use'] == 'True'
        assert 'gyro lost' not in node.output()
    finally:
        node.stop()
