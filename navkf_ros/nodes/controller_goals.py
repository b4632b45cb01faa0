"""
The goals quadratic_controller executes, and its Nav2 action servers.

:class:`ControllerGoal` is one goal (from ``goal_pose``, ``plan`` or the action) with its
UUID; :func:`pose_from_msg` and :func:`planar` turn goal messages into planar poses.

:class:`NavigateToPoseServer` serves nav2_msgs/action/NavigateToPose (Jazzy's definition)
when nav2_msgs is importable, as Nav2's bt_navigator does for RViz's Nav2 panel and
nav2_simple_commander: a goal becomes the controller's current goal, feedback (current
pose, distance and estimated time remaining, navigation time, re-plans as recoveries)
goes out at every control step, a cancel request ends it CANCELED, a newer goal
pre-empts it (ABORTED, as Nav2 does), and the result carries ``error_code``
(:data:`NAV_ERROR_UNKNOWN`, :data:`NAV_ERROR_TF`) and ``error_msg``.

:class:`FollowPathServer` serves nav2_msgs/action/FollowPath (Jazzy's), as Nav2's
controller_server does for bt_navigator's FollowPath node, with the same rules: the
path becomes the current goal (driven as a ``plan``), feedback carries the distance to
the goal along the path and the robot's speed, cancel ends it CANCELED, a newer goal
pre-empts it (ABORTED); ``controller_id``, ``goal_checker_id`` and
``progress_checker_id`` are accepted and not used (the controller has one of each).
"""

from __future__ import annotations

import math
from typing import Any, Callable, List, Optional, Tuple
import uuid

from action_msgs.msg import GoalInfo, GoalStatus
from navkf_ros.core.kinematics import Pose2D, yaw_from_quaternion
from navkf_ros.nodes.messages import yaw_quaternion
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future
from unique_identifier_msgs.msg import UUID

#: NavigateToPose error codes: Jazzy's definition names only NONE (0); 9000 and 9002 are
#: what later Nav2 releases call UNKNOWN and TF_ERROR
NAV_ERROR_NONE = 0
NAV_ERROR_UNKNOWN = 9000
NAV_ERROR_TF = 9002
#: FollowPath error codes (Jazzy's definition)
FOLLOW_ERROR_NONE = 0
FOLLOW_ERROR_UNKNOWN = 100
FOLLOW_ERROR_INVALID_PATH = 103


class GoalRejected(ValueError):
    """A goal message the controller will not execute (the reason is the message)."""


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw of a goal's quaternion; a bad quaternion rejects the goal."""
    try:
        return yaw_from_quaternion(x, y, z, w)
    except ValueError as exc:
        raise GoalRejected(str(exc)) from exc


def pose_from_msg(pose: Any) -> Pose2D:
    """Return a goal message pose as a Pose2D (raises GoalRejected when unusable)."""
    p = pose.position
    if not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
        raise GoalRejected('position is not finite')
    o = pose.orientation
    return Pose2D(p.x, p.y, quaternion_yaw(o.x, o.y, o.z, o.w))


def planar(pose: Pose2D, tx: float, ty: float, yaw: float) -> Pose2D:
    """Return ``pose`` moved by the planar transform (tx, ty, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return Pose2D(tx + c * pose.x - s * pose.y, ty + s * pose.x + c * pose.y, pose.yaw + yaw)


class ControllerGoal:
    """The goal being executed (or waiting for odometry), with its id."""

    def __init__(self, stamp: Any, pose: Optional[Pose2D] = None,
                 waypoints: Optional[List[Tuple[float, float]]] = None,
                 goal_yaw: Optional[float] = None) -> None:
        self.info = GoalInfo()
        self.info.goal_id = UUID(uuid=list(uuid.uuid4().bytes))
        self.info.stamp = stamp
        self.pose = pose
        self.waypoints = waypoints
        self.goal_yaw = goal_yaw
        self.started = False
        #: the NavigateToPose goal handle, and the future of (status code, reason)
        self.action: Any = None
        self.done: Optional[Future] = None
        #: the action server that gets the goal's feedback (None: no action)
        self.server: Any = None
        self.start_ns = 0

    @property
    def id_text(self) -> str:
        """Return the goal's UUID as text."""
        return str(uuid.UUID(bytes=bytes(self.info.goal_id.uuid)))


def finish(goal: ControllerGoal, code: int, reason: str) -> None:
    """Hand a goal's outcome (a GoalStatus code and the reason) to its action, if any."""
    if goal.done is not None and not goal.done.done():
        goal.done.set_result((code, reason))


