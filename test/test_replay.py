"""
navkf_replay on bags written with rosbags: every storage, and what real bags contain.

A simulated drive (:mod:`bag_helpers`) fed live to the five estimators is written as a
bag; the replay must end exactly where the live estimators ended, whatever the storage.
Then the bag is spoiled the ways real bags are (duplicated, late, missing, foreign,
undecodable messages, gaps, clock jumps, other rates, a killed recorder): each gives a
clear note or a clear error, never a traceback.
"""

import json
import math
import os

from bag_helpers import EPOCH_S, messages, simulated_drive, write_bag
from navkf_ros.core.estimators import EstimatorConfig, ESTIMATORS
from navkf_ros.tools.bag_io import BagError, read_run
from navkf_ros.tools.replay import main
from navkf_ros.tools.replay_run import order_streams, replay
import pytest

CONFIG = EstimatorConfig()


@pytest.fixture(scope='module')
def store():
    """Give the Jazzy type store of rosbags."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope='module')
def drive():
    """Simulate one drive, fed live to the estimators."""
    return simulated_drive()


@pytest.fixture(scope='module')
def items(store, drive):
    """Give the drive's messages in receive order."""
    return messages(store, drive)


def _replayed(path, jump_back_s=1.0):
    run = read_run(str(path))
    streams = order_streams(run, jump_back_s)
    streams.notes[:0] = run.notes
    return replay(streams, CONFIG)


def _assert_same(result, final, tol=1e-9):
    for name in ESTIMATORS:
        e, live = result.estimates[name], final[name]
        assert abs(e.x_m - live.x) < tol and abs(e.y_m - live.y) < tol, name
        assert abs(math.remainder(e.yaw_rad - live.yaw, 2 * math.pi)) < tol, name


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3', 'rosbag1'])
def test_every_storage_replays_to_the_live_estimates(tmp_path, items, drive, storage):
    """rosbag2 MCAP, rosbag2 sqlite3 and ROS 1: the same samples, the same ends."""
    path = tmp_path / ('run.bag' if storage == 'rosbag1' else 'run')
    result = _replayed(write_bag(path, items, storage))
    _assert_same(result, drive.final)
    assert result.truth_source == 'ground_truth/odom'
    assert result.estimates['ekf'].error_m < 0.02
    assert abs(result.estimates['encoder'].path_m - 1.5) < 0.05   # 6 s at 0.25 m/s
    assert result.notes == []


def test_duplicated_and_late_messages_are_put_in_order(tmp_path, items, drive):
    """Duplicates dropped, late messages put back in stamp order: the same ends."""
    wheels = [m for m in items if m[0] == '/joint_states']
    gyro = [m for m in items if m[0] == '/imu/data']
    spoiled = list(items) + [m[:2] + (m[2] + 0.001, m[3]) for m in wheels[10:20]]  # twice
    late = {id(m) for m in gyro[100:140:2]}   # received after the next one
    spoiled = [m[:2] + (m[2] + 0.015, m[3]) if id(m) in late else m for m in spoiled]
    result = _replayed(write_bag(tmp_path / 'bag', spoiled))
    _assert_same(result, drive.final)
    text = ' '.join(result.notes)
    assert 'joint_states: 10 message(s) with a duplicated stamp' in text
    assert 'imu/data: 20 message(s) recorded after a newer stamp' in text


def test_gyro_gap_is_reported_and_bridged_by_the_encoders(tmp_path, items):
    """A second without the gyro: a note names the gap; the gyro estimators go on."""
    t_gap = EPOCH_S + 4.0
    spoiled = [m for m in items if not (m[0] == '/imu/data' and t_gap <= m[2] < t_gap + 1.0)]
    result = _replayed(write_bag(tmp_path / 'bag', spoiled))
    assert any(n.startswith('imu/data: 1 gap(s)') and 's at +3.9' in n
               for n in result.notes), result.notes
    assert result.estimates['ekf'].error_m < 0.05


def test_clock_jump_back_restarts_like_ekf_node(tmp_path, store, drive, items):
    """A restarted simulation in the same bag: the replay is that of the second run."""
    first = messages(store, simulated_drive(3.0, seed=9))
    shift = drive.wheels[-1][0] - EPOCH_S + 5.0   # the second run recorded afterwards
    later = [(topic, typ, t + shift, msg) for topic, typ, t, msg in items]
    result = _replayed(write_bag(tmp_path / 'bag', first + later))
    _assert_same(result, drive.final, tol=1e-5)   # other stamps: other float roundings
    assert any('clock jumped back' in n and '151 joint_states message(s) before it' in n
               for n in result.notes), result.notes


