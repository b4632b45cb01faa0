"""
navkf_record on the running fake-hardware system, navkf_replay on what it recorded.

The five executables run as processes (ekf_node with ``publish_comparison``), the
recorders beside them; the robot drives to a goal and stands. One live run is recorded by
three recorders at once (:func:`recorded_run`, shared by the tests: a live run is the
slow part). The replay of each bag must end where the live ``odom`` and ``odom/<mode>``
ended (the tolerance is explained at :data:`LIVE_TOLERANCE_M`), in MCAP and in sqlite3;
the recorder killed with SIGKILL leaves a bag that is still replayed up to its last flush.
"""

import json
import math
import os
import signal
import time

from harness import NodeProcess, ros_env, run_to_exit, wait_until
from navkf_ros.core.params_file import write_with_overrides
from navkf_ros.installation import params_file
from navkf_ros.tools.supervisor import Supervisor
from process_modes import PROCESS_MODES
import pytest

pytestmark = [pytest.mark.slow(seconds=49), pytest.mark.system, pytest.mark.process]

GOAL = ('0.8', '0.3', '20')
TOPICS = ['joint_states', 'imu/data', 'imu/data_raw', 'odom', 'odom/*', 'ground_truth/odom']
#: Live and replayed estimates fuse the samples alike (the stamp-order buffer: a wheel
#: reading after the gyro sample past it), but a gyro packet later than the node's hold
#: is dropped live and fused in the replay: a wheel reading then goes with the gyro's
#: heading extrapolated with its latest rate; the next step differences against that same
#: value, so the heading error is undone one step later and only that one step's position
#: keeps it (its length times the extrapolation error: well under a millimetre at
#: 0.3 m/s).
#: But a gyro later than ``gyro_timeout`` makes the live node fall back to the encoders
#: for that step, and that is not undone: on a loaded 2-core machine the gyro packets
#: arrive up to half a second late, so the test gives ekf_node a ``gyro_timeout`` above
#: that (the replay reads it from the same params file). The live node also starts at
#: its first message, the replay at the bag's first, while the robot stands.
LIVE_TOLERANCE_M = 0.005
LIVE_TOLERANCE_RAD = 0.005
#: ``gyrodometry`` is the exception: it chooses the gyro or the encoders for each step by a
#: threshold on the difference of their rates, and a wheel reading taken before its gyro
#: packets (extrapolated rate) can flip that choice for a step; a flipped step is not
#: undone. Seen once on a loaded machine: 6.4 mm after 0.85 m.
GYRODOMETRY_TOLERANCE_M = 0.02
GYRODOMETRY_TOLERANCE_RAD = 0.01
GYRO_TIMEOUT_S = 10.0


def _params(scratch):
    gyro, motor = os.path.join(scratch, 'gyro'), os.path.join(scratch, 'motor')
    return write_with_overrides(params_file(), os.path.join(scratch, 'params.yaml'), {
        'fake_hardware': {'gyro_port': gyro, 'motor_port': motor},
        'gyro_driver': {'port': gyro}, 'motor_bridge': {'port': motor},
        'ekf_node': {'publish_comparison': True, 'gyro_timeout': GYRO_TIMEOUT_S},
        # Coarse tolerances: the robot stands (the final estimates settled) sooner.
        'quadratic_controller': {'xy_goal_tolerance': 0.03, 'yaw_goal_tolerance': 0.03}})


#: The bags one live run writes: two closed ones (MCAP, sqlite3) and one whose recorder
#: is killed with SIGKILL (MCAP, never closed).
BAGS = ('mcap', 'sqlite3', 'mcap_killed')


def _drive_and_record(ros, domain_id, scratch, single_process):
    """Drive one goal with three recorders running; return their bags and the params."""
    params = _params(scratch)
    bags = {name: os.path.join(scratch, f'run_{name}') for name in BAGS}
    launcher = Supervisor(params, os.path.join(scratch, 'logs'), env=ros_env(domain_id))
    recorders = {}
    try:
        # Not goal_pose: a recorder subscribed to it lets send_goal publish before the
        # controller's subscription is matched (send_goal waits for any subscriber).
        for name, bag in bags.items():
            storage = name.split('_')[0]
            recorders[name] = NodeProcess(
                'navkf_record', [bag, '--storage', storage, '--topics'] + TOPICS,
                domain_id=domain_id)
        launcher.start_all(lambda topic: ros.node.count_publishers(topic) > 0, timeout_s=40.0,
                           single_process=single_process)
        for recorder in recorders.values():
            assert wait_until(lambda: 'recording /odom/encoder' in recorder.output(), 20.0), \
                recorder.output()
        time.sleep(2.0)   # stand: the EKF learns the gyro bias
        done = run_to_exit('send_goal', list(GOAL) + ['--wait', '--timeout', '120'],
                           domain_id=domain_id, timeout=150)
        assert done.returncode == 0, (done.stdout + done.stderr + '\n'
                                      + launcher.tail('quadratic_controller', 30))
        time.sleep(2.0)   # standing: no heading extrapolated at the last live message
        time.sleep(1.5)   # at least one flush after the stop, for the killed recorder
        killed = recorders['mcap_killed']
        killed.send_signal(signal.SIGKILL)
        killed.wait(timeout=10.0)
        for name in ('mcap', 'sqlite3'):
            recorder = recorders[name]
            assert recorder.stop(signal.SIGINT, timeout=20.0) == 0, recorder.output()
            assert 'messages in' in recorder.output()
    finally:
        for recorder in recorders.values():
            recorder.stop()
        launcher.stop_all()
    return bags, params


