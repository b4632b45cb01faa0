"""
Named cases of what real robots and real logs do to a dead-reckoning filter.

Each :class:`RobustnessScenario` is one way a real robot or a recorded log departs from
the benchmark's ideal world (a differential-drive robot that stands still before it
drives, both streams at fixed rates with aligned stamps, in order): a log that starts
while the robot drives, a skid-steer base whose effective wheelbase widens in turns, a
slip in the first second, other rates and a late IMU, messages out of stamp order, a long
stop, wheel-count spikes from bumps. :mod:`navkf_ros.sim_robustness_feed` turns a case
and a seed into the stamped message streams and the ground truth; ``navkf_bench
robustness`` runs every estimator through them.

All cases drive the same course (:data:`COURSE`: straight runs, curves both ways, turns in
place), with the robot's errors drawn per seed from the priors the filters are told (a
robot of the family, not a tuned one).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Dict, Tuple

#: The drive: ``(seconds, v [m/s], w [rad/s])`` segments, open loop through the motors.
COURSE: Tuple[Tuple[float, float, float], ...] = (
    (8.0, 0.3, 0.0), (5.0, 0.25, 0.6), (6.0, 0.3, 0.0), (2.5, 0.0, 1.0),
    (7.0, 0.3, 0.0), (5.0, 0.25, -0.5), (6.0, 0.3, 0.05), (3.0, 0.0, -1.0),
    (7.0, 0.3, 0.0), (4.0, 0.2, 0.8), (8.0, 0.3, -0.03), (2.0, 0.0, 0.0),
)


@dataclass(frozen=True)
class RobustnessScenario:
    """
    One named case: the robot's base, its streams, and what happens on the course.

    Attributes
    ----------
    key, description
        Name (a table row) and one line of what it reproduces.
    wheel_rate_hz, imu_rate_hz
        Rates of the two streams. The gyro's white noise is scaled so that its angle
        random walk stays the data sheet's at every rate.
    wheel_offset_s
        Offset of the wheel stamps from the IMU's (they are never aligned).
    imu_latency_s
        Arrival delay of each IMU message after its stamp (a wheel message arrives at
        its stamp plus ``arrival_jitter_s`` at most).
    arrival_jitter_s
        Extra arrival delay of every message of either stream, uniform in [0, this]:
        with a jitter above a stream's period its messages arrive out of stamp order.
    still_start_s
        Standing still before the course (0: the log starts while the robot drives,
        ``moving_start_s`` into the course).
    moving_start_s
        With ``still_start_s`` 0: how far into the course the estimators start [s].
    skid_widening, skid_widening_per_rad_s
        A skid-steer base: in a turn the effective wheelbase is the nominal one times
        ``1 + skid_widening + skid_widening_per_rad_s |w|`` (at most 1.5); the wheels
        slide sideways, so the encoders over-read every turn by that factor.
    start_slip_rad, start_slip_s
        In the first ``start_slip_s`` the robot yaws by ``start_slip_rad`` while its
        wheels barely roll (pushed, or spinning its wheels on a loose floor).
    stop_s
        A stop of this length in the middle of the course.
    bumps
        Wheel-count spikes: this many times one wheel turns by 10-40 counts within one
        reading without the robot moving (a bump lifts it, the wheel spins free).

    """

    key: str
    description: str
    wheel_rate_hz: float = 50.0
    imu_rate_hz: float = 100.0
    wheel_offset_s: float = 0.007
    imu_latency_s: float = 0.0
    arrival_jitter_s: float = 0.002
    still_start_s: float = 5.0
    moving_start_s: float = 3.0
    skid_widening: float = 0.0
    skid_widening_per_rad_s: float = 0.0
    start_slip_rad: float = 0.0
    start_slip_s: float = 1.2
    stop_s: float = 0.0
    bumps: int = 0

    def __post_init__(self) -> None:
        """Validate the figures; raise ValueError naming the bad one."""
        for name in ('wheel_rate_hz', 'imu_rate_hz', 'start_slip_s'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)!r}')
        for name in ('imu_latency_s', 'arrival_jitter_s', 'still_start_s', 'moving_start_s',
                     'skid_widening', 'skid_widening_per_rad_s', 'stop_s', 'wheel_offset_s'):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)!r}')
        if self.bumps < 0:
            raise ValueError(f'bumps must be >= 0, got {self.bumps!r}')


_NOMINAL = RobustnessScenario('nominal', 'the benchmark world: 5 s still, 50/100 Hz, in order')

#: Every case, in table order.
SCENARIOS: Tuple[RobustnessScenario, ...] = (
    _NOMINAL,
    replace(_NOMINAL, key='moving_start', description='log starts while driving: no stop',
            still_start_s=0.0),
    replace(_NOMINAL, key='skid_steer',
            description='effective wheelbase 5 % wider, + 45 % per rad/s of yaw rate',
            skid_widening=0.05, skid_widening_per_rad_s=0.45),
    replace(_NOMINAL, key='skid_moving_start',
            description='skid-steer log at 10/30 Hz, IMU 25 ms late, starts driving, a stop',
            still_start_s=0.0, skid_widening=0.05, skid_widening_per_rad_s=0.1,
            wheel_rate_hz=10.0, imu_rate_hz=30.0, imu_latency_s=0.025, stop_s=9.5),
    replace(_NOMINAL, key='slip_first_second',
            description='yaws 3 deg in the first 1.2 s, wheels roll 5 mm; 50/50 Hz',
            still_start_s=0.0, moving_start_s=0.0, start_slip_rad=0.052,
            imu_rate_hz=50.0),
    replace(_NOMINAL, key='rates_10_30', description='wheels 10 Hz, IMU 30 Hz 25 ms late',
            wheel_rate_hz=10.0, imu_rate_hz=30.0, imu_latency_s=0.025),
    replace(_NOMINAL, key='rates_100_50', description='wheels 100 Hz, IMU 50 Hz 40 ms late',
            wheel_rate_hz=100.0, imu_rate_hz=50.0, imu_latency_s=0.04),
    replace(_NOMINAL, key='rates_30_10', description='wheels 30 Hz, IMU 10 Hz in time',
            wheel_rate_hz=30.0, imu_rate_hz=10.0),
    replace(_NOMINAL, key='reordered',
            description='arrival jitter 30 ms: both streams out of stamp order',
            arrival_jitter_s=0.03, imu_latency_s=0.01),
    replace(_NOMINAL, key='long_stop', description='starts driving, stops 10 s midway',
            still_start_s=0.0, stop_s=10.0),
    replace(_NOMINAL, key='bumps', description='6 wheel-count spikes of 10-40 counts',
            bumps=6),
)

SCENARIOS_BY_KEY: Dict[str, RobustnessScenario] = {s.key: s for s in SCENARIOS}
