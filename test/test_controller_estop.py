"""quadratic_controller and the emergency stop: abort (default) or pause, never a resume."""

import time

from action_msgs.msg import GoalStatus
from harness import NodeProcess, ros_args, wait_until
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from test_interop import Navigator
from test_quadratic_controller_node import goal_msg, KinematicRobot, PARAMS, Rig

pytestmark = [pytest.mark.process]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def commands_after(robot, t_s):
    """Return the wheel commands received after monotonic time t_s."""
    return [m for m, t in zip(robot.commands.messages, robot.commands.arrival_times)
            if t > t_s]


@pytest.mark.timeout(90)
def test_a_stop_aborts_the_navigate_to_pose_goal_and_nothing_resumes(ros, domain_id):
    """Default abort: NavigateToPose ABORTED 'emergency stop'; goals refused; no resume."""
    robot = KinematicRobot(ros)
    state = ros.publisher(Bool, 'motor_bridge/estop_state', LATCHED)
    state.publish(Bool(data=False))
    nav = Navigator(ros)
    node = NodeProcess('quadratic_controller', ros_args(PARAMS), domain_id)
    try:
        assert nav.client.wait_for_server(timeout_sec=20.0), node.output()
        handle = nav.send(5.0, 0.0)
        assert wait_until(lambda: any(f.goal_id == handle.goal_id for f in nav.feedback),
                          10.0), node.output()
        state.publish(Bool(data=True))
        status, result = nav.result(handle, 10.0)
        assert status == GoalStatus.STATUS_ABORTED, (result, node.output())
        assert result.error_msg == 'emergency stop' and result.error_code != 0
        t_abort = time.monotonic()
        # a goal while stopped: aborted at once, with the same reason
        status, result = nav.result(nav.send(1.0, 0.0), 10.0)
        assert status == GoalStatus.STATUS_ABORTED and result.error_msg == 'emergency stop'
        state.publish(Bool(data=False))     # released
        time.sleep(1.5)
        assert commands_after(robot, t_abort + 0.3) == [], node.output()
        assert 'emergency stop released' in node.output()
    finally:
        node.stop()


@pytest.mark.timeout(90)
def test_pause_holds_the_goal_until_resume_after_the_release(ros, domain_id):
    """estop_reaction pause: held, no commands, still held after the release; ~/resume."""
    state = ros.publisher(Bool, 'motor_bridge/estop_state', LATCHED)
    state.publish(Bool(data=False))
    rig = Rig(ros, domain_id, {'estop_reaction': 'pause'})
    try:
        rig.send(goal_msg(5.0, 0.0, 0.0))
        goal_id = rig.executing()
        assert goal_id is not None and rig.moving(), rig.proc.output()
        state.publish(Bool(data=True))
        assert wait_until(lambda: 'paused by the emergency stop' in rig.proc.output(), 5.0)
        t_pause = time.monotonic()
        time.sleep(1.0)
        assert commands_after(rig.robot, t_pause + 0.3) == []
        response = ros.call(Trigger, 'quadratic_controller/resume')
        assert not response.success and 'still latched' in response.message
        state.publish(Bool(data=False))
        time.sleep(1.0)
        assert commands_after(rig.robot, t_pause + 0.3) == []     # no resume by itself
        assert rig.outcome(goal_id, GoalStatus.STATUS_ABORTED, 0.1) is None
        t_resume = time.monotonic()
        response = ros.call(Trigger, 'quadratic_controller/resume')
        assert response.success, response.message
        assert wait_until(lambda: any(abs(m.data[0]) > 1.0
                                      for m in commands_after(rig.robot, t_resume)), 5.0)
    finally:
        rig.close()
