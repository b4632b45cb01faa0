"""The shared node helpers: parameter declaration/validation, diagnostics, run_node."""

import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from harness import ros_env, wait_until
from navkf_ros.nodes.diagnostics import DiagnosticsPublisher, ERROR, OK
from navkf_ros.nodes.parameters import (
    declare_parameters, ParameterError, ParamSpec, validate_value)
from navkf_ros.nodes.shared_parameters import geometry_specs
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

pytestmark = [pytest.mark.process]

SPECS = [
    ParamSpec('rate_hz', 100, 'Output rate', 'Hz', choices=[25, 50, 100]),
    ParamSpec('gain', 1.5, 'A gain', min_value=0.0, max_value=10.0),
    ParamSpec('port', '/dev/ttyUSB0', 'Device', check=lambda v: None if v else 'empty'),
    ParamSpec('invert', True, 'Negate'),
] + geometry_specs()


def make_node(ros, overrides):
    """Create a node on the probe context with parameter overrides."""
    return Node('param_probe', context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in overrides.items()])


@pytest.mark.timeout(30)
def test_defaults_are_declared_with_descriptors(ros):
    """Defaults come back typed; each parameter carries its unit and is read-only."""
    node = make_node(ros, {})
    try:
        values = declare_parameters(node, SPECS)
        assert values['rate_hz'] == 100 and values['gain'] == 1.5 and values['invert'] is True
        desc = node.describe_parameter('wheel_radius')
        assert '[m]' in desc.description and desc.read_only
        assert 'one of 25, 50, 100' in node.describe_parameter('rate_hz').additional_constraints
    finally:
        node.destroy_node()


@pytest.mark.timeout(30)
@pytest.mark.parametrize('overrides, fragment', [
    ({'rate_hz': 30}, "'rate_hz' must be one of 25, 50, 100"),
    ({'gain': 11.0}, "'gain'"),
    ({'port': ''}, "'port': empty"),
    ({'wheel_radius': 0.0}, "'wheel_radius' must be > 0.0"),
    ({'invert': 'yes'}, "'invert' must be a bool"),
    ({'gain': 'high'}, "'gain' must be of type float"),
])
def test_bad_values_raise_with_the_name_and_value(ros, overrides, fragment):
    """A bad override raises ParameterError naming the parameter and the rule."""
    node = make_node(ros, overrides)
    try:
        with pytest.raises(ParameterError) as info:
            declare_parameters(node, SPECS)
        assert fragment in str(info.value)
    finally:
        node.destroy_node()


def test_int_given_for_float_is_accepted():
    """Take YAML's `1` for a float parameter is taken as 1.0, not a type error."""
    spec = ParamSpec('gain', 1.5, 'A gain', min_value=0.0, max_value=10.0)
    assert validate_value(spec, 2) == 2.0 and isinstance(validate_value(spec, 2), float)
    with pytest.raises(ParameterError):
        validate_value(spec, float('nan'))


@pytest.mark.timeout(30)
def test_diagnostics_publisher_publishes_each_task(ros):
    """Statuses are named '<node>: <task>' with levels, messages and key/values."""
    got = ros.subscribe(DiagnosticArray, '/diagnostics')
    node = Node('diag_probe', context=ros.context)
    try:
        diag = DiagnosticsPublisher(node, hardware_id='hw0', period_s=0.1)
        diag.add('link', lambda: (OK, 'fine', {'rate': 99.5}))
        diag.add('broken', lambda: 1 / 0)
        ros.executor.add_node(node)
        assert wait_until(lambda: len(got) > 0, 10.0)
        status = {s.name: s for s in got.last().status}
        assert status['diag_probe: link'].level == OK
        assert status['diag_probe: link'].values[0].key == 'rate'
        assert status['diag_probe: link'].hardware_id == 'hw0'
        assert status['diag_probe: broken'].level == ERROR
        assert 'ZeroDivisionError' in status['diag_probe: broken'].message
    finally:
        ros.executor.remove_node(node)
        node.destroy_node()


