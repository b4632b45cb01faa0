"""The table2 scenarios: the scripted paths and the velocity profile that drives them."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Sequence, Tuple

from navkf_ros.core.kinematics import angle_diff, Pose2D

V_MAX_M_S = 0.3
A_MAX_M_S2 = 0.3
W_MAX_RAD_S = 1.0
ALPHA_MAX_RAD_S2 = 2.0
STILL_START_S = 30.0    # static alignment: the filters learn the gyro bias
STILL_BETWEEN_S = 0.5
HEADING_GAIN = 2.0      # [1/s] the script's heading correction
LOOKAHEAD_M = 1.0       # [m] the script's look-ahead to the path


@dataclass(frozen=True)
class Scenario:
    """
    A scripted path: ``('line', metres)`` and ``('turn', radians)`` segments.

    ``paper_cm`` holds the seed paper's final position errors for this run [cm], by
    table2 column (its Table 2 for the simulations, its Table 3 for the experiment).
    """

    key: str
    label: str
    segments: Tuple[Tuple[str, float], ...]
    paper_cm: Tuple[Tuple[str, float], ...] = ()


SCENARIOS: Tuple[Scenario, ...] = (
    Scenario('sim1', '1: (0, 0, 0) -> (1000 cm, 0, 0)', (('line', 10.0),),
             (('encoder', 4.80), ('gyro', 3.87), ('kf', 2.47))),
    Scenario('sim2', '2: (0, 0, 0) -> (1000 cm, 1000 cm, 45 deg)',
             (('turn', math.pi / 4.0), ('line', 10.0 * math.sqrt(2.0))),
             (('encoder', 8.87), ('gyro', 7.23), ('kf', 4.91))),
    Scenario('exp3m', 'experiment: 3 m straight', (('line', 3.0),),
             (('encoder', 22.91), ('gyro', 10.98), ('kf', 6.14))),
)


class VelocityProfile:
    """
    The scripted drive: trapezoidal ``(v, w)`` along a scenario's segments.

    The feed-forward profile alone would let the robot's true path bend away (a 0.3 %
    wheel diameter difference curves a "straight" 10 m run by 10 deg), so the script
    steers like an ideal path follower: it corrects the heading towards the nominal path
    using the TRUE pose (lateral offset through a look-ahead, gain ``HEADING_GAIN``).
    Every estimator then sees the same motion along the scenario's path.
    """

    def __init__(self, segments: Sequence[Tuple[str, float]]) -> None:
        self._phases: List[Tuple[float, float, str, float, float, float, Pose2D]] = []
        t = STILL_START_S
        pose = Pose2D(0.0, 0.0, 0.0)
        for kind, amount in segments:
            if kind == 'line':
                peak, accel = V_MAX_M_S, A_MAX_M_S2
            elif kind == 'turn':
                peak, accel = W_MAX_RAD_S, ALPHA_MAX_RAD_S2
            else:
                raise ValueError(f'unknown segment kind {kind!r}')
            sign = 1.0 if amount >= 0.0 else -1.0
            dist = abs(amount)
            peak = min(peak, math.sqrt(dist * accel))   # triangular when short
            ramp_s = peak / accel
            cruise_s = dist / peak - ramp_s
            duration = 2.0 * ramp_s + cruise_s
            self._phases.append((t, duration, kind, sign * peak, ramp_s, cruise_s, pose))
            if kind == 'line':
                pose = Pose2D(pose.x + amount * math.cos(pose.yaw),
                              pose.y + amount * math.sin(pose.yaw), pose.yaw)
            else:
                pose = Pose2D(pose.x, pose.y, pose.yaw + amount)
            t += duration + STILL_BETWEEN_S
        self.duration_s = t
        self.goal = pose

    def command(self, t_s: float, true_pose: Pose2D) -> Tuple[float, float]:
        """Return the commanded ``(v_m_s, w_rad_s)`` at ``t_s`` (zero while standing)."""
        for start, duration, kind, peak, ramp_s, cruise_s, origin in self._phases:
            tau = t_s - start
            if not 0.0 <= tau < duration:
                continue
            if tau < ramp_s:
                value = peak * tau / ramp_s
                done = 0.5 * value * tau
            elif tau < ramp_s + cruise_s:
                value = peak
                done = peak * (tau - 0.5 * ramp_s)
            else:
                left_s = max(0.0, duration - tau)
                value = peak * left_s / ramp_s
                done = peak * (duration - ramp_s) - 0.5 * value * left_s
            if kind == 'line':
                c, s = math.cos(origin.yaw), math.sin(origin.yaw)
                lateral = -(true_pose.x - origin.x) * s + (true_pose.y - origin.y) * c
                yaw_ref = origin.yaw - math.atan2(lateral, LOOKAHEAD_M)
                return value, HEADING_GAIN * angle_diff(yaw_ref, true_pose.yaw)
            yaw_ref = origin.yaw + done
            return 0.0, value + HEADING_GAIN * angle_diff(yaw_ref, true_pose.yaw)
        return 0.0, 0.0