class NavigateToPoseServer:
    """The ``navigate_to_pose`` action of a controller (see the module docstring)."""

    #: the action's name in messages, its type's name in nav2_msgs.action, its error codes
    LABEL = 'NavigateToPose'
    ERROR_NONE = NAV_ERROR_NONE
    ERROR_UNKNOWN = NAV_ERROR_UNKNOWN
    ERROR_REJECTED = NAV_ERROR_TF

    def __init__(self, node: Node, action_type: Any, name: str,
                 start_goal: Callable[[Any], ControllerGoal]) -> None:
        """Serve ``action_type`` as ``name``; ``start_goal(handle)`` makes it current."""
        self._node = node
        self._type = action_type
        self._start_goal = start_goal
        self._server = ActionServer(
            node, action_type, name, execute_callback=self._execute,
            goal_callback=self._on_request,
            cancel_callback=lambda _request: CancelResponse.ACCEPT)

    @classmethod
    def create(cls, node: Node, name: str, start_goal: Callable[[Any], ControllerGoal]
               ) -> Optional['NavigateToPoseServer']:
        """Return the server, or None (with a warning) when nav2_msgs is not importable."""
        try:
            import nav2_msgs.action as actions
            action_type = getattr(actions, cls.LABEL)
        except (ImportError, AttributeError):
            node.get_logger().warning(
                f"nav2_msgs is not importable: no '{name}' action server (Nav2's "
                f'{cls.LABEL}); goals come only on goal_pose and plan')
            return None
        return cls(node, action_type, name, start_goal)

    def check_request(self, request: Any) -> None:
        """Raise GoalRejected for a goal that cannot be executed."""
        pose_from_msg(request.pose.pose)

    def _on_request(self, request: Any) -> GoalResponse:
        try:
            self.check_request(request)
        except GoalRejected as exc:
            self._node.get_logger().warning(f'{self.LABEL} goal rejected: {exc}')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute(self, handle: Any) -> Any:
        result = self._type.Result()
        try:
            goal = self._start_goal(handle)
        except GoalRejected as exc:
            self._node.get_logger().warning(f'{self.LABEL} goal aborted: {exc}')
            handle.abort()
            result.error_code, result.error_msg = self.ERROR_REJECTED, str(exc)
            return result
        goal.server = self
        code, reason = await goal.done
        result.error_msg = reason
        if code == GoalStatus.STATUS_SUCCEEDED:
            handle.succeed()
            result.error_code = self.ERROR_NONE
        elif code == GoalStatus.STATUS_CANCELED and handle.is_cancel_requested:
            handle.canceled()
            result.error_code = self.ERROR_NONE
        else:
            handle.abort()
            result.error_code = self.ERROR_UNKNOWN
        return result

    def feedback(self, goal: ControllerGoal, pose: Pose2D, frame_id: str,
                 remaining_m: float, remaining_s: float, replans: int,
                 speed_m_s: float) -> None:
        """Publish one feedback message of ``goal`` (the robot at ``pose``)."""
        now_ns = self._node.get_clock().now().nanoseconds
        msg = self._type.Feedback()
        msg.current_pose.header.frame_id = frame_id
        msg.current_pose.header.stamp = self._node.get_clock().now().to_msg()
        msg.current_pose.pose.position.x = pose.x
        msg.current_pose.pose.position.y = pose.y
        msg.current_pose.pose.orientation = yaw_quaternion(pose.yaw)
        msg.distance_remaining = float(remaining_m)
        msg.navigation_time = Duration(nanoseconds=max(0, now_ns - goal.start_ns)).to_msg()
        msg.estimated_time_remaining = Duration(seconds=max(0.0, remaining_s)).to_msg()
        msg.number_of_recoveries = min(replans, 32767)
        goal.action.publish_feedback(msg)


class FollowPathServer(NavigateToPoseServer):
    """The ``follow_path`` action of a controller (see the module docstring)."""

    LABEL = 'FollowPath'
    ERROR_NONE = FOLLOW_ERROR_NONE
    ERROR_UNKNOWN = FOLLOW_ERROR_UNKNOWN
    ERROR_REJECTED = FOLLOW_ERROR_INVALID_PATH

    def check_request(self, request: Any) -> None:
        """Raise GoalRejected for an empty path or one with a waypoint not finite."""
        if not request.path.poses:
            raise GoalRejected('the path is empty')
        for stamped in request.path.poses:
            p = stamped.pose.position
            if not all(math.isfinite(v) for v in (p.x, p.y)):
                raise GoalRejected('a waypoint is not finite')

    def feedback(self, goal: ControllerGoal, pose: Pose2D, frame_id: str,
                 remaining_m: float, remaining_s: float, replans: int,
                 speed_m_s: float) -> None:
        """Publish one feedback message: the distance to the goal and the speed."""
        msg = self._type.Feedback()
        msg.distance_to_goal = float(remaining_m)
        msg.speed = float(speed_m_s)
        goal.action.publish_feedback(msg)
