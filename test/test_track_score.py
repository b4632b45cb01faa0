"""The reference scoring maths and the URDF wheel reader (pure, plain pytest)."""

import math

from bag_helpers import TURTLEBOT3_URDF
from navkf_ros.core.track_score import (
    geodetic_to_local, loop_closure, read_reference_csv, rigid_align_2d, score_track)
from navkf_ros.core.urdf_wheels import wheels_from_urdf
import pytest


def _moved(points, theta, tx, ty):
    c, s = math.cos(theta), math.sin(theta)
    return [(c * x - s * y + tx, s * x + c * y + ty) for x, y in points]


def test_rigid_alignment_recovers_a_known_transform():
    """Points rotated by 2 rad and moved: the alignment finds exactly that."""
    src = [(0.0, 0.0), (1.0, 0.2), (1.5, 1.0), (0.3, 2.0)]
    a = rigid_align_2d(src, _moved(src, 2.0, -1.0, 4.0))
    assert abs(a.theta_rad - 2.0) < 1e-12 and abs(a.tx_m + 1.0) < 1e-12
    assert abs(a.ty_m - 4.0) < 1e-12
    assert rigid_align_2d([(1.0, 1.0)], [(3.0, 0.0)]).apply(1.0, 1.0) == (3.0, 0.0)
    with pytest.raises(ValueError):
        rigid_align_2d([], [])


def test_score_of_a_track_off_by_a_constant_after_the_window():
    """Aligned on the first 5 s; 10 cm sideways afterwards: RMS, final, max as computed."""
    track = [(t * 0.1, 0.1 * t * 0.1, 0.0) for t in range(201)]          # 0..20 s, 1 m/20 s
    ref_local = [(t, x, (0.1 if t > 10.0 else 0.0)) for t, x, _ in track[::5]]
    ref = [(t,) + _moved([(x, y)], 0.5, 2.0, 1.0)[0] for t, x, y in ref_local]
    sc = score_track(track, ref, motion_start_s=0.0, align_s=5.0)
    assert sc.window == 'first 5 s of motion'
    assert abs(sc.alignment.theta_rad - 0.5) < 1e-9
    off = sum(1 for t, _, _ in ref if t > 10.0)
    assert abs(sc.rms_m - 0.1 * math.sqrt(off / len(ref))) < 1e-9
    assert abs(sc.final_m - 0.1) < 1e-9 and abs(sc.max_m - 0.1) < 1e-9
    assert abs(sc.loop_closure_m - 2.0) < 1e-12
    whole = score_track(track, ref, 0.0, None)
    assert whole.window == 'whole run' and whole.rms_m < sc.rms_m


def test_score_falls_back_to_the_whole_run_when_the_window_does_not_move():
    """No motion within the window: no rotation to fix there, the whole run is used."""
    track = [(float(t), 0.0 if t < 30 else t - 30.0, 0.0) for t in range(60)]
    ref = [(t, x + 5.0, y) for t, x, y in track]
    sc = score_track(track, ref, motion_start_s=0.0, align_s=20.0)
    assert sc.window.startswith('whole run') and sc.rms_m < 1e-9
    with pytest.raises(ValueError, match='no reference sample'):
        score_track(track, [(100.0, 0.0, 0.0)], 0.0)


def test_geodetic_to_local_metres():
    """One arc minute of latitude is about 1852 m; east shrinks with cos(latitude)."""
    east, north = geodetic_to_local(47.0 + 1 / 60, 8.0, 47.0, 8.0)
    assert east == 0.0 and abs(north - 1853.3) < 1.0
    east, north = geodetic_to_local(0.0, 1e-3, 0.0, 0.0)
    assert abs(east - 111.319) < 0.01 and north == 0.0
    assert loop_closure([(0, 0.0, 0.0), (1, 3.0, 4.0)]) == 5.0


def test_reference_csv():
    """A header, comments, an optional yaw column; a bad line is named."""
    text = 't,x,y,yaw\n# uwb\n2.0,1.0,2.0,0.1\n1.0,0.5,0.5\n'
    assert read_reference_csv(text) == [(1.0, 0.5, 0.5), (2.0, 1.0, 2.0)]
    with pytest.raises(ValueError, match='line 3'):
        read_reference_csv('t,x,y\n1,2,3\n1,2\n')
    with pytest.raises(ValueError, match='line 3'):
        read_reference_csv('t,x,y\n1,2,3\nx,y,z\n')


def test_turtlebot3_urdf_wheels():
    """The Burger: its wheel joints, radius 0.033 m, separation 0.160 m."""
    w = wheels_from_urdf(TURTLEBOT3_URDF)
    assert (w.left_joint, w.right_joint) == ('wheel_left_joint', 'wheel_right_joint')
    assert w.radius_m == 0.033 and abs(w.separation_m - 0.160) < 1e-12 and not w.problems


def test_urdf_sides_by_origin_and_ambiguity():
    """Two unnamed continuous joints: +y is left; three: no guess, a problem said."""
    joint = ('<joint name="{n}" type="continuous"><parent link="base"/><child link="{n}_l"/>'
             '<origin xyz="0 {y} 0"/></joint><link name="{n}_l"><visual><geometry>'
             '<cylinder radius="0.05" length="0.02"/></geometry></visual></link>')
    two = '<robot name="r"><link name="base"/>' + joint.format(n='a', y=-0.2) + \
        joint.format(n='b', y=0.2) + '</robot>'
    w = wheels_from_urdf(two)
    assert (w.left_joint, w.right_joint, w.radius_m) == ('b', 'a', 0.05)
    assert abs(w.separation_m - 0.4) < 1e-12
    three = two.replace('</robot>', joint.format(n='c', y=0.0) + '</robot>')
    w = wheels_from_urdf(three)
    assert w.left_joint is None and 'no unambiguous pair' in w.problems[0]
    assert 'not a readable URDF' in wheels_from_urdf('<robot').problems[0]
