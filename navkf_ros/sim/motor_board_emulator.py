"""
A ROSArduinoBridge motor board, emulated on bytes, driving a simulated robot.

Pure code: bytes in, bytes out, time passed in by the caller. The emulator does not
advance its plant (a :class:`navkf_ros.sim.simulator.RobotSimulator`): its owner calls
``plant.advance(dt)`` and :meth:`MotorBoardEmulator.tick` in its own loop, and moves bytes
between the emulator and a serial port (a pseudo-terminal in the tests and in
``fake_hardware``).

What it reproduces of the firmware (``doc/protocols/motor_board.md``):

- The PID frame is ``PID_INTERVAL = 1000 / PID_RATE`` integer milliseconds (33 ms for
  30: 30.30 frames per second), :func:`navkf_ros.core.kinematics.pid_frame_s`.
- ``m L R`` sets the wheel targets, in counts per PID frame, for the firmware's integer
  PID (:class:`navkf_ros.sim.firmware_pid.PidWheelDrive`: gains, ``Ko``, the output
  accumulated and clamped to +-255, and the deadband that follows: from rest, ``m 2 2``
  does not move a wheel with the default gains, ``m 3 3`` does). The PWM drives the
  plant's motor model (``full_pwm_speed_rad_s`` at full PWM, nothing below
  ``static_pwm``). ``m 0 0`` stops at once and resets the PID. With
  ``firmware_pid=False`` the plant's motor model stands in for an ideal PID instead:
  the wheel speed target is exactly ``m``'s counts per frame.
- Before the first ``m`` after a reset the motors are held stopped; no ``m`` for
  ``auto_stop_s`` (2000 ms) stops them.
- ``e`` answers the plant's integer encoder counts, wrapped to signed 32 bit.
- ``r`` resets both counts (an offset on the plant's counts) and the PID (stop).
- ``u Kp:Kd:Ki:Ko`` sets the PID gains until the next reset (:meth:`power_cycle` goes
  back to the power-up gains); ``Ko`` 0, on which the firmware would divide by zero, is
  answered ``Invalid Command``. ``b`` answers the baud rate.
- Anything else, including wrong argument counts, non-integers, an empty line and
  arguments outside the firmware's 16-bit ``int``, gets ``Invalid Command``. The raw-PWM
  command ``o`` of some forks is not supported (``Invalid Command``).
- An Arduino resets when its port is opened: its owner calls :meth:`power_cycle` then
  (``fake_hardware`` does, on :meth:`navkf_ros.sim.pty_device.PtyDevice.take_opened`);
  the bootloader ignores every byte for ``boot_s`` (about 1 s).

Fault injection: :attr:`no_reply` (commands run, nothing is answered: a dead TX line),
:attr:`garbage_reply_rate` and :meth:`inject_garbage` (a reply replaced by non-ASCII
bytes), :attr:`drop_reply_rate` (a reply lost), :meth:`power_cycle` (the board resets:
counts zero, motors stopped, power-up gains, deaf for ``boot_s``). Losing the port
itself is the pseudo-terminal's business (``navkf_ros.sim.pty_device``).
"""

from __future__ import annotations

import collections
import math
import random
import re
from typing import Deque, List, Optional, Tuple

from navkf_ros.core.kinematics import (
    checked_ticks_per_rev, counts_per_pid_frame_to_wheel_speed, pid_frame_s)
from navkf_ros.devices.motor_board import wrap_counter
from navkf_ros.sim.firmware_pid import DEFAULT_GAINS, PidWheelDrive

_INT = r'-?[0-9]+'
_M_RE = re.compile(rf'm ({_INT}) ({_INT})\Z')
_U_RE = re.compile(rf'u ({_INT}):({_INT}):({_INT}):({_INT})\Z')
_ARG_MIN = -32768
_ARG_MAX = 32767
# the firmware's serial input buffer; longer lines are answered Invalid Command
_MAX_LINE = 64


