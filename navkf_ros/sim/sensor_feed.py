"""
The simulated robot's sensors feeding estimators: the one loop benchmarks and tests share.

simulator -> gyro model -> REP 103 sign -> estimators, at the rates of the real robot
(the gyro streams at 100 Hz, the bridge reads the encoders at 50 Hz), through the same
``update_gyro`` / ``update_wheels`` interface ``ekf_node`` uses.

A feed can also be recorded (:class:`MessageRecorder`) as stamped messages, given the
order they would arrive at a node in (:func:`arrival_order`: latency per stream and a
seeded jitter) and replayed into estimators (:func:`replay`) as they arrive, or in stamp
order through the reorder buffer ``ekf_node`` uses.
"""

from __future__ import annotations

import math
import random
from typing import Callable, Dict, List, Mapping, NamedTuple, Optional, Protocol, Sequence, Tuple

from navkf_ros.core.estimators.config import GYRO_INPUTS
from navkf_ros.core.estimators.reorder import (
    GYRO, Released, StampOrderBuffer, StreamKind, WHEELS)
from navkf_ros.core.kinematics import Pose2D, ticks_to_angle
from navkf_ros.sim.gyro_model import GyroSensorModel
from navkf_ros.sim.simulator import RobotSimulator

__all__ = ['arrival_order', 'FEEDS', 'Message', 'MessageRecorder', 'Output', 'replay',
           'SensorFeed']

#: How :func:`replay` hands messages over: in stamp order (the buffer), or as they arrive.
FEEDS = ('stamp', 'arrival')

#: ``(t_s, left_rad, right_rad)`` of a wheel sample.
WheelCallback = Callable[[float, float, float], None]
#: ``(t_s, left_rad, right_rad) -> (left_rad, right_rad)``: a fault on the wheel readings.
WheelDisturbance = Callable[[float, float, float], Tuple[float, float]]


class Estimator(Protocol):
    """What the feed drives: the estimators' input interface."""

    def update_gyro(self, t_s: float, yaw_rad: Optional[float] = None,
                    yaw_rate_rad_s: Optional[float] = None) -> object:
        """Take a gyro reading (REP 103)."""

    def update_wheels(self, t_s: float, left_rad: float, right_rad: float) -> object:
        """Take the wheels' cumulative angles."""


