"""The package's layout: what runs on the robot does not import sim/, modules stay small."""

import ast
import os

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = os.path.join(REPO, 'navkf_ros')
#: The layers that run on the robot, and the one node allowed to use the simulation.
ROBOT_LAYERS = ('core', 'devices', 'nodes')
ALLOWED = {os.path.join('nodes', 'fake_hardware.py')}
MAX_LINES = 500
#: Folders that are not the repository's own content.
NOT_OURS = {'.git', '.venv', '.ws', 'build', 'install', 'log', '__pycache__',
            '.pytest_cache', '.hypothesis'}
# Built so that this file does not mention them itself.
OUTSIDE_PATHS = ('/' + 'shared' + '/', '..' + '/shared')


def module_name(path):
    """Return the dotted name of the module in ``path`` (a file under the package)."""
    rel = os.path.relpath(path, REPO)[:-len('.py')].split(os.sep)
    if rel[-1] == '__init__':
        rel = rel[:-1]
    return '.'.join(rel)


def imported_modules(source, name, is_package=False):
    """
    Return the absolute module names ``source`` (module ``name``) imports.

    ``from a import b`` counts as ``a`` and ``a.b`` (``b`` may be a module); relative
    imports are resolved against the module's package.
    """
    package = name.split('.') if is_package else name.split('.')[:-1]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                parent = '.'.join(base + ([node.module] if node.module else []))
            else:
                parent = node.module
            found.add(parent)
            found.update(f'{parent}.{alias.name}' for alias in node.names)
    return found


def imports_sim(source, name, is_package=False):
    """Return the imports of ``navkf_ros.sim`` (or a module of it) in ``source``."""
    return sorted(m for m in imported_modules(source, name, is_package)
                  if m == 'navkf_ros.sim' or m.startswith('navkf_ros.sim.'))


def package_files(*folders):
    """Yield the .py files under the package (or under its ``folders``)."""
    roots = [os.path.join(PACKAGE, f) for f in folders] or [PACKAGE]
    for root in roots:
        for folder, dirs, files in os.walk(root):
            dirs[:] = sorted(d for d in dirs if d not in NOT_OURS)
            for f in sorted(files):
                if f.endswith('.py'):
                    yield os.path.join(folder, f)


@pytest.mark.parametrize('source, name, expected', [
    ('import navkf_ros.sim.simulator', 'navkf_ros.core.x', ['navkf_ros.sim.simulator']),
    ('from navkf_ros.sim.simulator import RobotSimulator', 'navkf_ros.core.x',
     ['navkf_ros.sim.simulator', 'navkf_ros.sim.simulator.RobotSimulator']),
    ('from navkf_ros import sim', 'navkf_ros.nodes.x', ['navkf_ros.sim']),
    ('from ..sim import faults', 'navkf_ros.devices.x', ['navkf_ros.sim', 'navkf_ros.sim.faults']),
    ('from .. import sim', 'navkf_ros.devices.x', ['navkf_ros.sim']),
    ('def f():\n    from ...sim.gyro_model import GyroSensorModel\n',
     'navkf_ros.core.estimators.x',
     ['navkf_ros.sim.gyro_model', 'navkf_ros.sim.gyro_model.GyroSensorModel']),
    ('from .simulator import X', 'navkf_ros.core.x', []),
    ('from navkf_ros.simulation import X\nimport navkf_ros.simx', 'navkf_ros.core.x', []),
])
def test_the_import_check_sees_every_form(source, name, expected):
    """Absolute, ``from``, relative and function-level imports of sim/ are all found."""
    assert imports_sim(source, name) == expected


def test_the_import_check_resolves_a_package_init():
    """In a package's ``__init__``, ``.`` is the package itself, not its parent."""
    assert imports_sim('from . import sim', 'navkf_ros.devices', is_package=True) == []
    assert imports_sim('from .. import sim', 'navkf_ros.devices',
                       is_package=True) == ['navkf_ros.sim']
    assert imports_sim('from .. import sim', 'navkf_ros.core.estimators',
                       is_package=True) == []


def test_nothing_that_runs_on_the_robot_imports_sim():
    """core/, devices/ and the nodes (but fake_hardware) do not import navkf_ros.sim."""
    offenders = {}
    files = list(package_files(*ROBOT_LAYERS))
    assert len(files) > 10   # the layers were found
    for path in files:
        if os.path.relpath(path, PACKAGE) in ALLOWED:
            continue
        with open(path, encoding='utf-8') as fh:
            source = fh.read()
        found = imports_sim(source, module_name(path), path.endswith('__init__.py'))
        if found:
            offenders[os.path.relpath(path, REPO)] = found
    assert not offenders, f'modules that run on the robot import the simulation: {offenders}'


def test_fake_hardware_is_the_node_that_uses_sim():
    """The one exception is real (else the check above would test an empty rule)."""
    path = os.path.join(PACKAGE, 'nodes', 'fake_hardware.py')
    with open(path, encoding='utf-8') as fh:
        assert imports_sim(fh.read(), 'navkf_ros.nodes.fake_hardware')


def test_no_module_is_over_500_lines():
    """Every module of the package has at most 500 lines."""
    long = {}
    for path in package_files():
        with open(path, encoding='utf-8') as fh:
            n = sum(1 for _ in fh)
        if n > MAX_LINES:
            long[os.path.relpath(path, REPO)] = n
    assert not long, f'modules over {MAX_LINES} lines: {long}'


def test_nothing_in_the_repository_points_outside_it():
    """No file of the repository mentions a path of the shared design folder."""
    hits = []
    for folder, dirs, files in os.walk(REPO):
        dirs[:] = sorted(d for d in dirs if d not in NOT_OURS)
        for f in sorted(files):
            path = os.path.join(folder, f)
            try:
                with open(path, encoding='utf-8') as fh:
                    text = fh.read()
            except (UnicodeDecodeError, OSError):
                continue   # binary (a figure) or unreadable: not text that can point
            for lineno, line in enumerate(text.splitlines(), 1):
                if any(needle in line for needle in OUTSIDE_PATHS):
                    hits.append(f'{os.path.relpath(path, REPO)}:{lineno}')
    assert not hits, f'files that point outside the repository: {hits}'
