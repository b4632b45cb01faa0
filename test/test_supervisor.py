"""The one supervisor (tools/supervisor.py): its stop policy and its parent-death rule."""

import os
import signal
import subprocess
import sys
import time

from harness import process_alive, wait_until
from navkf_ros.installation import ROBOT_NODES, SYSTEM_NODES
from navkf_ros.tools.supervisor import (
    merged_args, process_plan, STOP_KILL_AFTER_S, STOP_TERM_AFTER_S, Supervisor)
import pytest

pytestmark = [pytest.mark.process]

#: stands in for a node: ignores the signals named, writes its pid, then waits
STUB = """#!{python}
import os, signal, time
for name in {ignores!r}:
    signal.signal(getattr(signal, name), signal.SIG_IGN)
with open(os.path.join(os.path.dirname(__file__), 'pid'), 'w') as f:
    f.write(str(os.getpid()))
time.sleep(120)
"""


def _stub(tmp_path, ignores):
    """Install a fake 'gyro_driver' executable under a prefix; return the environment."""
    lib = tmp_path / 'prefix' / 'lib' / 'navkf_ros'
    lib.mkdir(parents=True)
    exe = lib / 'gyro_driver'
    exe.write_text(STUB.format(python=sys.executable, ignores=list(ignores)))
    exe.chmod(0o755)
    return str(tmp_path / 'prefix'), str(lib / 'pid')


@pytest.mark.timeout(60)
@pytest.mark.parametrize('ignores, signal_that_ends_it, after_s', [
    ([], signal.SIGINT, 0.0),
    (['SIGINT'], signal.SIGTERM, STOP_TERM_AFTER_S),
    (['SIGINT', 'SIGTERM'], signal.SIGKILL, STOP_KILL_AFTER_S),
])
def test_stop_policy_int_then_term_then_kill(tmp_path, monkeypatch, ignores,
                                             signal_that_ends_it, after_s):
    """SIGINT at once, SIGTERM after 2 s, SIGKILL after 6 s (named), by process group."""
    prefix, pid_file = _stub(tmp_path, ignores)
    monkeypatch.setenv('AMENT_PREFIX_PATH', prefix + os.pathsep
                       + os.environ.get('AMENT_PREFIX_PATH', ''))
    said = []
    sup = Supervisor(str(tmp_path / 'params.yaml'), str(tmp_path / 'logs'), say=said.append)
    try:
        proc = sup.start('gyro_driver')
        assert os.getpgid(proc.pid) == proc.pid   # a group of its own
        assert wait_until(lambda: os.path.exists(pid_file), 20.0)
        started = time.monotonic()
        codes = sup.stop_all()
        took = time.monotonic() - started
    finally:
        for p in sup.procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
    assert codes == {'gyro_driver': -signal_that_ends_it}
    assert after_s <= took < after_s + 2.0, took
    killed = [s for s in said if 'did not stop in' in s]
    assert bool(killed) == (signal_that_ends_it == signal.SIGKILL), said


PARENT = """
import sys, time
from navkf_ros.tools.supervisor import Supervisor
sup = Supervisor(sys.argv[1], sys.argv[2])
print(sup.start('gyro_driver').pid, flush=True)
time.sleep(120)
"""


@pytest.mark.timeout(60)
def test_a_supervisor_killed_by_sigkill_takes_its_children_with_it(tmp_path):
    """The parent-death signal: SIGKILL of the supervisor, its node gets SIGTERM and ends."""
    prefix, pid_file = _stub(tmp_path, ['SIGINT'])   # TERM still ends it
    env = dict(os.environ, AMENT_PREFIX_PATH=prefix + os.pathsep
               + os.environ.get('AMENT_PREFIX_PATH', ''))
    parent = subprocess.Popen([sys.executable, '-c', PARENT, str(tmp_path / 'p.yaml'),
                               str(tmp_path / 'logs')], stdout=subprocess.PIPE, text=True,
                              env=env, start_new_session=True)
    child = None
    try:
        child = int(parent.stdout.readline())
        assert wait_until(lambda: os.path.exists(pid_file), 20.0)
        assert process_alive(child)
        parent.kill()
        parent.wait(timeout=10)
        assert wait_until(lambda: not process_alive(child), 10.0)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(timeout=10)
        if child is not None and process_alive(child):
            os.killpg(child, signal.SIGKILL)


def test_process_plan_one_process_per_node_or_the_robot_in_one():
    """Separate: a process per node; single: fake_hardware, then navkf_robot for the rest."""
    plan = process_plan(SYSTEM_NODES)
    assert [p.name for p in plan] == list(SYSTEM_NODES)
    assert all(p.options == [] and p.nodes == (p.name,) for p in plan)
    single = process_plan(SYSTEM_NODES, single_process=True)
    assert [p.name for p in single] == ['fake_hardware', 'navkf_robot']
    robot = single[1]
    assert robot.nodes == ROBOT_NODES
    assert robot.options == ['--nodes', ','.join(ROBOT_NODES)]
    # up when every one of its nodes' topics has a publisher
    assert robot.topics == ('/imu/data', '/joint_states', '/odom', '/wheel_commands')
    # the robot's nodes without the controller (--no-controller)
    plan = process_plan(['gyro_driver', 'motor_bridge', 'ekf_node'], single_process=True)
    assert [(p.name, p.nodes) for p in plan] == [
        ('navkf_robot', ('gyro_driver', 'motor_bridge', 'ekf_node'))]


def test_merged_args_give_each_distinct_argument_list_once():
    """The calibration overlay given to three nodes goes once to their one process."""
    overlay = ['--params-file', '/x/calibration.yaml']
    extra = {'gyro_driver': overlay, 'motor_bridge': overlay, 'ekf_node': ['-p', 'a:=1']}
    assert merged_args(extra, ['gyro_driver', 'motor_bridge', 'ekf_node']) == \
        overlay + ['-p', 'a:=1']
    assert merged_args({}, ROBOT_NODES) == []