class SensorFeed:
    """
    Sample a simulator's gyro and encoders on a fixed schedule and feed estimators.

    The caller commands the wheels and calls :meth:`run_until`; the feed advances the
    simulator in whole steps from one sample to the next. Gyro samples come every
    ``gyro_period_s`` from one period after the start; the gyro model sees the mean true
    yaw rate over the period (the rate of the last internal step carries the slip jitter
    of that one step), and its clockwise-positive reading is negated to REP 103, as
    ``gyro_driver`` does with ``invert=true``. Encoder samples come every
    ``wheel_period_s`` from ``wheel_offset_s`` after the start, are converted to wheel
    angles with the simulator's ``ticks_per_rev`` and stamped ``wheel_stamp_delay_s``
    after they were taken.

    Parameters
    ----------
    sim
        The simulator.
    estimators
        What is fed, in this order.
    sensor
        The gyro model; None feeds the encoders only.
    gyro_input
        ``'angle'``: the device's integrated angle; ``'rate'``: its rate output; ``'auto'``:
        the angle (what an estimator with ``gyro_input: auto`` takes from a device that
        outputs both).
    gyro_period_s, wheel_period_s, wheel_offset_s
        The schedule; whole multiples of the simulator's step.
    wheel_stamp_delay_s
        Added to the wheel samples' stamps (a late stamp, not a late sample).
    on_wheels
        Called after each wheel sample was fed, with ``(t_s, left_rad, right_rad)``
        (e.g. to command the wheels from it).
    wheel_disturbance
        Applied to each wheel sample before it is fed (fault injection).
    clock
        Returns the stamp of the simulator's present state; default its ``time_s``.

    """

    def __init__(self, sim: RobotSimulator, estimators: Sequence[Estimator],
                 sensor: Optional[GyroSensorModel] = None, gyro_input: str = 'angle',
                 gyro_period_s: float = 0.01, wheel_period_s: float = 0.02,
                 wheel_offset_s: float = 0.0, wheel_stamp_delay_s: float = 0.0,
                 on_wheels: Optional[WheelCallback] = None,
                 wheel_disturbance: Optional[WheelDisturbance] = None,
                 clock: Optional[Callable[[], float]] = None) -> None:
        if gyro_input not in GYRO_INPUTS:
            raise ValueError(f'gyro_input must be one of {GYRO_INPUTS}, got {gyro_input!r}')
        if not math.isfinite(wheel_stamp_delay_s):
            raise ValueError(f'wheel_stamp_delay_s must be finite, got {wheel_stamp_delay_s!r}')
        self._sim = sim
        self._estimators = list(estimators)
        self._sensor = sensor
        self._use_angle = gyro_input != 'rate'   # 'auto' takes the device's angle
        self._gyro_period_s = float(gyro_period_s)
        self._gyro_steps = self._steps('gyro_period_s', gyro_period_s, positive=True)
        self._wheel_steps = self._steps('wheel_period_s', wheel_period_s, positive=True)
        start = sim.steps
        self._next_gyro = start + self._gyro_steps
        self._next_wheel = start + self._steps('wheel_offset_s', wheel_offset_s)
        self._stamp_delay_s = float(wheel_stamp_delay_s)
        self._on_wheels = on_wheels
        self._disturbance = wheel_disturbance
        self._yaw_at_gyro = sim.pose.yaw
        self._clock = clock if clock is not None else (lambda: sim.time_s)

    def _steps(self, name: str, value_s: float, positive: bool = False) -> int:
        step_s = self._sim.step_s
        n = round(value_s / step_s) if math.isfinite(value_s) else -1
        if n < (1 if positive else 0) or abs(n * step_s - value_s) > 1e-9:
            raise ValueError(f'{name} must be a whole number of simulator steps '
                             f'({step_s:g} s), got {value_s!r}')
        return n

    def run_until(self, t_s: float) -> None:
        """
        Feed every sample due at or before ``t_s`` (the gyro's first when both are due).

        The simulator is left at the last sample's time, not advanced past it.

        Raises
        ------
        ValueError
            When the simulator was advanced past a sample that is due.

        """
        sim = self._sim
        end = math.floor(t_s / sim.step_s + 1e-6)
        while True:
            step = min(self._next_gyro, self._next_wheel)
            if step > end:
                return
            if step < sim.steps:
                raise ValueError(f'the simulator was advanced past a sample due at '
                                 f'{step * sim.step_s:.6f} s (it is at {sim.time_s:.6f} s)')
            sim.advance_steps(step - sim.steps)
            if step == self._next_gyro:
                self._next_gyro += self._gyro_steps
                if self._sensor is not None:
                    self._feed_gyro(self._clock())
            if step == self._next_wheel:
                self._next_wheel += self._wheel_steps
                self._feed_wheels(self._clock())

    def _feed_gyro(self, t_s: float) -> None:
        dt_s = self._gyro_period_s
        yaw = self._sim.pose.yaw
        reading = self._sensor.sample(dt_s, (yaw - self._yaw_at_gyro) / dt_s)
        self._yaw_at_gyro = yaw
        # The device is clockwise positive; REP 103 is the negated reading.
        for est in self._estimators:
            if self._use_angle:
                est.update_gyro(t_s, yaw_rad=-reading.angle_rad)
            else:
                est.update_gyro(t_s, yaw_rate_rad_s=-reading.rate_rad_s)

    def _feed_wheels(self, t_s: float) -> None:
        tpr = self._sim.geometry.ticks_per_rev
        left_counts, right_counts = self._sim.encoder_counts
        left, right = ticks_to_angle(left_counts, tpr), ticks_to_angle(right_counts, tpr)
        if self._disturbance is not None:
            left, right = self._disturbance(t_s, left, right)
        stamp = t_s + self._stamp_delay_s
        for est in self._estimators:
            est.update_wheels(stamp, left, right)
        if self._on_wheels is not None:
            self._on_wheels(t_s, left, right)


