"""
Scoring an estimated track against a position reference: rigid 2-D alignment and errors.

Pure maths (no rclpy, no bag), used by ``navkf_replay --reference``:

* :func:`rigid_align_2d`: the rotation and translation that put one set of planar points
  best (least squares) on another (the 2-D Kabsch / Umeyama solution, no scale);
* :func:`score_track`: an estimator's track, interpolated at the reference's stamps,
  aligned over the first ``align_s`` seconds of motion (or the whole run), and its RMS,
  final and maximum position error, and its loop-closure distance (end to start);
* :func:`geodetic_to_local`: latitude / longitude to local east / north metres around a
  first fix (the WGS84 ellipsoid's radii of curvature there), for a NavSatFix reference.

The estimators start at the origin facing +x, a reference (UWB, GNSS, motion capture)
has its own frame: the alignment finds the one rigid transform between them, so only the
shape of the track is scored, not the arbitrary frames. With ``align_s`` only the start
of the run fixes the transform, and the drift after it shows as error, as a user
comparing dead reckoning with a reference expects.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Optional, Sequence, Tuple

#: WGS84 semi-major axis [m] and first eccentricity squared.
WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3
#: The alignment needs points spread at least this far [m] to fix a rotation.
MIN_SPREAD_M = 0.05

Point = Tuple[float, float, float]   # t_s, x_m, y_m


@dataclass(frozen=True)
class Alignment:
    """``p_ref = R(theta) p_est + (tx, ty)``."""

    theta_rad: float
    tx_m: float
    ty_m: float

    def apply(self, x: float, y: float) -> Tuple[float, float]:
        """Return a point of the estimate's frame in the reference's frame."""
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        return c * x - s * y + self.tx_m, s * x + c * y + self.ty_m


@dataclass(frozen=True)
class TrackScore:
    """One estimator against the reference (errors in metres; pairs: points compared)."""

    rms_m: float
    final_m: float
    max_m: float
    loop_closure_m: float
    pairs: int
    aligned_pairs: int
    alignment: Alignment
    window: str


def rigid_align_2d(source: Sequence[Tuple[float, float]],
                   target: Sequence[Tuple[float, float]]) -> Alignment:
    """
    Return the rigid transform (no scale) that maps ``source`` best onto ``target``.

    Least squares over paired points. With one pair (or points all at one place) the
    rotation is undetermined and taken as 0. Raises ValueError without a pair.
    """
    n = len(source)
    if n == 0 or n != len(target):
        raise ValueError(f'need as many source as target points, at least one (got {n} and '
                         f'{len(target)})')
    sx = sum(p[0] for p in source) / n
    sy = sum(p[1] for p in source) / n
    tx = sum(p[0] for p in target) / n
    ty = sum(p[1] for p in target) / n
    a = b = 0.0   # sum of dot and cross products of the centred pairs
    for (px, py), (qx, qy) in zip(source, target):
        px, py, qx, qy = px - sx, py - sy, qx - tx, qy - ty
        a += px * qx + py * qy
        b += px * qy - py * qx
    theta = math.atan2(b, a) if (a or b) else 0.0
    c, s = math.cos(theta), math.sin(theta)
    return Alignment(theta, tx - (c * sx - s * sy), ty - (s * sx + c * sy))


def interpolate(track: Sequence[Point], t_s: float) -> Optional[Tuple[float, float]]:
    """Return the track's position at ``t_s`` (linear), None outside its time span."""
    if not track or t_s < track[0][0] or t_s > track[-1][0]:
        return None
    i = _bisect(track, t_s)
    if i < len(track) and track[i][0] == t_s:
        return track[i][1], track[i][2]
    a, b = track[i - 1], track[i]
    f = (t_s - a[0]) / (b[0] - a[0])
    return a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])


def _bisect(track: Sequence[Point], t_s: float) -> int:
    lo, hi = 0, len(track)
    while lo < hi:
        mid = (lo + hi) // 2
        if track[mid][0] < t_s:
            lo = mid + 1
        else:
            hi = mid
    return lo


