"""package.xml names what the code imports by keys rosdep knows; setup.py installs runtime."""

import ast
import os
import sys
import xml.etree.ElementTree as ET

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEYS_FILE = os.path.join(REPO, 'doc', 'rosdep_keys.txt')


def rosdep_keys():
    """Return ``{key: module or None}`` of doc/rosdep_keys.txt (the keys rosdistro has)."""
    keys = {}
    with open(KEYS_FILE, encoding='utf-8') as fh:
        for line in fh:
            if line.strip() and not line.startswith('#'):
                key, module, _where = line.split()
                keys[key] = None if module == '-' else module
    return keys


def declared(*tags):
    """Return the keys package.xml names in the given dependency tags."""
    root = ET.parse(os.path.join(REPO, 'package.xml')).getroot()
    return {e.text.strip() for e in root if e.tag in tags}


def imported_packages(*folders):
    """Return the top-level modules the .py files under ``folders`` import (not stdlib)."""
    found = set()
    for folder in folders:
        for root, _dirs, files in os.walk(os.path.join(REPO, folder)):
            for name in files:
                if not name.endswith('.py'):
                    continue
                with open(os.path.join(root, name), encoding='utf-8') as fh:
                    tree = ast.parse(fh.read())
                for node in ast.walk(tree):
                    if isinstance(node, ast.Import):
                        found.update(a.name.split('.')[0] for a in node.names)
                    elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                        found.add(node.module.split('.')[0])
    return {m for m in found if m not in sys.stdlib_module_names and m != 'navkf_ros'}


def key_of(module):
    """Return the rosdep key that provides a Python module (from the keys list)."""
    by_module = {m: k for k, m in rosdep_keys().items() if m}
    return by_module.get(module, module)


def test_the_keys_list_is_dated():
    """The list says when it was read against rosdistro."""
    with open(KEYS_FILE, encoding='utf-8') as fh:
        assert '(read 20' in fh.readline()


def test_every_key_of_package_xml_is_one_rosdistro_has():
    """A key rosdep cannot resolve makes ``rosdep install`` fail on a robot."""
    unknown = declared('depend', 'exec_depend', 'test_depend', 'build_depend') - set(
        rosdep_keys())
    assert not unknown, f'package.xml names keys not in doc/rosdep_keys.txt: {sorted(unknown)}'
    assert 'python3-rosbags' not in rosdep_keys()   # not a key; python3-rosbags-pip is


def test_package_xml_declares_every_import_of_the_package():
    """Each package the code imports is an exec_depend (rosdep installs what it names)."""
    used = {key_of(m) for m in imported_packages('navkf_ros')}
    assert 'tf2_msgs' in used and 'rcl_interfaces' in used and 'python3-rosbags-pip' in used
    missing = used - declared('depend', 'exec_depend')
    assert not missing, f'package.xml does not declare {sorted(missing)}'


def test_what_only_the_tests_use_is_a_test_depend():
    """A robot does not install test tools; the tests get everything they import."""
    runtime = {key_of(m) for m in imported_packages('navkf_ros')}
    local = {f[:-3] for f in os.listdir(os.path.join(REPO, 'test')) if f.endswith('.py')}
    tests = {key_of(m) for m in imported_packages('test') - local}
    test_only = declared('test_depend')
    assert not (test_only & runtime), sorted(test_only & runtime)
    assert not (declared('exec_depend') - runtime), sorted(declared('exec_depend') - runtime)
    missing = tests - declared('depend', 'exec_depend', 'test_depend')
    assert not missing, f'the tests import what package.xml does not name: {sorted(missing)}'
    # run_tests.sh runs pytest-xdist workers and every process test has a timeout
    assert {'python3-pytest-xdist', 'python3-pytest-timeout'} <= test_only


@pytest.mark.parametrize('script', ['bringup_fake.sh', 'bringup_robot.sh'])
def test_setup_installs_the_bringups_and_no_development_script(script):
    """share/navkf_ros/scripts holds what runs on a robot, not dev_env.sh or run_tests.sh."""
    with open(os.path.join(REPO, 'setup.py'), encoding='utf-8') as fh:
        source = fh.read()
    tree = ast.parse(source)
    installed = next(ast.literal_eval(node.value) for node in tree.body
                     if isinstance(node, ast.Assign)
                     and getattr(node.targets[0], 'id', '') == 'RUNTIME_SCRIPTS')
    assert f'scripts/{script}' in installed
    assert not {'scripts/dev_env.sh', 'scripts/run_tests.sh', 'scripts/flake_check.sh',
                'scripts/demo.sh'} & set(installed)
    assert "'/scripts', RUNTIME_SCRIPTS)" in source   # what data_files installs
