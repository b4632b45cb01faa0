"""
The way every wheel command takes in ``motor_bridge``: e-stop latch, then the mux.

Pure code, driven by the caller's clock. :class:`CommandGate` puts the
:class:`~navkf_ros.devices.emergency_stop.EmergencyStop` in front of the
:class:`~navkf_ros.devices.command_mux.CommandMux`: while the stop is latched every
command of every input is refused (counted per input) and nothing is selected; a stop
forgets every input's last command, and so does a release, so that after a release the
wheels stay still until a source sends a *new* command. The limits
(:class:`~navkf_ros.devices.wheel_speed_limiter.WheelSpeedLimiter`) come after the gate,
in :class:`~navkf_ros.devices.motor_bridge_logic.MotorBridgeLogic`, so that no input can
bypass them.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

from navkf_ros.devices.bridge_results import LogLevel, LogLine
from navkf_ros.devices.command_mux import CommandMux
from navkf_ros.devices.emergency_stop import EmergencyStop

#: the name published on ~/active_source when no input is live
NO_SOURCE = 'none'


class CommandGate:
    """The e-stop latch in front of the command mux (see the module docstring)."""

    def __init__(self, mux: CommandMux, estop: EmergencyStop) -> None:
        self.mux = mux
        self.estop = estop
        #: commands refused while stopped, per input
        self.refused = {i.name: 0 for i in mux.inputs}
        self.active = NO_SOURCE

    @property
    def latched(self) -> bool:
        """Return True while the emergency stop is latched."""
        return self.estop.latched

    def offer(self, name: str, command: Any, t_s: float) -> Optional[LogLine]:
        """Pass a command of input ``name`` to the mux, or refuse it while stopped."""
        self.check(t_s)
        if self.estop.latched:
            self.refused[name] += 1
            return LogLine(LogLevel.WARNING, f'command on {name} refused: emergency stop '
                           'latched (call ~/release)', 5.0, 'refused_' + name)
        self.mux.offer(name, command, t_s)
        return None

    def check(self, t_s: float) -> Optional[LogLine]:
        """Check the dead-man heartbeat; return the stop's log line when it latched now."""
        return self.stopped(self.estop.check(t_s), t_s)

    def stopped(self, latched_now: bool, t_s: float) -> Optional[LogLine]:
        """After a stop request: forget the inputs and return the line when it latched now."""
        if not latched_now:
            return None
        self.mux.clear()
        return LogLine(LogLevel.ERROR, 'EMERGENCY STOP latched: '
                       f'{self.estop.cause.text(t_s)}; motors stopped, every command refused '
                       'until ~/release')

    def release(self, t_s: float, who: str) -> Tuple[bool, str]:
        """Release the stop when no source holds it; the inputs start from nothing."""
        released, text = self.estop.release(t_s, who)
        if released:
            self.mux.clear()
        return released, text

    def select(self, t_s: float) -> Optional[Tuple[str, Any]]:
        """Return (input, command) to execute now, or None (stopped, or no live input)."""
        chosen = None if self.estop.latched else self.mux.select(t_s)
        self.active = NO_SOURCE if chosen is None else chosen[0]
        return chosen

    def values(self, t_s: float) -> Dict[str, Any]:
        """Return the diagnostics values of the stop and the mux."""
        estop = self.estop
        cause = estop.cause
        values: Dict[str, Any] = {
            'estop_latched': estop.latched,
            'estop_source': str(cause.source) if cause else '',
            'estop_by': cause.who if cause else '',
            'estop_latched_for_s': t_s - cause.since_s if cause else 0.0,
            'estop_topic': ('none yet' if estop.topic_value is None else
                            f'{str(estop.topic_value).lower()} from {estop.topic_who}'),
            'estop_heartbeat_timeout_s': estop.heartbeat_timeout_s,
            'estop_heartbeat_age_s': (estop.heartbeat_age_s(t_s)
                                      if estop.heartbeat_enabled else -1.0),
            'active_source': self.active,
        }
        values.update({f'estop_{k}': v for k, v in estop.counters.items()})
        for i in self.mux.inputs:
            values[f'input_{i.name}_received'] = self.mux.received[i.name]
            values[f'input_{i.name}_refused_while_stopped'] = self.refused[i.name]
        return values