class Message(NamedTuple):
    """One stamped message: ``kind`` and ``a``, ``b`` as in the reorder buffer's Released."""

    kind: StreamKind
    t_s: float
    a: Optional[float]
    b: Optional[float]


class MessageRecorder:
    """An estimator stand-in for :class:`SensorFeed` that keeps what it is fed."""

    def __init__(self) -> None:
        self.messages: List[Message] = []

    def update_gyro(self, t_s: float, yaw_rad: Optional[float] = None,
                    yaw_rate_rad_s: Optional[float] = None) -> None:
        """Record a gyro reading."""
        self.messages.append(Message(GYRO, t_s, yaw_rad, yaw_rate_rad_s))

    def update_wheels(self, t_s: float, left_rad: float, right_rad: float) -> None:
        """Record a wheel reading."""
        self.messages.append(Message(WHEELS, t_s, left_rad, right_rad))


def arrival_order(messages: Sequence[Message], latency_s: Mapping[StreamKind, float],
                  jitter_s: float, seed: int) -> List[Message]:
    """
    Return ``messages`` in the order they arrive at a node.

    Each arrives at its stamp plus its stream's ``latency_s[kind]`` plus a uniform
    jitter in ``[0, jitter_s]`` drawn with ``seed``.
    """
    rng = random.Random(seed)
    keyed = sorted((m.t_s + latency_s.get(m.kind, 0.0) + rng.uniform(0.0, jitter_s), i)
                   for i, m in enumerate(messages))
    return [messages[i] for _, i in keyed]


class Output(NamedTuple):
    """An estimator's pose (and its 3x3 covariance) right after a wheel update."""

    t_s: float
    pose: Pose2D
    covariance: Optional[Tuple[Tuple[float, ...], ...]] = None


def replay(estimators: Mapping[str, Estimator], messages: Sequence[Message],
           how: str = 'stamp', buffer: Optional[StampOrderBuffer] = None
           ) -> Dict[str, List[Output]]:
    """
    Hand ``messages`` (in arrival order) to every estimator; return their outputs.

    ``how='stamp'``: through a :class:`StampOrderBuffer` (``buffer``, or a default one),
    as ``ekf_node`` does; ``'arrival'``: as they arrive, a message not newer than the last
    of its stream dropped (a node's stamp guard without the buffer). The outputs are each
    estimator's pose after every wheel update that advanced it.
    """
    if how not in FEEDS:
        raise ValueError(f'how must be one of {FEEDS}, got {how!r}')
    outputs: Dict[str, List[Output]] = {name: [] for name in estimators}
    items = list(estimators.items())

    def deliver(m: Released) -> None:
        if m.kind == GYRO:
            for _, est in items:
                est.update_gyro(m.t_s, yaw_rad=m.a, yaw_rate_rad_s=m.b)
            return
        for name, est in items:
            if est.update_wheels(m.t_s, m.a, m.b):
                outputs[name].append(Output(m.t_s, est.pose, est.pose_covariance))

    if how == 'stamp':
        buf = buffer if buffer is not None else StampOrderBuffer()
        for m in messages:
            push = buf.push_gyro if m.kind == GYRO else buf.push_wheels
            for r in push(m.t_s, m.a, m.b):
                deliver(r)
        for r in buf.flush():
            deliver(r)
        return outputs
    last: Dict[StreamKind, float] = {}
    for m in messages:
        if m.t_s <= last.get(m.kind, -math.inf):
            continue
        last[m.kind] = m.t_s
        deliver(Released(*m))
    return outputs
