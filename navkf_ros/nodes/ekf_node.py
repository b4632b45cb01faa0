"""
``ekf_node``: wheel odometry and gyro fused into ``odom``.

Inputs: ``joint_states`` (sensor_msgs/JointState, the wheel joints named by
``left_wheel_joint``/``right_wheel_joint``, cumulative angles in ``position``) and, by
``gyro_input`` (:mod:`navkf_ros.core.estimators.gyro_input`), ``imu/data``'s orientation
or ``imu/data_raw``'s ``angular_velocity.z`` (``auto``: either, logged), REP 103 signs.

Outputs: ``odom`` (nav_msgs/Odometry in ``odom_frame``, child ``base_frame``, pose and
twist covariances from the estimator) at every accepted wheel message (and gyro sample,
``publish_on_gyro``), stamped with it, at most ``publish_rate`` a second (the first input
of each slot of 1/``publish_rate`` s of stamp time; the others are fused, not published);
with ``publish_comparison`` every other estimator on ``odom/<mode>`` from the same
inputs; the TF ``odom_frame -> base_frame`` on ``/tf`` (tf2_msgs/TFMessage, the same
stamp as ``odom``; no tf2_ros needed) when ``publish_tf`` is true and tf2_msgs is
importable (one warning when it is not); ``/diagnostics``.

QoS (REP 2003): ``joint_states`` and ``imu/*`` are subscribed with the sensor-data
profile (best-effort and reliable publishers both reach it); publishers use the system
default; every endpoint can be overridden from the parameters file
(``qos_overrides./joint_states.subscription.reliability`` and so on).

``set_pose`` (geometry_msgs/PoseWithCovarianceStamped, frame ``odom_frame`` or empty)
moves every estimate; ``~/reset`` (std_srvs/Trigger) starts every estimator over at the
origin.

Time is the messages' stamps (:mod:`navkf_ros.core.estimators.stamps`), fused in stamp
order through :class:`~navkf_ros.core.estimators.reorder.RewindReplay`: a gyro sample the
moment it arrives (and its odometry published), a wheel reading newer than every gyro
sample with the sample after it (at most ``WHEEL_WAIT_S`` later); one that belongs before
what was already fused rewinds the estimators to a snapshot and fuses the last
``REPLAY_HISTORY_S`` again in stamp order, so the result does not depend on the order
messages arrive in. Duplicates and messages older than the history are dropped and
counted, a stamp that jumps back by more than
``time_jump_threshold`` resets with a warning, NaN/inf inputs are dropped and counted. A
gyro silent for ``gyro_timeout`` (stamp time) makes the estimators fall back to the
encoders' heading (diagnostics WARN); they take the gyro back at its next samples.

Parameters: :mod:`navkf_ros.nodes.ekf_parameters` (one table: parameter, config field).
"""

from __future__ import annotations

import math
import time
from typing import Any, Dict, List, Optional, Tuple

from geometry_msgs.msg import PoseWithCovarianceStamped, TransformStamped
from nav_msgs.msg import Odometry
from navkf_ros.core.estimators import Estimator, EstimatorError, ESTIMATORS, make_estimator
from navkf_ros.core.estimators.gyro_input import (
    GyroInputChooser, IMU_DATA, IMU_TOPICS, topics_for)
from navkf_ros.core.estimators.reorder import (
    Entry, EstimatorSet, GYRO, RewindReplay, WHEELS)
from navkf_ros.core.estimators.stamps import StampGuard, StampVerdict
from navkf_ros.core.kinematics import Pose2D, yaw_from_quaternion
from navkf_ros.nodes.covariance import covariance_6x6, twist_covariance_6x6
from navkf_ros.nodes.diagnostics import DiagnosticsPublisher, ERROR, OK, WARN
from navkf_ros.nodes.ekf_parameters import estimator_config, SPECS
from navkf_ros.nodes.messages import planar_odometry
from navkf_ros.nodes.parameters import declare_parameters, ParameterError
from navkf_ros.nodes.qos import default_qos, OVERRIDABLE, sensor_qos
from navkf_ros.nodes.qos_watch import WatchedNode
from navkf_ros.nodes.rclpy_private import take_queued
from navkf_ros.nodes.runner import message_info_supported, run_node
from navkf_ros.nodes.shared_parameters import prefixed_frames
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Int64MultiArray
from std_srvs.srv import Trigger

