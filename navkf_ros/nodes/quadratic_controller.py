"""
quadratic_controller: path tracking to goal poses sent on a topic.

A thin node around :class:`navkf_ros.core.controller.PathTracker` (the quadratic-curve law
of the paper's 3.1, with a velocity profile, goal tolerances and a final rotate-to-heading).

* ``goal_pose`` (geometry_msgs/PoseStamped, as RViz's "2D Goal Pose"): frame
  ``odom_frame`` or empty; another frame is transformed with tf2 when tf2_ros is
  importable (planar: the transform's yaw and translation), else rejected with a warning.
  NaN/inf values or a quaternion that cannot be normalised are rejected with a warning
  (the current goal, if any, goes on). A new goal replaces the old one (the old one is
  reported CANCELED).
* ``plan`` (nav_msgs/Path): a waypoint path, driven forwards; the last pose's orientation
  is the goal heading (a zero quaternion there: arrive along the last segment).
* ``odom`` (nav_msgs/Odometry): the pose the controller tracks with.
* publishes ``wheel_commands`` (std_msgs/Float64MultiArray [left, right] rad/s) at
  ``control_rate`` while a goal is active, ``cmd_vel`` alongside when
  ``publish_cmd_vel`` (geometry_msgs/Twist, or TwistStamped when ``cmd_vel_stamped``, as
  Jazzy's diff_drive_controller takes it); zeros when the odometry is older than
  ``odom_timeout``, and for a few periods after a goal ended (reached, cancelled,
  aborted); nothing while idle, so teleoperation through ``cmd_vel`` is not fought.
  While the odometry is stale the goal is held (not aborted): it resumes from rest when
  odometry returns, and the outage does not count against its time budget.
* ``~/reference_path`` (nav_msgs/Path, latched), ``~/goal_status`` (action_msgs/GoalStatus,
  latched; each goal has a UUID in goal_info), ``/diagnostics``.
* service ``~/cancel`` (std_srvs/Trigger).
* ``estop_state_topic`` (std_msgs/Bool, latched; ``motor_bridge/estop_state``): the
  bridge's emergency stop. When it latches, the goal is aborted with the reason
  "emergency stop" (``estop_reaction: abort``, the default; NavigateToPose reports it)
  or paused (``pause``: held, its time budget stopped, until ``~/resume``, std_srvs/
  Trigger, after the release); nothing resumes by itself. Goals that arrive while it is
  latched are aborted at once.
* action ``navigate_to_pose`` (nav2_msgs/action/NavigateToPose, name
  ``navigate_to_pose_action``) when nav2_msgs imports:
  :class:`navkf_ros.nodes.controller_goals.NavigateToPoseServer`.

QoS (REP 2003): ``odom`` is subscribed with the sensor-data profile (best-effort and
reliable publishers both reach it), the other endpoints use the system default; every
endpoint can be overridden from the parameters file (``qos_overrides./odom.subscription.
reliability`` and so on). On SIGINT or SIGTERM the node publishes a zero command (and waits,
briefly, for it to be acknowledged) before the context shuts down.
"""

from __future__ import annotations

import math
from typing import Any, Optional, Tuple

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from navkf_ros.core.controller import PathTracker, TrackerStatus
from navkf_ros.core.controller.path import PathError
from navkf_ros.core.kinematics import inverse_kinematics, Pose2D
from navkf_ros.nodes.controller_goals import (
    ControllerGoal, finish, FollowPathServer, GoalRejected, NavigateToPoseServer, planar,
    pose_from_msg, quaternion_yaw)
from navkf_ros.nodes.controller_parameters import SPECS, tracker_config
from navkf_ros.nodes.diagnostics import DiagnosticsPublisher, OK, WARN
from navkf_ros.nodes.messages import yaw_quaternion
from navkf_ros.nodes.parameters import declare_parameters, ParameterError
from navkf_ros.nodes.qos import default_qos, OVERRIDABLE, sensor_qos
from navkf_ros.nodes.qos_watch import WatchedNode
from navkf_ros.nodes.runner import run_node
from navkf_ros.nodes.shared_parameters import prefixed_frames
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rclpy.time import Time
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

