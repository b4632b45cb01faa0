"""
The package's one process supervisor: start the system's nodes, watch them, stop them.

Used by the bring-up scripts (through :mod:`navkf_ros.tools.bringup`), the demo, the
benchmarks and the system tests. Its rules, in one place:

- **Commands**: the executables of :mod:`navkf_ros.installation` (the one table),
  each with ``--ros-args --params-file`` and the caller's extra arguments; each node's
  output goes to ``<log_dir>/<node>.log``.
- **Process groups**: every child runs in a session and process group of its own (its
  PID is the group id) and is signalled by group, so a node's own children stop with it.
- **Parent death**: every child asks the kernel to send it SIGTERM when the supervisor
  dies (``prctl(PR_SET_PDEATHSIG)``), so a supervisor killed with SIGKILL, which cannot
  clean up, leaves no node behind; a child whose parent is already gone when it asks
  does not start. (The signal follows the thread that started the child: start them
  from a thread that lives as long as they should.)
- **Stop policy**: SIGINT to every group (the last started first; what Ctrl-C sends),
  SIGTERM after :data:`STOP_TERM_AFTER_S`, SIGKILL after :data:`STOP_KILL_AFTER_S`
  (named: ``<node> did not stop in 6 s: killing its process group <pgid>``).
- **Ready**: a node is up when its topic of :data:`navkf_ros.installation.READY_TOPIC`
  has a publisher; :class:`TopicWatcher` asks the ROS graph (a private context).
- **One process** (``single_process``): the robot's nodes run in one ``navkf_robot``
  process (:func:`process_plan`), up when every one of its nodes' topics has a publisher.
- **Namespace**: with ``namespace`` every node runs in it (``-r __ns:=/NAME``, before the
  caller's extra arguments) and its ready topic is looked for there.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import time
from typing import Any, Callable, Dict, IO, List, Mapping, Optional, Sequence

from navkf_ros.core.params_file import normalize_namespace
from navkf_ros.installation import (
    executable_command, ONE_PROCESS, READY_TOPIC, ROBOT_NODES, SYSTEM_NODES)

PR_SET_PDEATHSIG = 1
#: the stop policy: SIGINT at once, SIGTERM after this long, SIGKILL after STOP_KILL_AFTER_S
STOP_TERM_AFTER_S = 2.0
STOP_KILL_AFTER_S = 6.0


class LaunchError(RuntimeError):
    """A node could not be started or did not come up."""


def _find_prctl() -> Optional[Callable[..., int]]:
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


#: libc's prctl, looked up once here: a child between fork and exec must not dlopen
#: (another thread of the parent, such as DDS's, may hold the loader's lock)
_PRCTL = _find_prctl()


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux)."""
    return _PRCTL is not None and _PRCTL(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0


def _tied_to(parent_pid: int) -> Callable[[], None]:
    """Return the child's set-up before exec: die with ``parent_pid`` (or do not start)."""
    def setup() -> None:
        set_parent_death_signal(signal.SIGTERM)
        if os.getppid() != parent_pid:   # the parent died before the request took effect
            os._exit(1)
    return setup


def group_alive(pgid: int) -> bool:
    """Tell whether any process of the process group ``pgid`` is left."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def signal_group(pgid: int, sig: int) -> None:
    """Send ``sig`` to the process group ``pgid`` (nothing if it is gone)."""
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def namespaced(topic: str, namespace: str) -> str:
    """Return the absolute name of ``topic`` (relative to the root) in ``namespace``."""
    return normalize_namespace(normalize_namespace(namespace) + '/' + topic.lstrip('/'))


def shell_exit_code(returncode: Optional[int]) -> Optional[int]:
    """Return a child's exit code as a shell reports it (128 + signal when killed)."""
    if returncode is not None and returncode < 0:
        return 128 - returncode
    return returncode


class Process:
    """One process to start: its name (the executable), options, ready topics, nodes."""

    def __init__(self, name: str, nodes: Sequence[str]) -> None:
        self.name = name
        self.nodes = tuple(nodes)
        self.options: List[str] = [] if name == nodes[0] and len(nodes) == 1 \
            else ['--nodes', ','.join(nodes)]
        self.topics = tuple(READY_TOPIC[n] for n in nodes)


def process_plan(nodes: Sequence[str], single_process: bool = False) -> List[Process]:
    """
    Return the processes that run ``nodes``, in start order.

    One per node; with ``single_process`` the robot's nodes among them
    (:data:`navkf_ros.installation.ROBOT_NODES`) are one ``navkf_robot`` process, where
    the first of them would start.
    """
    robot = [n for n in nodes if n in ROBOT_NODES] if single_process else []
    plan: List[Process] = []
    for name in nodes:
        if name not in robot:
            plan.append(Process(name, [name]))
        elif name == robot[0]:
            plan.append(Process(ONE_PROCESS, robot))
    return plan


def merged_args(extra_args: Mapping[str, Sequence[str]], nodes: Sequence[str]) -> List[str]:
    """Return the nodes' extra ``--ros-args`` for their one process (each distinct once)."""
    out: List[str] = []
    seen = []
    for name in nodes:
        args = list(extra_args.get(name, ()))
        if args and args not in seen:
            seen.append(args)
            out += args
    return out


class Supervisor:
    """
    Processes of the system, started with one params file and stopped together.

    Parameters
    ----------
    params_file
        Passed to every node with ``--params-file``.
    log_dir
        Each node's output goes to ``<log_dir>/<node>.log``.
    env
        Environment of the children (default: this process's).
    say
        Where the stop policy reports a group it had to kill (default: nowhere).
    namespace
        The nodes' namespace (``/`` or ``''``: the root).

    """

    def __init__(self, params_file: str, log_dir: str,
                 env: Optional[Mapping[str, str]] = None,
                 say: Optional[Callable[[str], None]] = None,
                 namespace: str = '/') -> None:
        self.params_file = params_file
        self.namespace = normalize_namespace(namespace)
        self.log_dir = log_dir
        os.makedirs(log_dir, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault('PYTHONUNBUFFERED', '1')
        self.env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
        self.procs: Dict[str, subprocess.Popen] = {}
        self._logs: Dict[str, IO] = {}
        self._say = say or (lambda text: None)

    def log_path(self, name: str) -> str:
        """Return the log file of a node."""
        return os.path.join(self.log_dir, f'{name}.log')

    def start(self, name: str, extra_args: Sequence[str] = (),
              options: Sequence[str] = ()) -> subprocess.Popen:
        """
        Start one node (``extra_args`` go after the params file in --ros-args).

        ``options`` go before ``--ros-args`` (``navkf_robot``'s ``--nodes``).
        """
        if name in self.procs and self.procs[name].poll() is None:
            raise LaunchError(f'{name} is already running')
        cmd = executable_command(name) + list(options) + \
            ['--ros-args', '--params-file', self.params_file]
        if self.namespace != '/':
            cmd += ['-r', f'__ns:={self.namespace}']
        cmd += list(extra_args)
        log = open(self.log_path(name), 'ab')
        self._logs[name] = log
        try:
            self.procs[name] = subprocess.Popen(
                cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                env=self.env, start_new_session=True, preexec_fn=_tied_to(os.getpid()))
        except OSError as exc:
            raise LaunchError(f'cannot run {cmd[0]}: {exc}') from exc
        return self.procs[name]

    def wait_up(self, name: str, has_publisher: Callable[[str], bool],
                timeout_s: float = 30.0,
                stop_requested: Callable[[], bool] = lambda: False,
                topics: Optional[Sequence[str]] = None) -> bool:
        """
        Wait until the node's ready topic has a publisher; raise if it dies or hangs.

        ``topics``: the ready topics to wait for (default the node's); a process of
        several nodes is up when each has a publisher. Returns False at once when
        ``stop_requested()`` turns true meanwhile.
        """
        proc = self.procs[name]
        topics = self.ready_topics(topics or [READY_TOPIC[name]])
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if stop_requested():
                return False
            if proc.poll() is not None:
                raise LaunchError(f'{name} died at start (exit code '
                                  f'{shell_exit_code(proc.returncode)})')
            topics = [t for t in topics if not has_publisher(t)]
            if not topics:
                return True
            time.sleep(0.05)
        raise LaunchError(f'{name} did not come up within {timeout_s:g}s '
                          f'(no publisher on {", ".join(topics)})')

    def ready_topics(self, topics: Sequence[str]) -> List[str]:
        """Return ready topics (relative to the root) in the supervisor's namespace."""
        return [namespaced(t, self.namespace) for t in topics]

    def start_all(self, has_publisher: Callable[[str], bool],
                  nodes: Sequence[str] = SYSTEM_NODES, timeout_s: float = 30.0,
                  extra_args: Optional[Mapping[str, Sequence[str]]] = None,
                  single_process: bool = False) -> None:
        """
        Start the nodes in order, each after the previous one is up (see :meth:`start`).

        ``single_process``: the robot's nodes in one process (:func:`process_plan`).
        """
        for process in process_plan(nodes, single_process):
            name = process.name
            self.start(name, merged_args(extra_args or {}, process.nodes), process.options)
            try:
                self.wait_up(name, has_publisher, timeout_s, topics=process.topics)
            except LaunchError as exc:
                raise LaunchError(f'{exc}:\n{self.tail(name)}') from None

    def pid(self, name: str) -> int:
        """Return the process id of a node (also its process group id)."""
        return self.procs[name].pid

    def alive(self, name: str) -> bool:
        """Tell whether a node runs."""
        return name in self.procs and self.procs[name].poll() is None

    def exit_codes(self) -> Dict[str, Optional[int]]:
        """Return each node's exit code (None while running)."""
        return {name: proc.poll() for name, proc in self.procs.items()}

    def tail(self, name: str, lines: int = 15) -> str:
        """Return the end of a node's log."""
        try:
            with open(self.log_path(name), 'r', errors='replace') as fh:
                return ''.join(fh.readlines()[-lines:])
        except OSError:
            return ''

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Send a signal to one node (its process only, not its group)."""
        proc = self.procs.get(name)
        if proc is not None and proc.poll() is None:
            proc.send_signal(sig)

    def stop(self, name: str) -> Optional[int]:
        """Stop one node by the stop policy; return its exit code (None if never started)."""
        return self.stop_all([name]).get(name)

    def stop_all(self, names: Optional[Sequence[str]] = None) -> Dict[str, Optional[int]]:
        """
        Stop nodes by the stop policy, all at once, the last started first; return the codes.

        SIGINT to each process group, SIGTERM to the groups left after
        :data:`STOP_TERM_AFTER_S`, SIGKILL to those left after :data:`STOP_KILL_AFTER_S`.
        """
        names = [n for n in reversed(list(self.procs)) if names is None or n in names]
        for name in names:
            signal_group(self.procs[name].pid, signal.SIGINT)
        started = time.monotonic()
        termed = False
        while True:
            left = [n for n in names if self._group_left(n)]
            if not left:
                break
            waited = time.monotonic() - started
            if waited >= STOP_KILL_AFTER_S:
                for name in left:
                    pgid = self.procs[name].pid
                    self._say(f'{name} did not stop in {STOP_KILL_AFTER_S:g} s: killing its '
                              f'process group {pgid}')
                    signal_group(pgid, signal.SIGKILL)
                break
            if waited >= STOP_TERM_AFTER_S and not termed:
                termed = True
                for name in left:
                    signal_group(self.procs[name].pid, signal.SIGTERM)
            time.sleep(0.05)
        codes = {}
        for name in names:
            proc = self.procs[name]
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pass
            log = self._logs.pop(name, None)
            if log is not None:
                log.close()
            codes[name] = proc.returncode
        return codes

    def _group_left(self, name: str) -> bool:
        proc = self.procs[name]
        proc.poll()   # reap the leader, else a zombie would count as alive
        return group_alive(proc.pid)

    def __enter__(self) -> 'Supervisor':
        """Use as a context manager that stops everything on exit."""
        return self

    def __exit__(self, *exc: Any) -> None:
        """Stop every node."""
        self.stop_all()


class TopicWatcher:
    """
    A node on a private rclpy context that answers "has this topic a publisher?".

    Not spun (the graph is the middleware's); :meth:`close` destroys it. Imports rclpy
    only when made, so the supervisor itself needs no ROS.
    """

    def __init__(self, domain_id: Optional[int] = None, name: str = 'navkf_supervisor') -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions
        self._rclpy = rclpy
        self.context = Context()
        kwargs: Dict[str, Any] = {}
        if domain_id is not None:
            kwargs['domain_id'] = domain_id
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO,
                   **kwargs)
        self.node = Node(name, context=self.context, start_parameter_services=False)

    def has_publisher(self, topic: str) -> bool:
        """Tell whether ``topic`` (relative names are in the root namespace) has a publisher."""
        return self.node.count_publishers(topic if topic.startswith('/') else '/' + topic) > 0

    def close(self) -> None:
        """Destroy the node and shut the private context down."""
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def resident_memory_kib(pid: int) -> Optional[int]:
    """Return a process's resident memory in KiB (None when it is gone)."""
    try:
        with open(f'/proc/{pid}/status') as fh:
            for line in fh:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def tail_lines(path: str, lines: int) -> List[str]:
    """Return the last ``lines`` lines of a file ([] when it cannot be read)."""
    try:
        with open(path, 'r', errors='replace') as fh:
            return fh.read().splitlines()[-lines:]
    except OSError:
        return []
