"""The quadratic-curve law and the pure-pursuit baseline, including the singular cases."""

import math

from hypothesis import assume, given
from hypothesis import strategies as st
from navkf_ros.core.controller.pure_pursuit import pure_pursuit_curvature, pure_pursuit_law
from navkf_ros.core.controller.quadratic_curve import (
    quadratic_curve_curvature, quadratic_curve_law)
import pytest

V_MAX = 0.3
DEG = math.pi / 180.0


def test_published_formulas():
    """A = e_y / e_x^2, kappa = 2A, v = v_max / (1 + |A|), w = 2 A v."""
    cmd = quadratic_curve_law(0.5, 0.1, V_MAX)
    a = 0.1 / 0.25
    assert cmd.curve_coefficient == pytest.approx(a)
    assert cmd.curvature_1_m == pytest.approx(2 * a)
    assert cmd.v_m_s == pytest.approx(V_MAX / (1 + a))
    assert cmd.w_rad_s == pytest.approx(2 * a * V_MAX / (1 + a))
    assert not cmd.rotate_in_place


def test_target_straight_ahead_drives_straight_at_full_speed():
    """No lateral error: no turn, v_max."""
    cmd = quadratic_curve_law(0.4, 0.0, V_MAX)
    assert cmd.v_m_s == V_MAX and cmd.w_rad_s == 0.0


@pytest.mark.parametrize('e_y', [0.3, -0.3])
@pytest.mark.parametrize('e_x', [0.0, 1e-12, -1e-12, 0.01])
def test_target_beside_the_robot_turns_in_place_toward_it(e_x, e_y):
    """The singular case e_x -> 0: a turn in place with the target's sign, no division."""
    cmd = quadratic_curve_law(e_x, e_y, V_MAX)
    assert cmd.rotate_in_place and cmd.v_m_s == 0.0
    assert math.copysign(1.0, cmd.w_rad_s) == math.copysign(1.0, e_y)
    assert all(math.isfinite(v) for v in cmd)


def test_target_behind_turns_in_place_unless_reverse_is_allowed():
    """Behind and slightly left: turn left in place; with reverse: back up on the curve."""
    cmd = quadratic_curve_law(-0.5, 0.1, V_MAX)
    assert cmd.rotate_in_place and cmd.w_rad_s > 0.0
    back = quadratic_curve_law(-0.5, 0.1, V_MAX, allow_reverse=True)
    a = 0.1 / 0.25
    assert not back.rotate_in_place
    assert back.v_m_s == pytest.approx(-V_MAX / (1 + a))
    # The published w = 2 A v with the signed v: backing toward a target on the left
    # turns the robot clockwise (its back swings left).
    assert back.w_rad_s == pytest.approx(2 * a * back.v_m_s)
    assert back.w_rad_s < 0.0


def test_pure_pursuit_curvature():
    """Pure pursuit: kappa = 2 e_y / d^2, the circle through the robot and the target."""
    kappa, a = pure_pursuit_curvature(0.3, 0.4)
    assert kappa == pytest.approx(2 * 0.4 / 0.25) and a == pytest.approx(kappa / 2)
    cmd = pure_pursuit_law(0.3, 0.4, V_MAX)
    assert cmd.w_rad_s == pytest.approx(cmd.curvature_1_m * cmd.v_m_s)


def test_curvature_functions_refuse_a_target_they_cannot_handle():
    """Called directly, the bare formulas raise instead of dividing by zero."""
    with pytest.raises(ValueError):
        quadratic_curve_curvature(0.0, 1.0)
    with pytest.raises(ValueError):
        pure_pursuit_curvature(0.0, 0.0)
    with pytest.raises(ValueError):
        quadratic_curve_law(math.nan, 0.0, V_MAX)


targets = st.tuples(st.floats(-5, 5), st.floats(-5, 5))


@given(target=targets, reverse=st.booleans())
def test_yaw_rate_bounded_by_twice_v_max(target, reverse):
    """|w| <= 2 v_max by construction, and every output is finite."""
    cmd = quadratic_curve_law(*target, V_MAX, allow_reverse=reverse)
    assert all(math.isfinite(v) for v in cmd)
    if not cmd.rotate_in_place:
        assert abs(cmd.w_rad_s) <= 2 * V_MAX + 1e-12
        assert abs(cmd.v_m_s) <= V_MAX


@given(e_x=st.floats(0.05, 3.0), e_y=st.floats(-3.0, 3.0))
def test_quadratic_curve_steers_harder_than_pure_pursuit(e_x, e_y):
    """kappa_qc / kappa_pp = 1 / cos^2(bearing) (spec section 4)."""
    assume(abs(e_y) > 1e-6 and abs(math.atan2(e_y, e_x)) < 60 * DEG)
    k_qc, _ = quadratic_curve_curvature(e_x, e_y)
    k_pp, _ = pure_pursuit_curvature(e_x, e_y)
    bearing = math.atan2(e_y, e_x)
    assert k_qc / k_pp == pytest.approx(1.0 / math.cos(bearing) ** 2, rel=1e-9)
