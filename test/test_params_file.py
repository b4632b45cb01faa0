"""The one params-file reader (core/params_file.py): its section rule, order and errors."""

from navkf_ros.core.params_file import (
    fully_qualified_name, load, node_parameters, ParamsFileError, read_parameters,
    section_applies, with_overrides, write_with_overrides)
import pytest


@pytest.mark.parametrize('section, node, namespace, applies', [
    ('/**', 'ekf_node', '/', True),
    ('/**', 'ekf_node', '/robot1', True),
    ('/**/ekf_node', 'ekf_node', '/', True),
    ('/**/ekf_node', 'ekf_node', '/robot1/left', True),
    ('/**/ekf_node', 'gyro_driver', '/', False),
    ('ekf_node', 'ekf_node', '/', True),
    ('/ekf_node', 'ekf_node', '/', True),
    ('ekf_node', 'ekf_node', '/robot1', False),     # no leading slash: the root namespace
    ('/robot1/ekf_node', 'ekf_node', '/robot1', True),
    ('/robot1/ekf_node', 'ekf_node', '/', False),
    ('/robot1/ekf_node', 'ekf_node', '/robot2', False),
    ('/robot1/**', 'ekf_node', '/robot1', True),
    ('/*/ekf_node', 'ekf_node', '/robot1', True),
    ('/*/ekf_node', 'ekf_node', '/', False),          # * is exactly one token
    ('/*', 'ekf_node', '/', True),
    ('/robot1/ekf_node', 'ekf_node', None, True),     # any namespace
    ('/robot1/gyro_driver', 'ekf_node', None, False),
])
def test_section_rule(section, node, namespace, applies):
    """A section applies as rcl matches it against the node's fully qualified name."""
    assert section_applies(section, node, namespace) is applies


def test_fully_qualified_names():
    """Namespaces with or without slashes give one name."""
    assert fully_qualified_name('n') == '/n'
    assert fully_qualified_name('n', 'robot1/') == '/robot1/n'
    assert fully_qualified_name('n', '/a/b') == '/a/b/n'


def test_sections_in_file_order_later_wins_and_nested_names_are_dotted(tmp_path):
    """The file's order decides, as rcl takes it; nested mappings become dotted names."""
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    a: 1\n    b: 1\n'
                    'ekf_node:\n  ros__parameters:\n    b: 2\n'
                    '    qos_overrides:\n      /odom:\n        publisher:\n'
                    '          depth: 5\n'
                    '/**/ekf_node:\n  ros__parameters:\n    c: 3\n'
                    '/robot1/ekf_node:\n  ros__parameters:\n    a: 9\n')
    sections = load(str(path))
    assert list(sections) == ['/**', 'ekf_node', '/**/ekf_node', '/robot1/ekf_node']
    assert node_parameters(sections, 'ekf_node') == {
        'a': 1, 'b': 2, 'c': 3, 'qos_overrides./odom.publisher.depth': 5}
    assert node_parameters(sections, 'ekf_node', '/robot1') == {'a': 9, 'b': 1, 'c': 3}
    assert node_parameters(sections, 'gyro_driver') == {'a': 1, 'b': 1}


def test_files_in_order_later_files_win(tmp_path):
    """--params-file a --params-file b: b's values win; a missing file is an error."""
    a, b = tmp_path / 'a.yaml', tmp_path / 'b.yaml'
    a.write_text('ekf_node:\n  ros__parameters:\n    x: 1\n    y: 1\n')
    b.write_text('/**:\n  ros__parameters:\n    x: 2\n')
    assert read_parameters([str(a), str(b)], 'ekf_node', defaults={'z': 0}) == {
        'x': 2, 'y': 1, 'z': 0}
    with pytest.raises(ParamsFileError, match='no such params file'):
        read_parameters([str(tmp_path / 'none.yaml')], 'ekf_node')


@pytest.mark.parametrize('text, problem', [
    ('- a list\n', 'top level is not a mapping'),
    ('node: 3\n', "node 'node' has no ros__parameters"),
    ('/**:\n  params: {}\n', "node '/**' has no ros__parameters"),
    ('{unclosed', 'cannot read it as YAML'),
])
def test_a_file_that_is_not_a_params_file_is_an_error_naming_it_and_why(tmp_path, text,
                                                                        problem):
    """Not YAML, not a mapping, no ros__parameters: an error with the file's name."""
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ParamsFileError) as info:
        load(str(path))
    assert str(path) in str(info.value) and problem in str(info.value)
    assert load(str(tmp_path / 'missing.yaml')) == {}
    (tmp_path / 'empty.yaml').write_text('')
    assert load(str(tmp_path / 'empty.yaml')) == {}


def test_overrides_are_written_into_a_copy(tmp_path):
    """An override of a section in the file replaces its value; a new section comes last."""
    base, out = tmp_path / 'base.yaml', tmp_path / 'out.yaml'
    base.write_text('/**:\n  ros__parameters:\n    a: 1\n'
                    'gyro_driver:\n  ros__parameters:\n    port: /dev/ttyUSB0\n')
    write_with_overrides(str(base), str(out), {'gyro_driver': {'port': '/tmp/g'},
                                               'motor_bridge': {'port': '/tmp/m'}})
    sections = load(str(out))
    assert list(sections) == ['/**', 'gyro_driver', 'motor_bridge']
    assert node_parameters(sections, 'gyro_driver') == {'a': 1, 'port': '/tmp/g'}
    assert node_parameters(sections, 'motor_bridge') == {'a': 1, 'port': '/tmp/m'}
    original = {'n': {'v': [1]}}
    changed = with_overrides(original, {'n': {'w': 2}})
    assert original == {'n': {'v': [1]}} and changed == {'n': {'v': [1], 'w': 2}}


def test_ticks_per_rev_may_be_fractional():
    """ticks_per_rev 253.3 (a gear ratio that is not whole) is taken; 0 and -1 are not."""
    from navkf_ros.nodes.parameters import ParameterError, validate_value
    from navkf_ros.nodes.shared_parameters import encoder_specs
    spec = next(s for s in encoder_specs() if s.name == 'ticks_per_rev')
    assert validate_value(spec, 253.3) == 253.3
    assert validate_value(spec, 1320) == 1320.0   # an integer in a params file still works
    for bad in (0, -1.0, True):
        with pytest.raises(ParameterError, match='ticks_per_rev'):
            validate_value(spec, bad)
