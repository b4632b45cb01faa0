"""
navkf_replay on other robots' bags: their topic and joint names, their URDF, a reference.

Bags written with rosbags in the shapes the issue names: a TurtleBot3-shaped Humble
sqlite3 bag (``/imu``, ``/joint_states`` with ``wheel_left_joint`` / ``wheel_right_joint``,
the driver's own ``/odom``, ``/robot_description``), MCAP and ROS 1 bags with named topics,
an IMU without orientation, a position-only reference (CSV and every topic type). The
replay of a simulated drive must end where the live estimators ended; the reference
scores must find the drive's true track in the reference's frame.
"""

import csv
import json
import math
import os

from bag_helpers import (
    EPOCH_S, foreign_odometry, messages, odometry, reference_messages, robot_description,
    simulated_drive, transformed, TURTLEBOT3_URDF, write_bag)
from navkf_ros.core.estimators import ESTIMATORS
from navkf_ros.tools.bag_io import read_run
from navkf_ros.tools.replay import main
from navkf_ros.tools.replay_run import own_odometry
import pytest

TB3_JOINTS = ('wheel_left_joint', 'wheel_right_joint')
REFERENCE_TYPES = ['nav_msgs/msg/Odometry', 'geometry_msgs/msg/PoseStamped',
                   'geometry_msgs/msg/PoseWithCovarianceStamped',
                   'geometry_msgs/msg/PointStamped', 'sensor_msgs/msg/NavSatFix']
#: The reference's frame: rotated and moved from the robot's start.
THETA, TX, TY = 0.7, 3.0, -2.0