def test_clock_jump_forward_is_reported_as_a_jump(tmp_path, store, drive):
    """Stamps 100 s ahead from the middle on, bag times not: named a clock jump."""
    half = EPOCH_S + 4.0
    spoiled = []
    for topic, typ, t, msg in messages(store, drive):
        if t >= half:
            msg.header.stamp.sec += 100
        spoiled.append((topic, typ, t, msg))
    result = _replayed(write_bag(tmp_path / 'bag', spoiled))
    assert any('joint_states: stamps jump forward by 100.0' in n for n in result.notes), \
        result.notes


def test_topics_at_other_rates(tmp_path, items, drive):
    """A 20 Hz gyro under 50 Hz wheels: rates printed, the estimates close to live."""
    gyro = [m for m in items if m[0] == '/imu/data']
    slow = {id(m) for m in gyro[4::5]}
    spoiled = [m for m in items if m[0] != '/imu/data' or id(m) in slow]
    result = _replayed(write_bag(tmp_path / 'bag', spoiled))
    assert round(result.rates_hz['imu/data']) == 20
    assert round(result.rates_hz['joint_states']) == 50
    assert any('slower than joint_states' in n for n in result.notes)
    for name in ('gyro', 'ekf'):
        e, live = result.estimates[name], drive.final[name]
        assert math.hypot(e.x_m - live.x, e.y_m - live.y) < 0.005, name


def test_missing_imu_runs_on_the_encoders(tmp_path, items):
    """No IMU topic: a note; every gyro-aided estimator ends where the encoders do."""
    result = _replayed(write_bag(tmp_path / 'bag', [m for m in items if m[0] != '/imu/data']))
    assert any('no IMU on imu/data or imu/data_raw' in n for n in result.notes)
    enc = result.estimates['encoder']
    for name in ('gyro', 'kf'):
        assert abs(result.estimates[name].x_m - enc.x_m) < 1e-6


def test_imu_without_orientation_uses_the_rate(tmp_path, store, drive):
    """imu/data with orientation_covariance[0] = -1: the rate is integrated, with a note."""
    result = _replayed(write_bag(tmp_path / 'bag', messages(store, drive, orientation=False)))
    assert any('no orientation' in n for n in result.notes)
    assert result.estimates['gyro'].error_m < 0.05


def test_another_type_on_the_imu_topic_is_ignored(tmp_path, items):
    """A JointState on imu/data is named and ignored, the rest replayed."""
    spoiled = [(('/imu/data', 'sensor_msgs/msg/JointState') + m[2:]) if m[0] == '/joint_states'
               and i % 7 == 0 else m for i, m in enumerate(items) if m[0] != '/imu/data']
    spoiled += [m for m in items if m[0] == '/joint_states']
    spoiled.sort(key=lambda m: m[2])
    result = _replayed(write_bag(tmp_path / 'bag', spoiled))
    assert any('/imu/data carries sensor_msgs/msg/JointState, not sensor_msgs/msg/Imu'
               in n for n in result.notes), result.notes


def test_undecodable_messages_are_counted(tmp_path, items, drive):
    """Damaged bytes in a few joint_states: skipped and counted."""
    spoiled = list(items)
    wheels = [i for i, m in enumerate(spoiled) if m[0] == '/joint_states']
    for i in wheels[50:53]:
        topic, typ, t, _ = spoiled[i]
        spoiled[i] = (topic, typ, t, b'\x00\x01\x00\x00\xff\xff\xff\x7f')
    result = _replayed(write_bag(tmp_path / 'bag', spoiled))
    assert any('3 message(s) could not be decoded' in n for n in result.notes)
    _assert_same(result, drive.final, tol=0.01)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_killed_recorder_bag_is_read_up_to_its_last_flush(tmp_path, items, storage):
    """No metadata.yaml, no MCAP summary: read through a repaired copy, bag untouched."""
    cut = len(items) - 150
    bag = write_bag(tmp_path / 'bag', items, storage, crash_after=cut, flush_every=100)
    files = {f.name: f.read_bytes() for f in bag.iterdir()}
    assert 'metadata.yaml' not in files
    result = _replayed(bag)
    flushed = [m for m in items[:cut - cut % 100] if m[0] == '/joint_states']
    assert result.wheel_updates == len(flushed)   # everything up to the last flush
    text = ' '.join(result.notes)
    assert 'metadata.yaml was missing' in text
    assert ('was not closed' in text) == (storage == 'mcap')
    assert {f.name: f.read_bytes() for f in bag.iterdir()} == files


