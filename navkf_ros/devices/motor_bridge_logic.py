"""
What the motor bridge decides, without ROS or a serial port.

:class:`MotorBridgeLogic` holds the board link
(:class:`~navkf_ros.devices.motor_link.MotorBoardLink`), the encoder tracker
(:class:`~navkf_ros.devices.wheel_encoders.WheelEncoderTracker`) and the command limiter
(:class:`~navkf_ros.devices.wheel_speed_limiter.WheelSpeedLimiter`), and makes the
``motor_bridge`` node's decisions: which commands to take and when to stop (command
timeout, bad input, a refused command, faults), what to do with each link event and
encoder reading (publish, drop, read again), when the board is silent or lost and the
port must be dropped and reopened (with a :class:`~navkf_ros.devices.serial_port.Backoff`),
and what the diagnostics say. It returns plain results (:class:`BridgeStep`,
:class:`LogLine`, :class:`PortDrop`) that the node turns into messages, log lines and
port operations; it is driven by the caller's clock, so it is tested against the board
emulator on a simulated clock.

A damaged reply is not a silent board: it is counted and the request retried. A board
silent for up to ``silence_tolerance`` is a glitch: commands keep going out and nothing
else happens. A board silent for longer is stopped and pinged on the open port; when it
answers again it is used again at once (its counts went on); only after another
``silent_timeout`` without an answer is it lost: the port is dropped and reopened with
backoff (which resets an Arduino and takes ``startup_delay``). After a reconnect the wheel
angles keep the motion of the break when the board's counts went on, and carry on from
the last values (the break's motion lost, and logged) when the board reset them.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

from navkf_ros.core.kinematics import inverse_kinematics
from navkf_ros.devices.motor_board import InvalidCommandReply, MotorBoardProtocol
from navkf_ros.devices.motor_link import (
    LinkEvent, LinkEventKind, LinkRequest, LostReason, MotorBoardLink)
from navkf_ros.devices.serial_port import Backoff
from navkf_ros.devices.wheel_encoders import (
    DiscontinuityKind, ImplausibleEncoderReading, WheelEncoderTracker, WheelState)
from navkf_ros.devices.wheel_speed_limiter import WheelSpeedLimiter

#: requests in a row without one good reply (only damaged ones) after which it is lost
MAX_BAD_REPLIES = 20
#: reconnect backoff: first wait and longest wait [s] (doubling in between)
BACKOFF_FIRST_S = 0.5
BACKOFF_MAX_S = 5.0
#: extra time after startup_delay for the board to answer the first ping [s]
HANDSHAKE_GRACE_S = 2.0


class LogLevel(enum.Enum):
    """Severity of a :class:`LogLine`."""

    INFO = 'info'
    WARNING = 'warning'
    ERROR = 'error'


@dataclasses.dataclass(frozen=True)
class LogLine:
    """
    A line for the node's logger.

    With ``throttle_s``, at most one line of the same ``throttle_key`` goes out per
    ``throttle_s`` seconds (the first one, then the first after the pause).
    """

    level: LogLevel
    text: str
    throttle_s: Optional[float] = None
    throttle_key: str = ''


class Health(enum.IntEnum):
    """The diagnostics level (the values of diagnostic_msgs/DiagnosticStatus)."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclasses.dataclass(frozen=True)
class PortDrop:
    """The port must be closed (after writing a stop when ``send_stop``) and reopened."""

    problem: str
    send_stop: bool


@dataclasses.dataclass
class BridgeStep:
    """
    What one :meth:`MotorBridgeLogic.step` asks of the node.

    Write ``write`` to the port; publish ``joint_states``; log ``logs``; then, when
    ``drop`` is set, close the port and call :meth:`MotorBridgeLogic.schedule_reopen`.
    ``events`` are the link's events, for observers.
    """

    write: bytes = b''
    joint_states: List[WheelState] = dataclasses.field(default_factory=list)
    logs: List[LogLine] = dataclasses.field(default_factory=list)
    drop: Optional[PortDrop] = None
    events: List[LinkEvent] = dataclasses.field(default_factory=list)


