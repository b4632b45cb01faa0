"""
The bring-up program behind ``scripts/bringup_fake.sh`` and ``scripts/bringup_robot.sh``.

::

    python3 -m navkf_ros.tools.bringup fake|robot --prog NAME --default-params FILE [options]

Starts the nodes one after another with the params file (``fake``: fake_hardware, then
the robot's nodes; ``robot``: the robot's nodes), waits until each one's topic has a
publisher, writes each node's output to ``<log dir>/<node>.log``, and then watches
them: SIGINT / SIGTERM stops everything (exit 0); a node that dies stops the rest and
the program exits 1 naming it. A second copy on the same ROS_DOMAIN_ID and namespace is
refused (a lock file in ``${TMPDIR:-/tmp}`` held with flock, so the kernel drops it when
the holder dies). ``--namespace NAME`` runs every node in ``/NAME`` (frames ``NAME/odom``
... by the nodes' ``frame_prefix``): the params file's and the overlay's root-namespace
node sections (``motor_bridge:``) are moved into the namespace in a copy in the log
folder, and fake_hardware's port links get a folder of the namespace
(``/tmp/navkf/NAME/gyro``). ``--network local|lan`` is the DDS discovery range
(LOCALHOST or SUBNET; default: the environment's ``ROS_AUTOMATIC_DISCOVERY_RANGE``, else
``lan`` for the robot and ``local`` for the fake hardware). Before the nodes start, a
serial port that another process holds is named with
that process's PID and command line, and the program exits 1. The processes are
started, tied to this one's life and stopped by :class:`navkf_ros.tools.supervisor.
Supervisor`. Exit codes: 0 stopped by a signal, 1 a node died or did not come up, the
lock or a port is held, 2 a bad argument, params file or calibration overlay.
"""

from __future__ import annotations

import argparse
import fcntl
import os
import signal
import sys
import time
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from navkf_ros.core.params_file import (
    dumps, load, namespaced_sections, node_parameters, normalize_namespace, ParamsFileError,
    with_overrides)
from navkf_ros.installation import ROBOT_NODES, SYSTEM_NODES
from navkf_ros.tools.ports import check_ports
from navkf_ros.tools.supervisor import (
    LaunchError, merged_args, process_plan, shell_exit_code, Supervisor, tail_lines,
    TopicWatcher)

PREFIX = 'navkf bring-up'
EXIT_STOPPED = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
WATCH_PERIOD_S = 0.5
#: the ports each bring-up checks before it starts a node
PORT_KEYS = {
    'fake': ('fake_hardware.gyro_port', 'fake_hardware.motor_port', 'gyro_driver.port',
             'motor_bridge.port'),
    'robot': ('gyro_driver.port', 'motor_bridge.port'),
}


class Stop(Exception):
    """SIGINT or SIGTERM arrived."""


class Failed(Exception):
    """The bring-up cannot go on (the message says why)."""


def say(text: str) -> None:
    """Print a progress line."""
    print(f'{PREFIX}: {text}', flush=True)


def error(text: str) -> None:
    """Print an error line (stderr)."""
    print(f'{PREFIX}: ERROR: {text}', file=sys.stderr, flush=True)


def build_parser(prog: str = 'bringup') -> argparse.ArgumentParser:
    """Return the parser of both bring-ups (``robot`` adds the port overrides)."""
    parser = argparse.ArgumentParser(prog=prog, add_help=False)
    parser.add_argument('system', choices=('fake', 'robot'))
    parser.add_argument('--prog', default=prog, help=argparse.SUPPRESS)
    parser.add_argument('--default-params', required=True, help=argparse.SUPPRESS)
    parser.add_argument('--params')
    parser.add_argument('--calibration')
    parser.add_argument('--no-calibration', action='store_true')
    parser.add_argument('--gyro-port')
    parser.add_argument('--motor-port')
    parser.add_argument('--log-dir', default=os.environ.get('NAVKF_LOG_DIR'))
    parser.add_argument('--timeout', type=float, default=30.0)
    parser.add_argument('--no-controller', action='store_true')
    parser.add_argument('--single-process', action='store_true')
    parser.add_argument('--namespace', default='')
    parser.add_argument('--network', choices=NETWORKS)
    return parser


