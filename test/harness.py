"""
Shared test harness: node processes, an isolated rclpy context, and waiting helpers.

Every ROS test gets its own ROS_DOMAIN_ID (see :func:`unique_domain_id`) with discovery
limited to localhost, so tests never see each other's (or a robot's) traffic. Processes
started here are killed on teardown even when the test fails.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from typing import Any, Callable, Dict, IO, List, Optional, Sequence, Tuple

from navkf_ros.installation import executable_command
from navkf_ros.tools.probe import BackgroundNode
from rclpy.qos import QoSProfile

_domain_counter = itertools.count()


_claimed_domains: Dict[int, Any] = {}   # domain id -> its open, locked file


def unique_domain_id() -> int:
    """
    Pick a ROS domain id no other test on this machine uses at the same time.

    Fast DDS on localhost allows ids 0..232; 1..99 are tried from a start spread by
    process id and a counter, and the first one whose lock file (in the temporary
    folder) this process can lock is taken, so that two pytest runs on one machine
    (several developers, CI jobs) never share a domain. The lock is held until
    :func:`release_domain_ids` (after each test, see conftest.py) or the process ends.
    """
    domain, lock = claim_domain_id()
    if lock is not None:
        _claimed_domains[domain] = lock
    return domain


def claim_domain_id() -> Tuple[int, Optional[IO]]:
    """
    Lock a free ROS domain id (see :func:`unique_domain_id`); return it and its lock.

    The caller holds the lock (closing the file frees the id): for a fixture that
    outlives one test (module scope), whose id must not be freed after each test.
    The lock is None when every id is taken (the id is then shared).
    """
    start = os.getpid() * 7 + next(_domain_counter)
    for k in range(99):
        domain = 1 + (start + k) % 99
        if domain in _claimed_domains:
            continue
        lock = open(os.path.join(tempfile.gettempdir(), f'navkf_ros_domain_{domain}.lock'),
                    'a')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        return domain, lock
    return 1 + start % 99, None   # all taken: share one, as before the locks


def release_domain_ids() -> None:
    """Let other processes use the domain ids this process claimed."""
    while _claimed_domains:
        _, lock = _claimed_domains.popitem()
        lock.close()


def ros_env(domain_id: int, extra: Optional[Dict[str, str]] = None) -> Dict[str, str]:
    """Environment for a child process on the given domain, localhost discovery only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    if extra:
        env.update(extra)
    return env


def ros_args(params: Optional[Dict[str, Any]] = None,
             params_file: Optional[str] = None,
             remaps: Optional[Dict[str, str]] = None,
             node_name: Optional[str] = None) -> List[str]:
    """Build ``--ros-args`` for parameters, a params file and remappings."""
    out: List[str] = ['--ros-args']
    if params_file:
        out += ['--params-file', params_file]
    for key, value in (params or {}).items():
        out += ['-p', f'{key}:={_param_text(value)}']
    for src, dst in (remaps or {}).items():
        out += ['-r', f'{src}:={dst}']
    if node_name:
        out += ['-r', f'__node:={node_name}']
    return out


def _param_text(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return value if value else "''"
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_text(v) for v in value) + ']'
    return repr(value)