STUCK_NODE = """
from navkf_ros.nodes.runner import run_node
from rclpy.node import Node
import sys
import time


class Stuck(Node):
    def __init__(self):
        super().__init__('stuck_on_close')
        print('up', flush=True)

    def close(self):
        print('closing', flush=True)
        if sys.argv[1] == 'hang':
            time.sleep(60)


sys.exit(run_node(Stuck, [], shutdown_deadline_s=1.0))
"""


def _run_and_terminate(tmp_path, domain_id, mode, executor='auto', sig=signal.SIGTERM):
    script = tmp_path / 'stuck.py'
    script.write_text(STUCK_NODE)
    env = dict(ros_env(domain_id), NAVKF_EXECUTOR=executor)
    proc = subprocess.Popen([sys.executable, str(script), mode], stdout=subprocess.PIPE,
                            text=True, env=env)
    try:
        assert proc.stdout.readline().strip() == 'up'
        started = time.monotonic()
        proc.send_signal(sig)
        assert proc.stdout.readline().strip() == 'closing'
        code = proc.wait(timeout=30)
        return code, time.monotonic() - started
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


@pytest.mark.timeout(60)
def test_a_way_out_that_hangs_is_ended_by_the_shutdown_deadline(tmp_path, domain_id):
    """close() (or DDS teardown) stuck after SIGTERM: the kernel ends it at the deadline."""
    code, took = _run_and_terminate(tmp_path, domain_id, 'hang')
    assert code == -signal.SIGALRM, code
    assert took < 30


@pytest.mark.timeout(60)
@pytest.mark.parametrize('executor', ['events', 'single_threaded'])
@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT], ids=['TERM', 'INT'])
def test_a_clean_way_out_exits_0_before_the_deadline_fires(tmp_path, domain_id, executor, sig):
    """The deadline is only a backstop: a normal stop runs close() and exits 0."""
    code, _ = _run_and_terminate(tmp_path, domain_id, 'ok', executor, sig)
    assert code == 0


def test_the_executor_is_chosen_by_navkf_executor(monkeypatch):
    """Auto (or unset) is the events executor where rclpy has it; a bad value says why."""
    from navkf_ros.nodes import runner
    assert runner.executor_kind({}) == 'events'    # the Jazzy wheels' rclpy has it
    assert runner.executor_kind({'NAVKF_EXECUTOR': 'auto'}) == 'events'
    assert runner.executor_kind({'NAVKF_EXECUTOR': ' Single-Threaded '}) == 'single_threaded'
    assert runner.executor_kind({'NAVKF_EXECUTOR': 'events'}) == 'events'
    with pytest.raises(ValueError, match='use one of auto, events, single_threaded'):
        runner.executor_kind({'NAVKF_EXECUTOR': 'multi'})
    assert runner.message_info_supported({'NAVKF_EXECUTOR': 'single_threaded'})
    assert not runner.message_info_supported({})
    assert not runner.message_info_supported({'NAVKF_EXECUTOR': 'multi'})
    # an rclpy without the events executor: auto falls back, asking for it is an error
    monkeypatch.setattr(runner, 'events_executor_class', lambda: None)
    assert runner.executor_kind({}) == 'single_threaded'
    assert runner.message_info_supported({})
    with pytest.raises(ValueError, match='no rclpy.experimental.EventsExecutor'):
        runner.executor_kind({'NAVKF_EXECUTOR': 'events'})


@pytest.mark.timeout(60)
def test_a_bad_navkf_executor_is_exit_2_with_the_reason(tmp_path, domain_id):
    """An executable started with NAVKF_EXECUTOR=bogus exits 2 and names the values."""
    script = tmp_path / 'stuck.py'
    script.write_text(STUCK_NODE)
    result = subprocess.run([sys.executable, str(script), 'ok'], capture_output=True,
                            text=True, timeout=30,
                            env=dict(ros_env(domain_id), NAVKF_EXECUTOR='bogus'))
    assert result.returncode == 2, result.stdout + result.stderr
    assert "NAVKF_EXECUTOR='bogus': use one of auto, events, single_threaded" in result.stderr
    assert 'up' not in result.stdout
