"""
Helpers of the bring-up scripts (``scripts/bringup_lib.sh``); no rclpy.

Two subcommands::

    python3 -m navkf_ros.tools.bringup_helper spawn PARENT_PID -- COMMAND [ARGS...]
    python3 -m navkf_ros.tools.bringup_helper ports PARAMS_FILE NODE.PARAM [NODE.PARAM...]

``spawn`` runs COMMAND (by ``exec``, so it keeps this process's PID) in a process group
and session of its own, and asks the kernel to send it SIGTERM when its parent, the
bring-up script, dies (``prctl(PR_SET_PDEATHSIG)``): a bring-up killed with SIGKILL,
which cannot clean up, leaves no node behind. If the parent is already gone when the
request is made, COMMAND is not started (exit code 1).

``ports`` reads the serial ports the nodes will open (``NODE.PARAM``, e.g.
``gyro_driver.port``; the node's own section of the params file, else ``/**``) and looks
for processes that hold one open (the links in ``/proc/<pid>/fd``; processes of other
users are visible only to root). Each holder is printed with its PID and command line
and the exit code is 1; 0 when no port is held.
"""

from __future__ import annotations

import ctypes
import errno
import os
import signal
import sys
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

PR_SET_PDEATHSIG = 1
PREFIX = 'navkf bring-up'


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def spawn(parent_pid: int, command: Sequence[str]) -> int:
    """Become a session/process-group leader tied to ``parent_pid``, then exec ``command``."""
    if not command:
        print(f'{PREFIX}: ERROR: spawn needs a command', file=sys.stderr)
        return 2
    try:
        os.setsid()
    except OSError as exc:  # already a group leader: it has a group of its own
        if exc.errno != errno.EPERM:
            raise
    if not set_parent_death_signal(signal.SIGTERM):
        print(f'{PREFIX}: warning: prctl(PR_SET_PDEATHSIG) failed: {command[0]} will not '
              'stop by itself if the bring-up is killed', file=sys.stderr)
    if os.getppid() != parent_pid:  # the parent died before the request took effect
        return 1
    try:
        os.execvp(command[0], list(command))
    except OSError as exc:
        print(f'{PREFIX}: ERROR: cannot run {command[0]}: {exc}', file=sys.stderr)
        return 127
    return 0  # not reached


def port_values(params_file: str, keys: Iterable[str]) -> List[Tuple[str, str]]:
    """Return ``(NODE.PARAM, value)`` for each key set in the params file (node, then /**)."""
    import yaml  # here, not at the top: ``spawn`` starts every node and must be quick

    with open(params_file, encoding='utf-8') as f:
        data = yaml.safe_load(f) or {}
    out = []
    for key in keys:
        node, _, param = key.partition('.')
        value = None
        for section in (node, '/' + node, '/**'):
            params = (data.get(section) or {}).get('ros__parameters') or {}
            if param in params:
                value = params[param]
                break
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


def check_ports(params_file: str, keys: Sequence[str]) -> int:
    """Print every holder of a port the params file names; return 1 if any, else 0."""
    held = 0
    seen = set()
    for key, path in port_values(params_file, keys):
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


def main(argv: Optional[List[str]] = None) -> int:
    """Run the ``spawn`` or ``ports`` subcommand (see the module docstring)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) >= 3 and args[0] == 'spawn' and args[2] == '--':
        return spawn(int(args[1]), args[3:])
    if len(args) >= 2 and args[0] == 'ports':
        return check_ports(args[1], args[2:])
    print(__doc__.strip().split('\n\n')[1], file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
