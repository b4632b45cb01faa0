"""The drivers' one serial transport on a real pseudo-terminal, and the reconnect backoff."""

import os
import tty

from navkf_ros.devices.serial_port import Backoff, PortFailed, PortUnavailable, SerialPort
import pytest

pytestmark = [pytest.mark.process]


@pytest.fixture
def pty_pair():
    """Return (master fd, slave path) of a raw pty; both closed afterwards."""
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    path = os.ttyname(slave)
    os.close(slave)
    yield master, path
    try:
        os.close(master)
    except OSError:
        pass


@pytest.mark.timeout(10)
def test_read_write_and_hang_up(pty_pair):
    """Reads never block; bytes go both ways; a hung-up port fails the next read."""
    master, path = pty_pair
    port = SerialPort(path, 57600)
    port.connect()
    try:
        assert port.is_open and port.fileno() is not None
        assert port.read() == b''
        assert port.write(b'e\r') == 2
        assert os.read(master, 16) == b'e\r'
        os.write(master, b'1 2\r\n')
        data = b''
        for _ in range(100):
            data += port.read()
            if data.endswith(b'\n'):
                break
        assert data == b'1 2\r\n'
        os.close(master)
        with pytest.raises(PortFailed):
            for _ in range(100):
                port.read()
    finally:
        port.close()
    assert not port.is_open and port.fileno() is None
    with pytest.raises(PortFailed):
        port.read()
    port.close()


@pytest.mark.timeout(10)
def test_open_is_exclusive_and_a_missing_port_is_unavailable(pty_pair, tmp_path):
    """A second opener and a missing device both raise PortUnavailable, naming the path."""
    _, path = pty_pair
    first = SerialPort(path, 115200)
    first.connect()
    try:
        with pytest.raises(PortUnavailable, match=path):
            SerialPort(path, 115200).connect()
    finally:
        first.close()
    missing = str(tmp_path / 'nothing')
    with pytest.raises(PortUnavailable, match='cannot open'):
        SerialPort(missing, 9600).connect()


def test_backoff_doubles_to_the_cap_and_resets():
    """Delays double up to the cap; reset starts over."""
    b = Backoff(0.1, 1.0)
    assert [b.next_delay() for _ in range(6)] == pytest.approx([0.1, 0.2, 0.4, 0.8, 1.0, 1.0])
    assert b.failures == 6
    b.reset()
    assert b.next_delay() == 0.1 and b.failures == 1
    with pytest.raises(ValueError):
        Backoff(0.0, 1.0)