@dataclasses.dataclass(frozen=True)
class BridgeSettings:
    """The motor bridge's parameters the logic reads; field names are the parameter names."""

    port: str
    baud: int
    wheel_radius: float
    wheel_separation: float
    wheel_speed_limit: float
    max_wheel_speed: float
    max_wheel_accel: float
    command_timeout: float
    poll_rate: float
    startup_delay: float
    reply_timeout: float
    silence_tolerance: float
    silent_timeout: float

    @classmethod
    def from_params(cls, params: Dict[str, Any]) -> 'BridgeSettings':
        """Take the fields from a parameter dict (extra parameters are ignored)."""
        return cls(**{f.name: params[f.name] for f in dataclasses.fields(cls)})


def silent_requests(silence_tolerance_s: float, reply_timeout_s: float) -> int:
    """Return how many requests in a row without a byte of reply span the tolerance."""
    return max(1, math.ceil(silence_tolerance_s / reply_timeout_s - 1e-9))


def _info(text: str) -> LogLine:
    return LogLine(LogLevel.INFO, text)


def _warning(text: str, throttle_s: Optional[float] = None, throttle_key: str = '') -> LogLine:
    return LogLine(LogLevel.WARNING, text, throttle_s, throttle_key)


class MotorBridgeLogic:
    """
    The motor bridge's decisions on commands, link events, readings and port failures.

    Parameters
    ----------
    protocol
        The board's codec (also converts counts and quantises commands).
    settings
        The node's validated parameters (:class:`BridgeSettings`).
    link
        The board link; by default one built from ``settings``.

    """

    def __init__(self, protocol: MotorBoardProtocol, settings: BridgeSettings,
                 link: Optional[MotorBoardLink] = None) -> None:
        s = settings
        self.protocol = protocol
        self.settings = s
        if link is None:
            link = MotorBoardLink(protocol, s.reply_timeout, s.startup_delay,
                                  max_silent=silent_requests(s.silence_tolerance,
                                                             s.reply_timeout),
                                  max_bad_replies=MAX_BAD_REPLIES,
                                  silent_timeout_s=s.silent_timeout)
        self.link = link
        self.tracker = WheelEncoderTracker(protocol, s.wheel_speed_limit)
        self.limiter = WheelSpeedLimiter(s.max_wheel_speed, s.max_wheel_accel)
        self.backoff = Backoff(BACKOFF_FIRST_S, BACKOFF_MAX_S)
        self.next_open_s = 0.0
        self.port_open = False
        #: stops because the board refused our speeds (not counted in the diagnostics)
        self.refused_speed_stops = 0
        self._opened_s = 0.0
        self._problem = 'port not opened yet'
        self._ever_ready = False
        self._silent_since: Optional[float] = None
        self._target = (0.0, 0.0)
        self._last_command_s: Optional[float] = None
        self._timed_out = True
        self._last_control_s: Optional[float] = None
        self._commanded = (0.0, 0.0)
        self._measured = (math.nan, math.nan)
        self.counters = {'reconnects': 0, 'silences_ridden_out': 0, 'port_failures': 0,
                         'silent_board': 0,
                         'garbled_board': 0, 'rejected_commands': 0, 'command_timeouts': 0,
                         'poll_overruns': 0, 'joint_states_published': 0}
        self._diag_last = (0, 0, 0)

    # -- commands ------------------------------------------------------------------

    def _reject(self, why: str) -> LogLine:
        self.counters['rejected_commands'] += 1
        self.stop_now()
        return _warning(f'rejected wheel command ({why}); stopping', 2.0, 'rejected')

    def _accept(self, left_rad_s: float, right_rad_s: float, t_s: float) -> None:
        self._target = (left_rad_s, right_rad_s)
        self._last_command_s = t_s
        self._timed_out = False

    def wheel_command(self, values: Sequence[float], t_s: float) -> Optional[LogLine]:
        """Take [left, right] wheel speeds [rad/s] received at ``t_s``; stop on bad input."""
        data = list(values)
        if len(data) != 2:
            return self._reject(f'expected [left, right], got {len(data)} values')
        if not all(math.isfinite(v) for v in data):
            return self._reject(f'non-finite value in {data}')
        self._accept(data[0], data[1], t_s)
        return None

    def twist_command(self, v_m_s: float, w_rad_s: float, t_s: float) -> Optional[LogLine]:
        """Take a body twist received at ``t_s`` as wheel speeds; stop on bad input."""
        if not (math.isfinite(v_m_s) and math.isfinite(w_rad_s)):
            return self._reject(f'non-finite cmd_vel linear.x={v_m_s} angular.z={w_rad_s}')
        self._accept(*inverse_kinematics(
            v_m_s, w_rad_s, self.settings.wheel_radius, self.settings.wheel_separation), t_s)
        return None

    def stop_now(self) -> None:
        """Zero the target and the ramp, and put ``m 0 0`` at the head of the queue."""
        self._target = (0.0, 0.0)
        self.limiter.reset()
        self._commanded = (0.0, 0.0)
        if self.link.ready:
            self.link.command_stop()

    def control_step(self, t_s: float) -> Optional[LogLine]:
        """Queue this control step's motor command and encoder read (at ``poll_rate``)."""
        period = 1.0 / self.settings.poll_rate
        dt = period if self._last_control_s is None else t_s - self._last_control_s
        dt = min(max(dt, 0.0), 2.0 * period)
        self._last_control_s = t_s
        if not self.link.ready:
            self.limiter.reset()
            self._commanded = (0.0, 0.0)
            return None
        line = None
        stale = self._last_command_s is None or \
            t_s - self._last_command_s > self.settings.command_timeout
        if stale:
            if not self._timed_out:
                self._timed_out = True
                self.counters['command_timeouts'] += 1
                line = _info(f'no wheel command for {self.settings.command_timeout} s: '
                             'stopping')
            self._target = (0.0, 0.0)
            self.limiter.reset()
            self._commanded = (0.0, 0.0)
            # m 0 0 at every step keeps the board stopped and its auto-stop quiet
            self.link.command_stop()
        else:
            left, right = self.limiter.step(self._target[0], self._target[1], dt)
            self._commanded = self.protocol.quantize_wheel_speeds(left, right)
            self.link.command_speeds(left, right)
        if not self.link.request_encoders():
            self.counters['poll_overruns'] += 1
        return line

    # -- the port ------------------------------------------------------------------

    def on_port_opened(self, t_s: float) -> LogLine:
        """Start the handshake on the port opened at ``t_s``."""
        self.port_open = True
        self._opened_s = t_s
        self.link.on_port_opened(t_s)
        return _info(f'opened {self.settings.port}; waiting {self.settings.startup_delay} s '
                     'for the board')

    def on_port_closed(self) -> None:
        """Forget the board after the node closed the port."""
        self.port_open = False
        self._silent_since = None
        self.link.on_port_closed()
        self.limiter.reset()
        self._commanded = (0.0, 0.0)
        self._measured = (math.nan, math.nan)

    def port_failed(self, problem: str) -> PortDrop:
        """Count a failed read or write; the port is to be dropped (no stop can go out)."""
        self.counters['port_failures'] += 1
        return PortDrop(problem, send_stop=False)

    def schedule_reopen(self, t_s: float, problem: str) -> LogLine:
        """Set :attr:`next_open_s` after the port could not be opened or was dropped."""
        delay_s = self.backoff.next_delay()
        text = f'{problem}; retrying in {delay_s:.1f} s'
        line = (LogLine(LogLevel.ERROR, text) if problem != self._problem
                else _warning(text, 10.0, 'reopen'))
        self._problem = problem
        self.next_open_s = t_s + delay_s
        return line

    def check_handshake(self, t_s: float) -> Optional[PortDrop]:
        """Drop the port when the board did not answer the handshake in time."""
        # a board lost once ready is the link's LOST event; here only the handshake
        link = self.link
        if self.port_open and not link.ready and not link.lost and not link.silent \
                and t_s - self._opened_s > self.settings.startup_delay + HANDSHAKE_GRACE_S:
            self.counters['silent_board'] += 1
            return PortDrop(f'no answer to the handshake on {self.settings.port}', True)
        return None

    # -- link events ---------------------------------------------------------------

    def step(self, t_s: float, received: bytes) -> BridgeStep:
        """Step the link with the bytes read at ``t_s``; decide on its events."""
        out, events = self.link.step(t_s, received)
        result = BridgeStep(events=events)
        for event in events:
            self._on_event(event, result)
            if result.drop is not None:
                return result
        result.write = out
        return result

    def _on_event(self, event: LinkEvent, result: BridgeStep) -> None:
        kind = event.kind
        if kind == LinkEventKind.READY:
            self._on_ready(event, result.logs)
        elif kind == LinkEventKind.ENCODERS:
            self._on_encoders(event, result)
        elif kind == LinkEventKind.SILENT:
            self._on_silent(event.t_s, result.logs)
        elif kind == LinkEventKind.LOST:
            result.drop = self._on_lost(event.value)
        elif kind == LinkEventKind.TIMEOUT:
            result.logs.append(_warning(f'no reply to {event.request} within '
                                        f'{self.settings.reply_timeout} s', 2.0, 'timeout'))
        elif kind == LinkEventKind.ERROR:
            result.logs.append(self._on_error(event))

    def _on_ready(self, event: LinkEvent, logs: List[LogLine]) -> None:
        if event.value != self.settings.baud:
            logs.append(_warning(f'board reports {event.value} baud, parameter baud is '
                                 f'{self.settings.baud}'))
        if self._silent_since is not None:
            self.counters['silences_ridden_out'] += 1
            logs.append(_info(
                f'motor board answers again after {event.t_s - self._silent_since:.2f} s '
                'of silence (port kept open)'))
        else:
            if self._ever_ready:
                self.counters['reconnects'] += 1
            logs.append(_info(f'motor board ready on {self.settings.port}'))
        self._silent_since = None
        self._ever_ready = True
        self.backoff.reset()
        self._problem = ''
        # the next reading decides whether the board's counts went on
        self.tracker.reconnected(event.t_s)
        # whatever the board did before, it starts from a stop
        self.stop_now()

    def _on_silent(self, t_s: float, logs: List[LogLine]) -> None:
        # the link sends m 0 0 and pings; nothing is commanded until it answers
        self._silent_since = t_s
        self._problem = (f'board not answering ({self.link.max_silent} requests in a row '
                         'without a byte of reply): motors stopped, pinging it on the open '
                         'port')
        logs.append(LogLine(LogLevel.ERROR, self._problem))
        self.limiter.reset()
        self._commanded = (0.0, 0.0)
        self._measured = (math.nan, math.nan)

    def _on_lost(self, why: LostReason) -> PortDrop:
        s = self.settings
        if why == LostReason.SILENT:
            self.counters['silent_board'] += 1
            problem = ('board stopped answering (no byte of reply for '
                       f'{s.silence_tolerance + s.silent_timeout:g} s, on the open port)')
        elif self._silent_since is not None:
            self.counters['garbled_board'] += 1
            problem = ('board stopped answering: no intelligible reply to a ping for '
                       f'{s.silent_timeout:g} s (baud rate? line noise?)')
        else:
            self.counters['garbled_board'] += 1
            problem = (f'board answers, but not one of {self.link.max_bad_replies} replies '
                       'in a row parsed (baud rate? line noise?)')
        # try to stop the motors; the firmware's auto-stop is the backstop
        return PortDrop(problem, send_stop=True)

    def _on_encoders(self, event: LinkEvent, result: BridgeStep) -> None:
        left_raw, right_raw = event.value
        sent_s = event.t_s - event.rtt_s if event.rtt_s is not None else None
        try:
            state = self.tracker.update(event.t_s, left_raw, right_raw, sent_s=sent_s)
        except ImplausibleEncoderReading as exc:
            result.logs.append(_warning(f'dropped a damaged encoder reply: {exc}', 2.0,
                                        'implausible'))
            # read again now rather than leave a gap until the next control step
            self.link.request_encoders()
            return
        line = self._discontinuity_line()
        if line is not None:
            result.logs.append(line)
        if state is not None:
            self._measured = (state.left_rad_s, state.right_rad_s)
            result.joint_states.append(state)
            self.counters['joint_states_published'] += 1

    def _discontinuity_line(self) -> Optional[LogLine]:
        note = self.tracker.take_discontinuity()
        if note is None:
            return None
        to_rad = self.protocol.counts_to_angle_rad
        if note.kind == DiscontinuityKind.CONTINUED:
            return _info(
                f'encoder counts went on across the {note.gap_s:.2f} s break: keeping '
                f'{note.counts[0]} {note.counts[1]} counts ({to_rad(note.counts[0]):.3f} '
                f'{to_rad(note.counts[1]):.3f} rad) turned meanwhile')
        if note.kind == DiscontinuityKind.RESET:
            return _warning(
                f'the board reset its encoder counts (now {note.counts[0]} '
                f'{note.counts[1]}): wheel motion during the {note.gap_s:.2f} s break is '
                'lost; angles carry on from the last published ones')
        return _warning(
            f'encoder counts jumped by {note.counts[0]} {note.counts[1]} and stayed '
            f'there (board restarted?): motion over the last {note.gap_s:.2f} s is '
            'lost; angles carry on from the last published ones')

    def _on_error(self, event: LinkEvent) -> LogLine:
        error = event.error
        retry = ', retrying' if event.retrying else ''
        if event.request == LinkRequest.MOTOR and isinstance(error, InvalidCommandReply) \
                and not event.retrying:
            # the board did not take our speeds, twice: do not let it run on old ones
            self.refused_speed_stops += 1
            self.stop_now()
        return _warning(f'bad reply to {event.request}: {error}{retry}', 2.0, 'bad_reply')

    # -- diagnostics ---------------------------------------------------------------

    def diagnose(self, t_s: float) -> Tuple[Health, str, Dict[str, Any]]:
        """Return the diagnostics at ``t_s``: level, message and values."""
        stats = self.link.stats
        tracker = self.tracker.stats
        failures = (stats.timeouts, stats.errors, tracker.rejected)
        new_failures = failures != self._diag_last
        self._diag_last = failures
        if not self.port_open:
            level, message = Health.ERROR, f'disconnected: {self._problem}'
        elif self.link.silent:
            level, message = Health.ERROR, self._problem
        elif not self.link.ready:
            level, message = Health.ERROR, 'port open, waiting for the board to answer'
        elif new_failures:
            level, message = Health.WARN, 'board answering, with timeouts or bad replies'
        else:
            level, message = Health.OK, 'board answering'
        age = math.inf if self._last_command_s is None else t_s - self._last_command_s
        values = {
            'port': self.settings.port,
            'state': ('ready' if self.link.ready else 'silent' if self.link.silent else
                      'connecting' if self.port_open else 'disconnected'),
            'round_trip_last_ms': stats.last_rtt_s * 1e3,
            'round_trip_mean_ms': stats.mean_rtt_s * 1e3,
            'round_trip_max_ms': stats.max_rtt_s * 1e3,
            'requests': stats.requests,
            'replies': stats.replies,
            'timeouts': stats.timeouts,
            'errors': stats.errors,
            'invalid_command_replies': stats.invalid_command_replies,
            'malformed_replies': stats.malformed_replies,
            'unexpected_replies': stats.unexpected_replies,
            'partial_replies': stats.partial_replies,
            'stray_bytes': stats.stray_bytes,
            'retries': stats.retries,
            'implausible_readings': tracker.rejected,
            'counts_continued_after_reconnect': tracker.continued,
            'counter_resets': tracker.resets,
            'counter_jumps': tracker.jumps,
            'commanded_left_rad_s': self._commanded[0],
            'commanded_right_rad_s': self._commanded[1],
            'measured_left_rad_s': self._measured[0],
            'measured_right_rad_s': self._measured[1],
            'command_age_s': age,
        }
        values.update(self.counters)
        return level, message, values
