"""
Every estimator over a recorded run, in stamp order: the paper's Table 3 for one bag.

:func:`order_streams` puts a :class:`~navkf_ros.tools.bag_io.RecordedRun`'s wheel and gyro
samples in stamp order the way ``ekf_node`` treats stamps (a clock that jumps back
starts the run over; duplicates dropped; late messages put in their place) and notes
what it found: gaps, rates, jumps. :func:`replay` feeds them, merged by stamp through the
stamp-order buffer ``ekf_node`` fuses through (a wheel reading after the gyro sample past
it), to all five estimators and returns each one's final pose, error
against the measured end pose, and path. No rclpy: the ``navkf_replay`` command
(:mod:`navkf_ros.tools.replay`) adds the params file, the printout and the plot.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace as dc_replace
import math
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple, TypeVar

from navkf_ros.core.estimators import (
    EstimatorConfig, EstimatorError, ESTIMATORS, make_estimator)
from navkf_ros.core.estimators.gyro_input import GyroInputChooser
from navkf_ros.core.estimators.reorder import GYRO, Released, StampOrderBuffer
from navkf_ros.core.kinematics import angle_diff, Pose2D, wrap_angle
from navkf_ros.core.track_score import score_track, TrackScore
from navkf_ros.tools.bag_io import GyroSample, PoseSample, RecordedRun, WheelSample

S = TypeVar('S', WheelSample, GyroSample, PoseSample)

#: A stream silent for this many of its median periods (and at least GAP_MIN_S) is a gap.
GAP_PERIODS = 5.0
GAP_MIN_S = 0.2
#: At most this many gaps are listed per stream.
GAPS_LISTED = 3
#: A wheel turned this far from its first angle [rad] has started the motion.
MOTION_START_RAD = 0.02


@dataclass
class Streams:
    """The samples a replay uses, in stamp order, and what ordering them found."""

    wheels: List[WheelSample]
    gyro: List[GyroSample]
    truth: List[PoseSample]
    odometry: Dict[str, List[PoseSample]]
    rates_hz: Dict[str, float]
    notes: List[str] = field(default_factory=list)
    gyro_topic: str = 'imu'


@dataclass
class EstimateResult:
    """
    One estimator's end of the run (errors None without a measured end pose).

    ``track`` is ``(t_s, x_m, y_m, yaw_rad)`` at every wheel step. ``live`` is the last
    estimate the bag holds from the live node (``odom`` or ``odom/<mode>``) at a wheel
    stamp of the replay, and ``replayed`` the replay's pose at that same stamp: the two
    to compare (the live node's last message may be older than the bag's last wheels).
    """

    x_m: float
    y_m: float
    yaw_rad: float
    path_m: float
    error_m: Optional[float]
    error_deg: Optional[float]
    track: List[Tuple[float, float, float, float]]
    live: Optional[PoseSample] = None
    replayed: Optional[Tuple[float, float, float, float]] = None
    stats: Dict[str, Any] = field(default_factory=dict)


@dataclass
class ReplayResult:
    """What :func:`replay` gives: every estimator, the truth, the speed and the notes."""

    estimates: Dict[str, EstimateResult]
    truth: Optional[Pose2D]
    truth_source: str
    truth_track: List[Tuple[float, float]]
    duration_s: float
    wheel_updates: int
    gyro_updates: int
    estimator_wall_s: float
    rates_hz: Dict[str, float]
    notes: List[str]
    #: Samples each stream fed (``'wheels'``, ``'gyro'``) and how many were rejected.
    fed: Dict[str, int] = field(default_factory=dict)
    rejected: Dict[str, int] = field(default_factory=dict)
    #: The stamp the wheels first turn (the start of the motion), None when they never do.
    motion_start_s: Optional[float] = None
    #: Per estimator, its score against ``--reference`` (:func:`score_reference`).
    scores: Dict[str, TrackScore] = field(default_factory=dict)
    reference: List[Tuple[float, float, float]] = field(default_factory=list)
    reference_source: str = ''

    def unusable(self) -> List[str]:
        """Return a warning line per stream of which every sample was rejected."""
        return [f'every {kind} sample ({n}) was rejected by the estimators: that stream '
                'was unusable' for kind, n in self.fed.items()
                if n and self.rejected.get(kind, 0) >= n]

    @property
    def speed_x(self) -> float:
        """Stamp time replayed per wall second of the five estimators (real time = 1)."""
        return self.duration_s / self.estimator_wall_s if self.estimator_wall_s > 0 else \
            math.inf


def _cut_at_jump(samples: List[S], jump_back_s: float) -> Optional[float]:
    """Return the receive time after the last backward clock jump of a stream, or None."""
    newest = -math.inf
    cut = None
    for s in samples:
        if s.t_s < newest - jump_back_s:
            cut = s.recv_s
            newest = s.t_s
        newest = max(newest, s.t_s)
    return cut


def _in_order(samples: List[S], name: str, notes: List[str]) -> List[S]:
    """Sort a stream by stamp; drop duplicated stamps; note both."""
    late = 0
    newest = -math.inf
    for s in samples:
        if s.t_s < newest:
            late += 1
        newest = max(newest, s.t_s)
    ordered = sorted(samples, key=lambda s: s.t_s)
    kept: List[S] = []
    for s in ordered:
        if kept and s.t_s == kept[-1].t_s:
            continue
        kept.append(s)
    dup = len(ordered) - len(kept)
    if late:
        notes.append(f'{name}: {late} message(s) recorded after a newer stamp: put back '
                     'in stamp order')
    if dup:
        notes.append(f'{name}: {dup} message(s) with a duplicated stamp: dropped (as '
                     'ekf_node does)')
    return kept


def _median_period(samples: Sequence[S]) -> Optional[float]:
    steps = sorted(b.t_s - a.t_s for a, b in zip(samples, samples[1:]))
    return steps[len(steps) // 2] if steps else None


def _gaps(samples: Sequence[S], name: str, t0_s: float, notes: List[str]) -> None:
    period = _median_period(samples)
    if period is None:
        return
    limit = max(GAP_PERIODS * period, GAP_MIN_S)
    gaps = [(b.t_s - a.t_s, a, b) for a, b in zip(samples, samples[1:])
            if b.t_s - a.t_s > limit]
    if gaps:
        listed = ', '.join(f'{g:.2f} s at {a.t_s - t0_s:+.2f} s'
                           for g, a, _ in sorted(gaps, key=lambda g: -g[0])[:GAPS_LISTED])
        notes.append(f'{name}: {len(gaps)} gap(s) longer than {limit:.2f} s ({listed})')
    for g, a, b in gaps:
        recv_gap = b.recv_s - a.recv_s
        if g > 1.0 and recv_gap < 0.5 * g:
            notes.append(f'{name}: stamps jump forward by {g:.2f} s at {a.t_s - t0_s:+.2f} s '
                         f'while the bag times advance {recv_gap:.2f} s: a clock jump, seen '
                         'by the estimators as a gap')


def order_streams(run: RecordedRun, jump_back_s: float = 1.0) -> Streams:
    """
    Prepare a run's samples for the estimators (see the module docstring).

    A stamp more than ``jump_back_s`` older than the newest one of its stream is a clock
    that went back (a restarted simulation, a looped bag): as ``ekf_node`` would, the
    replay starts over there, and every stream keeps only what was recorded after it.
    """
    notes: List[str] = []
    wheels = [s for s in run.wheels if math.isfinite(s.t_s)
              and math.isfinite(s.left_rad) and math.isfinite(s.right_rad)]
    gyro = [s for s in run.gyro if math.isfinite(s.t_s) and math.isfinite(s.rate_rad_s)]
    dropped = len(run.wheels) - len(wheels) + len(run.gyro) - len(gyro)
    if dropped:
        notes.append(f'{dropped} message(s) with a NaN or infinite value: dropped')
    cuts = [c for c in (_cut_at_jump(wheels, jump_back_s), _cut_at_jump(gyro, jump_back_s))
            if c is not None]
    truth, odometry = run.truth, run.odometry
    if cuts:
        cut = max(cuts)
        before = len(wheels)
        wheels = [s for s in wheels if s.recv_s >= cut]
        gyro = [s for s in gyro if s.recv_s >= cut]
        truth = [s for s in truth if s.recv_s >= cut]
        odometry = {k: [s for s in v if s.recv_s >= cut] for k, v in odometry.items()}
        notes.append(f'the clock jumped back (restarted simulation or looped bag?) at bag '
                     f'time {cut:.3f} s: replayed from there, as ekf_node restarts; '
                     f'{before - len(wheels)} joint_states message(s) before it left out')
    if not wheels:
        raise ValueError('no joint_states sample left to replay')
    wheels = _in_order(wheels, 'joint_states', notes)
    gyro_name = run.gyro_topic or 'imu'
    gyro = _in_order(gyro, gyro_name, notes)
    t0 = wheels[0].t_s
    _gaps(wheels, 'joint_states', t0, notes)
    _gaps(gyro, gyro_name, t0, notes)
    rates = {}
    for name, samples in (('joint_states', wheels), (gyro_name, gyro)):
        period = _median_period(samples)
        if period:
            rates[name] = 1.0 / period
    if gyro and rates.get(gyro_name, 0.0) < rates.get('joint_states', 0.0):
        notes.append(f'{gyro_name} is slower than joint_states: the gyro heading is '
                     'interpolated between its samples')
    if gyro and (gyro[0].t_s > wheels[-1].t_s or gyro[-1].t_s < wheels[0].t_s):
        notes.append(f'{gyro_name} does not overlap joint_states in time (stamps from '
                     'another clock?): the gyro-aided estimators run on the encoders')
    ordered_truth = sorted(truth, key=lambda s: s.t_s)
    ordered_odom = {k: sorted(v, key=lambda s: s.t_s) for k, v in odometry.items()}
    return Streams(wheels, gyro, ordered_truth, ordered_odom, rates, notes, gyro_name)


def _nearest(samples: Sequence[PoseSample], t_s: float) -> PoseSample:
    return min(samples, key=lambda s: abs(s.t_s - t_s))


def truth_from_track(truth: Sequence[PoseSample], t_start_s: float, t_end_s: float,
                     notes: List[str]) -> Pose2D:
    """
    Return the true end pose relative to the true start pose (the estimators' origin).

    The samples nearest ``t_start_s`` and ``t_end_s`` are used; a note says when they
    are more than half a second away.
    """
    start, end = _nearest(truth, t_start_s), _nearest(truth, t_end_s)
    for s, t, what in ((start, t_start_s, 'first'), (end, t_end_s, 'last')):
        if abs(s.t_s - t) > 0.5:
            notes.append(f'ground_truth/odom has nothing within 0.5 s of the {what} wheel '
                         f'sample (nearest {s.t_s - t:+.2f} s away)')
    c, s_ = math.cos(start.yaw_rad), math.sin(start.yaw_rad)
    dx, dy = end.x_m - start.x_m, end.y_m - start.y_m
    return Pose2D(c * dx + s_ * dy, -s_ * dx + c * dy, wrap_angle(end.yaw_rad - start.yaw_rad))


def _last_common(live: Sequence[PoseSample],
                 track: Sequence[Tuple[float, float, float, float]]
                 ) -> Tuple[Optional[PoseSample], Optional[Tuple[float, float, float, float]]]:
    """Return the newest live sample stamped like a replayed step, and that step."""
    by_stamp = {round(t * 1e6): step for step in track for t in (step[0],)}
    for sample in reversed(live):
        step = by_stamp.get(round(sample.t_s * 1e6))
        if step is not None:
            return sample, step
    return None, None


def replay(streams: Streams, config: EstimatorConfig, truth: Optional[Pose2D] = None,
           primary_mode: str = 'ekf', modes: Sequence[str] = tuple(ESTIMATORS)
           ) -> ReplayResult:
    """
    Run ``modes`` over the streams and compare their ends with the measured end pose.

    ``truth`` is the measured end pose in the frame the robot started in; without it the
    ground truth track is used when the bag has one. ``primary_mode`` is the estimator
    the bag's ``odom`` topic came from (ekf_node's ``mode``), to pair live and replayed.
    """
    notes = list(streams.notes)
    use_angle = config.gyro_input != 'rate'   # 'auto': each sample's orientation if any
    without = sum(s.yaw_rad is None for s in streams.gyro)
    if config.gyro_input == 'auto' and without:
        notes.append(f'gyro_input auto: {without} of {len(streams.gyro)} IMU messages carry '
                     'no orientation: their angular_velocity.z is integrated')
    if config.gyro_input == 'angle' and streams.gyro \
            and any(s.yaw_rad is None for s in streams.gyro):
        notes.append('the IMU messages carry no orientation: the gyro rate is integrated '
                     "instead (gyro_input 'rate')")
        use_angle = False
        config = dc_replace(config, gyro_input='rate')
    estimators = {m: make_estimator(m, config) for m in modes}
    tracks: Dict[str, List[Tuple[float, float, float, float]]] = {m: [] for m in modes}
    events = [(s.t_s, 0, s) for s in streams.gyro] + [(s.t_s, 1, s) for s in streams.wheels]
    events.sort(key=lambda e: (e[0], e[1]))
    rejected = {'wheels': 0, 'gyro': 0}
    wheel_updates = gyro_updates = 0
    items = list(estimators.items())
    gyro_users = [est for est in estimators.values() if est.uses_gyro]
    buffer = StampOrderBuffer()
    started = time.perf_counter()

    def take(released: List[Released]) -> None:
        nonlocal wheel_updates, gyro_updates
        for r in released:
            kind = 'gyro' if r.kind == GYRO else 'wheels'
            try:
                if r.kind == GYRO:
                    gyro_updates += 1
                    for est in gyro_users:
                        est.update_gyro(r.t_s, yaw_rad=r.a, yaw_rate_rad_s=r.b)
                    continue
                wheel_updates += 1
                for name, est in items:
                    if est.update_wheels(r.t_s, r.a, r.b):
                        p = est.pose
                        tracks[name].append((r.t_s, p.x, p.y, p.yaw))
            except EstimatorError:
                rejected[kind] += 1

    # Each message as ekf_node takes it (gyro_input's one rule), on the bag's IMU topic.
    chooser = GyroInputChooser(config.gyro_input if use_angle else 'rate',
                               topic=streams.gyro_topic)
    for t_s, kind, sample in events:
        if kind == 0:
            how = chooser.take(streams.gyro_topic, sample.yaw_rad is not None)
            if how is None:
                continue
            take(buffer.push_gyro(t_s, sample.yaw_rad if how == 'angle' else None,
                                  None if how == 'angle' else sample.rate_rad_s))
        else:
            take(buffer.push_wheels(t_s, sample.left_rad, sample.right_rad))
    take(buffer.flush())
    wall_s = time.perf_counter() - started
    for kind, n in rejected.items():
        if n:
            notes.append(f'{n} {kind} sample(s) rejected by the estimators')
    t_first, t_last = streams.wheels[0].t_s, streams.wheels[-1].t_s
    source = 'none'
    truth_track: List[Tuple[float, float]] = []
    if truth is not None:
        source = 'measured (--truth)'
    elif streams.truth:
        truth = truth_from_track(streams.truth, t_first, t_last, notes)
        source = 'ground_truth/odom'
        start = _nearest(streams.truth, t_first)
        c, s_ = math.cos(start.yaw_rad), math.sin(start.yaw_rad)
        truth_track = [(c * (p.x_m - start.x_m) + s_ * (p.y_m - start.y_m),
                        -s_ * (p.x_m - start.x_m) + c * (p.y_m - start.y_m))
                       for p in streams.truth if t_first <= p.t_s <= t_last]
    estimates: Dict[str, EstimateResult] = {}
    for name, est in estimators.items():
        p = est.pose
        track = [(t_first, 0.0, 0.0, 0.0)] + tracks[name]
        path_m = sum(math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(track, track[1:]))
        err_m = err_deg = None
        if truth is not None:
            err_m = math.hypot(p.x - truth.x, p.y - truth.y)
            err_deg = abs(math.degrees(angle_diff(p.yaw, truth.yaw)))
        live, replayed = _last_common(streams.odometry.get(
            'odom' if name == primary_mode else name, []), tracks[name])
        estimates[name] = EstimateResult(p.x, p.y, p.yaw, path_m, err_m, err_deg, track,
                                         live, replayed, dict(est.stats))
        notes += [f'{name} warned at {e.t_s:.2f} s: {e.kind}: {e.text}' for e in est.events]
    return ReplayResult(estimates, truth, source, truth_track, t_last - t_first,
                        wheel_updates, gyro_updates, wall_s, streams.rates_hz, notes,
                        fed={'wheels': wheel_updates, 'gyro': gyro_updates if gyro_users
                             else 0},
                        rejected=rejected, motion_start_s=motion_start(streams.wheels))


def motion_start(wheels: Sequence[WheelSample]) -> Optional[float]:
    """Return the first stamp a wheel has turned :data:`MOTION_START_RAD`, None if never."""
    if not wheels:
        return None
    first = wheels[0]
    return next((w.t_s for w in wheels
                 if max(abs(w.left_rad - first.left_rad),
                        abs(w.right_rad - first.right_rad)) > MOTION_START_RAD), None)


def score_reference(result: ReplayResult, reference: Sequence[Tuple[float, float, float]],
                    source: str, align_s: Optional[float]) -> None:
    """
    Score every estimator of ``result`` against a position reference ``(t, x, y)``.

    :func:`navkf_ros.core.track_score.score_track` per estimator, aligned from the start
    of the motion (the first stamp a wheel turned); fills ``result.scores``. Raises
    ValueError when no reference stamp falls within the replayed run.
    """
    result.reference = list(reference)
    result.reference_source = source
    start = result.motion_start_s
    if start is None:
        start = next(iter(result.estimates.values())).track[0][0]
        result.notes.append('the wheels never turned: the alignment uses the whole run')
    for name, e in result.estimates.items():
        result.scores[name] = score_track([(t, x, y) for t, x, y, _ in e.track],
                                          reference, start, align_s)


def write_tracks_csv(result: ReplayResult, path: str) -> None:
    """
    Write every estimator's track at the wheel stamps as CSV.

    Columns ``t`` (the stamp [s]) then ``<estimator>_x``, ``_y``, ``_yaw`` [m, m, rad] in
    the frame the robot started in; a row per wheel stamp any estimator stepped at (an
    empty cell where an estimator did not step, e.g. a rejected sample).
    """
    names = list(result.estimates)
    by_t: Dict[float, Dict[str, Tuple[float, float, float]]] = {}
    for name in names:
        for t, x, y, yaw in result.estimates[name].track:
            by_t.setdefault(t, {})[name] = (x, y, yaw)
    with open(path, 'w') as fh:
        fh.write(','.join(['t'] + [f'{n}_{c}' for n in names for c in ('x', 'y', 'yaw')])
                 + '\n')
        for t in sorted(by_t):
            row = [f'{t:.9f}']
            for name in names:
                p = by_t[t].get(name)
                row += ['', '', ''] if p is None else [f'{v:.6f}' for v in p]
            fh.write(','.join(row) + '\n')


def own_odometry(run: RecordedRun, odom_frame: str = 'odom', base_frame: str = 'base_link'
                 ) -> Optional[str]:
    """
    Tell whether the bag's ``odom`` is ekf_node's; return a note when it is not (else None).

    ekf_node's (the only odometry ``live - replay`` may compare with) is recognised by
    what the recording holds: ``odom/<mode>`` siblings (``publish_comparison``), or
    ``odom`` in the frames ekf_node stamps (``odom_frame`` -> ``base_frame`` of the
    params). Any other ``odom`` (a robot's own driver, another filter) is foreign: the
    note says so and the caller leaves it out of the comparison.
    """
    frames = run.odom_frames.get('odom')
    if frames is None or len(run.odometry) > 1 or frames == (odom_frame, base_frame):
        return None
    return (f"odom in the bag is not ekf_node's ({frames[0]} -> {frames[1]}, no odom/<mode> "
            f'siblings; ekf_node publishes {odom_frame} -> {base_frame}): a foreign odometry '
            "(the robot's own driver?), left out of the live - replay column")
