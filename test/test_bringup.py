"""
The bring-up scripts as real processes: nothing is left behind, one copy at a time.

Each test runs ``scripts/bringup_fake.sh`` or ``scripts/bringup_robot.sh`` with its own
ROS_DOMAIN_ID, TMPDIR (where the lock lives) and device links in a scratch folder, and
in ``finally`` kills by process group whatever it started: the scripts (started in a
session of their own) and every node they reported (each node leads its own group).
"""

import os
import re
import signal
import subprocess
import sys
import threading

from harness import process_alive, ros_env, wait_until
from navkf_ros.core.params_file import write_with_overrides
from navkf_ros.installation import params_file
from process_modes import mode_flags
import pytest
import yaml

pytestmark = [pytest.mark.slow(seconds=35), pytest.mark.system, pytest.mark.process]

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FAKE = os.path.join(REPO, 'scripts', 'bringup_fake.sh')
ROBOT = os.path.join(REPO, 'scripts', 'bringup_robot.sh')
STARTED = re.compile(r'started (\w+) \(pid (\d+)')


class BringUp:
    """A bring-up script run in a session of its own, its output collected by a thread."""

    def __init__(self, script, args, env, prefix=()):
        # In the scratch folder (TMPDIR): the default overlay is ./calibration.yaml.
        # prefix: a command the script runs under (ip netns exec NS).
        self.proc = subprocess.Popen(list(prefix) + ['bash', script] + list(args),
                                     stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, env=env,
                                     start_new_session=True, cwd=env['TMPDIR'])
        self._lines = []
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            with self._lock:
                self._lines.append(line)

    def text(self):
        """Return everything the script printed so far."""
        with self._lock:
            return ''.join(self._lines)

    def node_pids(self):
        """Return ``{node: pid}`` of the nodes the script reported starting."""
        return {m.group(1): int(m.group(2)) for m in STARTED.finditer(self.text())}

    def wait_for_text(self, fragment, timeout):
        """Wait until the output contains ``fragment`` (False on timeout or exit)."""
        wait_until(lambda: fragment in self.text() or not self._reader.is_alive(), timeout,
                   0.05)
        return fragment in self.text()

    def wait_exit(self, timeout):
        """Wait for the script to end; return its exit code."""
        code = self.proc.wait(timeout=timeout)
        self._reader.join(timeout=5.0)
        return code

    def kill_everything(self):
        """SIGKILL the script's group and every reported node's group (cleanup)."""
        for pgid in [self.proc.pid] + list(self.node_pids().values()):
            _killpg(pgid)
        if self.proc.poll() is None:
            self.proc.wait(timeout=10)


def _killpg(pgid):
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


@pytest.fixture
def env(domain_id, scratch):
    """Return the environment of the scripts: own domain, own TMPDIR (the lock's folder)."""
    return ros_env(domain_id, {'TMPDIR': scratch})


def _fake_params(scratch):
    gyro, motor = os.path.join(scratch, 'gyro'), os.path.join(scratch, 'motor')
    return write_with_overrides(params_file(), os.path.join(scratch, 'params.yaml'), {
        'fake_hardware': {'gyro_port': gyro, 'motor_port': motor},
        'gyro_driver': {'port': gyro},
        'motor_bridge': {'port': motor},
    })


def _fake_args(scratch, name):
    return ['--params', _fake_params(scratch), '--no-controller',
            '--log-dir', os.path.join(scratch, name)]


def _parameters(ros, node, names):
    from rcl_interfaces.srv import GetParameters
    values = ros.call(GetParameters, f'/{node}/get_parameters',
                      GetParameters.Request(names=names), 10.0).values
    return [v.double_value for v in values]