@pytest.fixture(scope='module', params=PROCESS_MODES)
def recorded_run(tmp_path_factory, request):
    """
    One live run recorded into every bag of :data:`BAGS` (shared by the tests below).

    Once per process mode (the robot's nodes separate, then in one navkf_robot). A
    failure here fails each test that uses it, with the same message.
    """
    from harness import RosTestContext, unique_domain_id
    scratch = str(tmp_path_factory.mktemp('recorded'))
    domain_id = unique_domain_id()
    ros = RosTestContext(domain_id)
    try:
        bags, params = _drive_and_record(ros, domain_id, scratch, request.param == 'single')
    finally:
        ros.close()
    return bags, params


def _replay(bag, params, scratch):
    out = os.path.join(scratch, 'replay.json')
    done = run_to_exit('navkf_replay', [bag, '--params', params, '--json', out,
                                        '--plot', os.path.join(scratch, 'replay.png')],
                       timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    with open(out) as fh:
        return json.load(fh), done.stdout


def _check_against_live(figures):
    for name, e in figures['estimators'].items():
        live = e['live']
        assert live is not None, f'no live odometry of {name} in the bag'
        mine = live['replayed']   # the replay at the stamp of the live node's last message
        tol_m, tol_rad = ((GYRODOMETRY_TOLERANCE_M, GYRODOMETRY_TOLERANCE_RAD)
                          if name == 'gyrodometry' else (LIVE_TOLERANCE_M, LIVE_TOLERANCE_RAD))
        assert math.hypot(mine['x'] - live['x'], mine['y'] - live['y']) < tol_m, (name, e)
        assert abs(math.remainder(mine['yaw'] - live['yaw'], 2 * math.pi)) < tol_rad, (name, e)
        assert e['error_m'] is not None and e['error_m'] < 0.2   # ground truth was there
    assert abs(figures['estimators']['ekf']['x'] - 0.8) < 0.1


@pytest.mark.timeout(300)   # the first test also runs the shared live run
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_recorded_run_replays_to_the_live_estimates(recorded_run, scratch, storage):
    """A run recorded by navkf_record replays to what ekf_node published live."""
    bags, params = recorded_run
    bag = bags[storage]
    assert os.path.isfile(os.path.join(bag, 'metadata.yaml'))
    figures, text = _replay(bag, params, scratch)
    _check_against_live(figures)
    assert 'x real time' in text
    assert os.path.getsize(os.path.join(scratch, 'replay.png')) > 1000


@pytest.mark.timeout(300)
def test_killed_recorder_leaves_a_replayable_bag(recorded_run, scratch):
    """SIGKILL: no metadata, no MCAP summary; the replay recovers up to the last flush."""
    bags, params = recorded_run
    bag = bags['mcap_killed']
    assert not os.path.exists(os.path.join(bag, 'metadata.yaml'))
    figures, text = _replay(bag, params, scratch)
    assert 'was not closed' in text and 'metadata.yaml was missing' in text
    _check_against_live(figures)
    assert not os.path.exists(os.path.join(bag, 'metadata.yaml'))   # the bag is untouched


def test_record_refuses_an_existing_directory(scratch):
    """An existing OUT is not overwritten: exit 2 with a message."""
    done = run_to_exit('navkf_record', [scratch, '--duration', '1'], timeout=30)
    assert done.returncode == 2, done.stdout + done.stderr
    assert 'exists already' in done.stderr


@pytest.mark.timeout(60)
def test_record_duration_closes_the_bag_and_an_empty_bag_is_refused(scratch, domain_id):
    """--duration ends the recording with a closed bag; replaying it says what is missing."""
    bag = os.path.join(scratch, 'empty')
    done = run_to_exit('navkf_record', [bag, '--duration', '1.5', '--storage', 'sqlite3'],
                       domain_id=domain_id, timeout=30)
    assert done.returncode == 0, done.stdout + done.stderr
    assert '0 messages in' in done.stdout
    assert os.path.isfile(os.path.join(bag, 'metadata.yaml'))
    done = run_to_exit('navkf_replay', [bag], timeout=30)
    assert done.returncode == 3
    assert 'no sensor_msgs/msg/JointState on joint_states' in done.stderr