#: --network -> ROS_AUTOMATIC_DISCOVERY_RANGE
NETWORKS = {'local': 'LOCALHOST', 'lan': 'SUBNET'}


def valid_namespace(text: str) -> Optional[str]:
    """Return ``/a/b`` for ``a/b`` or ``/a/b``; None when it is not a valid ROS namespace."""
    ns = normalize_namespace(text)
    for token in [t for t in ns.split('/') if t]:
        if not token.replace('_', 'a').isalnum() or not token.isascii() \
                or token[0].isdigit():
            return None
    return ns


def discovery_range(network: Optional[str], system: str,
                    environ: Mapping[str, str]) -> Tuple[str, str]:
    """
    Return (ROS_AUTOMATIC_DISCOVERY_RANGE, where it came from) for the bring-up.

    ``--network`` wins; else the environment's range (``ROS_LOCALHOST_ONLY=1`` counts as
    LOCALHOST); else SUBNET on the robot (a laptop's RViz must see it) and LOCALHOST on
    the fake hardware (a simulation keeps to this computer).
    """
    if network:
        return NETWORKS[network], f'--network {network}'
    if environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'):
        return environ['ROS_AUTOMATIC_DISCOVERY_RANGE'], 'ROS_AUTOMATIC_DISCOVERY_RANGE'
    if environ.get('ROS_LOCALHOST_ONLY') == '1':
        return 'LOCALHOST', 'ROS_LOCALHOST_ONLY=1'
    network = 'lan' if system == 'robot' else 'local'
    return NETWORKS[network], f'the default for {system} (--network {network})'


def network_hint(discovery: str, domain_id: str) -> str:
    """Return the line on how to see the robot from another computer."""
    if discovery == 'LOCALHOST':
        return ('only this computer sees the nodes; for RViz on another computer start '
                'with --network lan (doc/multi_robot.md)')
    low, high = fastdds_ports(int(domain_id) if domain_id.isdigit() else 0)
    return (f'another computer on this network sees the nodes with ROS_DOMAIN_ID={domain_id} '
            f'(rviz2 there; both firewalls must let UDP {low}-{high} through: '
            'doc/multi_robot.md)')


def fastdds_ports(domain_id: int) -> Tuple[int, int]:
    """
    Return the UDP port range Fast DDS uses for a domain (RTPS's well-known ports).

    7400 + 250 * domain: discovery multicast (d0 = 0), user multicast (d1 = 1), and per
    participant p the discovery unicast 7410 + 2 p and user unicast 7411 + 2 p; the 250
    ports of the domain hold them all.
    """
    base = 7400 + 250 * domain_id
    return base, base + 249


def calibration_overlay(prog: str, path: Optional[str], explicit: bool) -> Optional[str]:
    """
    Return the calibration overlay's absolute path, or None for none.

    A missing file is fine when it is the default (a robot not calibrated yet), an error
    (exit 2) when it was given; so is a file that is not a ROS 2 params file.
    """
    if not path:
        return None
    if not os.path.exists(path):
        if explicit:
            raise SystemExit(f"{prog}: calibration overlay '{path}' not found")
        return None
    try:
        load(path)
    except ParamsFileError as exc:
        raise SystemExit(f'{prog}: bad calibration overlay: {exc}') from None
    return os.path.abspath(path)