@pytest.mark.timeout(240)
def test_sigkill_of_the_bringup_leaves_no_node_and_the_next_one_takes_over(
        env, scratch, ros, process_mode):
    """
    SIGKILL the bring-up script mid-run: its nodes stop by themselves; a second starts.

    The nodes get SIGTERM from the kernel when their parent dies and shut down as on
    Ctrl-C (what motor_bridge logs then depends on which node goes first: the fake
    board's pty may already be gone), so the second bring-up finds the ports free; it
    takes over the dead one's lock with a message, comes up, and stops cleanly. The
    first has no calibration overlay; the second finds ./calibration.yaml (the default)
    and gives it to the robot's nodes after the params file, not to fake_hardware.
    """
    first = BringUp(FAKE, _fake_args(scratch, 'logs1') + mode_flags(process_mode), env)
    second = None
    try:
        assert first.wait_for_text('all nodes up', 120), first.text()
        assert 'no calibration overlay' in first.text()
        pids = first.node_pids()
        assert set(pids) == ({'fake_hardware', 'navkf_robot'} if process_mode == 'single'
                             else {'fake_hardware', 'gyro_driver', 'motor_bridge', 'ekf_node'})
        assert all(os.getpgid(pid) == pid for pid in pids.values())  # own groups
        os.kill(first.proc.pid, signal.SIGKILL)
        first.wait_exit(10)
        assert wait_until(lambda: not any(process_alive(p) for p in pids.values()), 30.0), \
            {name: process_alive(pid) for name, pid in pids.items()}

        overlay = os.path.join(scratch, 'calibration.yaml')
        with open(overlay, 'w', encoding='utf-8') as f:
            yaml.safe_dump({'/**': {'ros__parameters': {
                'wheel_separation': 0.162, 'right_wheel_radius_multiplier': 1.0015}},
                'ekf_node': {'ros__parameters': {'wheelbase_scale_std': 0.0005}}}, f)
        second = BringUp(FAKE, _fake_args(scratch, 'logs2') + mode_flags(process_mode), env)
        assert second.wait_for_text('all nodes up', 120), second.text()
        assert 'taking over the stale lock' in second.text()
        assert f'bring-up pid {first.proc.pid} (not running' in second.text()
        assert f'calibration overlay: {overlay}' in second.text()
        names = ['wheel_separation', 'right_wheel_radius_multiplier']
        for node in ('ekf_node', 'motor_bridge'):
            assert _parameters(ros, node, names) == [0.162, 1.0015], node
        assert _parameters(ros, 'ekf_node', ['wheelbase_scale_std']) == [0.0005]
        assert _parameters(ros, 'fake_hardware', ['wheel_separation']) == [0.16]
        pids2 = second.node_pids()
        second.proc.send_signal(signal.SIGINT)
        assert second.wait_exit(60) == 0, second.text()
        assert not any(process_alive(p) for p in pids2.values())
        assert not os.path.exists(os.path.join(scratch, f'navkf_bringup_domain'
                                               f'{env["ROS_DOMAIN_ID"]}.lock'))
    finally:
        first.kill_everything()
        if second is not None:
            second.kill_everything()


@pytest.mark.timeout(60)
@pytest.mark.parametrize('script', [FAKE, ROBOT])
def test_a_calibration_overlay_given_but_missing_or_bad_is_exit_2(env, scratch, script):
    """--calibration FILE that does not exist, or is no params file: exit 2, nothing runs."""
    missing = os.path.join(scratch, 'nowhere.yaml')
    bad = os.path.join(scratch, 'bad.yaml')
    with open(bad, 'w', encoding='utf-8') as f:
        f.write('- just a list\n')
    name = os.path.basename(script)
    for path, fragment in ((missing, f"{name}: calibration overlay '{missing}' not found"),
                           (bad, f'{name}: bad calibration overlay: {bad}: not a ROS 2')):
        bringup = BringUp(script, ['--calibration', path,
                                   '--log-dir', os.path.join(scratch, 'logs')], env)
        try:
            assert bringup.wait_exit(30) == 2, bringup.text()
            assert fragment in bringup.text()
            assert 'started' not in bringup.text()
        finally:
            bringup.kill_everything()


@pytest.mark.timeout(240)
def test_two_simultaneous_starts_exactly_one_wins(env, scratch):
    """Two bring-ups started together, three times: one runs, the other exits 1 naming it."""
    for round_ in range(3):
        pair = [BringUp(FAKE, _fake_args(scratch, f'logs{round_}{i}'), env) for i in (0, 1)]
        try:
            assert wait_until(lambda: any(b.proc.poll() is not None for b in pair), 60.0), \
                [b.text() for b in pair]
            losers = [b for b in pair if b.proc.poll() is not None]
            assert len(losers) == 1, [b.text() for b in pair]
            loser = losers[0]
            winner = pair[1 - pair.index(loser)]
            assert loser.wait_exit(10) == 1
            assert f'another bring-up (pid {winner.proc.pid}' in loser.text(), loser.text()
            assert 'started' not in loser.text()
            assert winner.wait_for_text('started fake_hardware', 60), winner.text()
            assert winner.proc.poll() is None
            pids = winner.node_pids()
            winner.proc.send_signal(signal.SIGINT)  # a stop during the start
            assert winner.wait_exit(60) == 0, winner.text()
            assert not any(process_alive(p) for p in pids.values())
        finally:
            for b in pair:
                b.kill_everything()


