"""UMBmark (navkf_ros.core.calibration.umbmark): E_d and E_b of the simulated robot."""

from calibration_sim import make_sim, relative_error, run_script
from navkf_ros.core.calibration.motion import square_path
from navkf_ros.core.calibration.umbmark import (
    borenstein_formulas, square_end_error, umbmark)
from navkf_ros.sim.wiring_faults import FloorOracle
import pytest

SIDE_M = 1.0
B = 0.16


def end_errors(sim_kwargs, clockwise, runs=1):
    """Run the square ``runs`` times; return the end errors measured on the floor."""
    errors = []
    for run in range(runs):
        sim = make_sim(seed=run + 1, **sim_kwargs)
        oracle = FloorOracle()
        oracle.mark(sim.pose)
        result = run_script(sim, square_path(SIDE_M, clockwise))
        x, y, _ = oracle.measure(result.true_pose)
        errors.append((x - result.odometry_pose.x, y - result.odometry_pose.y))
    return errors


@pytest.mark.parametrize('e_d, e_b', [(1.003, 1.01), (0.995, 0.99), (1.0, 1.02),
                                      (1.004, 1.0)])
def test_umbmark_recovers_the_simulated_e_d_and_e_b_to_0_1_percent(e_d, e_b):
    """Both directions on the simulator, read off the floor: E_d, E_b within 0.1 %."""
    kwargs = {'e_d': e_d, 'e_b': e_b}
    result = umbmark(end_errors(kwargs, True), end_errors(kwargs, False), SIDE_M, B)
    assert relative_error(result.e_d, e_d) < 1e-3
    assert relative_error(result.e_b, e_b) < 1e-3
    # The multipliers make the wheels the true ones (mean radius kept).
    assert result.right_wheel_radius_multiplier / result.left_wheel_radius_multiplier == \
        pytest.approx(result.e_d)
    assert result.left_wheel_radius_multiplier + result.right_wheel_radius_multiplier == \
        pytest.approx(2.0)


def test_with_slip_the_mean_of_five_runs_still_recovers_e_b():
    """Random slip spreads the ends; the centres of gravity of 5 runs keep E_b to 0.1 %."""
    kwargs = {'e_d': 1.002, 'e_b': 1.01, 'slip': 1e-8}
    result = umbmark(end_errors(kwargs, True, 5), end_errors(kwargs, False, 5), SIDE_M, B)
    assert relative_error(result.e_b, 1.01) < 1e-3
    assert relative_error(result.e_d, 1.002) < 1e-3


def test_the_published_formulas_are_the_first_order_answer():
    """On the exact 4 m square, the formulas are only near (E_b); the refinement is exact."""
    cw = square_end_error(1.003, 1.01, 4.0, B, True)
    ccw = square_end_error(1.003, 1.01, 4.0, B, False)
    e_d, e_b = borenstein_formulas(cw, ccw, 4.0, B)
    assert e_d == pytest.approx(1.003, rel=1e-3)
    assert e_b == pytest.approx(1.01, rel=1e-2)   # first order: the E_d cross term
    result = umbmark([cw], [ccw], 4.0, B)
    assert result.e_d == pytest.approx(1.003, rel=1e-9)
    assert result.e_b == pytest.approx(1.01, rel=1e-9)
    # A perfect robot closes the square both ways.
    assert square_end_error(1.0, 1.0, 4.0, B, True) == pytest.approx((0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize('cw, ccw, fragment', [
    ([], [(0.0, 0.0)], 'no runs'),
    ([(float('nan'), 0.0)], [(0.0, 0.0)], 'finite'),
    ([(0.0, 3.0)], [(0.0, 3.0)], 'far from 1'),
])
def test_bad_end_errors_are_refused(cw, ccw, fragment):
    """No runs, a NaN, or ends that are no calibration: a clear error."""
    with pytest.raises(ValueError, match=fragment):
        umbmark(cw, ccw, SIDE_M, B)