class DomainLock:
    """
    The lock of one ROS_DOMAIN_ID and namespace.

    flock on ``${TMPDIR:-/tmp}/navkf_bringup_domain<id>.lock`` (``..._ns_<name>.lock`` in
    a namespace).

    The file stays open for the life of the holder, so the kernel releases the lock
    however the holder ends; it holds the holder's PID. A file whose PID is not running
    is the lock of a bring-up that was killed: it is taken over, with a message. After
    flock succeeds, the path must still be the file locked (a holder that exits removes
    it; a lock on the removed file would not count).
    """

    def __init__(self, domain_id: str, namespace: str = '/') -> None:
        folder = os.environ.get('TMPDIR') or '/tmp'
        self.domain_id = domain_id
        self.namespace = normalize_namespace(namespace)
        ns = self.namespace.strip('/').replace('/', '__')
        self.path = os.path.join(folder, f'navkf_bringup_domain{domain_id}'
                                 f'{"_ns_" + ns if ns else ""}.lock')
        self.fd: Optional[int] = None

    def take(self) -> None:
        """Take the lock or raise :class:`Failed` naming its holder."""
        for _ in range(5):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise Failed(f'cannot open the lock file {self.path}: {exc}') from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise Failed(self._held_message()) from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except OSError:
                same = False
            if not same:
                os.close(fd)   # locked a file that was removed meanwhile: try again
                continue
            other = self._holder()
            if other and other != str(os.getpid()):
                say(f'taking over the stale lock {self.path} of bring-up pid {other} '
                    '(not running; it was killed)')
            os.ftruncate(fd, 0)
            os.pwrite(fd, f'{os.getpid()}\n'.encode(), 0)
            self.fd = fd
            return
        raise Failed(f'could not take the lock {self.path}')

    def _holder(self) -> str:
        try:
            with open(self.path, encoding='ascii', errors='replace') as f:
                return f.readline().strip()
        except OSError:
            return ''

    def _held_message(self) -> str:
        # The holder writes its PID right after taking the lock: give it a moment.
        other = self._holder()
        for _ in range(20):
            if other.isdigit() and os.path.exists(f'/proc/{other}'):
                break
            time.sleep(0.05)
            other = self._holder()
        try:
            with open(f'/proc/{other or 0}/cmdline', 'rb') as f:
                cmdline = f.read().replace(b'\0', b' ').decode('utf-8', 'replace').strip()
        except OSError:
            cmdline = 'starting'
        where = '' if self.namespace == '/' else f' in namespace {self.namespace}'
        return (f'another bring-up (pid {other or "?"}: {cmdline}) runs on '
                f'ROS_DOMAIN_ID={self.domain_id}{where}; stop it first or give another '
                f'--namespace (lock {self.path})')

    def release(self) -> None:
        """Remove the lock file (if it is still ours) and close it."""
        if self.fd is None:
            return
        try:
            if os.path.samestat(os.fstat(self.fd), os.stat(self.path)):
                os.unlink(self.path)
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None


