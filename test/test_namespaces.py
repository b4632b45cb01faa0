"""
The pieces of a namespaced bring-up, without processes.

Params sections moved into a namespace, frame prefixes, the tools' ``--namespace``, the
discovery range and the lock.
"""

import os

from navkf_ros.core.params_file import (
    load, namespaced_sections, node_parameters, own_sections)
from navkf_ros.installation import params_file
from navkf_ros.nodes.parameters import params_files_of
from navkf_ros.nodes.shared_parameters import frame_prefix, prefixed_frames
from navkf_ros.tools import bringup
from navkf_ros.tools.ros_client import with_namespace
import pytest


def test_root_node_sections_move_into_the_namespace_and_wildcards_stay():
    sections = {'/**': {'wheel_radius': 0.03}, 'motor_bridge': {'port': '/dev/a'},
                '/gyro_driver': {'port': '/dev/g'}, '/**/ekf_node': {'mode': 'kf'},
                '/r2/quadratic_controller': {'law': 'pure_pursuit'}}
    out = namespaced_sections(sections, 'r1')
    assert list(out) == ['/**', '/r1/motor_bridge', '/r1/gyro_driver', '/**/ekf_node',
                         '/r2/quadratic_controller']
    expected = {'wheel_radius': 0.03, 'port': '/dev/a'}
    assert node_parameters(out, 'motor_bridge', '/r1') == expected
    # the root namespace keeps the file as it is
    assert namespaced_sections(sections, '/') == sections


def test_the_shipped_params_reach_every_node_in_a_namespace():
    """Through the bring-up's copy, each node in /r1 takes its own section of the file."""
    sections = load(params_file(), missing_ok=False)
    moved = namespaced_sections(sections, '/r1')
    for node in ('fake_hardware', 'gyro_driver', 'motor_bridge', 'ekf_node',
                 'quadratic_controller'):
        assert not own_sections(sections, node, '/r1'), node   # as shipped: the root's
        assert own_sections(moved, node, '/r1') == [f'/r1/{node}']
        assert node_parameters(moved, node, '/r1') == node_parameters(sections, node)


def test_own_sections_are_named_ones_not_wildcards():
    names = ['/**', '/*', 'motor_bridge', '/**/motor_bridge', '/r1/motor_bridge']
    assert own_sections(names, 'motor_bridge', '/') == ['motor_bridge', '/**/motor_bridge']
    assert own_sections(names, 'motor_bridge', '/r1') == ['/**/motor_bridge',
                                                          '/r1/motor_bridge']
    assert own_sections(['/**'], 'motor_bridge', '/') == []


def test_params_files_are_read_from_the_ros_args_only():
    argv = ['prog', '--params-file', 'not_ros.yaml', '--ros-args', '--params-file', 'a.yaml',
            '-r', '__ns:=/r1', '--params-file', 'b.yaml', '--', '--params-file', 'c.yaml']
    assert params_files_of(argv) == ['a.yaml', 'b.yaml']


@pytest.mark.parametrize('value, namespace, expected', [
    ('<namespace>/', '/', ''), ('<namespace>/', '/r1', 'r1/'),
    ('<namespace>/', '/fleet/r1', 'fleet/r1/'), ('', '/r1', ''), ('robot_a/', '/r1', 'robot_a/'),
    ('site/<namespace>/', '/r2', 'site/r2/'),
])
def test_frame_prefix(value, namespace, expected):
    assert frame_prefix(value, namespace) == expected


def test_prefixed_frames_by_default_and_overridden():
    values = {'odom_frame': 'odom', 'base_frame': 'base_link', 'frame_prefix': '<namespace>/',
              'other': 1}
    assert prefixed_frames(values, '/r1') == dict(values, odom_frame='r1/odom',
                                                  base_frame='r1/base_link')
    assert prefixed_frames(values, '/') == values
    none = dict(values, frame_prefix='')
    assert prefixed_frames(none, '/r1')['odom_frame'] == 'odom'


def test_tools_namespace_is_the_remap_syntax():
    assert with_namespace(['send_goal'], '') == ['send_goal']
    assert with_namespace(['send_goal'], 'r1') == ['send_goal', '--ros-args', '-r',
                                                   '__ns:=/r1']
    assert with_namespace(['t', '--ros-args', '-p', 'a:=1'], '/f/r2/') == [
        't', '--ros-args', '-p', 'a:=1', '-r', '__ns:=/f/r2']


def test_namespace_names_are_checked():
    assert bringup.valid_namespace('r1') == '/r1'
    assert bringup.valid_namespace('/fleet/r_2/') == '/fleet/r_2'
    assert bringup.valid_namespace('') == '/'
    for bad in ('1robot', 'r-1', 'r 1', 'é'):
        assert bringup.valid_namespace(bad) is None, bad


def test_discovery_range_defaults():
    rng = bringup.discovery_range
    assert rng(None, 'fake', {})[0] == 'LOCALHOST'
    assert rng(None, 'robot', {})[0] == 'SUBNET'
    assert rng(None, 'robot', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})[0] == \
        'LOCALHOST'
    assert rng(None, 'robot', {'ROS_LOCALHOST_ONLY': '1'})[0] == 'LOCALHOST'
    assert rng('lan', 'fake', {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}) == (
        'SUBNET', '--network lan')
    assert rng('local', 'robot', {}) == ('LOCALHOST', '--network local')
    assert '7650-7899' in bringup.network_hint('SUBNET', '1')
    assert '--network lan' in bringup.network_hint('LOCALHOST', '0')


def test_fastdds_ports_of_a_domain():
    assert bringup.fastdds_ports(0) == (7400, 7649)
    assert bringup.fastdds_ports(42) == (17900, 18149)


def test_port_links_get_the_namespace_folder():
    assert bringup.namespaced_port('/tmp/navkf/gyro', '/r1') == '/tmp/navkf/r1/gyro'
    assert bringup.namespaced_port('/tmp/navkf/gyro', '/f/r2') == '/tmp/navkf/f/r2/gyro'
    assert bringup.namespaced_port('/tmp/navkf/gyro', '/') == '/tmp/navkf/gyro'


def test_the_lock_is_per_domain_and_namespace(tmp_path, monkeypatch):
    monkeypatch.setenv('TMPDIR', str(tmp_path))
    root, r1, r2 = (bringup.DomainLock('7', ns) for ns in ('/', '/r1', '/r2'))
    other_r1 = bringup.DomainLock('7', 'r1')
    try:
        for lock in (root, r1, r2):
            lock.take()
        assert len({root.path, r1.path, r2.path}) == 3
        with pytest.raises(bringup.Failed, match='namespace /r1'):
            other_r1.take()
    finally:
        for lock in (root, r1, r2):
            lock.release()
    assert not os.listdir(tmp_path)
