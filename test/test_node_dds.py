"""The nodes' DDS transports (navkf_ros.nodes.dds): Fast DDS without shared memory."""

import xml.etree.ElementTree as ET

from diagnostic_msgs.msg import DiagnosticArray
from harness import NodeProcess, ros_args, wait_until
from navkf_ros.nodes.dds import (
    apply_transport_environment, describe, OPT_OUT, profile_file, transport_environment)
import pytest

pytestmark = [pytest.mark.process]

PROFILE = '/share/navkf_ros/params/fastdds_localhost_udp.xml'
LOCALHOST_CHANGES = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
                     'ROS_LOCALHOST_ONLY': None, 'FASTRTPS_DEFAULT_PROFILES_FILE': PROFILE}
NS = {'d': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


@pytest.mark.parametrize('environ, expected', [
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, LOCALHOST_CHANGES),
    ({'ROS_LOCALHOST_ONLY': '1'}, LOCALHOST_CHANGES),
    ({'ROS_LOCALHOST_ONLY': '1', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},
     LOCALHOST_CHANGES),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'},
     LOCALHOST_CHANGES),
    ({}, {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'},
     {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}, {}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'},
     {}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'FASTRTPS_DEFAULT_PROFILES_FILE': '/my.xml'},
     {}),
    ({'FASTDDS_BUILTIN_TRANSPORTS': 'SHM'}, {}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '192.168.0.7'}, {}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', OPT_OUT: '1'}, {}),
])
def test_the_rule(environ, expected):
    """LOCALHOST gets the profile, SUBNET UDP only; a user's own choice is left alone."""
    assert transport_environment(environ, PROFILE) == expected


def test_localhost_is_left_alone_without_the_profile():
    """A missing profile file changes nothing (Fast DDS's defaults, not a broken setup)."""
    assert transport_environment({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, None) == {}


def test_apply_changes_the_mapping_and_says_so():
    """Values are set, None unsets; the log line names every change and the opt-out."""
    environ = {'ROS_LOCALHOST_ONLY': '1', 'PATH': '/bin'}
    changes = apply_transport_environment(environ)
    assert environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert 'ROS_LOCALHOST_ONLY' not in environ and environ['PATH'] == '/bin'
    assert environ['FASTRTPS_DEFAULT_PROFILES_FILE'] == profile_file()
    line = describe(changes)
    assert 'ROS_LOCALHOST_ONLY unset' in line and OPT_OUT in line
    assert describe({}) == ''


def test_the_profile_is_udp_on_the_loopback_without_multicast():
    """The shipped profile: the default one, no builtin (shared-memory) transports."""
    path = profile_file()
    assert path is not None and path.endswith('params/fastdds_localhost_udp.xml')
    root = ET.parse(path).getroot()
    transports = root.findall('.//d:transport_descriptor', NS)
    assert [t.find('d:type', NS).text for t in transports] == ['UDPv4']
    assert [a.text for a in root.iterfind('.//d:interfaceWhiteList/d:address', NS)] \
        == ['127.0.0.1']
    participant = root.find('.//d:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    assert participant.find('.//d:useBuiltinTransports', NS).text == 'false'
    builtin = participant.find('.//d:builtin', NS)
    assert builtin.find('d:metatrafficMulticastLocatorList', NS) is None
    assert builtin.find('.//d:initialPeersList//d:address', NS).text == '127.0.0.1'


def shared_memory_segments(pid):
    """Return the Fast DDS shared-memory files a process has mapped."""
    with open(f'/proc/{pid}/maps') as fh:
        return {line.split()[-1] for line in fh if '/dev/shm/fastrtps' in line}


@pytest.mark.timeout(60)
@pytest.mark.parametrize('opt_out', [False, True])
def test_a_node_maps_no_shared_memory_and_a_default_probe_hears_it(ros, opt_out):
    """ekf_node under LOCALHOST: UDP only, heard by the tests' (shared-memory) probe."""
    diagnostics = ros.subscribe(DiagnosticArray, '/diagnostics', 100)
    node = NodeProcess('ekf_node', ros_args({'diagnostics_period': 0.2}), ros.domain_id,
                       env={OPT_OUT: '1'} if opt_out else None)
    try:
        assert wait_until(lambda: any(s.name.startswith('ekf_node')
                                      for m in diagnostics.messages for s in m.status),
                          20.0), node.output()
        segments = shared_memory_segments(node.pid)
        if opt_out:
            assert segments, 'the opt-out keeps Fast DDS shared memory'
            assert 'DDS without shared memory' not in node.output()
        else:
            assert segments == set(), segments
            assert 'DDS without shared memory' in node.output()
    finally:
        node.stop()
