"""A wheel's step response and the calibration overlay (pure: no ROS)."""

import math

from navkf_ros.core.calibration.overlay import OverlayError, write_overlay
from navkf_ros.core.calibration.step_response import (
    smallest_moving_command, step_response)
from navkf_ros.core.params_file import load, ParamsFileError, read_parameters
from navkf_ros.sim.simulator import MotorModel, OdometryErrorModel, RobotSimulator
import pytest
import yaml


def first_order_step(tau_s, command_rad_s=5.0, period_s=0.005, seconds=1.0):
    """Return (times, left wheel angles) of a step on a first-order wheel (no accel limit)."""
    sim = RobotSimulator(motor=MotorModel(tau_s, math.inf), errors=OdometryErrorModel.ideal())
    sim.set_wheel_targets(command_rad_s, 0.0)
    times, angles = [0.0], [0.0]
    for k in range(int(seconds / period_s)):
        sim.advance(period_s)
        times.append((k + 1) * period_s)
        angles.append(sim.wheel_angles_rad[0])
    return times, angles


@pytest.mark.parametrize('tau_s', [0.05, 0.1])
def test_the_rise_time_of_a_first_order_wheel_is_tau_ln_9(tau_s):
    """10 % to 90 % of a first-order lag is tau ln 9; no steady-state error, no overshoot."""
    resp = step_response(*first_order_step(tau_s), 5.0)
    assert resp.rise_time_s == pytest.approx(tau_s * math.log(9.0), abs=0.006)
    assert abs(resp.steady_state_error) < 0.01
    assert resp.overshoot < 0.01


def test_a_wheel_that_never_gets_there_has_no_rise_time_and_a_large_error():
    """A wheel at half its command: rise time None, steady-state error -50 %."""
    times = [0.01 * k for k in range(100)]
    resp = step_response(times, [2.5 * t for t in times], 5.0)
    assert resp.rise_time_s is None
    assert resp.steady_state_error == pytest.approx(-0.5)


def test_the_smallest_moving_command_ignores_the_ones_that_did_not_move():
    """Commands tried from rest: the smallest one that moved the wheel forward."""
    trials = [(0.5, 0.0), (1.0, 0.01), (1.5, 0.4), (2.0, 0.9), (-1.5, -0.3)]
    assert smallest_moving_command(trials) == 1.5
    assert smallest_moving_command([(0.5, 0.0), (1.0, -0.5)]) is None


def test_the_overlay_merges_and_keeps_what_this_run_did_not_measure(tmp_path):
    """Two runs into one file: the second keeps the first's values and replaces its own."""
    path = str(tmp_path / 'calibration.yaml')
    write_overlay(path, {'/**': {'wheel_separation': 0.1616},
                         'ekf_node': {'wheelbase_scale_std': 0.0005}}, 'spin test')
    write_overlay(path, {'/**': {'left_wheel_radius_multiplier': 0.9985,
                                 'wheel_separation': 0.1617},
                         'gyro_driver': {'scale': 0.995}})
    params = load(path)
    assert params == {'/**': {'wheel_separation': 0.1617,
                              'left_wheel_radius_multiplier': 0.9985},
                      'ekf_node': {'wheelbase_scale_std': 0.0005},
                      'gyro_driver': {'scale': 0.995}}
    with open(path) as f:
        text = f.read()
    assert text.startswith('# navkf_setup')
    assert list(yaml.safe_load(text))[0] == '/**'
    # The previous content is kept beside it.
    assert load(path + '.bak')['/**']['wheel_separation'] == 0.1616


def test_later_params_files_win_and_a_node_block_wins_over_all_nodes(tmp_path):
    """robot.yaml then calibration.yaml, as --params-file takes them."""
    robot, overlay = tmp_path / 'robot.yaml', tmp_path / 'calibration.yaml'
    robot.write_text('/**:\n  ros__parameters:\n    wheel_separation: 0.16\n'
                     '    wheel_radius: 0.033\ngyro_driver:\n  ros__parameters:\n'
                     '    scale: 1.0\n    invert: true\n')
    write_overlay(str(overlay), {'/**': {'wheel_separation': 0.1616},
                                 'gyro_driver': {'scale': 0.99}})
    values = read_parameters([str(robot), str(overlay)], 'gyro_driver')
    assert values == {'wheel_separation': 0.1616, 'wheel_radius': 0.033, 'scale': 0.99,
                      'invert': True}


@pytest.mark.parametrize('text', ['- a list\n', 'node: 3\n', 'node:\n  params: {}\n',
                                  '{unclosed'])
def test_a_file_that_is_not_a_params_file_is_refused_and_left_alone(tmp_path, text):
    """A bad overlay is an error naming the file; it is not overwritten."""
    path = tmp_path / 'calibration.yaml'
    path.write_text(text)
    with pytest.raises(ParamsFileError, match='calibration.yaml'):
        write_overlay(str(path), {'/**': {'wheel_separation': 0.1616}})
    assert path.read_text() == text


def test_a_non_finite_value_is_never_written(tmp_path):
    """A NaN is refused before anything is written."""
    path = tmp_path / 'calibration.yaml'
    with pytest.raises(OverlayError, match='nan'):
        write_overlay(str(path), {'/**': {'wheel_separation': math.nan}})
    assert not path.exists()


def test_the_allan_plot_is_a_png_and_the_findings_table_has_every_row(tmp_path):
    """navkf_setup's outputs: a PNG of the Allan deviation, one table row per finding."""
    from navkf_ros.core.calibration.gyro import allan_deviation
    from navkf_ros.core.calibration.wiring_findings import Finding
    from navkf_ros.tools.calibration_cli.report import findings_table, params_of, write_allan_plot
    import numpy as np
    taus, adev = allan_deviation(np.random.default_rng(2).normal(0.0, 1e-3, 5000), 0.01)
    path = tmp_path / 'allan.png'
    write_allan_plot(str(path), taus, adev, 'test')
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    findings = [Finding('gyro sign', 'fault', 'inverted', {'gyro_driver': {'invert': False}}),
                Finding('left step', 'info', 'rise time 100 ms')]
    table = findings_table(findings).splitlines()
    assert len(table) == 4 and 'FAULT' in table[2] and 'INFO' in table[3]
    assert params_of(findings) == {'gyro_driver': {'invert': False}}
