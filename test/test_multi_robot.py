"""
Two robots on one computer and one ROS_DOMAIN_ID, each reaching its own goal.

``bringup_fake.sh --namespace r1`` and ``--namespace r2 --single-process``, as real
processes (r1's nodes one process each, r2's in one navkf_robot: both modes side by side).

Each robot reaches its own goal (``send_goal --namespace``) by its own ground truth, both
goals running at the same time; the robot not given a goal does not move while the
other drives; ``/tf`` carries both frame trees (``r1/odom -> r1/base_link``, the same for
r2) and the gyro's frame is ``rN/imu_link``. Then a FollowPath goal (Nav2's path
follower interface) on ``/r1/follow_path`` in ``r1/odom`` succeeds on r1's fake hardware.
``navkf_record --namespace r2`` records r2's topics (and the global ``/tf``), none of r1's.
The figures (arrival errors) are printed (``pytest -s``).
"""

import math
import os
import signal
import time

from harness import NodeProcess, wait_until
from nav_msgs.msg import Odometry
from navkf_ros.nodes.qos import sensor_qos
from navkf_ros.tools.demo import sample_of
import pytest
from sensor_msgs.msg import Imu
from test_bringup import _fake_params, BringUp, env, FAKE  # noqa: F401 (env: a fixture)
from test_interop import PathFollower
from test_system import final_error

pytestmark = [pytest.mark.slow(seconds=34), pytest.mark.system, pytest.mark.process]

#: short goals, so that two fake systems on a 2-core machine are done soon
GOALS = {'r1': (0.4, 0.1, 0.0), 'r2': (0.3, -0.15, 20.0)}
#: each robot's process mode: r1 one process per node, r2 all in one navkf_robot
MODE_FLAGS = {'r1': [], 'r2': ['--single-process']}
#: the robot stands this long after its bring-up (the ekf learns the gyro bias)
STAND_S = 2.0


def _moved(collector, start):
    last = collector.last()
    if last is None or start is None:
        return 0.0
    x, y, _ = sample_of(last)
    return math.hypot(x - start[0], y - start[1])


def _goal_args(name, timeout=90):
    x, y, yaw = GOALS[name]
    return [str(x), str(y), str(yaw), '--namespace', name, '--wait', '--timeout', str(timeout)]


