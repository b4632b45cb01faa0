"""
A pseudo-terminal device endpoint: the "device side" of an emulated serial port.

A driver opens the slave end through a stable symlink (``link_path``), exactly as it
would open ``/dev/ttyUSB0``; an emulator reads and writes the master end through this
class. Both ends are raw (no echo, no CR/LF translation), as a real USB-serial line is.

``vanish()`` closes the pty and removes the link (the driver sees its port fail, as when
a cable is pulled); ``reappear()`` creates a new pty behind the same link.

With ``detect_open``, an inotify watch on the slave device counts the driver's opens of
the port (through the link or the device name): :meth:`PtyDevice.take_opened` returns
how many happened since the last call. An emulated Arduino resets on it, as a real one
resets when its port is opened (DTR).
"""

from __future__ import annotations

import ctypes
import errno
import os
import struct
import termios
import tty
from typing import Optional


class PtyDeviceError(OSError):
    """The pty could not be created or the link could not be placed."""


# struct inotify_event without its name: wd, mask, cookie, len
_EVENT = struct.Struct('iIII')
_IN_OPEN = 0x20


def _open_watch(path: str) -> int:
    """Return a non-blocking inotify descriptor reporting every open of ``path``."""
    libc = ctypes.CDLL(None, use_errno=True)
    fd = libc.inotify_init1(os.O_NONBLOCK | os.O_CLOEXEC)
    if fd < 0:
        code = ctypes.get_errno()
        raise PtyDeviceError(code, f'inotify_init1: {os.strerror(code)}')
    if libc.inotify_add_watch(fd, os.fsencode(path), _IN_OPEN) < 0:
        code = ctypes.get_errno()
        os.close(fd)
        raise PtyDeviceError(code, f'inotify watch on {path}: {os.strerror(code)}')
    return fd


class PtyDevice:
    """
    The master side of a raw pseudo-terminal reachable through a symlink.

    Parameters
    ----------
    link_path:
        Where the symlink to the slave end is created. An existing symlink there is
        replaced (a stale link from a crashed run); an existing regular file or
        directory is an error, never overwritten.
    detect_open:
        Count the driver's port opens (packet mode; see :meth:`take_opened`).

    """

    def __init__(self, link_path: str, detect_open: bool = False) -> None:
        if not link_path:
            raise ValueError('link_path must not be empty')
        self.link_path = os.path.abspath(link_path)
        self.detect_open = bool(detect_open)
        self._watch: Optional[int] = None
        self._master: Optional[int] = None
        self._slave: Optional[int] = None
        self.slave_name = ''
        self._open()

    # -- life cycle -----------------------------------------------------------------
    def _open(self) -> None:
        master, slave = os.openpty()
        for fd in (master, slave):
            tty.setraw(fd, termios.TCSANOW)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        # Keeping our own slave descriptor open keeps the line settings and stops the
        # master from seeing a hang-up every time the driver closes and reopens.
        self.slave_name = os.ttyname(slave)
        if self.detect_open:
            self._watch = _open_watch(self.slave_name)
        self._place_link()

    def _place_link(self) -> None:
        link_dir = os.path.dirname(self.link_path)
        if link_dir:
            os.makedirs(link_dir, exist_ok=True)
        if os.path.lexists(self.link_path):
            if not os.path.islink(self.link_path):
                raise PtyDeviceError(
                    errno.EEXIST, f'{self.link_path} exists and is not a symlink; '
                    'refusing to replace it')
            os.unlink(self.link_path)
        tmp = f'{self.link_path}.tmp{os.getpid()}'
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(self.slave_name, tmp)
        os.replace(tmp, self.link_path)

    def _remove_link(self) -> None:
        try:
            if os.path.islink(self.link_path) and \
                    os.readlink(self.link_path) == self.slave_name:
                os.unlink(self.link_path)
        except OSError:
            pass

    def _close_fds(self) -> None:
        for fd in (self._master, self._slave, self._watch):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = self._watch = None

    @property
    def is_open(self) -> bool:
        """Tell whether the pty exists (between creation/reappear() and vanish()/close())."""
        return self._master is not None

    def vanish(self) -> None:
        """Simulate a pulled cable: close the pty and remove the link."""
        self._remove_link()
        self._close_fds()

    def reappear(self) -> None:
        """Simulate the device coming back: a new pty behind the same link."""
        if self.is_open:
            return
        self._open()

    def close(self) -> None:
        """Close the pty and remove the link (only if it still points at our pty)."""
        self.vanish()

    def __enter__(self) -> 'PtyDevice':
        """Use as a context manager that closes on exit."""
        return self

    def __exit__(self, *exc) -> None:
        """Close on leaving the context."""
        self.close()

    # -- data -----------------------------------------------------------------------
    def fileno(self) -> int:
        """Return the master descriptor (for select/poll); raise when vanished."""
        if self._master is None:
            raise PtyDeviceError(errno.EBADF, 'pty is closed')
        return self._master

    def read(self, max_bytes: int = 65536) -> bytes:
        """Read what the driver wrote, without blocking (b'' when nothing or closed)."""
        if self._master is None:
            return b''
        try:
            return os.read(self._master, max_bytes)
        except BlockingIOError:
            return b''
        except OSError as exc:
            if exc.errno == errno.EIO:
                return b''
            raise

    def write(self, data: bytes) -> int:
        """
        Send bytes to the driver without blocking; returns how many were taken.

        When the driver does not read and the line buffer is full, the rest is dropped,
        like bytes a real device sends to a port nobody reads.
        """
        if self._master is None or not data:
            return 0
        try:
            return os.write(self._master, data)
        except BlockingIOError:
            return 0
        except OSError as exc:
            if exc.errno == errno.EIO:
                return 0
            raise

    def take_opened(self) -> int:
        """Return how many times the driver opened the port since the last call."""
        if not self.detect_open:
            raise PtyDeviceError(errno.EINVAL, 'take_opened needs detect_open=True')
        if self._watch is None:
            return 0
        opens = 0
        while True:
            try:
                data = os.read(self._watch, 4096)
            except BlockingIOError:
                return opens
            offset = 0
            while offset + _EVENT.size <= len(data):
                name_len = _EVENT.unpack_from(data, offset)[3]
                offset += _EVENT.size + name_len
                opens += 1

    def discard_pending(self) -> None:
        """Drop bytes waiting in the line for the driver (as a device powering up)."""
        if self._slave is not None:
            termios.tcflush(self._slave, termios.TCIFLUSH)
