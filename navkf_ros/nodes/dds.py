"""
The DDS transports of the nodes: Fast DDS without its shared-memory transport.

Why (the figures: doc/dds.md and doc/benchmarks.md#latency): when a Fast DDS 2.x
participant first sends to another participant over shared memory (a new participant,
a new endpoint matched), it opens that participant's port and checks it; while the
port's listener looks idle the check sleeps a third of the port's
``healthy_check_timeout_ms``, inside ``StatefulWriter::matched_reader_add`` or an
initial ACKNACK, with the writer's or the participant's mutex held. A node's
``publish()`` then waits that long: the stalls of ekf_node's odometry. Over UDP no port
is opened and nothing sleeps.

:func:`transport_environment` is the rule, applied by :func:`~navkf_ros.nodes.runner.
run_node` to the process's environment before ``rclpy.init``, so every node gets it
however it is started:

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (the bring-up's default) or
  ``ROS_LOCALHOST_ONLY=1``: ``SYSTEM_DEFAULT`` with the profile
  ``params/fastdds_localhost_udp.xml`` (``FASTRTPS_DEFAULT_PROFILES_FILE``): discovery
  by unicast on 127.0.0.1 as rmw_fastrtps's LOCALHOST does, UDP on the loopback only
  (with LOCALHOST rmw_fastrtps would replace a profile's transports by its own
  shared-memory + UDP pair, so the range itself must change);
- ``SUBNET``, ``SYSTEM_DEFAULT`` or unset (Jazzy's default is SUBNET):
  ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``;
- left alone: another RMW (``RMW_IMPLEMENTATION``), ``OFF``, a user's own
  ``FASTRTPS_DEFAULT_PROFILES_FILE`` or ``FASTDDS_BUILTIN_TRANSPORTS``, LOCALHOST with
  ``ROS_STATIC_PEERS`` (the profile has no place for them), and ``NAVKF_DDS_DEFAULTS=1``
  (the opt-out: Fast DDS's own transports).

Other processes (ros2 CLI, rviz, the tests' probes) need nothing: with their defaults
they discover these participants and talk to them over UDP.
"""

from __future__ import annotations

import os
from typing import Dict, Mapping, MutableMapping, Optional

from navkf_ros.installation import NotInstalled, params_file

#: The Fast DDS profile of the LOCALHOST case, in the package's params folder.
PROFILE_NAME = 'fastdds_localhost_udp.xml'
#: Set to 1 to keep Fast DDS's own transports (shared memory included).
OPT_OUT = 'NAVKF_DDS_DEFAULTS'


def transport_environment(environ: Mapping[str, str], profile: Optional[str]
                          ) -> Dict[str, Optional[str]]:
    """
    Return the environment changes that keep Fast DDS off shared memory (None: unset).

    ``profile``: the path of ``fastdds_localhost_udp.xml`` (None when it is not found:
    the LOCALHOST case is then left alone). Empty when nothing is to change (see the
    module docstring for the rule).
    """
    if environ.get(OPT_OUT) == '1' or environ.get('FASTRTPS_DEFAULT_PROFILES_FILE') \
            or environ.get('FASTDDS_BUILTIN_TRANSPORTS'):
        return {}
    if not (environ.get('RMW_IMPLEMENTATION') or 'rmw_fastrtps').startswith('rmw_fastrtps'):
        return {}
    discovery = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')
    if environ.get('ROS_LOCALHOST_ONLY') == '1' or discovery == 'LOCALHOST':
        if environ.get('ROS_STATIC_PEERS') or not profile:
            return {}
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT', 'ROS_LOCALHOST_ONLY': None,
                'FASTRTPS_DEFAULT_PROFILES_FILE': profile}
    if discovery in ('', 'SUBNET', 'SYSTEM_DEFAULT'):
        return {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}
    return {}


def profile_file() -> Optional[str]:
    """Return the path of the package's LOCALHOST profile, None when it is missing."""
    try:
        return params_file(PROFILE_NAME)
    except NotInstalled:
        return None


def apply_transport_environment(environ: MutableMapping[str, str] = os.environ
                                ) -> Dict[str, Optional[str]]:
    """Apply :func:`transport_environment` to ``environ``; return what changed."""
    changes = transport_environment(environ, profile_file())
    for key, value in changes.items():
        if value is None:
            environ.pop(key, None)
        else:
            environ[key] = value
    return changes


def describe(changes: Mapping[str, Optional[str]]) -> str:
    """Return the log line for the changes made (empty when none)."""
    if not changes:
        return ''
    what = ', '.join(f'{k}={v}' if v is not None else f'{k} unset'
                     for k, v in sorted(changes.items()))
    return (f'DDS without shared memory (its port checks stall publish() up to 333 ms; '
            f'{OPT_OUT}=1 keeps it): {what}')