# Zero commands sent after a goal ends, so that a lost message does not leave the wheels
# turning until the motor bridge's own command timeout.
STOP_REPEATS = 5
REFERENCE_PATH_SPACING_M = 0.05
#: how long close() waits for the subscribers to acknowledge the stop command
STOP_ACK_TIMEOUT_S = 0.5

_STATUS_CODES = {
    TrackerStatus.EXECUTING: GoalStatus.STATUS_EXECUTING,
    TrackerStatus.SUCCEEDED: GoalStatus.STATUS_SUCCEEDED,
    TrackerStatus.ABORTED: GoalStatus.STATUS_ABORTED,
    TrackerStatus.CANCELED: GoalStatus.STATUS_CANCELED,
}


class QuadraticController(WatchedNode):
    """The quadratic_controller node (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__('quadratic_controller')
        self._params = prefixed_frames(declare_parameters(self, SPECS), self.get_namespace())
        p = self._params
        try:
            config = tracker_config(p)
        except ValueError as exc:
            raise ParameterError(str(exc)) from exc
        self._tracker = PathTracker(config)
        self._odom_frame = p['odom_frame']
        self._goal: Optional[ControllerGoal] = None
        self._odom: Optional[Tuple[Pose2D, Tuple[float, float]]] = None
        self._odom_rx_ns: Optional[int] = None
        self._odom_timeout_ns = int(p['odom_timeout'] * 1e9)
        self._stale = False
        self._stop_repeats = 0
        self._published_path = None
        self._warned_odom_frame = False

        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        qos = {'qos_profile': default_qos(), 'qos_overriding_options': OVERRIDABLE}
        self._wheel_pub = self.create_publisher(Float64MultiArray, 'wheel_commands', **qos)
        self._cmd_vel_type = TwistStamped if p['cmd_vel_stamped'] else Twist
        self._cmd_vel_pub = self.create_publisher(self._cmd_vel_type, 'cmd_vel', **qos) \
            if p['publish_cmd_vel'] else None
        self._path_pub = self.create_publisher(Path, '~/reference_path', latched,
                                               qos_overriding_options=OVERRIDABLE)
        self._status_pub = self.create_publisher(GoalStatus, '~/goal_status', latched,
                                                 qos_overriding_options=OVERRIDABLE)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, **qos)
        self.create_subscription(Path, 'plan', self._on_plan, **qos)
        self.create_subscription(Odometry, 'odom', self._on_odom, sensor_qos(),
                                 qos_overriding_options=OVERRIDABLE)
        self.create_service(Trigger, '~/cancel', self._on_cancel)
        self._estopped = False
        self._paused = False
        self.create_subscription(Bool, p['estop_state_topic'], self._on_estop_state, latched,
                                 qos_overriding_options=OVERRIDABLE)
        self.create_service(Trigger, '~/resume', self._on_resume)
        self._nav_server = NavigateToPoseServer.create(
            self, p['navigate_to_pose_action'], self._start_action_goal) \
            if p['navigate_to_pose_action'] else None
        self._follow_server = FollowPathServer.create(
            self, p['follow_path_action'], self._start_follow_path_goal) \
            if p['follow_path_action'] else None
        # Runs while a goal is active and for the stop repeats after it; cancelled when
        # idle (nothing to do between goals), reset by a goal (_accept).
        self._control_timer = self.create_timer(1.0 / p['control_rate'], self._control)
        self._control_timer.cancel()
        self._diag = DiagnosticsPublisher(self)
        self._diag.add('controller', self._diag_status)

        self._tf_buffer = None
        try:
            import tf2_ros
        except ImportError:
            self.get_logger().warning(
                'tf2_ros is not importable: goals (goal_pose, plan) must be in '
                f"'{self._odom_frame}' or have an empty frame_id; goals in any other frame "
                "(such as 'map') are rejected, as they cannot be transformed")
        else:
            self._tf_buffer = tf2_ros.Buffer()
            self._tf_listener = tf2_ros.TransformListener(self._tf_buffer, self)
        self.get_logger().info(
            f"{p['law']} controller at {p['control_rate']:g} Hz: v <= "
            f"{p['max_linear_speed']:g} m/s, w <= {p['max_angular_speed']:g} rad/s, "
            f"tolerances {p['xy_goal_tolerance']:g} m / {p['yaw_goal_tolerance']:g} rad")

    def _start_action_goal(self, handle: Any) -> ControllerGoal:
        """Accept a NavigateToPose goal as the current goal (raises GoalRejected)."""
        msg = handle.request.pose
        pose = self._to_odom(msg.header.frame_id, pose_from_msg(msg.pose))
        goal = ControllerGoal(self.get_clock().now().to_msg(), pose=pose)
        goal.info.goal_id = handle.goal_id
        goal.action = handle
        goal.done = Future()
        if not self._accept(goal):
            return goal
        self.get_logger().info(
            f'NavigateToPose goal {goal.id_text}: ({pose.x:.3f}, {pose.y:.3f}, '
            f'{math.degrees(pose.yaw):.1f} deg) in {self._odom_frame}')
        return goal

    def _start_follow_path_goal(self, handle: Any) -> ControllerGoal:
        """Accept a FollowPath goal as the current goal (raises GoalRejected)."""
        goal = self._plan_goal(handle.request.path)
        goal.info.goal_id = handle.goal_id
        goal.action = handle
        goal.done = Future()
        if self._accept(goal):
            self.get_logger().info(
                f'FollowPath goal {goal.id_text}: {len(handle.request.path.poses)} poses')
        return goal

    def _to_odom(self, frame_id: str, pose: Pose2D) -> Pose2D:
        if frame_id in ('', self._odom_frame):
            return pose
        if self._tf_buffer is None:
            raise GoalRejected(
                f"frame '{frame_id}' is not '{self._odom_frame}' and tf2_ros is not "
                'available to transform it')
        try:
            tf = self._tf_buffer.lookup_transform(self._odom_frame, frame_id, Time())
        except Exception as exc:  # noqa: B902 - tf2's lookup errors share no base class
            raise GoalRejected(
                f"no transform from '{frame_id}' to '{self._odom_frame}': {exc}") from exc
        t, q = tf.transform.translation, tf.transform.rotation
        return planar(pose, t.x, t.y, quaternion_yaw(q.x, q.y, q.z, q.w))

    def _on_goal(self, msg: PoseStamped) -> None:
        try:
            pose = self._to_odom(msg.header.frame_id, pose_from_msg(msg.pose))
        except GoalRejected as exc:
            self.get_logger().warning(f'goal_pose rejected: {exc}')
            return
        if not self._accept(ControllerGoal(self.get_clock().now().to_msg(), pose=pose)):
            return
        self.get_logger().info(
            f'goal {self._goal.id_text}: ({pose.x:.3f}, {pose.y:.3f}, '
            f'{math.degrees(pose.yaw):.1f} deg) in {self._odom_frame}')

    def _on_plan(self, msg: Path) -> None:
        try:
            goal = self._plan_goal(msg)
        except GoalRejected as exc:
            self.get_logger().warning(f'plan rejected: {exc}')
            return
        if not self._accept(goal):
            return
        self.get_logger().info(f'plan {self._goal.id_text}: {len(msg.poses)} waypoints')

    def _plan_goal(self, msg: Path) -> ControllerGoal:
        """Return the goal of a path (``plan``, FollowPath): raises GoalRejected."""
        if not msg.poses:
            raise GoalRejected('the path is empty')
        frame = msg.header.frame_id
        points = []
        for stamped in msg.poses:
            pos = stamped.pose.position
            if not all(math.isfinite(v) for v in (pos.x, pos.y)):
                raise GoalRejected('a waypoint is not finite')
            p = self._to_odom(frame, Pose2D(pos.x, pos.y, 0.0))
            points.append((p.x, p.y))
        o = msg.poses[-1].pose.orientation
        goal_yaw = None
        if not all(math.isfinite(v) for v in (o.x, o.y, o.z, o.w)):
            raise GoalRejected('the last orientation is not finite')
        if math.sqrt(o.x * o.x + o.y * o.y + o.z * o.z + o.w * o.w) > 1e-6:
            goal_yaw = self._to_odom(frame, Pose2D(0.0, 0.0, quaternion_yaw(
                o.x, o.y, o.z, o.w))).yaw
        if len(points) == 1:
            return ControllerGoal(self.get_clock().now().to_msg(), pose=Pose2D(
                points[0][0], points[0][1], goal_yaw if goal_yaw is not None else 0.0))
        return ControllerGoal(self.get_clock().now().to_msg(), waypoints=points,
                              goal_yaw=goal_yaw)

    def _on_odom(self, msg: Odometry) -> None:
        try:
            pose = pose_from_msg(msg.pose.pose)
        except GoalRejected as exc:
            self.get_logger().warning(f'odom ignored: {exc}', throttle_duration_sec=5.0)
            return
        twist = (msg.twist.twist.linear.x, msg.twist.twist.angular.z)
        if not all(math.isfinite(v) for v in twist):
            twist = (0.0, 0.0)
        if msg.header.frame_id not in ('', self._odom_frame) and not self._warned_odom_frame:
            self._warned_odom_frame = True
            self.get_logger().warning(
                f"odom is in frame '{msg.header.frame_id}', not '{self._odom_frame}': "
                'goals are tracked in the odometry frame as it is')
        self._odom = (pose, twist)
        # Age is measured from arrival: robust to clock offsets between machines.
        self._odom_rx_ns = self.get_clock().now().nanoseconds

    def _on_cancel(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        goal = self._goal
        if goal is None:
            response.success = False
            response.message = 'no active goal'
            return response
        self._tracker.cancel()
        self._end(GoalStatus.STATUS_CANCELED, 'canceled')
        response.success = True
        response.message = f'goal {goal.id_text} canceled'
        return response

    # --- the emergency stop -------------------------------------------------------------

    def _on_estop_state(self, msg: Bool) -> None:
        if msg.data == self._estopped:
            return
        self._estopped = msg.data
        goal = self._goal
        if not msg.data:
            self.get_logger().warning('emergency stop released' + (
                f': goal {goal.id_text} stays paused until ~/resume' if goal else ''))
            return
        self.get_logger().error('emergency stop latched by motor_bridge')
        if goal is None:
            return
        if self._params['estop_reaction'] == 'abort':
            self._tracker.abort('emergency stop')
            self._end(GoalStatus.STATUS_ABORTED, 'emergency stop', send_stop=False)
        else:
            self._paused = True
            self.get_logger().warning(f'goal {goal.id_text} paused by the emergency stop')

    def _on_resume(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        response.success = False
        if self._estopped:
            response.message = 'emergency stop still latched: release motor_bridge first'
        elif self._goal is None or not self._paused:
            response.message = 'no paused goal'
        else:
            self._paused = False
            response.success = True
            response.message = f'goal {self._goal.id_text} resumed'
            self.get_logger().info(response.message)
        return response

    # --- goals -------------------------------------------------------------------------

    def _accept(self, goal: ControllerGoal) -> bool:
        if self._estopped:
            self.get_logger().warning(f'goal {goal.id_text} aborted: emergency stop latched')
            self._publish_status(goal, GoalStatus.STATUS_ABORTED)
            finish(goal, GoalStatus.STATUS_ABORTED, 'emergency stop')
            return False
        old = self._goal
        if old is not None:
            self._publish_status(old, GoalStatus.STATUS_CANCELED)
            self.get_logger().info(f'goal {old.id_text} replaced')
            finish(old, GoalStatus.STATUS_ABORTED, f'preempted by goal {goal.id_text}')
        goal.start_ns = self.get_clock().now().nanoseconds
        self._goal = goal
        self._stop_repeats = 0
        self._paused = False
        if self._control_timer.is_canceled():
            self._control_timer.reset()
        self._publish_status(goal, GoalStatus.STATUS_EXECUTING)
        return True

    def _start(self, goal: ControllerGoal, pose: Pose2D, t_s: float) -> bool:
        try:
            if goal.pose is not None:
                path = self._tracker.set_goal(goal.pose, pose, t_s)
            else:
                path = self._tracker.set_plan(goal.waypoints, pose, t_s, goal.goal_yaw)
        except (PathError, ValueError) as exc:
            self.get_logger().warning(f'goal {goal.id_text} aborted: {exc}')
            self._end(GoalStatus.STATUS_ABORTED, str(exc))
            return False
        goal.started = True
        self._publish_path(path)
        self.get_logger().info(
            f'goal {goal.id_text}: path {path.length_m:.2f} m, minimum time '
            f'{self._tracker.minimum_time_s:.1f} s')
        return True

    def _end(self, code: int, reason: str, send_stop: bool = True) -> None:
        goal = self._goal
        self._goal = None
        self._paused = False
        if goal is not None:
            self._publish_status(goal, code)
            self.get_logger().info(f'goal {goal.id_text}: {reason}')
            finish(goal, code, reason)
        if send_stop:   # (a stopped bridge refuses it: not sent after an emergency stop)
            self._stop_repeats = STOP_REPEATS
            self._send(0.0, 0.0)
            if self._control_timer.is_canceled():
                self._control_timer.reset()   # (the repeats go out from the timer)

    # --- the control loop --------------------------------------------------------------

    def _odom_fresh(self, now_ns: int) -> bool:
        return self._odom_rx_ns is not None and now_ns - self._odom_rx_ns <= \
            self._odom_timeout_ns

    def _control(self) -> None:
        goal = self._goal
        if goal is None:
            if self._stop_repeats > 0:
                self._stop_repeats -= 1
                self._send(0.0, 0.0)
            else:
                self._control_timer.cancel()   # idle: no wake-ups until the next goal
            return
        now_ns = self.get_clock().now().nanoseconds
        if goal.action is not None and goal.action.is_cancel_requested:
            self._tracker.cancel()
            self._end(GoalStatus.STATUS_CANCELED, 'canceled by the action client')
            return
        if self._paused:
            # held by the emergency stop: nothing sent (the bridge refuses it anyway)
            self._tracker.hold(now_ns * 1e-9)
            return
        if not self._odom_fresh(now_ns):
            if not self._stale:
                self._stale = True
                self.get_logger().warning(
                    'odometry is older than odom_timeout: wheels stopped'
                    if self._odom_rx_ns is not None else 'no odometry yet: waiting')
            # the goal waits (its time budget paused) with the wheels at zero
            self._tracker.hold(now_ns * 1e-9)
            self._send(0.0, 0.0)
            return
        if self._stale:
            self._stale = False
            held = self._tracker.held
            self.get_logger().info('odometry is back' + (': goal resumed' if held else ''))
        pose, twist = self._odom
        t_s = now_ns * 1e-9
        if not goal.started and not self._start(goal, pose, t_s):
            return
        corrections = self._tracker.corrections
        try:
            v, w = self._tracker.compute(pose, twist, t_s)
        except ValueError as exc:
            self._tracker.abort(str(exc))
        if self._tracker.corrections > corrections and \
                self._tracker.status is TrackerStatus.EXECUTING:
            dist, err = self._tracker.last_correction
            self.get_logger().info(
                f'goal {goal.id_text}: stopped {dist * 1000:.1f} mm, {math.degrees(err):.2f} '
                f'deg off: correction {self._tracker.corrections} of '
                f'{self._tracker.config.max_corrections}')
        status = self._tracker.status
        if status is not TrackerStatus.EXECUTING:
            self._end(_STATUS_CODES.get(status, GoalStatus.STATUS_ABORTED),
                      self._tracker.status_text)
            return
        path = self._tracker.path
        if path is not self._published_path:
            self._publish_path(path)    # re-planned
        self._send(v, w)
        if goal.action is not None and goal.server is not None:
            debug = self._tracker.debug
            remaining = debug.remaining_m if debug is not None else math.hypot(
                goal.pose.x - pose.x, goal.pose.y - pose.y)
            goal.server.feedback(goal, pose, self._odom_frame, remaining,
                                 remaining / self._params['max_linear_speed'],
                                 self._tracker.replans, abs(self._odom[1][0]))

    # --- outputs -----------------------------------------------------------------------

    def _send(self, v: float, w: float) -> None:
        p = self._params
        left, right = inverse_kinematics(v, w, p['wheel_radius'], p['wheel_separation'],
                                         p['left_wheel_radius_multiplier'],
                                         p['right_wheel_radius_multiplier'])
        self._wheel_pub.publish(Float64MultiArray(data=[left, right]))
        if self._cmd_vel_pub is not None:
            msg = self._cmd_vel_type()
            twist = msg
            if isinstance(msg, TwistStamped):
                msg.header.stamp = self.get_clock().now().to_msg()
                msg.header.frame_id = self._params['base_frame']
                twist = msg.twist
            twist.linear.x = v
            twist.angular.z = w
            self._cmd_vel_pub.publish(msg)

    def _publish_status(self, goal: ControllerGoal, code: int) -> None:
        self._status_pub.publish(GoalStatus(goal_info=goal.info, status=code))

    def _publish_path(self, path: Any) -> None:
        self._published_path = path
        msg = Path()
        msg.header.frame_id = self._odom_frame
        msg.header.stamp = self.get_clock().now().to_msg()
        for pose in path.poses(REFERENCE_PATH_SPACING_M)[:5000]:
            stamped = PoseStamped()
            stamped.header = msg.header
            stamped.pose.position.x = pose.x
            stamped.pose.position.y = pose.y
            stamped.pose.orientation = yaw_quaternion(pose.yaw)
            msg.poses.append(stamped)
        self._path_pub.publish(msg)

    def _diag_status(self):
        now_ns = self.get_clock().now().nanoseconds
        age = (now_ns - self._odom_rx_ns) * 1e-9 if self._odom_rx_ns is not None else -1.0
        tracker = self._tracker
        values = {'goal': self._goal.id_text if self._goal else '',
                  'status': tracker.status.value, 'phase': tracker.phase.value,
                  'odom_age_s': age, 'replans': tracker.replans,
                  'corrections': tracker.corrections,
                  'held_s': tracker.held_s,
                  'minimum_time_s': tracker.minimum_time_s}
        debug = tracker.debug
        if debug is not None:
            values['cross_track_m'] = debug.cross_track_m
            values['remaining_m'] = debug.remaining_m
        values['estop'] = self._estopped
        values['paused'] = self._paused
        if self._paused:
            return WARN, 'goal paused by the emergency stop (~/resume after the release)', \
                values
        if self._estopped:
            return WARN, 'emergency stop latched (motor_bridge)', values
        if self._goal is not None and not self._odom_fresh(now_ns):
            return WARN, 'odometry stale: wheels stopped', values
        return OK, 'executing' if self._goal is not None else 'idle', values

    def close(self) -> None:
        """Stop the wheels on the way out (run_node calls it before the context goes)."""
        if not self.context.ok():
            self.get_logger().warning('context already shut down: no stop command sent')
            return
        self._send(0.0, 0.0)
        wait = Duration(seconds=STOP_ACK_TIMEOUT_S)
        for pub in (self._wheel_pub, self._cmd_vel_pub):
            if pub is not None and not pub.wait_for_all_acked(wait):
                self.get_logger().warning(f'stop on {pub.topic_name} not acknowledged')


def main(args=None) -> int:
    """Run the quadratic_controller node."""
    return run_node(QuadraticController, args)