@pytest.fixture(scope='module')
def store():
    """Give the Jazzy type store of rosbags."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope='module')
def drive():
    """Simulate one drive, fed live to the estimators."""
    return simulated_drive()


def _tb3_items(store, drive, orientation='yes', urdf=TURTLEBOT3_URDF):
    items = messages(store, drive, joints=TB3_JOINTS, imu_topic='/imu', truth=False,
                     orientation=orientation)
    items += foreign_odometry(store, drive)
    items.append(robot_description(store, urdf, EPOCH_S - 0.5))
    return sorted(items, key=lambda m: m[2])


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def _json(path):
    return json.loads(path.read_text())


def _assert_live(figures, drive, tol=1e-9):
    for name in ESTIMATORS:
        e, live = figures['estimators'][name], drive.final[name]
        assert abs(e['x'] - live.x) < tol and abs(e['y'] - live.y) < tol, name


def test_turtlebot3_shaped_bag_replays_with_nothing_given(tmp_path, store, drive, capsys):
    """Humble sqlite3, /imu, wheel_left_joint, a foreign /odom, a URDF: all found, said."""
    bag = write_bag(tmp_path / 'tb3', _tb3_items(store, drive), 'sqlite3')
    code, out, err = _run([bag, '--json', tmp_path / 'r.json'], capsys)
    assert code == 0, err
    assert "wheel joints 'wheel_left_joint' (left) and 'wheel_right_joint' (right), from " \
        '/robot_description' in out
    assert 'wheel_radius 0.0330 m taken from' in out
    assert 'wheel_separation 0.1600 m taken from' in out
    assert 'the gyro is read from /imu, its only Imu topic' in out
    assert "odom in the bag is not ekf_node's (odom -> base_footprint" in out
    figures = _json(tmp_path / 'r.json')
    _assert_live(figures, drive)   # the gyro was used: the gyro estimators as live
    assert all(e['live'] is None for e in figures['estimators'].values())
    assert abs(figures['estimators']['gyro']['x'] - figures['estimators']['encoder']['x']) \
        > 1e-4


def test_urdf_geometry_reaches_the_estimators_unless_the_params_give_it(
        tmp_path, store, drive, capsys):
    """A URDF with the wheels 0.2 m apart scales the encoder turn; --params wins."""
    wide = TURTLEBOT3_URDF.replace('0.0 0.08 0.023', '0.0 0.1 0.023').replace(
        '0.0 -0.080 0.023', '0.0 -0.1 0.023')
    bag = write_bag(tmp_path / 'wide', _tb3_items(store, drive, urdf=wide))
    code, out, err = _run([bag, '--json', tmp_path / 'w.json'], capsys)
    assert code == 0 and 'wheel_separation 0.2000 m taken from' in out, err
    yaw = _json(tmp_path / 'w.json')['estimators']['encoder']['yaw']
    assert abs(yaw - drive.final['encoder'].yaw * 0.16 / 0.2) < 1e-3
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    wheel_separation: 0.16\n')
    code, out, _ = _run([bag, '--params', params, '--json', tmp_path / 'n.json'], capsys)
    assert code == 0 and "wheel_separation 0.16 m from --params (the bag's" in out
    yaw = _json(tmp_path / 'n.json')['estimators']['encoder']['yaw']
    assert abs(yaw - drive.final['encoder'].yaw) < 1e-9


@pytest.mark.parametrize('storage,argv', [
    ('mcap', ['--joint-states', '/wheels', '--imu', '/sensors/imu']),
    ('rosbag1', ['-r', '/wheels:=joint_states', '-r', '/sensors/imu:=imu/data']),
    ('sqlite3', ['--joint-states', 'wheels', '-r', 'sensors/imu:=imu/data'])])
def test_named_topics_in_every_storage(tmp_path, store, drive, storage, argv, capsys):
    """--joint-states / --imu and the remap syntax: the replay ends as live."""
    items = messages(store, drive, wheel_topic='/wheels', imu_topic='/sensors/imu')
    items += messages(store, drive, wheel_topic='/other_joints', imu_topic='/imu/bad',
                      truth=False)   # decoys: more than one candidate of each type
    path = tmp_path / ('run.bag' if storage == 'rosbag1' else 'run')
    bag = write_bag(path, sorted(items, key=lambda m: m[2]), storage)
    code, out, err = _run([bag, *argv, '--json', tmp_path / 'r.json'], capsys)
    assert code == 0, err
    _assert_live(_json(tmp_path / 'r.json'), drive)


@pytest.mark.parametrize('case', ['missing_imu', 'missing_wheels', 'wrong_type', 'two_imus',
                                  'sides_unknown', 'bad_remap', 'missing_reference'])
def test_a_name_the_bag_lacks_or_an_open_choice_is_exit_2(tmp_path, store, drive, case,
                                                          capsys):
    """Exit 2 and the candidates listed: never a silent run on the wrong topic."""
    items = messages(store, drive, imu_topic='/imu_a')
    argv = []
    if case == 'missing_imu':
        argv, expect = ['--imu', '/imu'], ['--imu /imu is not in the bag', '/imu_a (']
    elif case == 'missing_wheels':
        argv, expect = ['--joint-states', 'wheels'], ['candidates: /joint_states (']
    elif case == 'wrong_type':
        argv, expect = ['--imu', '/joint_states'], ['carries sensor_msgs/msg/JointState']
    elif case == 'two_imus':
        items += [('/imu_b',) + m[1:] for m in items if m[0] == '/imu_a']
        expect = ['several sensor_msgs/msg/Imu topics', '/imu_a (', '/imu_b (', '--imu']
    elif case == 'sides_unknown':
        items = messages(store, drive, joints=('wheel_a', 'wheel_b'))
        expect = ["which joints are the wheels? joint_states names ['wheel_a', 'wheel_b']"]
    elif case == 'bad_remap':
        argv, expect = ['-r', '/imu_a:=gps'], ['expected FROM:=TO with TO one of']
    else:
        argv, expect = ['--reference', '/uwb'], ['--reference /uwb is not in the bag',
                                                 'candidates: /ground_truth/odom (']
    bag = write_bag(tmp_path / 'bag', sorted(items, key=lambda m: m[2]))
    code, out, err = _run([bag, *argv], capsys)
    assert code == 2, (out, err)
    for text in expect:
        assert text in err, err
    assert 'Traceback' not in err


def test_imu_with_a_zero_quaternion_and_zero_covariance_uses_the_rate(tmp_path, store,
                                                                      drive, capsys):
    """A driver that leaves the orientation all zero: no orientation, the rate integrated."""
    bag = write_bag(tmp_path / 'bag', _tb3_items(store, drive, orientation='zero'))
    code, out, err = _run([bag, '--json', tmp_path / 'r.json'], capsys)
    assert code == 0, err
    assert 'IMU messages carry no orientation: their angular_velocity.z is integrated' in out
    figures = _json(tmp_path / 'r.json')['estimators']
    for name in ('gyro', 'ekf'):   # the rate, not the encoders alone
        live = drive.final[name]
        assert math.hypot(figures[name]['x'] - live.x, figures[name]['y'] - live.y) < 0.03
    assert abs(figures['gyro']['yaw'] - figures['encoder']['yaw']) > 1e-4


def test_every_gyro_sample_rejected_is_exit_4_with_a_warning(tmp_path, store, drive, capsys):
    """Orientations of NaN: replayed on the encoders, but said loudly and exit 4."""
    bag = write_bag(tmp_path / 'bag', messages(store, drive, orientation='nan'))
    code, out, err = _run([bag], capsys)
    assert code == 4, (out, err)
    assert 'warning: every gyro sample' in err and 'was unusable' in err
    assert '| EKF |' in out   # the table is still printed


def test_reference_without_a_single_fix_is_exit_4(tmp_path, store, drive, capsys):
    """A NavSatFix reference that never had a fix: the replay's table, a warning, exit 4."""
    ref = reference_messages(store, transformed(drive, THETA, TX, TY),
                             'sensor_msgs/msg/NavSatFix', no_fix=True)
    bag = write_bag(tmp_path / 'bag', sorted(messages(store, drive) + ref,
                                             key=lambda m: m[2]))
    code, out, err = _run([bag, '--reference', '/uwb'], capsys)
    assert code == 4 and 'gave no position: the reference was unusable' in err, err