class MotorBoardEmulator:
    """
    The ROSArduinoBridge firmware's serial behaviour, on top of a simulated plant.

    Parameters
    ----------
    plant
        Anything with ``set_wheel_targets(left_rad_s, right_rad_s)`` and an
        ``encoder_counts`` property (unbounded ints): the simulator core.
    ticks_per_rev
        Encoder counts per wheel revolution of the plant (must match the plant).
    pid_rate_hz
        The firmware's PID_RATE; ``m`` arguments are counts per frame of
        ``1000 // PID_RATE`` ms.
    auto_stop_s
        Motors stop when no ``m`` arrived for this long.
    reply_latency_s
        Delay between a command line's arrival and its reply.
    baud
        What ``b`` answers.
    seed
        Seed of the fault-injection random generator.
    boot_s
        How long the board is deaf after :meth:`power_cycle` (the bootloader).
    firmware_pid
        Drive the plant through the firmware's integer PID (True) or hold the wheel speed
        targets exactly (False: an ideal PID, for tests of the protocol alone).
    pid_gains
        Kp, Kd, Ki, Ko at power-up (the firmware's compiled-in defaults).
    full_pwm_speed_rad_s
        Wheel speed at PWM 255 (no-load speed of the motor model) [rad/s].
    static_pwm
        PWM magnitudes below this do not turn a wheel (static friction).

    """

    def __init__(self, plant, ticks_per_rev: float, pid_rate_hz: float = 30.0,
                 auto_stop_s: float = 2.0, reply_latency_s: float = 0.0, baud: int = 57600,
                 seed: int | None = 0, boot_s: float = 1.0, firmware_pid: bool = True,
                 pid_gains=DEFAULT_GAINS, full_pwm_speed_rad_s: float = 20.0,
                 static_pwm: int = 0) -> None:
        checked_ticks_per_rev(ticks_per_rev)
        for name, value in (('pid_rate_hz', pid_rate_hz), ('auto_stop_s', auto_stop_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be positive and finite, got {value!r}')
        for name, value in (('reply_latency_s', reply_latency_s), ('boot_s', boot_s)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be >= 0 and finite, got {value!r}')
        if not (isinstance(baud, int) and baud > 0):
            raise ValueError(f'baud must be a positive integer, got {baud!r}')
        self.plant = plant
        self.ticks_per_rev = ticks_per_rev
        self.pid_rate_hz = float(pid_rate_hz)
        #: the firmware's PID frame [s]: 1000 // PID_RATE integer milliseconds
        self.frame_s = pid_frame_s(self.pid_rate_hz)
        #: the firmware's PID on the plant, or None (an ideal PID)
        self.drive: Optional[PidWheelDrive] = None
        if firmware_pid:
            self.drive = PidWheelDrive(plant, full_pwm_speed_rad_s=full_pwm_speed_rad_s,
                                       gains=tuple(pid_gains), static_pwm=static_pwm)
        self.power_up_gains: Tuple[int, int, int, int] = tuple(pid_gains)  # type: ignore
        self.auto_stop_s = float(auto_stop_s)
        self.reply_latency_s = float(reply_latency_s)
        self.baud = baud
        self.boot_s = float(boot_s)
        self._rng = random.Random(seed)

        #: fault injection: execute commands but never answer
        self.no_reply = False
        #: fault injection: probability that a reply is replaced by garbage bytes
        self.garbage_reply_rate = 0.0
        #: fault injection: probability that a reply is lost
        self.drop_reply_rate = 0.0
        self._garbage_next = 0

        #: every complete command line received, as (t_s, line text), newest last
        self.history: Deque[Tuple[float, str]] = collections.deque(maxlen=100000)
        #: counters, for tests and diagnostics
        self.commands_received = 0
        self.invalid_commands = 0
        self.replies_sent = 0
        self.garbage_replies_sent = 0
        self.replies_dropped = 0
        self.power_cycles = 0
        self.auto_stops = 0
        self.pid_frames = 0
        #: the PID gains in force (the power-up gains until a ``u``)
        self.pid_gains: Tuple[int, int, int, int] = self.power_up_gains

        self._rx = bytearray()
        self._rx_overflow = False
        self._replies: Deque[Tuple[float, bytes]] = collections.deque()
        self._offset = (0, 0)
        self._target_counts = (0, 0)
        self._applied_counts = (0, 0)
        self._moving = False
        self._last_m_s: Optional[float] = None
        self._next_frame_s: Optional[float] = None
        self._deaf_until_s = -math.inf
        self._booting = False

    # -- host side -----------------------------------------------------------------

    def feed(self, data: bytes, t_s: float) -> None:
        r"""Take bytes from the host, in any chunking; run each complete ``\r`` line."""
        if t_s < self._deaf_until_s:
            return
        for byte in data:
            if byte == 0x0D:
                overflow = self._rx_overflow
                line = bytes(self._rx)
                self._rx.clear()
                self._rx_overflow = False
                self._execute(line, overflow, t_s)
            elif len(self._rx) < _MAX_LINE:
                self._rx.append(byte)
            else:
                self._rx_overflow = True

    def tick(self, t_s: float) -> bytes:
        """Run the PID frames and the auto-stop due up to ``t_s``; return replies now due."""
        if self._booting and t_s >= self._deaf_until_s:
            # the wheels may have coasted while the board booted: setup() zeroes from here
            self._booting = False
            self._offset = self.plant.encoder_counts
            self._stop_motors()
        self._run_frames(t_s)
        if self._moving and self._last_m_s is not None \
                and t_s - self._last_m_s > self.auto_stop_s:
            self._stop_motors()
            self.auto_stops += 1
        out = bytearray()
        while self._replies and self._replies[0][0] <= t_s:
            out.extend(self._replies.popleft()[1])
        return bytes(out)

    # -- board state ---------------------------------------------------------------

    @property
    def encoder_counts(self) -> Tuple[int, int]:
        """Return what ``e`` would answer now: counts since the last reset, 32-bit."""
        left, right = self.plant.encoder_counts
        return (wrap_counter(left - self._offset[0]), wrap_counter(right - self._offset[1]))

    @property
    def target_counts_per_frame(self) -> Tuple[int, int]:
        """Return the last ``m`` arguments in force (0, 0 after a stop or auto-stop)."""
        return self._target_counts

    @property
    def motor_commands(self) -> List[Tuple[float, int, int]]:
        """Every valid ``m`` received, as (t_s, left, right)."""
        out = []
        for t_s, line in self.history:
            match = _M_RE.match(line)
            if match:
                out.append((t_s, int(match.group(1)), int(match.group(2))))
        return out

    def set_counts(self, left: int, right: int) -> None:
        """Preset the board's counters (e.g. near the 32-bit wrap, for tests)."""
        plant_left, plant_right = self.plant.encoder_counts
        self._offset = (plant_left - left, plant_right - right)

    def inject_garbage(self, count: int = 1) -> None:
        """Replace the next ``count`` replies with garbage bytes."""
        self._garbage_next += int(count)

    @property
    def pwm(self) -> Tuple[int, int]:
        """Return the PWM the firmware's PID applies now ((0, 0) with an ideal PID)."""
        return self.drive.pwm if self.drive is not None else (0, 0)

    def power_cycle(self, t_s: float) -> None:
        """Reset the board: counts zero, motors stopped, power-up gains, deaf for ``boot_s``."""
        self.power_cycles += 1
        self._rx.clear()
        self._rx_overflow = False
        self._replies.clear()
        self._set_gains(self.power_up_gains)
        self._stop_motors()
        self._last_m_s = None
        left, right = self.plant.encoder_counts
        self._offset = (left, right)
        self._deaf_until_s = t_s + self.boot_s
        # setup() runs when the bootloader is done: counters and PID start from there
        self._booting = True

    # -- internals -----------------------------------------------------------------

    def _speed_rad_s(self, counts_per_frame: int) -> float:
        return counts_per_pid_frame_to_wheel_speed(
            counts_per_frame, self.ticks_per_rev, self.pid_rate_hz)

    def _set_gains(self, gains: Tuple[int, int, int, int]) -> None:
        self.pid_gains = gains
        if self.drive is not None:
            self.drive.set_gains(gains)

    def _stop_motors(self) -> None:
        self._target_counts = (0, 0)
        self._applied_counts = (0, 0)
        self._moving = False
        if self.drive is not None:
            self.drive.stop()
        else:
            self.plant.set_wheel_targets(0.0, 0.0)

    def _run_frames(self, t_s: float) -> None:
        period = self.frame_s
        if self._next_frame_s is None:
            self._next_frame_s = t_s
        if t_s - self._next_frame_s > 1.0:
            # the owner stalled: do not replay a second of frames one by one
            self._next_frame_s = t_s
        while self._next_frame_s <= t_s:
            self.pid_frames += 1
            if self.drive is not None:
                self.drive.frame()
            elif self._moving and self._applied_counts != self._target_counts:
                self._applied_counts = self._target_counts
                self.plant.set_wheel_targets(self._speed_rad_s(self._target_counts[0]),
                                             self._speed_rad_s(self._target_counts[1]))
            self._next_frame_s += period

    def _reply(self, text: bytes, t_s: float) -> None:
        if self.no_reply:
            return
        if self.drop_reply_rate > 0.0 and self._rng.random() < self.drop_reply_rate:
            self.replies_dropped += 1
            return
        payload = text + b'\r\n'
        garbage = self._garbage_next > 0 or (
            self.garbage_reply_rate > 0.0 and self._rng.random() < self.garbage_reply_rate)
        if garbage:
            if self._garbage_next > 0:
                self._garbage_next -= 1
            # bytes no ASCII parser accepts, line-terminated so the host resyncs
            payload = bytes(self._rng.randrange(0x80, 0x100)
                            for _ in range(self._rng.randrange(2, 12))) + b'\r\n'
            self.garbage_replies_sent += 1
        due = t_s + self.reply_latency_s
        if self._replies and self._replies[-1][0] > due:
            due = self._replies[-1][0]
        self._replies.append((due, payload))
        self.replies_sent += 1

    def _execute(self, raw: bytes, overflow: bool, t_s: float) -> None:
        self.commands_received += 1
        # a host that ends lines with \r\n leaves a \n in front of the next command;
        # the firmware overwrites it with the command letter, so it is harmless
        raw = raw.lstrip(b'\n')
        try:
            line = raw.decode('ascii')
        except UnicodeDecodeError:
            line = None
        if line is not None:
            self.history.append((t_s, line))
        reply = None if overflow or line is None else self._run(line, t_s)
        if reply is None:
            self.invalid_commands += 1
            reply = b'Invalid Command'
        self._reply(reply, t_s)

    def _run(self, line: str, t_s: float) -> Optional[bytes]:
        if line == 'e':
            return ('%d %d' % self.encoder_counts).encode('ascii')
        if line == 'b':
            return str(self.baud).encode('ascii')
        if line == 'r':
            left, right = self.plant.encoder_counts
            self._offset = (left, right)
            self._stop_motors()
            return b'OK'
        match = _M_RE.match(line)
        if match:
            left, right = int(match.group(1)), int(match.group(2))
            if not (_ARG_MIN <= left <= _ARG_MAX and _ARG_MIN <= right <= _ARG_MAX):
                return None
            self._last_m_s = t_s
            if left == 0 and right == 0:
                self._stop_motors()
            else:
                self._moving = True
                self._target_counts = (left, right)
                if self.drive is not None:
                    self.drive.set_targets(left, right)
            return b'OK'
        match = _U_RE.match(line)
        if match:
            gains = tuple(int(g) for g in match.groups())
            if not all(_ARG_MIN <= g <= _ARG_MAX for g in gains) or gains[3] == 0:
                return None
            self._set_gains(gains)  # type: ignore[arg-type]
            return b'OK'
        return None