class BringUp:
    """One bring-up: its supervisor, its watcher of topics, the stop flag."""

    def __init__(self, args: argparse.Namespace, params: str,
                 overlay: Optional[str], log_dir: str) -> None:
        self.args = args
        self.params = params
        self.overlay = overlay
        self.log_dir = log_dir
        self.supervisor = Supervisor(params, log_dir, say=say,
                                     namespace=args.namespace or '/')
        self.stop_signal: Optional[int] = None

    def on_signal(self, signum: int, frame: Any) -> None:
        """Note the stop; the loops see it at their next check."""
        self.stop_signal = signum

    def _check_stop(self) -> None:
        if self.stop_signal is not None:
            raise Stop()

    def nodes(self) -> List[str]:
        """Return the nodes to start, in order."""
        nodes = list(SYSTEM_NODES if self.args.system == 'fake' else ROBOT_NODES)
        if self.args.no_controller:
            nodes.remove('quadratic_controller')
        return nodes

    def tail(self, name: str) -> None:
        """Print the end of a node's log to stderr."""
        for line in tail_lines(self.supervisor.log_path(name), 5):
            print(f'  [{name}] {line}', file=sys.stderr, flush=True)

    def start_all(self) -> None:
        """Start the nodes in order, each waited for before the next."""
        if self.overlay:
            say(f'calibration overlay: {self.overlay} (after {self.params})')
        else:
            say('no calibration overlay')
        watcher = TopicWatcher()
        try:
            overlay = {name: ['--params-file', self.overlay] for name in self.nodes()
                       if self.overlay and name != 'fake_hardware'}   # the world's truth stays
            for process in process_plan(self.nodes(), self.args.single_process):
                self._check_stop()
                name = process.name
                try:
                    proc = self.supervisor.start(name, merged_args(overlay, process.nodes),
                                                 process.options)
                except LaunchError as exc:
                    raise Failed(str(exc)) from None
                say(f'started {name} (pid {proc.pid}, process group {proc.pid}), '
                    f'log: {self.supervisor.log_path(name)}')
                try:
                    up = self.supervisor.wait_up(name, watcher.has_publisher,
                                                 self.args.timeout,
                                                 lambda: self.stop_signal is not None,
                                                 topics=process.topics)
                except LaunchError as exc:
                    self.tail(name)
                    raise Failed(f'node {exc}; see {self.supervisor.log_path(name)}') \
                        from None
                if not up:
                    raise Stop()
                topics = self.supervisor.ready_topics(process.topics)
                say(f'{name} is up ({", ".join(t.lstrip("/") for t in topics)})')
        finally:
            watcher.close()

    def watch(self) -> None:
        """Watch the nodes until one dies (raise :class:`Failed`) or a signal stops us."""
        say(f'all nodes up; Ctrl-C stops them (logs in {self.log_dir})')
        while True:
            for name, proc in self.supervisor.procs.items():
                if proc.poll() is not None:
                    self.tail(name)
                    raise Failed(f'node {name} died (exit code '
                                 f'{shell_exit_code(proc.returncode)}); stopping the others')
            deadline = time.monotonic() + WATCH_PERIOD_S
            while time.monotonic() < deadline:
                self._check_stop()
                time.sleep(0.05)


def namespaced_port(path: str, namespace: str) -> str:
    """Return a port link in the namespace's folder (``/tmp/navkf/gyro``: ``.../r1/gyro``)."""
    if namespace == '/' or not path:
        return path
    return os.path.join(os.path.dirname(path), *namespace.strip('/').split('/'),
                        os.path.basename(path))


def effective_params(args: argparse.Namespace, params: str, log_dir: str) -> str:
    """
    Return the params file the nodes get: ``params`` itself, or a copy in ``log_dir``.

    The copy has ``--gyro-port``/``--motor-port`` (a node's own section in the file
    outranks a ``-p`` override) and, with ``--namespace``, fake_hardware's links in the
    namespace's folder and the root-namespace node sections moved into the namespace.
    """
    namespace = args.namespace or '/'
    overrides: Dict[str, Dict[str, Any]] = {}
    if args.gyro_port:
        overrides['gyro_driver'] = {'port': args.gyro_port}
    if args.motor_port:
        overrides['motor_bridge'] = {'port': args.motor_port}
    try:
        sections = load(params, missing_ok=False)
        if namespace != '/' and args.system == 'fake':
            world = node_parameters(sections, 'fake_hardware')
            gyro = namespaced_port(str(world.get('gyro_port', '/tmp/navkf/gyro')), namespace)
            motor = namespaced_port(str(world.get('motor_port', '/tmp/navkf/motor')),
                                    namespace)
            overrides.update({'fake_hardware': {'gyro_port': gyro, 'motor_port': motor},
                              'gyro_driver': {'port': gyro}, 'motor_bridge': {'port': motor}})
        if not overrides and namespace == '/':
            return params
        merged = namespaced_sections(with_overrides(sections, overrides), namespace)
        path = os.path.join(log_dir, 'params.yaml')
        with open(path, 'w', encoding='utf-8') as f:
            f.write(dumps(merged, f'# {params} for the bring-up in {namespace}\n'))
        return path
    except (OSError, ParamsFileError) as exc:
        raise Failed(f'cannot write the merged params file in {log_dir}: {exc}') from None