@pytest.mark.timeout(120)
def test_a_port_held_by_another_process_is_named_and_nothing_starts(env, scratch):
    """A process holding the gyro's port: the robot bring-up names it and exits 1."""
    master, slave = os.openpty()
    link = os.path.join(scratch, 'gyro')
    os.symlink(os.ttyname(slave), link)
    holder = subprocess.Popen(
        [sys.executable, '-c', 'import sys, time; f = open(sys.argv[1], "rb"); '
         'print("holding", flush=True); time.sleep(120)', link],
        stdout=subprocess.PIPE, text=True, start_new_session=True)
    os.close(slave)  # only the holder has the port open now
    bringup = None
    try:
        assert holder.stdout.readline().strip() == 'holding'
        bringup = BringUp(ROBOT, ['--gyro-port', link, '--motor-port',
                                  os.path.join(scratch, 'motor'),
                                  '--log-dir', os.path.join(scratch, 'logs')], env)
        assert bringup.wait_exit(60) == 1, bringup.text()
        text = bringup.text()
        assert f'port {link} (-> {os.path.realpath(link)}) (gyro_driver.port) is held by ' \
               f'pid {holder.pid}: {sys.executable} -c import sys' in text, text
        assert 'started' not in text
        assert holder.poll() is None  # named, not touched
    finally:
        if bringup is not None:
            bringup.kill_everything()
        _killpg(holder.pid)
        holder.wait(timeout=10)
        os.close(master)


STUBBORN_NODE = """#!/bin/bash
# Stands in for fake_hardware: ignores SIGINT and SIGTERM, and so does its child.
trap '' INT TERM
sleep 300 &
echo "$$ $!" > "$(dirname "$0")/pids"
wait
"""


@pytest.mark.timeout(120)
def test_a_node_that_ignores_int_and_term_is_killed_with_its_whole_group(env, scratch):
    """
    Ctrl-C while a node that ignores INT and TERM starts: its group gets SIGKILL.

    The node is an executable found first on AMENT_PREFIX_PATH; it never publishes, so the
    stop comes during the start. Its child (same group, signals ignored too) must die
    with it: the stop is by process group, not by PID.
    """
    prefix = os.path.join(scratch, 'prefix')
    lib = os.path.join(prefix, 'lib', 'navkf_ros')
    os.makedirs(lib)
    exe = os.path.join(lib, 'fake_hardware')
    with open(exe, 'w', encoding='utf-8') as f:
        f.write(STUBBORN_NODE)
    os.chmod(exe, 0o755)
    env = dict(env, AMENT_PREFIX_PATH=prefix + os.pathsep + env.get('AMENT_PREFIX_PATH', ''))
    bringup = BringUp(FAKE, _fake_args(scratch, 'logs'), env)
    pids = []
    try:
        pid_file = os.path.join(lib, 'pids')
        assert wait_until(lambda: os.path.exists(pid_file) and
                          len(open(pid_file, encoding='ascii').read().split()) == 2, 60.0), \
            bringup.text()
        pids = [int(p) for p in open(pid_file, encoding='ascii').read().split()]
        assert os.getpgid(pids[1]) == pids[0]  # the child is in the node's group
        bringup.proc.send_signal(signal.SIGINT)
        assert bringup.wait_exit(60) == 0, bringup.text()
        assert f'fake_hardware did not stop in 6 s: killing its process group {pids[0]}' \
            in bringup.text()
        assert wait_until(lambda: not any(process_alive(p) for p in pids), 10.0)
    finally:
        bringup.kill_everything()
        for pid in pids:
            _killpg(pid)


_PTY_DEVICE = """
import os, time
master, slave = os.openpty()
print(os.ttyname(slave), flush=True)
time.sleep(60)              # an emulator: both sides of its pty open
"""
_PTY_USER = """
import os, sys, time
fd = os.open(sys.argv[1], os.O_RDWR | os.O_NOCTTY)
print('open', flush=True)
time.sleep(60)              # a node left behind, holding the port
"""


@pytest.mark.timeout(30)
def test_an_emulator_holding_its_own_pty_is_not_a_holder_but_another_process_is():
    """The device side of a pseudo-terminal is the robot's device, not a stale node."""
    from navkf_ros.tools.ports import port_holders
    procs = []
    try:
        procs.append(subprocess.Popen([sys.executable, '-c', _PTY_DEVICE], text=True,
                                      stdout=subprocess.PIPE, start_new_session=True))
        name = procs[0].stdout.readline().strip()
        assert name.startswith('/dev/pts/'), name
        assert port_holders(name) == []
        procs.append(subprocess.Popen([sys.executable, '-c', _PTY_USER, name], text=True,
                                      stdout=subprocess.PIPE, start_new_session=True))
        assert procs[1].stdout.readline().strip() == 'open'
        assert [pid for pid, _ in port_holders(name)] == [procs[1].pid]
    finally:
        for proc in procs:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