def test_mcap_cut_before_any_chunk_is_an_error(tmp_path, items):
    """A recorder killed before its first flush leaves nothing to read: a clear error."""
    bag = write_bag(tmp_path / 'bag', items, crash_after=50, flush_every=1000)
    with pytest.raises(BagError, match='cut before its first chunk'):
        read_run(str(bag))


def _run_main(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize('case', ['no_joint_states', 'string_on_joint_states',
                                  'wrong_joint_names', 'not_a_bag', 'empty_dir', 'missing'])
def test_bags_that_cannot_be_replayed_exit_3_with_a_message(tmp_path, store, items, drive,
                                                            case, capsys):
    """Each unusable bag: exit code 3 and one line saying why, no traceback."""
    path = tmp_path / 'bag'
    argv = []
    if case == 'no_joint_states':
        write_bag(path, [m for m in items if m[0] != '/joint_states'])
        expect = 'no sensor_msgs/msg/JointState on joint_states'
    elif case == 'string_on_joint_states':
        text = store.types['std_msgs/msg/String'](data='hello')
        write_bag(path, [('/joint_states', 'std_msgs/msg/String', EPOCH_S, text)])
        expect = 'joint_states carries std_msgs/msg/String'
    elif case == 'wrong_joint_names':   # named in the params: not looked for in the bag
        write_bag(path, messages(store, drive, joints=('wheel_l', 'wheel_r')))
        expect = "names seen: ['wheel_l', 'wheel_r']"
        params = tmp_path / 'p.yaml'
        params.write_text('/**:\n  ros__parameters:\n    left_wheel_joint: left_wheel_joint\n'
                          '    right_wheel_joint: right_wheel_joint\n')
        argv = ['--params', str(params)]
    elif case == 'not_a_bag':
        path = tmp_path / 'notes.bag'
        path.write_text('not a bag')
        expect = 'not a readable rosbag2'
    elif case == 'empty_dir':
        path.mkdir()
        expect = 'not a readable rosbag2'
    else:
        expect = 'no such file or directory'
    code, out, err = _run_main([str(path)] + argv, capsys)
    assert code == 3
    assert expect in err and 'Traceback' not in err, err


def test_command_line_truth_json_and_plot(tmp_path, items, drive, capsys):
    """--truth overrides the ground truth; --json has the documented keys; --plot draws."""
    bag = write_bag(tmp_path / 'bag', items)
    out_json, out_png = tmp_path / 'r.json', tmp_path / 'r.png'
    truth = drive.truth[-1]
    code, out, err = _run_main([str(bag), '--truth', str(truth[1]), str(truth[2] + 0.1),
                                str(math.degrees(truth[3])), '--json', str(out_json),
                                '--plot', str(out_png)], capsys)
    assert code == 0, err
    assert 'measured end pose (measured (--truth))' in out
    assert 'x real time' in out
    figures = json.loads(out_json.read_text())
    for name in ESTIMATORS:
        e = figures['estimators'][name]
        assert set(e) >= {'x', 'y', 'yaw', 'error_m', 'error_deg'}
        assert abs(e['x'] - drive.final[name].x) < 1e-9
    assert figures['estimators']['ekf']['error_m'] > 0.08   # 10 cm off the truth
    assert os.path.getsize(out_png) > 1000
    # What the EKF learned: in the table and in the JSON (issue 22).
    assert 'what the ekf learned: gyro_bias_rad_s' in out and 'slip_intervals' in out
    learned = figures['estimators']['ekf']['learned']
    for key in ('gyro_bias_rad_s', 'gyro_scale', 'wheel_diameter_ratio', 'wheelbase_scale',
                'comparisons_accepted', 'comparisons_rejected', 'zupt_updates'):
        assert key in learned, key
    assert learned['comparisons_accepted'] > 0


def test_params_file_sets_the_estimators(tmp_path, items, capsys):
    """A params file's /** and ekf_node sections reach the estimators; bad values exit 2."""
    bag = write_bag(tmp_path / 'bag', items)
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    wheel_separation: 0.2\n')
    code, out, _ = _run_main([str(bag), '--params', str(params), '--json',
                              str(tmp_path / 'a.json')], capsys)
    assert code == 0
    wide = json.loads((tmp_path / 'a.json').read_text())['estimators']['encoder']
    code, out, _ = _run_main([str(bag), '--json', str(tmp_path / 'b.json')], capsys)
    nominal = json.loads((tmp_path / 'b.json').read_text())['estimators']['encoder']
    assert abs(wide['yaw'] - nominal['yaw'] * 0.16 / 0.2) < 1e-3
    params.write_text('ekf_node:\n  ros__parameters:\n    gyro_timeout: -1.0\n')
    code, out, err = _run_main([str(bag), '--params', str(params)], capsys)
    assert code == 2 and 'gyro_timeout' in err