@pytest.mark.timeout(300)
def test_two_namespaced_robots_reach_their_own_goals(env, scratch, ros, domain_id):  # noqa: F811
    """r1 and r2 drive at the same time, each to its goal; TF has both trees."""
    from tf2_msgs.msg import TFMessage
    truth = {n: ros.subscribe(Odometry, f'/{n}/ground_truth/odom') for n in GOALS}
    imu = {n: ros.subscribe(Imu, f'/{n}/imu/data', sensor_qos()) for n in GOALS}
    tf = ros.subscribe(TFMessage, '/tf')
    params = _fake_params(scratch)
    # r1 in separate processes, r2 in one navkf_robot process: both modes, one test
    bringups = {n: BringUp(FAKE, ['--params', params, '--namespace', n, '--log-dir',
                                  os.path.join(scratch, f'logs_{n}')] + MODE_FLAGS[n], env)
                for n in GOALS}
    senders = {}
    recorder = None
    bag = os.path.join(scratch, 'bag_r2')
    try:
        for name, bringup in bringups.items():
            assert bringup.wait_for_text('all nodes up', 150), bringup.text()
            assert f'namespace /{name}' in bringup.text()
            assert 'discovery range LOCALHOST' in bringup.text()
        assert 'navkf_robot is up' in bringups['r2'].text()
        assert 'gyro_driver is up' in bringups['r1'].text()
        # navkf_record --namespace r2: the relative topics are r2's, /tf stays global
        recorder = NodeProcess('navkf_record', [bag, '--namespace', 'r2', '--topics', 'odom',
                                                'joint_states', '/tf'], domain_id)
        assert wait_until(lambda: 'recording /r2/odom' in recorder.output(), 20.0), \
            recorder.output()
        # each robot's links in a folder of its namespace
        assert all(os.path.islink(os.path.join(scratch, n, 'gyro')) for n in GOALS)
        assert all(truth[n].wait_for_count(5, 20.0) for n in GOALS)
        time.sleep(STAND_S)
        start = {n: sample_of(truth[n].last()) for n in GOALS}

        senders['r1'] = NodeProcess('send_goal', _goal_args('r1'), domain_id)
        # r1 drives; r2, with no goal yet, stands where it was
        assert wait_until(lambda: _moved(truth['r1'], start['r1']) > 0.05, 30.0), \
            senders['r1'].output()
        r2_moved_meanwhile = _moved(truth['r2'], start['r2'])
        assert r2_moved_meanwhile < 0.002, r2_moved_meanwhile
        senders['r2'] = NodeProcess('send_goal', _goal_args('r2'), domain_id)
        # both run at once: r1's goal is still open when r2's starts
        assert senders['r1'].poll() is None, senders['r1'].output()
        for name, sender in senders.items():
            assert sender.wait(120) == 0, sender.output()
            assert 'SUCCEEDED' in sender.output()
        time.sleep(0.5)
        assert recorder.stop(signal.SIGINT, timeout=20.0) == 0, recorder.output()
        counts, odom_frames = _bag_contents(bag)
        assert {'/r2/odom', '/r2/joint_states', '/tf'} <= set(counts), counts
        assert not any(topic.startswith('/r1/') for topic in counts), counts
        assert odom_frames == {'r2/odom'}, odom_frames
        assert counts['/r2/odom'] > 50, counts
        errors = {n: final_error(truth[n].last(), GOALS[n]) for n in GOALS}
        print('\nMULTI_ROBOT arrival errors by ground truth: ' + ', '.join(
            f'{n}: {e[0] * 1000:.1f} mm, {e[1]:.2f} deg' for n, e in errors.items()))
        for name, (pos_err, yaw_err) in errors.items():
            assert pos_err < 0.05 and yaw_err < 2.0, (name, pos_err, yaw_err)

        pairs = {(t.header.frame_id, t.child_frame_id)
                 for msg in tf.messages for t in msg.transforms}
        assert {('r1/odom', 'r1/base_link'), ('r2/odom', 'r2/base_link')} <= pairs, pairs
        assert not any(parent == 'odom' for parent, _ in pairs), pairs
        for name in GOALS:
            assert truth[name].last().header.frame_id == f'{name}/odom'
            assert imu[name].last().header.frame_id == f'{name}/imu_link'

        from action_msgs.msg import GoalStatus
        follower = PathFollower(ros, '/r1/follow_path')
        assert follower.client.wait_for_server(timeout_sec=20.0)
        x0, y0, _ = sample_of(truth['r1'].last())
        target = (x0 + 0.2, y0)
        handle = follower.send_path([(x0 + 0.1, y0), target], frame='r1/odom')
        status, result = follower.result(handle, 60.0)
        assert status == GoalStatus.STATUS_SUCCEEDED, result
        time.sleep(0.5)
        x, y, _ = sample_of(truth['r1'].last())
        follow_err = math.hypot(x - target[0], y - target[1])
        print(f'MULTI_ROBOT FollowPath on r1: {follow_err * 1000:.1f} mm from the path end '
              'by ground truth')
        assert follow_err < 0.05
        assert any(f.feedback.speed > 0.02 for f in follower.feedback)
    finally:
        for sender in senders.values():
            sender.stop()
        if recorder is not None:
            recorder.stop()
        for bringup in bringups.values():
            bringup.kill_everything()


def _bag_contents(path):
    """Return a bag's message count per topic and the frames of its /r2/odom messages."""
    from rosbags.highlevel import AnyReader
    from pathlib import Path
    counts, frames = {}, set()
    with AnyReader([Path(path)]) as reader:
        for connection, _, raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == '/r2/odom':
                frames.add(reader.deserialize(raw, connection.msgtype).header.frame_id)
    return counts, frames


@pytest.mark.timeout(60)
def test_a_node_says_when_no_section_of_a_params_file_is_its_own(domain_id, scratch):
    """ekf_node in /r1 with the shipped file (sections for the root): a WARN naming the fix."""
    from navkf_ros.installation import params_file
    shipped = params_file()
    overlay = os.path.join(scratch, 'overlay.yaml')
    with open(overlay, 'w', encoding='utf-8') as f:
        f.write('/**/gyro_driver:\n  ros__parameters:\n    scale: 1.0\n')
    args = ['--ros-args', '-r', '__ns:=/r1', '--params-file', shipped,
            '--params-file', overlay]
    with NodeProcess('ekf_node', args, domain_id) as node:
        assert wait_until(lambda: 'has no section for ekf_node' in node.output(), 30.0), \
            node.output()
        text = node.output()
    assert f"params file {shipped}: its section 'ekf_node' does not apply" in text
    assert "write the section as '/**/ekf_node'" in text
    assert 'frames r1/odom -> r1/base_link' in text
    # in the root namespace the same file's section is its own: nothing said
    with NodeProcess('ekf_node', ['--ros-args', '--params-file', shipped], domain_id) as node:
        assert wait_until(lambda: 'frames odom -> base_link' in node.output(), 30.0), \
            node.output()
        time.sleep(1.0)
        assert 'section' not in node.output(), node.output()
