"""
The bring-up's port check: which processes hold a serial port the nodes will open.

:func:`check_ports` reads the ports from the params file (``NODE.PARAM``, e.g.
``gyro_driver.port``, by the package's one section rule,
:mod:`navkf_ros.core.params_file`) and looks for processes that hold one open (the
links in ``/proc/<pid>/fd``; processes of other users are visible only to root). Each
holder is printed with its PID and command line; no rclpy.
"""

from __future__ import annotations

import os
import sys
from typing import Dict, Iterable, List, Sequence, Tuple

from navkf_ros.core.params_file import load, node_parameters

PREFIX = 'navkf bring-up'


def port_values(params_file: str, keys: Iterable[str],
                namespace: str = '/') -> List[Tuple[str, str]]:
    """Return ``(NODE.PARAM, value)`` for each key the params file sets to a path."""
    sections = load(params_file, missing_ok=False)
    out = []
    for key in keys:
        node, _, param = key.partition('.')
        value = node_parameters(sections, node, namespace).get(param)
        if isinstance(value, str) and value:
            out.append((key, value))
    return out


def _cmdline(pid: int) -> str:
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as f:
            raw = f.read()
    except OSError:
        return '?'
    return ' '.join(part.decode('utf-8', 'replace') for part in raw.split(b'\0') if part)


def _holds_pty_master(fd_dir: str, fds: Sequence[str], tty_index: str, proc_pid: str) -> bool:
    """Tell whether a process holds the master side of pseudo-terminal ``tty_index``."""
    for fd in fds:
        try:
            if os.readlink(f'{fd_dir}/{fd}') not in ('/dev/ptmx', '/dev/pts/ptmx'):
                continue
            with open(f'{proc_pid}/fdinfo/{fd}') as f:
                if f'tty-index:\t{tty_index}\n' in f.read():
                    return True
        except OSError:
            continue
    return False


def port_holders(path: str, proc: str = '/proc') -> List[Tuple[int, str]]:
    """
    Return ``(pid, command line)`` of every process with ``path`` (resolved) open.

    A pseudo-terminal's own device side is not a holder: a process that has the
    terminal's master open as well (an emulator such as ``fake_hardware``, or socat) is
    the device the node talks to, not a competitor for the port.
    """
    target = os.path.realpath(path)
    pty = target[len('/dev/pts/'):] if target.startswith('/dev/pts/') else ''
    holders: Dict[int, str] = {}
    me = os.getpid()
    try:
        pids = [int(p) for p in os.listdir(proc) if p.isdigit()]
    except OSError:
        return []
    for pid in pids:
        if pid == me:
            continue
        fd_dir = f'{proc}/{pid}/fd'
        try:
            fds = os.listdir(fd_dir)
        except OSError:  # gone, or another user's
            continue
        for fd in fds:
            try:
                link = os.readlink(f'{fd_dir}/{fd}')
            except OSError:
                continue
            if link == target:
                if not (pty.isdigit()
                        and _holds_pty_master(fd_dir, fds, pty, f'{proc}/{pid}')):
                    holders[pid] = _cmdline(pid)
                break
    return sorted(holders.items())


def check_ports(params_file: str, keys: Sequence[str], namespace: str = '/') -> int:
    """Print every holder of a port the params file names; return 1 if any, else 0."""
    held = 0
    seen = set()
    for key, path in port_values(params_file, keys, namespace):
        target = os.path.realpath(path)
        if not os.path.exists(path) or target in seen:
            continue
        seen.add(target)
        shown = path if target == path else f'{path} (-> {target})'
        for pid, cmdline in port_holders(path):
            held += 1
            print(f'{PREFIX}: ERROR: port {shown} ({key}) is held by pid {pid}: {cmdline}',
                  file=sys.stderr)
    if held:
        print(f'{PREFIX}: ERROR: stop the process(es) above first (kill <pid>); a node left '
              'behind by an earlier bring-up holds its port exclusively', file=sys.stderr)
        return 1
    return 0
