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
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

from navkf_ros.core.kinematics import inverse_kinematics
from navkf_ros.devices import bridge_diagnostics
from navkf_ros.devices.board_commands import discontinuity_text, GainsKeeper, StallMonitor
from navkf_ros.devices.bridge_results import BridgeStep, Health, LogLevel, LogLine, PortDrop
from navkf_ros.devices.command_gate import CommandGate
from navkf_ros.devices.command_mux import CommandMux, default_inputs
from navkf_ros.devices.emergency_stop import EmergencyStop
from navkf_ros.devices.motor_board import (
    FIRMWARE_PID_GAINS, InvalidCommandReply, MotorBoardProtocol)
from navkf_ros.devices.motor_link import (
    LinkEvent, LinkEventKind, LinkRequest, LostReason, MotorBoardLink)
from navkf_ros.devices.serial_port import Backoff
from navkf_ros.devices.wheel_encoders import (
    DiscontinuityKind, ImplausibleEncoderReading, WheelEncoderTracker)
from navkf_ros.devices.wheel_speed_limiter import WheelSpeedLimiter

#: requests in a row without one good reply (only damaged ones) after which it is lost
MAX_BAD_REPLIES = 20
#: reconnect backoff: first wait and longest wait [s] (doubling in between)
BACKOFF_FIRST_S = 0.5
BACKOFF_MAX_S = 5.0
#: extra time after startup_delay for the board to answer the first ping [s]
HANDSHAKE_GRACE_S = 2.0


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
    pid_gains: Tuple[int, ...] = FIRMWARE_PID_GAINS
    board_min_counts: int = 3
    stall_window: float = 1.0
    left_wheel_radius_multiplier: float = 1.0
    right_wheel_radius_multiplier: float = 1.0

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
    gate
        The e-stop and the command mux every command goes through; by default
        :func:`~navkf_ros.devices.command_mux.default_inputs` with ``command_timeout``
        and no stop latched.

    """

    def __init__(self, protocol: MotorBoardProtocol, settings: BridgeSettings,
                 link: Optional[MotorBoardLink] = None,
                 gate: Optional[CommandGate] = None) -> None:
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
        self.gate = gate or CommandGate(CommandMux(default_inputs(s.command_timeout)),
                                        EmergencyStop())
        # the ceiling, not max_wheel_speed: m's rounding must not carry a wheel past it
        self.limiter = WheelSpeedLimiter(protocol.speed_ceiling_rad_s(s.max_wheel_speed),
                                         s.max_wheel_accel)
        self.backoff = Backoff(BACKOFF_FIRST_S, BACKOFF_MAX_S)
        #: the board's PID gains, sent with u after every connect and board reset
        self.gains = GainsKeeper(s.pid_gains)
        self.stall = StallMonitor(s.stall_window)
        self.next_open_s = 0.0
        self.port_open = False
        #: stops because the board refused our speeds (not counted in the diagnostics)
        self.refused_speed_stops = 0
        self._opened_s = 0.0
        self.problem = 'port not opened yet'
        self._ever_ready = False
        self._silent_since: Optional[float] = None
        self._timed_out = True
        self.last_source = ''
        self._last_control_s: Optional[float] = None
        self.commanded = (0.0, 0.0)
        self.measured = (math.nan, math.nan)
        self.counters = {'reconnects': 0, 'silences_ridden_out': 0, 'port_failures': 0,
                         'silent_board': 0,
                         'garbled_board': 0, 'rejected_commands': 0, 'command_timeouts': 0,
                         'poll_overruns': 0, 'joint_states_published': 0}
        self.diag_last = (0, 0, 0)

    # -- commands ------------------------------------------------------------------

    def _reject(self, source: str, why: str, t_s: float) -> LogLine:
        self.counters['rejected_commands'] += 1
        # a bad message is a stop from its input (held for that input's timeout)
        refused = self._accept(source, 0.0, 0.0, t_s)
        self.stop_now()
        return refused or _warning(f'rejected wheel command on {source} ({why}); stopping',
                                   2.0, 'rejected')

    def _accept(self, source: str, left_rad_s: float, right_rad_s: float,
                t_s: float) -> Optional[LogLine]:
        return self.gate.offer(source, (left_rad_s, right_rad_s), t_s)

    def wheel_command(self, values: Sequence[float], t_s: float,
                      source: str = 'wheel_commands') -> Optional[LogLine]:
        """Take [left, right] wheel speeds [rad/s] of input ``source``; stop on bad input."""
        data = list(values)
        if len(data) != 2:
            return self._reject(source, f'expected [left, right], got {len(data)} values', t_s)
        if not all(math.isfinite(v) for v in data):
            return self._reject(source, f'non-finite value in {data}', t_s)
        return self._accept(source, data[0], data[1], t_s)

    def twist_command(self, v_m_s: float, w_rad_s: float, t_s: float,
                      source: str = 'cmd_vel') -> Optional[LogLine]:
        """Take a body twist of input ``source`` as wheel speeds; stop on bad input."""
        if not (math.isfinite(v_m_s) and math.isfinite(w_rad_s)):
            return self._reject(
                source, f'non-finite twist linear.x={v_m_s} angular.z={w_rad_s}', t_s)
        s = self.settings
        return self._accept(source, *inverse_kinematics(
            v_m_s, w_rad_s, s.wheel_radius, s.wheel_separation,
            s.left_wheel_radius_multiplier, s.right_wheel_radius_multiplier), t_s)

    # -- the emergency stop (the latch is self.gate.estop) -----------------------------

    def emergency_stop(self, t_s: float, who: str, stop: bool = True,
                       from_topic: bool = False) -> Optional[LogLine]:
        """Take a stop request (``estop`` topic or ``~/estop``); stop the motors at once."""
        estop = self.gate.estop
        latched_now = estop.on_topic(stop, t_s, who) if from_topic else \
            estop.request_stop(t_s, who)
        line = self.gate.stopped(latched_now, t_s)
        if self.gate.latched:
            self.stop_now()
        return line

    def release(self, t_s: float, who: str) -> Tuple[bool, str]:
        """Re-arm when no stop source holds; nothing moves until a new command."""
        return self.gate.release(t_s, who)

    def stop_now(self) -> None:
        """Zero the ramp and put ``m 0 0`` at the head of the queue."""
        self.limiter.reset()
        self.commanded = (0.0, 0.0)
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
            self.commanded = (0.0, 0.0)
            return None
        line = self.gate.check(t_s)
        if line is not None:
            self.stop_now()
        self._send_gains_if_due(t_s)
        chosen = self.gate.select(t_s)
        stale = chosen is None
        if not stale and not self.gains.acknowledged:
            # a board that did not take our gains runs on unknown ones: hold it stopped
            self.limiter.reset()
            self.commanded = (0.0, 0.0)
            self.link.command_stop()
        elif stale:
            if not self._timed_out and not self.gate.latched:
                self.counters['command_timeouts'] += 1
                timeout = self.gate.mux.get_input(self.last_source).timeout_s
                line = _info(f'no wheel command for {timeout} s: stopping')
            self._timed_out = True
            self.limiter.reset()
            self.commanded = (0.0, 0.0)
            # m 0 0 at every step keeps the board stopped and its auto-stop quiet
            self.link.command_stop()
        else:
            self._timed_out = False
            self.last_source, target = chosen
            left, right = self.limiter.step(target[0], target[1], dt)
            self.commanded = self.protocol.quantize_wheel_speeds(left, right)
            self.link.command_speeds(left, right)
        if not self.link.request_encoders():
            self.counters['poll_overruns'] += 1
        return line

    def _send_gains_if_due(self, t_s: float) -> None:
        if self.link.ready and self.gains.due(t_s):
            self.gains.on_sent()
            self.link.set_pid_gains(self.gains.gains)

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
        self.gains.forget()
        self.stall.clear()
        self.link.on_port_closed()
        self.limiter.reset()
        self.commanded = (0.0, 0.0)
        self.measured = (math.nan, math.nan)

    def port_failed(self, problem: str) -> PortDrop:
        """Count a failed read or write; the port is to be dropped (no stop can go out)."""
        self.counters['port_failures'] += 1
        return PortDrop(problem, send_stop=False)

    def schedule_reopen(self, t_s: float, problem: str) -> LogLine:
        """Set :attr:`next_open_s` after the port could not be opened or was dropped."""
        delay_s = self.backoff.next_delay()
        text = f'{problem}; retrying in {delay_s:.1f} s'
        line = (LogLine(LogLevel.ERROR, text) if problem != self.problem
                else _warning(text, 10.0, 'reopen'))
        self.problem = problem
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
            if event.request == LinkRequest.GAINS:
                result.logs.append(self._gains_failed(event.t_s))
        elif kind == LinkEventKind.ERROR:
            result.logs.append(self._on_error(event))
            if event.request == LinkRequest.GAINS and not event.retrying:
                result.logs.append(self._gains_failed(event.t_s))
        elif kind == LinkEventKind.ACK and event.request == LinkRequest.GAINS:
            self.gains.on_ack()
            result.logs.append(_info(f'motor board took the PID gains ({self.gains.text})'))

    def _gains_failed(self, t_s: float) -> LogLine:
        self.gains.on_failure(t_s)
        return LogLine(LogLevel.ERROR, f'the board did not answer OK to {self.gains.text}: '
                       f'motors held stopped, sending it again in {self.gains.retry_s:g} s')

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
        self.problem = ''
        # the next reading decides whether the board's counts went on
        self.tracker.reconnected(event.t_s)
        # whatever the board did before, it starts from a stop, then gets its gains
        # (a board that went silent may have reset, and forgot them)
        self.stop_now()
        self.stall.clear()
        self.gains.board_reset(event.t_s)
        self._send_gains_if_due(event.t_s)

    def _on_silent(self, t_s: float, logs: List[LogLine]) -> None:
        # the link sends m 0 0 and pings; nothing is commanded until it answers
        self._silent_since = t_s
        self.problem = (f'board not answering ({self.link.max_silent} requests in a row '
                        'without a byte of reply): motors stopped, pinging it on the open '
                        'port')
        logs.append(LogLine(LogLevel.ERROR, self.problem))
        self.limiter.reset()
        self.commanded = (0.0, 0.0)
        self.measured = (math.nan, math.nan)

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
        line = self._discontinuity_line(event.t_s)
        if line is not None:
            result.logs.append(line)
        if state is not None:
            self._check_stall(event.t_s, (left_raw, right_raw), result.logs)
            self.measured = (state.left_rad_s, state.right_rad_s)
            result.joint_states.append(state)
            self.counters['joint_states_published'] += 1

    def _discontinuity_line(self, t_s: float) -> Optional[LogLine]:
        note = self.tracker.take_discontinuity()
        if note is None:
            return None
        if note.kind == DiscontinuityKind.JUMP:
            # the counts jumped (a RESET comes after a reconnect, which sent u already):
            # the board restarted on the open port, and lost its gains
            self.gains.board_reset(t_s)
            self.stall.clear()
        warn, text = discontinuity_text(note, self.protocol.counts_to_angle_rad)
        return _warning(text) if warn else _info(text)

    def _check_stall(self, t_s: float, raw: Tuple[int, int], logs: List[LogLine]) -> None:
        try:
            commanded = self.protocol.command_counts(*self.commanded)
        except NotImplementedError:
            return
        before = self.stall.stalls
        self.stall.update(t_s, raw, commanded)
        if self.stall.stalls != before:
            logs.append(_warning(f'wheel not moving: {self.stall.text}', 5.0, 'stall'))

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
        return bridge_diagnostics.diagnose(self, t_s)
