"""
The package's layout: layers import downwards only, no import circles, no sim/ on the robot.

The layers, lowest first (:data:`LAYERS`): the package's own ``navkf_ros`` and
``navkf_ros.installation`` (they import nothing of the package), ``core`` (the pure
algorithms), ``devices`` (the robot's device logic, sans I/O, over the core), ``sim``
(the simulated robot and device emulators, which speak the devices' codecs), ``nodes``
(the ROS executables over all of those), ``tools`` (command-line programs that talk to
or start the nodes) and ``bench`` (the benchmarks, which use the tools to run systems).
A module may import its own layer and the ones below it, never one above. Imports
inside functions count too (they were how circles used to be hidden).
"""

import ast
import os

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = os.path.join(REPO, 'navkf_ros')
#: The layers that run on the robot, and the one node allowed to use the simulation.
ROBOT_LAYERS = ('core', 'devices', 'nodes')
ALLOWED = {os.path.join('nodes', 'fake_hardware.py')}
#: the layers, lowest first; a module imports only its own layer and lower ones
LAYERS = (('navkf_ros', 'navkf_ros.installation'), ('navkf_ros.core',),
          ('navkf_ros.devices',), ('navkf_ros.sim',), ('navkf_ros.nodes',),
          ('navkf_ros.tools',), ('navkf_ros.bench',))
#: modules that may not import rclpy or ROS messages (they run and test without ROS)
NO_ROS_LAYERS = ('core', 'devices', 'sim')
ROS_PACKAGES = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'geometry_msgs',
                'nav_msgs', 'sensor_msgs', 'diagnostic_msgs', 'action_msgs', 'tf2_msgs',
                'nav2_msgs', 'std_srvs', 'unique_identifier_msgs', 'rosgraph_msgs')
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


def layer_of(module):
    """Return the index in :data:`LAYERS` of a module of the package (None if not ours)."""
    best = None
    for k, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if module == prefix or (prefix != 'navkf_ros' and module.startswith(prefix + '.')):
                best = k
    if best is None and (module == 'navkf_ros' or module.startswith('navkf_ros.')):
        raise AssertionError(f'{module} is in no layer of LAYERS: give it one')
    return best


def import_graph():
    """Return ``{module: {modules of the package it imports}}`` over the whole package."""
    files = {module_name(path): path for path in package_files()}
    graph = {}
    for name, path in files.items():
        with open(path, encoding='utf-8') as fh:
            found = imported_modules(fh.read(), name, path.endswith('__init__.py'))
        graph[name] = {m for m in found if m in files and m != name}
    return graph


def import_circles(graph):
    """Return the strongly connected groups of more than one module (Tarjan), sorted."""
    index, low, stack, on_stack, groups = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(groups)


def upward_imports(graph):
    """Return ``(importer, imported)`` pairs where a module imports a higher layer."""
    return sorted((a, b) for a, targets in graph.items() for b in targets
                  if layer_of(b) > layer_of(a))


def test_the_circle_and_layer_checks_see_what_they_look_for():
    """A circle through a function-level import and an upward import are both found."""
    graph = {'navkf_ros.core.a': {'navkf_ros.core.b'}, 'navkf_ros.core.b': {'navkf_ros.core.a'},
             'navkf_ros.nodes.n': {'navkf_ros.core.a'}, 'navkf_ros.core.c': {'navkf_ros.nodes.n'}}
    assert import_circles(graph) == [['navkf_ros.core.a', 'navkf_ros.core.b']]
    assert upward_imports(graph) == [('navkf_ros.core.c', 'navkf_ros.nodes.n')]
    source = 'def f():\n    from navkf_ros.bench.tracking import ClosedLoop\n'
    assert 'navkf_ros.bench.tracking' in imported_modules(source, 'navkf_ros.bench.x')


def test_no_import_circles():
    """No two modules of the package import each other, directly or round a circle."""
    graph = import_graph()
    assert len(graph) > 50   # the package was found
    circles = import_circles(graph)
    assert not circles, f'modules that import each other (round a circle): {circles}'


def test_no_module_imports_a_higher_layer():
    """Layers core < devices < sim < nodes < tools < bench: every import goes down or across."""
    offenders = upward_imports(import_graph())
    assert not offenders, f'imports of a higher layer (see LAYERS): {offenders}'


def test_the_pure_layers_import_no_ros():
    """core/, devices/ and sim/ import no rclpy and no ROS message package."""
    offenders = {}
    for path in package_files(*NO_ROS_LAYERS):
        with open(path, encoding='utf-8') as fh:
            found = imported_modules(fh.read(), module_name(path), path.endswith('__init__.py'))
        ros = sorted(m for m in found if m.split('.')[0] in ROS_PACKAGES)
        if ros:
            offenders[os.path.relpath(path, REPO)] = ros
    assert not offenders, f'pure modules that import ROS: {offenders}'


def test_tests_import_no_private_module_of_the_package():
    """What a test imports is public: no ``navkf_ros.<...>._name`` module."""
    offenders = {}
    test_dir = os.path.join(REPO, 'test')
    for f in sorted(os.listdir(test_dir)):
        if not f.endswith('.py'):
            continue
        with open(os.path.join(test_dir, f), encoding='utf-8') as fh:
            found = imported_modules(fh.read(), 'test.' + f[:-3])
        private = sorted(m for m in found if m.startswith('navkf_ros.') and any(
            part.startswith('_') and not part.startswith('__') for part in m.split('.')[1:-1]
            + ([m.split('.')[-1]] if m.split('.')[-1][:1] == '_' else [])))
        if private:
            offenders[f] = private
    assert not offenders, f'tests that import private modules: {offenders}'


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


#: what shows that a test file starts processes, opens ports or spins nodes
PROCESS_CALLS = ('NodeProcess', 'Popen', 'Supervisor', 'FakeSystem', 'BringUp', 'openpty',
                 'RosTestContext', 'BackgroundNode')
PROCESS_FIXTURES = ('ros', 'domain_id')


def file_marks(tree):
    """Return the marker names of a test module's ``pytestmark`` list."""
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'pytestmark':
            return {n.attr for n in ast.walk(node.value) if isinstance(n, ast.Attribute)
                    and n.attr not in ('mark',)}
    return set()


def starts_processes(tree):
    """Tell whether a test module calls what starts processes or uses a ROS fixture."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
            if name in PROCESS_CALLS:
                return True
        if isinstance(node, ast.FunctionDef) and node.name.startswith('test_') and any(
                a.arg in PROCESS_FIXTURES for a in node.args.args):
            return True
    return False


def test_test_files_that_start_processes_carry_the_process_marker():
    """A file that starts processes or spins nodes says so (pytestmark, marker process)."""
    unmarked = []
    test_dir = os.path.join(REPO, 'test')
    for f in sorted(os.listdir(test_dir)):
        if f.startswith('test_') and f.endswith('.py'):
            with open(os.path.join(test_dir, f), encoding='utf-8') as fh:
                tree = ast.parse(fh.read())
            if starts_processes(tree) and 'process' not in file_marks(tree):
                unmarked.append(f)
    assert not unmarked, f'test files that start processes without the process marker: {unmarked}'