@pytest.mark.parametrize('msgtype', REFERENCE_TYPES)
def test_reference_topic_of_every_type_scores_the_estimators(tmp_path, store, drive,
                                                             msgtype, capsys):
    """The true track in another frame: the EKF's RMS is small, the encoders' larger."""
    ref = reference_messages(store, transformed(drive, THETA, TX, TY), msgtype)
    items = sorted(messages(store, drive, truth=False) + ref, key=lambda m: m[2])
    bag = write_bag(tmp_path / 'bag', items)
    code, out, err = _run([bag, '--reference', '/uwb', '--json', tmp_path / 'r.json'],
                          capsys)
    assert code == 0, err
    assert 'against the reference /uwb' in out and '| RMS [cm] |' in out
    figures = _json(tmp_path / 'r.json')
    ekf = figures['estimators']['ekf']['reference']
    assert ekf['rms_m'] < 0.02 and ekf['max_m'] < 0.04 and ekf['final_m'] <= ekf['max_m']
    assert ekf['window'] == 'first 20 s of motion'
    assert abs(math.remainder(ekf['alignment']['theta_rad'] - THETA, 2 * math.pi)) < 0.03
    true_loop = math.hypot(drive.truth[-1][1], drive.truth[-1][2])
    assert abs(ekf['loop_closure_m'] - true_loop) < 0.03
    assert figures['reference']['points'] == len(ref)


def test_reference_csv_tracks_and_plot(tmp_path, store, drive, capsys):
    """CSV t,x,y (seconds from the start), --align-s all, --tracks, --json-tracks, --plot."""
    points = transformed(drive, THETA, TX, TY)
    t0 = drive.wheels[0][0]
    ref = tmp_path / 'uwb.csv'
    ref.write_text('t,x,y\n' + ''.join(f'{t - t0:.3f},{x:.4f},{y:.4f}\n'
                                       for t, x, y in points))
    bag = write_bag(tmp_path / 'bag', messages(store, drive))
    out_csv, out_json, out_png = tmp_path / 't.csv', tmp_path / 'r.json', tmp_path / 'r.png'
    code, out, err = _run([bag, '--reference', ref, '--align-s', 'all', '--tracks', out_csv,
                           '--json', out_json, '--json-tracks', '--plot', out_png], capsys)
    assert code == 0, err
    assert 'stamps below 1e+08 s taken as seconds from the first joint_states stamp' in out
    assert 'aligned over the whole run' in out
    figures = _json(out_json)
    assert figures['estimators']['ekf']['reference']['rms_m'] < 0.02
    track = figures['estimators']['ekf']['track']
    assert abs(track[-1][1] - drive.final['ekf'].x) < 1e-9
    with open(out_csv) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(drive.wheels)
    assert abs(float(rows[-1]['kf_x']) - drive.final['kf'].x) < 1e-5
    assert os.path.getsize(out_png) > 1000


def test_align_over_the_start_shows_drift_that_the_whole_run_hides(tmp_path, store, drive,
                                                                   capsys):
    """The encoders' heading drift: larger errors aligned over 2 s than over the run."""
    ref = reference_messages(store, transformed(drive, THETA, TX, TY), 'geometry_msgs/msg/'
                             'PointStamped')
    bag = write_bag(tmp_path / 'bag', sorted(messages(store, drive) + ref,
                                             key=lambda m: m[2]))
    rms = {}
    for window in ('2', 'all'):
        code, _, err = _run([bag, '--reference', '/uwb', '--align-s', window, '--json',
                             tmp_path / f'{window}.json'], capsys)
        assert code == 0, err
        rms[window] = _json(tmp_path / f'{window}.json')['estimators']['encoder'][
            'reference']['max_m']
    assert rms['2'] > rms['all']


def test_live_replay_compares_only_with_ekf_node_odometry(tmp_path, store, drive):
    """ekf_node's frames (or odom/<mode> siblings): compared; a driver's odom: not."""
    wheels = drive.wheels
    own = [('/odom', 'nav_msgs/msg/Odometry', t, odometry(store, t, 0.0, 0.0, 0.0))
           for t, _, _ in wheels[::10]]
    bag = write_bag(tmp_path / 'own', sorted(messages(store, drive) + own,
                                             key=lambda m: m[2]))
    assert own_odometry(read_run(str(bag))) is None
    bag = write_bag(tmp_path / 'foreign', sorted(messages(store, drive)
                                                 + foreign_odometry(store, drive),
                                                 key=lambda m: m[2]))
    run = read_run(str(bag))
    assert 'not ekf_node' in own_odometry(run)
    assert own_odometry(run, base_frame='base_footprint') is None   # ekf_node so set up
    siblings = foreign_odometry(store, drive) + foreign_odometry(store, drive, '/odom/kf')
    bag = write_bag(tmp_path / 'siblings', sorted(messages(store, drive) + siblings,
                                                  key=lambda m: m[2]))
    assert own_odometry(read_run(str(bag))) is None
