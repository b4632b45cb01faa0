"""
Two hosts on this machine: two network namespaces joined by a veth pair.

The "robot" namespace runs ``bringup_fake.sh --network lan``; the "laptop" namespace
runs a plain rclpy client (``two_host_client.py``) with ROS 2's defaults, shared memory
on, in a mount namespace of its own with a fresh ``/dev/shm`` (as a second computer has).
It must see odom at the rate a client on the robot itself sees, TF and diagnostics, and
drive a NavigateToPose goal to success (checked by ground truth). The only addresses are
the two ends of the test's own veth pair (a /30 of 10.254.0.0/16), with the multicast
range routed over it; both namespaces (and so the veth pair) are deleted in ``finally``.
Needs root and ``ip netns``: skipped, with the reason, where they are refused.
"""

import json
import os
import shutil
import subprocess
import sys

from harness import wait_until
from process_modes import mode_flags
import pytest
from test_bringup import _fake_params, BringUp, FAKE

pytestmark = [pytest.mark.slow(seconds=39), pytest.mark.system, pytest.mark.process]

HERE = os.path.dirname(os.path.abspath(__file__))
CLIENT = os.path.join(HERE, 'two_host_client.py')
GOAL = (0.4, 0.1)
MEASURE_S = 4.0


def _ip(*args, check=True):
    return subprocess.run(['ip'] + list(args), capture_output=True, text=True, timeout=20,
                          check=check)


class Hosts:
    """The two namespaces and their veth pair; :meth:`close` removes them."""

    def __init__(self, tag):
        self.robot, self.laptop = f'navkf_{tag}_robot', f'navkf_{tag}_laptop'
        self.made = []
        octet = os.getpid() % 250 + 1
        self.addresses = {self.robot: f'10.254.{octet}.1', self.laptop: f'10.254.{octet}.2'}

    def create(self):
        """Make the namespaces and the veth pair, raise CalledProcessError when refused."""
        for ns in (self.robot, self.laptop):
            _ip('netns', 'add', ns)
            self.made.append(ns)
        _ip('link', 'add', 'nkf_r', 'netns', self.robot, 'type', 'veth',
            'peer', 'name', 'nkf_l', 'netns', self.laptop)
        for ns, dev in ((self.robot, 'nkf_r'), (self.laptop, 'nkf_l')):
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
            _ip('-n', ns, 'addr', 'add', f'{self.addresses[ns]}/30', 'dev', dev)
            _ip('-n', ns, 'link', 'set', dev, 'up', 'multicast', 'on')
            _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)

    def close(self):
        """Delete the namespaces (their veth ends go with them)."""
        for ns in self.made:
            _ip('netns', 'del', ns, check=False)
        self.made = []


def _laptop_env(domain_id):
    """ROS 2's defaults: no discovery range, no transport settings of this package."""
    ours = ('ROS_', 'FASTDDS_', 'FASTRTPS_', 'NAVKF_')
    env = {k: v for k, v in os.environ.items() if not k.startswith(ours)}
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _run_client(hosts, ns, env, *args):
    """Run the client in ``ns`` with a private /dev/shm; return (code, JSON, output)."""
    script = ('mount -t tmpfs -o size=64m navkf_shm /dev/shm && exec "$0" "$@"')
    cmd = ['ip', 'netns', 'exec', ns, 'unshare', '--mount', '--propagation', 'private',
           'sh', '-c', script, sys.executable, CLIENT] + list(args)
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, start_new_session=True)


def _result(proc, timeout):
    out, _ = proc.communicate(timeout=timeout)
    lines = [line for line in out.splitlines() if line.startswith('{')]
    return proc.returncode, (json.loads(lines[-1]) if lines else {}), out


@pytest.mark.timeout(300)
def test_a_laptop_in_another_network_namespace_drives_the_robot(
        domain_id, scratch, process_mode):
    """The laptop sees odom at the robot's rate, TF and diagnostics; its goal succeeds."""
    if os.geteuid() != 0 or not shutil.which('ip') or not shutil.which('unshare'):
        pytest.skip('needs root, ip (iproute2) and unshare for two network namespaces')
    hosts = Hosts(f'{os.getpid()}')
    bringup = None
    clients = []
    try:
        try:
            hosts.create()
        except (subprocess.CalledProcessError, OSError) as exc:
            pytest.skip(f'ip netns / veth refused here: '
                        f'{getattr(exc, "stderr", "") or exc}'.strip())
        robot_env = dict(_laptop_env(domain_id), TMPDIR=scratch)
        bringup = BringUp(FAKE, ['--params', _fake_params(scratch), '--network', 'lan',
                                 '--log-dir', os.path.join(scratch, 'logs')]
                          + mode_flags(process_mode), robot_env,
                          prefix=['ip', 'netns', 'exec', hosts.robot])
        assert bringup.wait_for_text('all nodes up', 150), bringup.text()
        assert 'discovery range SUBNET (from --network lan)' in bringup.text()
        # the robot's own rate, seen on the robot, and the laptop's, at the same time
        clients.append(_run_client(hosts, hosts.robot, _laptop_env(domain_id), 'rate',
                                   str(MEASURE_S)))
        clients.append(_run_client(hosts, hosts.laptop, _laptop_env(domain_id), 'drive',
                                   str(MEASURE_S), str(GOAL[0]), str(GOAL[1])))
        code_r, on_robot, out_r = _result(clients[0], 120)
        code_l, laptop, out_l = _result(clients[1], 200)
        print(f'\nTWO_HOSTS [{process_mode}] odom rate on the robot '
              f'{on_robot.get("odom_rate_hz", 0):.1f} Hz, '
              f'on the laptop {laptop.get("odom_rate_hz", 0):.1f} Hz; arrival error by '
              f'ground truth {laptop.get("arrival_error_m", float("nan")) * 1000:.1f} mm')
        assert code_r == 0, out_r
        assert code_l == 0, (out_l, bringup.text())
        assert laptop['odom_rate_hz'] >= 0.9 * on_robot['odom_rate_hz'], (laptop, on_robot)
        assert 'odom->base_link' in laptop['tf']
        assert any(name.startswith('ekf_node') for name in laptop['diagnostics']), laptop
        assert laptop['arrival_error_m'] < 0.05, laptop
    finally:
        for proc in clients:
            if proc.poll() is None:
                os.killpg(proc.pid, 9)
                proc.wait(timeout=10)
        if bringup is not None:
            bringup.kill_everything()
            wait_until(lambda: bringup.proc.poll() is not None, 10.0)
        hosts.close()