#: No wheel message for this long (wall time) is an ERROR in the diagnostics.
WHEELS_STALE_S = 1.0
#: Input rates are measured over this many seconds of arrivals.
RATE_WINDOW_S = 2.0
#: How far back (stamp time) behind the newest message a late one is still fused in
#: stamp order (rewind and replay); an older one is dropped and counted.
REPLAY_HISTORY_S = 0.5
#: A wheel reading newer than every gyro sample waits at most this long (wall time) for
#: the gyro sample after it before it is fused without it (its gyro heading then
#: extrapolated); none waits when the gyro sent nothing for gyro_timeout.
WHEEL_WAIT_S = 0.12
#: Before each wheel reading, the gyro messages already queued (at most this many; the
#: queue is 50 deep) are taken: the executor takes one message per subscription and
#: wait, so a node short of CPU would drain the 100 Hz gyro no faster than the wheels,
#: fall behind by the whole queue, past REPLAY_HISTORY_S, and drop every sample as late.
GYRO_TAKE_MAX = 100


def stamp_seconds(stamp: Any) -> float:
    """Convert a builtin_interfaces/Time to seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


class _RateMeter:
    """Arrival rate of one input over the last RATE_WINDOW_S (wall time)."""

    def __init__(self) -> None:
        self._times: List[float] = []

    def tick(self, now_s: float) -> None:
        self._times.append(now_s)
        if len(self._times) > 4096:
            del self._times[:2048]

    def rate(self, now_s: float) -> float:
        recent = [t for t in self._times if now_s - t <= RATE_WINDOW_S]
        self._times = recent
        return len(recent) / RATE_WINDOW_S

    def age(self, now_s: float) -> Optional[float]:
        return now_s - self._times[-1] if self._times else None


class EkfNode(WatchedNode):
    """Fuse joint_states and the gyro into odom (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('ekf_node')
        p = prefixed_frames(declare_parameters(self, SPECS), self.get_namespace())
        self._params = p
        try:
            self._config = estimator_config(p)
        except ValueError as exc:   # the specs' ranges make this unlikely, not impossible
            raise ParameterError(str(exc)) from exc
        self._mode = p['mode']
        modes = list(ESTIMATORS) if p['publish_comparison'] else [self._mode]
        self._estimators: Dict[str, Estimator] = {
            m: make_estimator(m, self._config) for m in modes}
        self._primary = self._estimators[self._mode]
        # Stamp of the newest odom published, per mode (odom stamps never go back).
        self._last_pub_s = {m: -math.inf for m in modes}
        self._publish_rate = p['publish_rate']
        # The guards see the newest stamp of each stream (time jumps); stamp order is the
        # rewind-and-replay history's (core.estimators.reorder).
        self._wheel_guard = StampGuard(p['time_jump_threshold'])
        self._gyro_guard = StampGuard(p['time_jump_threshold'])
        fusion = EstimatorSet(self._estimators, self._refused)
        self._history = RewindReplay(fusion.apply, fusion.snapshot, fusion.restore,
                                     history_s=REPLAY_HISTORY_S)
        # When the oldest wheel reading held for its gyro sample arrived.
        self._held_since_s = 0.0
        # (checked at every wheel reading, and by a slow timer for when all input stops)
        self.create_timer(0.1, self._release_overdue)
        self._counts: Dict[str, int] = {
            'wheel_messages': 0, 'gyro_messages': 0, 'duplicates': 0, 'out_of_order': 0,
            'not_finite': 0, 'missing_joints': 0, 'time_jumps': 0, 'resets': 0,
            'gyro_without_orientation': 0, 'set_pose_rejected': 0,
            'gyro_taken_before_wheels': 0}
        self._wheel_rate = _RateMeter()
        self._gyro_rate = _RateMeter()
        self._gyro_was_in_use: Optional[bool] = None
        self._warned: Dict[str, bool] = {}

        self._odom_pubs = {m: self.create_publisher(
            Odometry, 'odom' if m == self._mode else f'odom/{m}', default_qos(50),
            qos_overriding_options=OVERRIDABLE) for m in modes}
        self.create_subscription(JointState, 'joint_states', self._on_joints, sensor_qos(),
                                 qos_overriding_options=OVERRIDABLE)
        self._gyro_choice = GyroInputChooser(p['gyro_input'])
        # publish_timing wants each message's DDS times (message_info), where the
        # executor gives them (runner.message_info_supported)
        self._imu_with_info = p['publish_timing'] and message_info_supported()
        self._imu_subs: Dict[str, Any] = {}
        self._imu_topics_all = topics_for(p['gyro_input'])
        self._sync_imu_subscriptions()
        self._logged_event = 0
        self.create_timer(1.0, self._check_imu_publishers)   # which has a publisher
        self.create_subscription(PoseWithCovarianceStamped, 'set_pose', self._on_set_pose,
                                 default_qos(), qos_overriding_options=OVERRIDABLE)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._tf = self._make_tf_broadcaster() if p['publish_tf'] else None
        self._timing = self.create_publisher(Int64MultiArray, '~/timing', default_qos(100)) \
            if p['publish_timing'] else None
        self._published_ns = 0   # system clock right after the last odom publish
        self._diag = DiagnosticsPublisher(self, period_s=p['diagnostics_period'])
        self._diag.add('inputs', self._inputs_status)
        self._diag.add('estimator', self._estimator_status)
        self.get_logger().info(
            f"mode '{self._mode}' on odom"
            + (f", comparison on odom/<{', '.join(m for m in modes if m != self._mode)}>"
               if len(modes) > 1 else '')
            + f"; gyro_input {p['gyro_input']} on {', '.join(self._imu_topics_all)}; frames "
            f"{p['odom_frame']} -> {p['base_frame']}")

    # ------------------------------------------------------------------ setup

    def _make_tf_broadcaster(self) -> Any:
        """Return a /tf publisher (what tf2_ros's broadcaster is), None without tf2_msgs."""
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.get_logger().warning(
                'tf2_msgs is not importable: the odom -> base_link transform is NOT '
                'broadcast (odom is still published); install tf2_msgs or set '
                'publish_tf:=false to silence this')
            return None
        self._tf_message = TFMessage
        # tf2_ros's TransformBroadcaster QoS: reliable, volatile, keep last 100
        return self.create_publisher(TFMessage, '/tf', default_qos(100),
                                     qos_overriding_options=OVERRIDABLE)

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn_once(self, key: str, text: str) -> None:
        if not self._warned.get(key):
            self._warned[key] = True
            self.get_logger().warning(text)

    # ------------------------------------------------------------------ inputs

    def _check_stamp(self, guard: StampGuard, t_s: float) -> bool:
        verdict = guard.classify(t_s)
        if verdict is StampVerdict.ACCEPT:
            guard.accept(t_s)
            return True
        if verdict in (StampVerdict.DUPLICATE, StampVerdict.OUT_OF_ORDER):
            return True   # the history decides: fused in order, a duplicate, or too late
        if verdict is StampVerdict.NOT_FINITE:
            self._counts['not_finite'] += 1
        elif verdict is StampVerdict.JUMP_BACK:
            self._counts['time_jumps'] += 1
            self.get_logger().warning(
                f'time jumped back from {guard.last_s:.3f} s to {t_s:.3f} s (restarted '
                'simulation or bag loop?): resetting the estimators')
            self._reset_all()
            guard.accept(t_s)
            return True
        return False

    def _check_imu_publishers(self) -> None:
        self._gyro_choice.set_publishers(*(self.count_publishers(t) for t in IMU_TOPICS))
        self._sync_imu_subscriptions()

    def _sync_imu_subscriptions(self) -> None:
        """
        Subscribe to the IMU topics whose messages are used now, and to no other.

        ``gyro_input`` auto with a driver that publishes both ``imu/data`` and
        ``imu/data_raw`` (gyro_driver does) uses one of them: the other's subscription
        goes (it cost a second message per gyro sample, received and dropped) and comes
        back when the publishers change so that it is needed (GyroInputChooser.listened).
        """
        wanted = self._gyro_choice.listened()
        for topic in wanted:
            if topic not in self._imu_subs:
                self._imu_subs[topic] = self.create_subscription(
                    Imu, topic, (lambda m, i, t=topic: self._on_imu(m, t, i))
                    if self._imu_with_info else (lambda m, t=topic: self._on_imu(m, t)),
                    sensor_qos(), qos_overriding_options=OVERRIDABLE)
        for topic in [t for t in self._imu_subs if t not in wanted]:
            self.destroy_subscription(self._imu_subs.pop(topic))

    def _take_queued_gyro(self) -> None:
        """Fuse the gyro messages already queued before a wheel reading (see the doc)."""
        for topic, sub in self._imu_subs.items():
            taken = take_queued(sub, GYRO_TAKE_MAX)
            self._counts['gyro_taken_before_wheels'] += len(taken)
            for msg, info in taken:
                self._on_imu(msg, topic, info)

    def _on_joints(self, msg: JointState) -> None:
        self._take_queued_gyro()
        self._log_events()
        self._wheel_rate.tick(self._now_s())
        self._counts['wheel_messages'] += 1
        p = self._params
        try:
            i_left = msg.name.index(p['left_wheel_joint'])
            i_right = msg.name.index(p['right_wheel_joint'])
            left = float(msg.position[i_left])
            right = float(msg.position[i_right])
        except (ValueError, IndexError):
            self._counts['missing_joints'] += 1
            self._warn_once('joints', 'joint_states without positions of '
                            f"'{p['left_wheel_joint']}' and '{p['right_wheel_joint']}' "
                            f'(got names {list(msg.name)}): ignored')
            return
        t_s = stamp_seconds(msg.header.stamp)
        if not (math.isfinite(left) and math.isfinite(right)):
            self._counts['not_finite'] += 1
            return
        if not self._check_stamp(self._wheel_guard, t_s):
            return
        # A wheel reading newer than every gyro sample waits for the one after it (its
        # gyro heading is then interpolated), unless the gyro is silent: by the stamps,
        # so that a node catching up after a stall does not fuse wheels ahead of queued
        # gyro messages (each would then rewind).
        now = self._now_s()
        hold = self._primary.uses_gyro \
            and t_s - self._history.newest_gyro_s <= self._params['gyro_timeout']
        self._release_overdue()
        if self._history.held == 0:
            self._held_since_s = now
        entry = self._push(WHEELS, t_s, msg.header.stamp, left, right, hold)
        if entry is not None and not self._history.is_held(entry):
            self._took_wheels([entry])

    def _took_wheels(self, entries: List[Entry]) -> None:
        """After wheel readings were fused: warn, watch the gyro, publish the newest."""
        if not entries:
            return
        self._watch_gyro()
        newest = max(entries, key=lambda e: e.t_s)
        advanced = newest.result
        if not advanced[self._mode] and self._primary.stats['wheel_outliers']:
            self._warn_once('outlier', f'joint_states implying a wheel faster than '
                            f"wheel_speed_limit {self._params['wheel_speed_limit']} rad/s "
                            'dropped as corrupted (counted in the diagnostics)')
        self._publish(newest.tag, advanced, newest.t_s)

    def _release_overdue(self) -> None:
        if self._history.held and self._now_s() - self._held_since_s > WHEEL_WAIT_S:
            self._took_wheels(self._history.release())

    def _push(self, kind: Any, t_s: float, stamp: Any, a: Optional[float], b: Optional[float],
              hold: bool = True) -> Optional[Entry]:
        """Fuse one message now (in stamp order: rewind and replay); None when dropped."""
        history = self._history
        duplicates, late = history.duplicates, history.late
        entry = history.push(kind, t_s, a, b, stamp, hold)
        self._counts['duplicates'] += history.duplicates - duplicates
        self._counts['out_of_order'] += history.late - late
        return entry

    def _refused(self, entry: Entry, exc: Exception) -> None:
        self._counts['not_finite'] += 1
        self.get_logger().warning(f'{entry.kind.value} sample rejected: {exc}')

    def _on_imu(self, msg: Imu, topic: str = IMU_DATA, info: Optional[Dict] = None) -> None:
        entered_ns = time.time_ns()
        self._imu_info = info or {}
        o = msg.orientation
        choice = self._gyro_choice
        read = choice.read(topic, (o.x, o.y, o.z, o.w), msg.orientation_covariance[0],
                           msg.angular_velocity.z)
        if choice.changed:
            choice.acknowledge()
            self.get_logger().info(choice.describe())
        if read is not None or choice.setting == 'angle':
            self._gyro_rate.tick(self._now_s())
            self._counts['gyro_messages'] += 1
        if read is None:
            if choice.setting == 'angle':
                self._counts['gyro_without_orientation'] += 1
                self._warn_once('orientation', 'imu/data carries no orientation: with '
                                "gyro_input 'angle' the device yaw is needed ('auto' or "
                                "'rate' take its rate)")
            return
        t_s = stamp_seconds(msg.header.stamp)
        kind, value = read
        if not math.isfinite(value):
            self._counts['not_finite'] += 1
            return
        if not self._check_stamp(self._gyro_guard, t_s):
            return
        entry = self._push(GYRO, t_s, msg.header.stamp, value if kind == 'angle' else None,
                           value if kind == 'rate' else None)
        # The wheel readings this sample released first (odom stamps never go back).
        self._took_wheels(self._history.released)
        published = entry is not None and self._publish_at_gyro(t_s, entry.tag)
        if entry is not None and self._timing is not None:
            self._publish_timing(msg, entered_ns, published)

    def _publish_timing(self, msg: Imu, entered_ns: int, published: bool) -> None:
        """Debug record of one imu message (publish_timing; see doc/nodes/ekf_node.md)."""
        info = self._imu_info
        self._timing.publish(Int64MultiArray(data=[
            msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
            int(info.get('source_timestamp') or 0), int(info.get('received_timestamp') or 0),
            entered_ns, self._published_ns if published else 0]))

    def _publish_at_gyro(self, t_s: float, stamp: Any) -> bool:
        if self._params['publish_on_gyro'] and self._primary.uses_gyro \
                and self._primary.t_s is not None and t_s >= self._primary.t_s \
                and t_s > self._last_pub_s[self._mode] and self._due(self._mode, t_s):
            # Odometry at the gyro's time, so the heading reaches the controller without
            # waiting up to a whole wheel poll period (only the primary estimator: the
            # comparison topics stay at the wheel rate). A gyro sample older than the
            # newest wheel reading fused gets none: the next odometry includes it.
            self._publish_one(self._mode, self._primary.pose_at(t_s), stamp, t_s)
            return True
        return False

    def _watch_gyro(self) -> None:
        uses = [e for e in self._estimators.values() if e.uses_gyro]
        if not uses:
            return
        in_use = uses[0].gyro_in_use
        if self._gyro_was_in_use is not None and in_use != self._gyro_was_in_use:
            if in_use:
                self.get_logger().info('gyro back: heading from the gyro again')
            else:
                self.get_logger().warning(
                    f"gyro lost (no sample within gyro_timeout {self._params['gyro_timeout']} s"
                    ' of the wheels): heading from the encoders until it returns')
        self._gyro_was_in_use = in_use

    def _on_set_pose(self, msg: PoseWithCovarianceStamped) -> None:
        frame = msg.header.frame_id
        if frame not in ('', self._params['odom_frame']):
            self._counts['set_pose_rejected'] += 1
            self.get_logger().warning(
                f"set_pose in frame '{frame}' ignored: it must be '{self._params['odom_frame']}'")
            return
        q = msg.pose.pose.orientation
        try:
            yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
        except ValueError as exc:
            self._counts['set_pose_rejected'] += 1
            self.get_logger().warning(f'set_pose ignored: {exc}')
            return
        pose = Pose2D(msg.pose.pose.position.x, msg.pose.pose.position.y, yaw)
        c = msg.pose.covariance
        index = (0, 1, 5)
        cov = [[c[6 * i + j] for j in index] for i in index]
        try:
            for est in self._estimators.values():
                est.set_pose(pose, cov)
        except EstimatorError as exc:
            self._counts['set_pose_rejected'] += 1
            self.get_logger().warning(f'set_pose ignored: {exc}')
            return
        self._history.barrier()   # a late message must not rewind to before the new pose
        self.get_logger().info(
            f'pose set to x={pose.x:.3f} m, y={pose.y:.3f} m, yaw={pose.yaw:.4f} rad')

    def _reset_all(self) -> None:
        for est in self._estimators.values():
            est.reset()
        self._wheel_guard.reset()
        self._gyro_guard.reset()
        self._history.clear()
        self._gyro_was_in_use = None
        for mode in self._last_pub_s:
            self._last_pub_s[mode] = -math.inf
        self._counts['resets'] += 1

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self._reset_all()
        self.get_logger().info('~/reset: every estimator starts over at the origin')
        response.success = True
        response.message = 'estimators reset to the origin'
        return response

    # ------------------------------------------------------------------ outputs

    def _due(self, mode: str, t_s: float) -> bool:
        """Tell whether an odom at ``t_s`` is the first of its publish_rate slot."""
        rate, last = self._publish_rate, self._last_pub_s[mode]
        if rate <= 0.0 or not math.isfinite(last):
            return True
        return math.floor(t_s * rate) != math.floor(last * rate)

    def _publish(self, stamp: Any, advanced: Dict[str, bool], t_s: float) -> None:
        for mode, est in self._estimators.items():
            if not advanced[mode] or not self._due(mode, t_s):
                continue   # latched (first message), dropped, or not due: nothing new
            if t_s < self._last_pub_s[mode] or est.t_s != t_s:
                # Already published at a newer stamp (a gyro sample's, or a late wheel
                # reading fused into the history): odom stamps never go back. The next
                # odometry includes this wheel reading. (At an equal stamp the wheel
                # step's pose is published: it is the better one.)
                continue
            self._publish_one(mode, est.pose, stamp, t_s)

    def _publish_one(self, mode: str, pose: Pose2D, stamp: Any, t_s: float) -> None:
        p = self._params
        est = self._estimators[mode]
        v, w = est.twist
        msg = planar_odometry(stamp, p['odom_frame'], p['base_frame'], pose.x, pose.y,
                              pose.yaw, v, w)
        msg.pose.covariance = covariance_6x6(est.pose_covariance)
        msg.twist.twist.linear.x = v
        msg.twist.twist.angular.z = w
        msg.twist.covariance = twist_covariance_6x6(est.twist_covariance)
        self._odom_pubs[mode].publish(msg)
        self._published_ns = time.time_ns()
        self._last_pub_s[mode] = t_s
        if mode == self._mode:
            if self._tf is not None:
                tf = TransformStamped()
                tf.header = msg.header
                tf.child_frame_id = p['base_frame']
                tf.transform.translation.x = pose.x
                tf.transform.translation.y = pose.y
                tf.transform.rotation = msg.pose.pose.orientation
                self._tf.publish(self._tf_message(transforms=[tf]))

    def _inputs_status(self) -> Tuple[bytes, str, Dict[str, Any]]:
        now = self._now_s()
        wheel_age = self._wheel_rate.age(now)
        gyro_age = self._gyro_rate.age(now)
        values: Dict[str, Any] = {
            'wheel_rate_hz': self._wheel_rate.rate(now),
            'gyro_rate_hz': self._gyro_rate.rate(now),
            'wheel_age_s': 'never' if wheel_age is None else wheel_age,
            'gyro_age_s': 'never' if gyro_age is None else gyro_age,
            'gyro_input': self._gyro_choice.describe(),
        }
        values.update(self._counts)
        uses_gyro = [e for e in self._estimators.values() if e.uses_gyro]
        gyro_in_use = bool(uses_gyro) and uses_gyro[0].gyro_in_use
        values['gyro_in_use'] = gyro_in_use
        if wheel_age is None or wheel_age > WHEELS_STALE_S:
            return ERROR, 'no joint_states: odometry is not updated', values
        if not uses_gyro:
            return OK, f"wheels in use ('{self._mode}' ignores the gyro)", values
        if not gyro_in_use:
            return WARN, 'gyro lost: heading from the encoders only', values
        return OK, 'wheels and gyro in use', values

    def _estimator_status(self) -> Tuple[bytes, str, Dict[str, Any]]:
        stats = dict(self._primary.stats)
        values: Dict[str, Any] = {'mode': self._mode}
        for key, value in stats.items():
            if key == 'gyro_bias_rad_s':
                values['gyro_bias_deg_h'] = math.degrees(value) * 3600.0
            values[key] = value
        cov = self._primary.pose_covariance
        values['position_std_m'] = math.sqrt(max(cov[0][0] + cov[1][1], 0.0))
        values['yaw_std_rad'] = math.sqrt(max(cov[2][2], 0.0))
        for event in self._primary.events[-3:]:
            values[f'warning_{event.seq}'] = f'{event.kind}: {event.text}'
        return OK, f"{self._mode}: {stats.get('gated', 0)} gated updates", values

    def _log_events(self) -> None:
        """WARN once per estimator event (a gate's run of rejections, what was done)."""
        for event in self._primary.events:
            if event.seq > self._logged_event:
                self._logged_event = event.seq
                self.get_logger().warning(f'{self._mode}: {event.kind}: {event.text}')


def main(args: Optional[List[str]] = None) -> int:
    """Run the node (console script ``ekf_node``)."""
    return run_node(EkfNode, args)
