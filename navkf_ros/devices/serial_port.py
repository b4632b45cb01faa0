"""
The one way both drivers open, read, write and reopen a serial port.

:class:`SerialPort` is a small transport over pyserial: opened non-blocking (reads never
wait, ``timeout=0``), exclusive (a second driver on the same device fails to open instead
of interleaving with the first), 8N1 without flow control. Its errors are typed:
:class:`PortUnavailable` when the device cannot be opened (missing, busy: try again
later), :class:`PortFailed` when an open port fails (unplugged, hung up: close it and
reopen). :class:`Backoff` is the schedule of those later attempts.

The drivers poll from executor callbacks, so :meth:`SerialPort.read` returns at once
with what is waiting. It always asks for at least one byte: a port that hung up reports
readable with nothing to read, which pyserial raises as an error, so a lost device is
noticed on the next read rather than only at the next write.
"""

from __future__ import annotations

from typing import Optional

import serial

#: At most this many bytes are read at once (a full pty/USB buffer is ~4 KiB).
MAX_READ_BYTES = 16384


class SerialPortError(Exception):
    """Base class of the errors of a :class:`SerialPort`."""


class PortUnavailable(SerialPortError):
    """The port cannot be opened now (missing, busy, refused): try again later."""


class PortFailed(SerialPortError):
    """An open port failed to read or write (device gone, hung up): close and reopen."""


class SerialPort:
    """
    A serial device opened non-blocking and exclusively, with typed errors.

    Parameters
    ----------
    path
        Device path (``/dev/ttyACM0``, a pty's symlink).
    baud
        Baud rate, 8N1.
    write_timeout_s
        Longest a write may block [s] (0: never; a full buffer writes partially).

    """

    def __init__(self, path: str, baud: int, write_timeout_s: float = 0.0) -> None:
        self.path = path
        self.baud = baud
        self.write_timeout_s = write_timeout_s
        self._serial: Optional[serial.Serial] = None

    @property
    def is_open(self) -> bool:
        """Tell whether the port is open."""
        return self._serial is not None

    def connect(self) -> None:
        """Open the port; raise :class:`PortUnavailable` when it cannot be opened."""
        if self._serial is not None:
            return
        try:
            self._serial = serial.Serial(
                port=self.path, baudrate=self.baud, bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE, stopbits=serial.STOPBITS_ONE, timeout=0,
                write_timeout=self.write_timeout_s, xonxoff=False, rtscts=False,
                dsrdtr=False, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise PortUnavailable(f'cannot open {self.path}: {exc}') from exc

    def discard_input(self) -> None:
        """Drop bytes queued before now (stale: stamping them now would lie)."""
        if self._serial is None:
            return
        try:
            self._serial.reset_input_buffer()
        except (serial.SerialException, OSError):
            pass

    def read(self, max_bytes: int = MAX_READ_BYTES) -> bytes:
        """Return the bytes waiting (maybe none), without blocking; raise :class:`PortFailed`."""
        if self._serial is None:
            raise PortFailed(f'{self.path} is not open')
        try:
            waiting = self._serial.in_waiting
            return self._serial.read(min(max(waiting, 1), max_bytes))
        except (serial.SerialException, OSError) as exc:
            raise PortFailed(str(exc)) from exc

    def write(self, data: bytes) -> int:
        """Write ``data``; return how many bytes went out; raise :class:`PortFailed`."""
        if self._serial is None:
            raise PortFailed(f'{self.path} is not open')
        try:
            written = self._serial.write(data)
        except (serial.SerialException, OSError) as exc:
            raise PortFailed(str(exc)) from exc
        return len(data) if written is None else written

    def flush(self) -> None:
        """Wait until everything written went out; raise :class:`PortFailed`."""
        if self._serial is None:
            return
        try:
            self._serial.flush()
        except (serial.SerialException, OSError) as exc:
            raise PortFailed(str(exc)) from exc

    def fileno(self) -> Optional[int]:
        """Return the file descriptor to wait on with ``select`` (None when closed)."""
        port = self._serial
        if port is None:
            return None
        try:
            return port.fileno()
        except (serial.SerialException, OSError, ValueError):
            return None

    def close(self) -> None:
        """Close the port (never raises; closing a closed port does nothing)."""
        port, self._serial = self._serial, None
        if port is None:
            return
        try:
            port.close()
        except (serial.SerialException, OSError):
            pass


class Backoff:
    """
    Retry delays that double from ``initial_s`` up to ``max_s``; :meth:`reset` on success.

    ``max_s`` bounds how long a recovered device waits to be noticed.
    """

    def __init__(self, initial_s: float = 0.1, max_s: float = 1.0, factor: float = 2.0) -> None:
        if not (0.0 < initial_s <= max_s and factor >= 1.0):
            raise ValueError(
                f'need 0 < initial_s <= max_s and factor >= 1, got {initial_s}, {max_s}, '
                f'{factor}')
        self._initial_s = initial_s
        self._max_s = max_s
        self._factor = factor
        self._next_s = initial_s
        self.failures = 0

    def next_delay(self) -> float:
        """Count a failure and return how long to wait before the next attempt [s]."""
        delay = self._next_s
        self._next_s = min(self._max_s, self._next_s * self._factor)
        self.failures += 1
        return delay

    def reset(self) -> None:
        """Start again from ``initial_s`` (after a success)."""
        self._next_s = self._initial_s
        self.failures = 0
