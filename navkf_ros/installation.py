"""
The package as installed: its executables and nodes (one table) and its shared files.

:data:`EXECUTABLES` is the one list of the package's executables: ``setup.py`` builds
its ``console_scripts`` entry points from it, and :func:`executable_command` starts any
of them (the installed script, else the module's ``main``). :data:`NODES` is the
system's nodes, in start order, each with the topic whose publisher shows it is up.
This module imports nothing of the package and no ROS (``setup.py`` runs it alone).
"""

from __future__ import annotations

import os
import sys
from typing import Dict, List, Tuple

PACKAGE = 'navkf_ros'

#: executable name -> ``module:function`` (the console scripts, ``ros2 run navkf_ros NAME``)
EXECUTABLES: Dict[str, str] = {
    'gyro_driver': 'navkf_ros.nodes.gyro_driver:main',
    'motor_bridge': 'navkf_ros.nodes.motor_bridge:main',
    'ekf_node': 'navkf_ros.nodes.ekf_node:main',
    'quadratic_controller': 'navkf_ros.nodes.quadratic_controller:main',
    'fake_hardware': 'navkf_ros.nodes.fake_hardware:main',
    'navkf_robot': 'navkf_ros.nodes.robot:main',
    'send_goal': 'navkf_ros.tools.send_goal:main',
    'navkf_bench': 'navkf_ros.bench.cli:main',
    'navkf_record': 'navkf_ros.tools.record:main',
    'navkf_replay': 'navkf_ros.tools.replay:main',
    'navkf_setup': 'navkf_ros.tools.calibration_cli.cli:main',
}

#: programs started as modules only (no console script): name -> ``module:function``
MODULE_PROGRAMS: Dict[str, str] = {
    'navkf_demo': 'navkf_ros.tools.demo:main',
}

#: the system's nodes in start order: (executable, topic whose publisher shows it is up)
NODES: Tuple[Tuple[str, str], ...] = (
    ('fake_hardware', '/ground_truth/odom'),
    ('gyro_driver', '/imu/data'),
    ('motor_bridge', '/joint_states'),
    ('ekf_node', '/odom'),
    ('quadratic_controller', '/wheel_commands'),
)
#: the nodes of the fake-hardware system, in start order
SYSTEM_NODES: Tuple[str, ...] = tuple(name for name, _ in NODES)
#: the robot's nodes (all but the simulated hardware), in start order
ROBOT_NODES: Tuple[str, ...] = SYSTEM_NODES[1:]
#: a topic per node whose publisher shows the node is up
READY_TOPIC: Dict[str, str] = dict(NODES)
#: the executable that runs the robot's nodes in one process (``--single-process``)
ONE_PROCESS = 'navkf_robot'


class NotInstalled(LookupError):
    """A file or executable of the package cannot be found."""


def console_scripts() -> List[str]:
    """Return the ``console_scripts`` entry points (``name = module:function``)."""
    return [f'{name} = {target}' for name, target in EXECUTABLES.items()]


def share_file(*parts: str) -> str:
    """Return the path of a file of the package's share folder (installed, else source)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = os.path.join(get_package_share_directory(PACKAGE), *parts)
        if os.path.isfile(path):
            return path
    except (ImportError, LookupError, ValueError, OSError):
        pass
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.path.join(here, *parts)
    if os.path.isfile(path):
        return path
    raise NotInstalled(f'{os.path.join(*parts)} not found (is {PACKAGE} installed?)')


def params_file(name: str = 'fake_hardware.yaml') -> str:
    """Return the path of a params file shipped with the package (``params/<name>``)."""
    return share_file('params', name)


def executable_command(name: str) -> List[str]:
    """Return the command that starts an executable (installed, else its module's function)."""
    if name in EXECUTABLES:
        # As ros2 run finds it: lib/navkf_ros/<name> under the first prefix that has it.
        for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
            path = os.path.join(prefix, 'lib', PACKAGE, name)
            if prefix and os.path.isfile(path) and os.access(path, os.X_OK):
                return [path]
    target = EXECUTABLES.get(name) or MODULE_PROGRAMS.get(name)
    if target is None:
        raise NotInstalled(f'no executable {name!r} in {PACKAGE}')
    module, function = target.split(':')
    return [sys.executable, '-c', f'import sys; from {module} import {function}; '
            f'sys.exit({function}())']
