"""The package builds with colcon and every executable is where ``ros2 run`` looks."""

import os
import shutil
import subprocess
import sys

from navkf_ros.installation import console_scripts
import pytest

pytestmark = [pytest.mark.process]

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def registered_executables():
    """Console-script names of the package's one table (setup.py builds its entry points)."""
    return [line.split(' = ')[0] for line in console_scripts()]


def test_every_planned_executable_is_registered():
    """setup.py registers the contract's executables and tools."""
    names = set(registered_executables())
    assert {'motor_bridge', 'gyro_driver', 'ekf_node', 'quadratic_controller',
            'fake_hardware', 'send_goal', 'navkf_bench'} <= names


@pytest.mark.timeout(300)
def test_colcon_build_installs_every_executable(tmp_path):
    """Build into a temporary folder and find lib/navkf_ros/<exe> via ament_index_python."""
    colcon = shutil.which('colcon')
    if colcon is None:
        pytest.fail('colcon is not on PATH: run the tests through scripts/run_tests.sh')
    src = tmp_path / 'src' / 'navkf_ros'
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        '.git', '.venv', '.ws', 'build', 'install', 'log', '__pycache__', '*.egg-info',
        '.pytest_cache', '.hypothesis'))
    ws = tmp_path
    build = subprocess.run(
        [colcon, '--log-base', str(ws / 'log'), 'build', '--base-paths', str(ws / 'src'),
         '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install')],
        cwd=str(ws), capture_output=True, text=True, timeout=280)
    assert build.returncode == 0, build.stdout + build.stderr
    names = registered_executables()
    probe = (
        'import os, sys\n'
        'from ament_index_python.packages import get_package_prefix, '
        'get_package_share_directory\n'
        "prefix = get_package_prefix('navkf_ros')\n"
        "share = get_package_share_directory('navkf_ros')\n"
        "assert os.path.isfile(os.path.join(share, 'package.xml'))\n"
        "assert os.path.isdir(os.path.join(share, 'params'))\n"
        'for name in sys.argv[1:]:\n'
        "    path = os.path.join(prefix, 'lib', 'navkf_ros', name)\n"
        '    assert os.access(path, os.X_OK), path\n'
        "print('found', len(sys.argv) - 1, 'in', prefix)\n")
    env = dict(os.environ)
    install = str(ws / 'install')
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [os.path.join(install, 'navkf_ros')] +
        [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
         if p and 'navkf_ros' not in p])
    found = subprocess.run([sys.executable, '-c', probe] + names, env=env,
                           capture_output=True, text=True, timeout=60)
    assert found.returncode == 0, found.stdout + found.stderr
    assert install in found.stdout
