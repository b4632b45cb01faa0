"""
Start the system's executables as processes from Python (benchmarks, demo, system tests).

The shell bring-up scripts in ``scripts/`` are what a user runs; this is the same job
for programs that need the process handles (to kill one node mid-run, read its memory,
or restart the system between runs). Each node gets the params file, its output goes
to ``<log_dir>/<node>.log``, and :meth:`SystemLauncher.stop_all` ends every process it
started (SIGINT, then SIGKILL) whatever happened.
"""

from __future__ import annotations

import copy
import os
import signal
import subprocess
import time
from typing import Any, Callable, Dict, IO, Mapping, Optional, Sequence

from navkf_ros.installation import executable_command, READY_TOPIC, SYSTEM_NODES
import yaml


class LaunchError(RuntimeError):
    """A node could not be started or did not come up."""


def merged_params(base_file: str, overrides: Mapping[str, Mapping[str, Any]]) -> Dict:
    """
    Load a params file and apply overrides.

    ``overrides`` maps a section (a node name, or ``'/**'``) to parameter values.
    """
    with open(base_file) as fh:
        data = yaml.safe_load(fh) or {}
    data = copy.deepcopy(data)
    for section, values in overrides.items():
        node = data.setdefault(section, {})
        params = node.setdefault('ros__parameters', {})
        params.update(values)
    return data


def write_params(base_file: str, out_file: str,
                 overrides: Mapping[str, Mapping[str, Any]]) -> str:
    """Write ``base_file`` with ``overrides`` applied to ``out_file``; return its path."""
    with open(out_file, 'w') as fh:
        yaml.safe_dump(merged_params(base_file, overrides), fh, sort_keys=False)
    return out_file


class SystemLauncher:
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

    """

    def __init__(self, params_file: str, log_dir: str,
                 env: Optional[Mapping[str, str]] = None) -> None:
        self.params_file = params_file
        self.log_dir = log_dir
        os.makedirs(log_dir, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault('PYTHONUNBUFFERED', '1')
        self.env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
        self.procs: Dict[str, subprocess.Popen] = {}
        self._logs: Dict[str, IO] = {}

    def log_path(self, name: str) -> str:
        """Return the log file of a node."""
        return os.path.join(self.log_dir, f'{name}.log')

    def start(self, name: str, extra_args: Sequence[str] = ()) -> subprocess.Popen:
        """Start one node (``extra_args`` go after the params file in --ros-args)."""
        if name in self.procs and self.procs[name].poll() is None:
            raise LaunchError(f'{name} is already running')
        log = open(self.log_path(name), 'ab')
        self._logs[name] = log
        cmd = executable_command(name) + ['--ros-args', '--params-file', self.params_file]
        cmd += list(extra_args)
        self.procs[name] = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=self.env, start_new_session=True)
        return self.procs[name]

    def wait_up(self, name: str, has_publisher: Callable[[str], bool],
                timeout_s: float = 30.0) -> None:
        """Wait until the node's ready topic has a publisher; raise if it dies or hangs."""
        proc = self.procs[name]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                raise LaunchError(f'{name} died at start (exit code {proc.returncode}):\n'
                                  + self.tail(name))
            if has_publisher(READY_TOPIC[name]):
                return
            time.sleep(0.05)
        raise LaunchError(f'{name} did not come up in {timeout_s:.0f} s:\n' + self.tail(name))

    def start_all(self, has_publisher: Callable[[str], bool],
                  nodes: Sequence[str] = SYSTEM_NODES, timeout_s: float = 30.0,
                  extra_args: Optional[Mapping[str, Sequence[str]]] = None) -> None:
        """Start the nodes in order, each after the previous one is up (see :meth:`start`)."""
        for name in nodes:
            self.start(name, (extra_args or {}).get(name, ()))
            self.wait_up(name, has_publisher, timeout_s)

    def pid(self, name: str) -> int:
        """Return the process id of a node."""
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
        """Send a signal to one node."""
        proc = self.procs.get(name)
        if proc is not None and proc.poll() is None:
            proc.send_signal(sig)

    def stop(self, name: str, timeout_s: float = 10.0) -> Optional[int]:
        """Stop one node (SIGINT, then SIGKILL of its process group); return its code."""
        proc = self.procs.get(name)
        if proc is None:
            return None
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                pass
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=5.0)
        log = self._logs.pop(name, None)
        if log is not None:
            log.close()
        return proc.returncode

    def stop_all(self) -> Dict[str, Optional[int]]:
        """Stop every node, the last started first; return the exit codes."""
        codes = {}
        for name in reversed(list(self.procs)):
            codes[name] = self.stop(name)
        return codes

    def __enter__(self) -> 'SystemLauncher':
        """Use as a context manager that stops everything on exit."""
        return self

    def __exit__(self, *exc) -> None:
        """Stop every node."""
        self.stop_all()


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
