"""navkf_robot: the robot's nodes in one process (nodes/robot.py, runner.run_nodes)."""

from harness import run_to_exit
from navkf_ros.installation import ROBOT_NODES
from navkf_ros.nodes.robot import node_classes, parse_nodes
import pytest

pytestmark = [pytest.mark.process]


def test_parse_nodes_keeps_the_start_order_and_refuses_unknown_nodes():
    """--nodes in any order runs them in start order; a name that is no robot node fails."""
    assert parse_nodes('ekf_node,gyro_driver') == ['gyro_driver', 'ekf_node']
    assert parse_nodes(','.join(ROBOT_NODES)) == list(ROBOT_NODES)
    for bad in ('fake_hardware', 'gyro_driver,nope', ''):
        with pytest.raises(ValueError):
            parse_nodes(bad)


def test_every_robot_node_has_its_class_with_its_own_name():
    """Each class in the table makes the node of that name (names, parameters, topics)."""
    classes = node_classes()
    assert list(classes) == list(ROBOT_NODES)
    for name, cls in classes.items():
        assert cls.__module__ == f'navkf_ros.nodes.{name}', (name, cls)


@pytest.mark.timeout(60)
def test_bad_parameter_in_one_node_ends_the_process_with_exit_2(domain_id):
    """A bad parameter of the second node ends the one process with 2, as alone."""
    result = run_to_exit('navkf_robot', ['--nodes', 'ekf_node,quadratic_controller',
                                         '--ros-args', '-p', 'control_rate:=-1.0'],
                         domain_id=domain_id, timeout=50)
    assert result.returncode == 2, result.stdout + result.stderr
    # named: in one process the log line's logger is not the node's
    assert "quadratic_controller: bad parameter: parameter 'control_rate'" in result.stderr, \
        result.stderr


@pytest.mark.timeout(30)
def test_unknown_node_is_a_usage_error(domain_id):
    """--nodes naming something else: exit 2 before any node starts."""
    result = run_to_exit('navkf_robot', ['--nodes', 'fake_hardware'], domain_id=domain_id,
                         timeout=20)
    assert result.returncode == 2
    assert "unknown node 'fake_hardware'" in result.stderr