def _spread(points: Sequence[Tuple[float, float]]) -> float:
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    return math.hypot(max(xs) - min(xs), max(ys) - min(ys))


def score_track(track: Sequence[Point], reference: Sequence[Point],
                motion_start_s: float, align_s: Optional[float] = 20.0) -> TrackScore:
    """
    Score an estimated track (``(t, x, y)`` in stamp order) against a reference track.

    The estimate is interpolated at every reference stamp inside its span. The
    alignment uses the pairs up to ``motion_start_s + align_s`` (the standstill before
    the motion and its first ``align_s`` seconds); ``align_s`` None, or a window whose
    points span less than :data:`MIN_SPREAD_M` (no rotation to fix), uses every pair,
    which ``window`` says. Raises ValueError when no reference stamp falls in the track.
    """
    pairs = []
    for t, rx, ry in reference:
        est = interpolate(track, t)
        if est is not None:
            pairs.append((t, est, (rx, ry)))
    if not pairs:
        raise ValueError('no reference sample within the time span of the track')
    window = 'whole run'
    chosen = pairs
    if align_s is not None:
        early = [p for p in pairs if p[0] <= motion_start_s + align_s]
        if len(early) >= 2 and _spread([p[1] for p in early]) >= MIN_SPREAD_M:
            chosen = early
            window = f'first {align_s:g} s of motion'
        else:
            window = (f'whole run (the first {align_s:g} s of motion span less than '
                      f'{MIN_SPREAD_M * 100:.0f} cm)')
    align = rigid_align_2d([p[1] for p in chosen], [p[2] for p in chosen])
    errors = []
    for _, (ex, ey), (rx, ry) in pairs:
        ax, ay = align.apply(ex, ey)
        errors.append(math.hypot(ax - rx, ay - ry))
    start, end = track[0], track[-1]
    return TrackScore(
        rms_m=math.sqrt(sum(e * e for e in errors) / len(errors)), final_m=errors[-1],
        max_m=max(errors), loop_closure_m=math.hypot(end[1] - start[1], end[2] - start[2]),
        pairs=len(pairs), aligned_pairs=len(chosen), alignment=align, window=window)


def loop_closure(reference: Sequence[Point]) -> float:
    """Return the distance from a track's first to its last point [m]."""
    return math.hypot(reference[-1][1] - reference[0][1], reference[-1][2] - reference[0][2])


def geodetic_to_local(lat_deg: float, lon_deg: float, lat0_deg: float,
                      lon0_deg: float) -> Tuple[float, float]:
    """
    Return ``(east, north)`` [m] of a fix relative to an origin fix.

    The local tangent plane at the origin with the WGS84 radii of curvature there
    (meridian and prime vertical): within a few kilometres the error is well under a
    centimetre per 100 m, below any GNSS's noise.
    """
    phi = math.radians(lat0_deg)
    w = math.sqrt(1.0 - WGS84_E2 * math.sin(phi) ** 2)
    meridian = WGS84_A * (1.0 - WGS84_E2) / w ** 3
    normal = WGS84_A / w
    east = math.radians(lon_deg - lon0_deg) * normal * math.cos(phi)
    north = math.radians(lat_deg - lat0_deg) * meridian
    return east, north


def read_reference_csv(text: str) -> List[Tuple[float, float, float]]:
    """
    Parse a reference CSV: rows ``t,x,y[,yaw]`` (a header line and ``#`` comments skipped).

    Returns ``(t, x, y)``; raises ValueError naming the first bad line.
    """
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith('#'):
            continue
        cells = [c.strip() for c in line.split(',')]
        try:
            values = [float(c) for c in cells]
        except ValueError:
            if not out:
                continue   # a header line before the first row
            raise ValueError(f'line {n}: not numbers: {line!r}') from None
        if len(values) not in (3, 4) or not all(math.isfinite(v) for v in values):
            raise ValueError(f'line {n}: expected t,x,y[,yaw] (finite numbers), got {line!r}')
        out.append((values[0], values[1], values[2]))
    if not out:
        raise ValueError('no t,x,y row')
    out.sort(key=lambda p: p[0])
    return out
