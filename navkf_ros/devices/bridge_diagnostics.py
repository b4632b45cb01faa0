"""
What ``motor_bridge``'s diagnostics say: the level, the message and the values.

Read from a :class:`~navkf_ros.devices.motor_bridge_logic.MotorBridgeLogic` (its link,
tracker, gains, stall monitor, counters and command gate); pure code.
"""

from __future__ import annotations

import math
from typing import Any, Dict, Tuple

from navkf_ros.devices.bridge_results import Health


def diagnose(logic: Any, t_s: float) -> Tuple[Health, str, Dict[str, Any]]:
    """Return the diagnostics of ``logic`` at ``t_s``: level, message and values."""
    stats = logic.link.stats
    tracker = logic.tracker.stats
    failures = (stats.timeouts, stats.errors, tracker.rejected)
    new_failures = failures != logic.diag_last
    logic.diag_last = failures
    if not logic.port_open:
        level, message = Health.ERROR, f'disconnected: {logic.problem}'
    elif logic.link.silent:
        level, message = Health.ERROR, logic.problem
    elif not logic.link.ready:
        level, message = Health.ERROR, 'port open, waiting for the board to answer'
    elif not logic.gains.acknowledged and logic.gains.failures_in_a_row:
        level, message = Health.ERROR, (
            f'the board does not answer OK to {logic.gains.text} '
            f'({logic.gains.failures_in_a_row} tries): motors held stopped')
    elif logic.stall.text:
        level, message = Health.WARN, f'wheel not moving: {logic.stall.text}'
    elif new_failures:
        level, message = Health.WARN, 'board answering, with timeouts or bad replies'
    else:
        level, message = Health.OK, 'board answering'
    if logic.gate.latched:
        level, message = Health.ERROR, _stopped_text(logic, t_s) + '; ' + message
    age = logic.gate.mux.age_s(logic.last_source, t_s) if logic.last_source else math.inf
    values = {
        'port': logic.settings.port,
        'state': ('ready' if logic.link.ready else 'silent' if logic.link.silent else
                  'connecting' if logic.port_open else 'disconnected'),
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
        'commanded_left_rad_s': logic.commanded[0],
        'commanded_right_rad_s': logic.commanded[1],
        'measured_left_rad_s': logic.measured[0],
        'measured_right_rad_s': logic.measured[1],
        'command_age_s': age,
        'pid_gains': logic.gains.text,
        'pid_gains_acknowledged': logic.gains.acknowledged,
        'pid_gains_sent': logic.gains.sent,
        'pid_gains_failures': logic.gains.failures,
        'board_min_counts': logic.settings.board_min_counts,
        'wheel_stalls': logic.stall.stalls,
        'stalled_wheels': logic.stall.text or 'none',
    }
    values.update(logic.counters)
    values.update(logic.gate.values(t_s))
    return level, message, values


def moving_while_stopped(logic: Any) -> bool:
    """Return True when a wheel turns by more than two counts per poll while stopped."""
    at_rest = logic.protocol.counts_to_angle_rad(2) * logic.settings.poll_rate
    return logic.gate.latched and any(abs(w) > at_rest for w in logic.measured
                                      if math.isfinite(w))


def _stopped_text(logic: Any, t_s: float) -> str:
    text = f'EMERGENCY STOP: {logic.gate.estop.cause.text(t_s)}'
    if moving_while_stopped(logic):
        speeds = ', '.join(f'{w:.2f}' for w in logic.measured)
        text += f'; wheels turning while stopped ({speeds} rad/s): pushed?'
    return text