class NodeProcess:
    """
    A node (or tool) running as a real process, with its output captured to a file.

    Use as a context manager, or call :meth:`stop` in a finally block: it sends SIGINT,
    then SIGKILL to the whole process group if the process does not end in time.
    """

    def __init__(self, name: str, args: Sequence[str] = (), domain_id: int = 0,
                 env: Optional[Dict[str, str]] = None, cwd: Optional[str] = None) -> None:
        self.name = name
        self._log = tempfile.NamedTemporaryFile(
            prefix=f'navkf_{name}_', suffix='.log', delete=False)
        self.log_path = self._log.name
        cmd = executable_command(name) + list(args)
        self.proc = subprocess.Popen(
            cmd, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=ros_env(domain_id, env), cwd=cwd, start_new_session=True)

    @property
    def pid(self) -> int:
        """Process id."""
        return self.proc.pid

    def poll(self) -> Optional[int]:
        """Exit code, or None while running."""
        return self.proc.poll()

    def wait(self, timeout: float) -> int:
        """Wait for the process to end; raises subprocess.TimeoutExpired."""
        return self.proc.wait(timeout=timeout)

    def send_signal(self, sig: int) -> None:
        """Send a signal to the process (not its group)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> Optional[int]:
        """Stop the process (sig, then SIGKILL after ``timeout``); return its exit code."""
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                pass
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait(timeout=5.0)
        self._log.close()
        return self.proc.returncode

    def output(self) -> str:
        """Everything the process printed so far."""
        if not self._log.closed:
            self._log.flush()
        with open(self.log_path, 'r', errors='replace') as fh:
            return fh.read()

    def __enter__(self) -> 'NodeProcess':
        """Context-manager entry."""
        return self

    def __exit__(self, *exc) -> None:
        """Stop the process on leaving the context."""
        self.stop()


def run_to_exit(name: str, args: Sequence[str] = (), domain_id: int = 0,
                timeout: float = 30.0) -> subprocess.CompletedProcess:
    """Run an executable to completion (killed after ``timeout``) and capture its output."""
    proc = subprocess.run(
        executable_command(name) + list(args), capture_output=True, text=True,
        timeout=timeout, env=ros_env(domain_id), stdin=subprocess.DEVNULL)
    return proc


def process_alive(pid: int) -> bool:
    """Tell whether ``pid`` runs (a zombie, dead but not reaped, does not count)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def wait_until(predicate: Callable[[], bool], timeout: float, period: float = 0.01) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` seconds passed."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(period)


class Collector:
    """Messages received on one topic, thread-safe, with waiting helpers."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: List[Any] = []
        self._times: List[float] = []

    def __call__(self, msg: Any) -> None:
        """Subscription callback."""
        with self._lock:
            self._items.append(msg)
            self._times.append(time.monotonic())

    @property
    def messages(self) -> List[Any]:
        """Return a copy of everything received so far."""
        with self._lock:
            return list(self._items)

    @property
    def arrival_times(self) -> List[float]:
        """Return time.monotonic() of each message's arrival."""
        with self._lock:
            return list(self._times)

    def __len__(self) -> int:
        """Return the number of messages received."""
        with self._lock:
            return len(self._items)

    def clear(self) -> None:
        """Forget what was received."""
        with self._lock:
            self._items.clear()
            self._times.clear()

    def last(self) -> Any:
        """Return the newest message (None when none)."""
        with self._lock:
            return self._items[-1] if self._items else None

    def wait_for_count(self, n: int, timeout: float) -> bool:
        """Wait until at least ``n`` messages have arrived."""
        return wait_until(lambda: len(self) >= n, timeout)

    def wait_for(self, predicate: Callable[[Any], bool], timeout: float) -> Any:
        """Wait for a message satisfying ``predicate``; return it or None on timeout."""
        found: List[Any] = []

        def check() -> bool:
            for m in self.messages:
                if predicate(m):
                    found.append(m)
                    return True
            return False
        wait_until(check, timeout)
        return found[0] if found else None


class RosTestContext(BackgroundNode):
    """
    A private rclpy context and node spun in a background thread.

    The test talks to the system under test through it: publishers, subscriptions
    (:class:`Collector`), service calls with timeouts.
    """

    def __init__(self, domain_id: int, node_name: str = 'navkf_test_probe') -> None:
        super().__init__(domain_id, node_name)

    def subscribe(self, msg_type: Any, topic: str, qos: Any = 1000) -> Collector:
        """
        Subscribe and collect messages.

        The default depth is deep so that nothing is lost while this process is not
        scheduled for a while on a busy machine (depth 10 lost gyro messages).
        """
        collector = Collector()
        self.node.create_subscription(msg_type, topic, collector, qos)
        return collector

    def publisher(self, msg_type: Any, topic: str, qos: Any = 10) -> Any:
        """Create a publisher on the probe node."""
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for_subscribers(self, pub: Any, count: int = 1, timeout: float = 10.0) -> bool:
        """Wait until ``pub`` is matched with ``count`` subscriptions."""
        return wait_until(lambda: pub.get_subscription_count() >= count, timeout)

    def call(self, srv_type: Any, name: str, request: Any = None,
             timeout: float = 10.0) -> Any:
        """Call a service; return the response or raise TimeoutError."""
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f'service {name} not available')
            future = client.call_async(request if request is not None
                                       else srv_type.Request())
            if not wait_until(future.done, timeout):
                raise TimeoutError(f'service {name} did not answer')
            return future.result()
        finally:
            self.node.destroy_client(client)


def reliable_qos(depth: int = 10) -> QoSProfile:
    """Return a reliable, volatile QoS profile of the given depth."""
    return QoSProfile(depth=depth)


def scratch_dir(prefix: str = 'navkf_test_') -> str:
    """Make a fresh temporary folder (the caller removes it with :func:`remove_dir`)."""
    return tempfile.mkdtemp(prefix=prefix)


def remove_dir(path: str) -> None:
    """Remove a folder made by :func:`scratch_dir`, ignoring errors."""
    shutil.rmtree(path, ignore_errors=True)