def namespaced_overlay(overlay: Optional[str], namespace: str, log_dir: str) -> Optional[str]:
    """Return the calibration overlay with its node sections in the namespace (a copy)."""
    if not overlay or namespace == '/':
        return overlay
    path = os.path.join(log_dir, 'calibration.yaml')
    try:
        text = dumps(namespaced_sections(load(overlay, missing_ok=False), namespace),
                     f'# {overlay} for the bring-up in {namespace}\n')
        with open(path, 'w', encoding='utf-8') as f:
            f.write(text)
    except (OSError, ParamsFileError) as exc:
        raise Failed(f'cannot write the overlay copy {path}: {exc}') from None
    return path


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run a bring-up (see the module docstring); return the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    prog = argv[argv.index('--prog') + 1] if '--prog' in argv[:-1] else 'bringup'
    parser = build_parser(prog)
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        print(f"{prog}: unknown argument '{unknown[0]}' (see --help)", file=sys.stderr)
        return EXIT_USAGE
    if args.system != 'robot' and (args.gyro_port or args.motor_port):
        print(f"{prog}: unknown argument '--gyro-port/--motor-port' (see --help)",
              file=sys.stderr)
        return EXIT_USAGE
    params = args.params or args.default_params
    if not os.path.isfile(params):
        print(f"{prog}: params file '{params}' not found", file=sys.stderr)
        return EXIT_USAGE
    params = os.path.abspath(params)
    namespace = valid_namespace(args.namespace)
    if namespace is None:
        print(f"{prog}: bad --namespace '{args.namespace}' (ROS names: letters, digits, "
              'underscores, not starting with a digit)', file=sys.stderr)
        return EXIT_USAGE
    args.namespace = namespace
    # --calibration FILE and --no-calibration: the later one on the command line wins
    last = {flag: max((k for k, a in enumerate(argv) if a == flag), default=-1)
            for flag in ('--calibration', '--no-calibration')}
    no_overlay = last['--no-calibration'] > last['--calibration']
    explicit = args.calibration is not None and not no_overlay
    default = None if no_overlay else (args.calibration or 'calibration.yaml')
    try:
        overlay = calibration_overlay(prog, default, explicit)
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return EXIT_USAGE

    log_dir = args.log_dir or os.path.join(
        os.environ.get('TMPDIR') or '/tmp', 'navkf_logs',
        f'{time.strftime("%Y%m%d-%H%M%S")}-{os.getpid()}')
    os.makedirs(log_dir, exist_ok=True)
    discovery, source = discovery_range(args.network, args.system, os.environ)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery
    if discovery != 'LOCALHOST':
        os.environ.pop('ROS_LOCALHOST_ONLY', None)
    domain_id = os.environ.get('ROS_DOMAIN_ID') or '0'
    lock = DomainLock(domain_id, namespace)
    try:
        lock.take()
    except Failed as exc:
        error(str(exc))
        return EXIT_FAILED
    bringup = BringUp(args, params, overlay, log_dir)
    previous = {sig: signal.signal(sig, bringup.on_signal)
                for sig in (signal.SIGINT, signal.SIGTERM)}
    code = EXIT_STOPPED
    try:
        bringup.params = params = effective_params(args, params, log_dir)
        bringup.supervisor.params_file = params
        bringup.overlay = namespaced_overlay(overlay, namespace, log_dir)
        say(f'params: {params}')
        if namespace != '/':
            say(f'namespace {namespace}: topics {namespace}/odom ..., frames by frame_prefix '
                f'({namespace.strip("/")}/odom, {namespace.strip("/")}/base_link unless '
                'the params file sets frame_prefix), TF on /tf')
        say(f'discovery range {discovery} (from {source}), ROS_DOMAIN_ID={domain_id}: '
            + network_hint(discovery, domain_id))
        if check_ports(params, PORT_KEYS[args.system], namespace):
            raise Failed('a port is in use (see above)')
        bringup.start_all()
        bringup.watch()
    except Stop:
        say('stopping all nodes')
    except Failed as exc:
        error(str(exc))
        code = EXIT_FAILED
    finally:
        # A second signal during the stop must not cut it short.
        for sig in previous:
            signal.signal(sig, signal.SIG_IGN)
        bringup.supervisor.stop_all()
        lock.release()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


if __name__ == '__main__':
    sys.exit(main())
