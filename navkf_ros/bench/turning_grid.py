"""
The turning grid of ``navkf_bench tracking --turning-grid``: short goals without detours.

From the origin, heading 0, the controller core drives to every goal of a grid (distances
x bearings x goal headings) in closed loop on the simulator (true pose; the wheels of
:class:`navkf_ros.bench.board_wheels.BoardWheels`), and the total turning of the run (the
integral of the robot's measured ``|yaw rate|``) is compared with what the goal needs.

What a goal *needs* (:func:`needed_turning_rad`) does not depend on the planner: the
least total heading change of any motion, forwards, from heading ``th0`` at the start to
``th1`` at the goal, whose displacement has the bearing ``b`` of the goal. The headings
swept must include ``b`` (a forward motion moves only along headings it has), so it is
the shortest sweep from ``th0`` to ``th1`` (either way round) extended to cover ``b``:
``|th1 - th0|`` when ``b`` lies between them, else that plus twice the overshoot to
``b`` (going out to ``b`` and back). It is exactly "turn onto the straight line to the
goal + drive it + turn to the goal heading" when ``b`` is not between the headings, and
the turning of a monotone curve when it is. A goal passes when its turning is at most
``TURNING_RATIO`` times its need plus ``TURNING_ALLOWANCE_RAD`` (a goal straight ahead
needs 0; the PID's steering on the way turns a degree or two).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Optional, Sequence

from navkf_ros.bench.closed_loop import ClosedLoop
from navkf_ros.core.controller.tracker import PathTracker, TrackerConfig
from navkf_ros.core.kinematics import angle_diff, Pose2D

TURNING_RATIO = 1.3
TURNING_ALLOWANCE_RAD = math.radians(3.0)
GRID_DISTANCES_M = (0.2, 0.5, 1.0, 1.5)
GRID_STEP_DEG = 45


def needed_turning_rad(goal: Pose2D, start: Pose2D = Pose2D(0.0, 0.0, 0.0)) -> float:
    """Return the least turning a forward motion from ``start`` to ``goal`` needs [rad]."""
    bearing = math.atan2(goal.y - start.y, goal.x - start.x)
    d = angle_diff(goal.yaw, start.yaw)
    best = math.inf
    for length, sense in ((abs(d), 1.0 if d >= 0.0 else -1.0),
                          (2.0 * math.pi - abs(d), -1.0 if d >= 0.0 else 1.0)):
        offset = (sense * angle_diff(bearing, start.yaw)) % (2.0 * math.pi)
        if offset <= length + 1e-9:
            best = min(best, length)
        else:
            best = min(best, length + 2.0 * min(offset - length, 2.0 * math.pi - offset))
    return best


@dataclass
class GridResult:
    """One goal of the grid."""

    distance_m: float
    bearing_deg: int
    heading_deg: int
    status: str
    turning_rad: float
    needed_rad: float
    time_s: float

    @property
    def passed(self) -> bool:
        """Succeeded, and turned at most ratio x need + allowance."""
        return self.status == 'succeeded' and self.turning_rad <= \
            TURNING_RATIO * self.needed_rad + TURNING_ALLOWANCE_RAD + 1e-9

    @property
    def excess_rad(self) -> float:
        """Return the turning beyond ratio x need [rad] (the sort key of the worst cases)."""
        return self.turning_rad - TURNING_RATIO * self.needed_rad


def run_goal(goal: Pose2D, config: Optional[TrackerConfig] = None, wheels: str = 'pid',
             control_rate_hz: float = 20.0, step_s: float = 0.002, seed: int = 0,
             max_time_s: float = 60.0):
    """Drive from the origin to ``goal`` on the true pose; return (status, turning, time)."""
    tracker = PathTracker(config if config is not None else TrackerConfig())
    loop = ClosedLoop(tracker, Pose2D(0.0, 0.0, 0.0), 'truth', control_rate_hz, step_s,
                      seed, wheels=wheels)
    t0 = loop.time_s
    tracker.set_goal(goal, loop.pose, t0)
    status = loop.run_until_done(max_time_s)
    turning = sum(abs(s.body_w_rad_s) for s in loop.samples) * loop.control_period_s
    return status.value, turning, loop.time_s - t0


def run_grid(distances_m: Sequence[float] = GRID_DISTANCES_M, step_deg: int = GRID_STEP_DEG,
             config: Optional[TrackerConfig] = None, wheels: str = 'pid',
             **kwargs) -> List[GridResult]:
    """Run every goal of the grid: distances x bearings x headings every ``step_deg``."""
    out = []
    angles = [a if a <= 180 else a - 360 for a in range(0, 360, step_deg)]
    for dist in distances_m:
        for bearing in angles:
            for heading in angles:
                b = math.radians(bearing)
                goal = Pose2D(dist * math.cos(b), dist * math.sin(b), math.radians(heading))
                status, turning, t = run_goal(goal, config, wheels, **kwargs)
                out.append(GridResult(dist, bearing, heading, status, turning,
                                      needed_turning_rad(goal), t))
    return out


def format_grid(results: Sequence[GridResult], worst: int = 10) -> str:
    """Return the pass count and the worst cases (largest turning beyond ratio x need)."""
    passed = sum(r.passed for r in results)
    rows = [f'turning grid: {passed}/{len(results)} goals pass (turning <= '
            f'{TURNING_RATIO:g} x need + {math.degrees(TURNING_ALLOWANCE_RAD):g} deg, '
            'status succeeded)', '',
            '| distance [m] | bearing [deg] | heading [deg] | status | turning [deg] | '
            'need [deg] | ratio | time [s] | pass |', '|' + '---|' * 9]
    for r in sorted(results, key=lambda r: (r.passed, -r.excess_rad))[:worst]:
        ratio = r.turning_rad / r.needed_rad if r.needed_rad > 1e-9 else math.inf
        rows.append(f'| {r.distance_m:g} | {r.bearing_deg} | {r.heading_deg} | {r.status} | '
                    f'{math.degrees(r.turning_rad):.1f} | {math.degrees(r.needed_rad):.1f} | '
                    f'{ratio:.2f} | {r.time_s:.2f} | {"yes" if r.passed else "NO"} |')
    return '\n'.join(rows)
