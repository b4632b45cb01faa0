"""The table2 ranking on a few seeded runs, and both benchmark commands on tiny workloads."""

import os

from navkf_ros.bench import cli
from navkf_ros.bench.filter_cost import measure
from navkf_ros.bench.table2 import (
    calibrate, check_targets, format_tables, run_benchmark, SCENARIOS, simulate_run,
    spin_test, SPIN_WHEELBASE_STD, summarise)
from navkf_ros.sim.error_models import ErrorModel
from navkf_ros.sim.simulator import OdometryErrorModel, RobotGeometry
import pytest

pytestmark = [pytest.mark.slow(seconds=41)]

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_YAML = os.path.join(REPO, 'params', 'error_model_default.yaml')
HARSH_YAML = os.path.join(REPO, 'params', 'error_model_harsh.yaml')


def positions(yaml_path, runs=4, seed=1):
    """Mean final position error [cm] per scenario and column, spin-calibrated as the CLI."""
    model = ErrorModel.load(yaml_path)
    config, spin = calibrate(model, model.estimator_config(), seed)
    summary = summarise(run_benchmark(runs, seed, model, config,
                                      separation_m=spin.separation_m))
    return {key: {c: v[0] for c, v in t['position_cm'].items()} for key, t in summary.items()}


def assert_ekf_within(pos, **factors):
    """Assert, per scenario, EKF error <= factor x the named column's error."""
    for key, p in pos.items():
        for column, factor in factors.items():
            assert p['ekf'] <= factor * p[column], (key, column, p['ekf'], p[column])


@pytest.mark.timeout(120)
def test_ranking_under_the_default_model():
    """
    The CruizCore-class gyro: fusion beats odometry by far; the EKF is the best fusion.

    Where the EKF and the raw gyro tie (the gyro's own bias is below what a stop can
    resolve; the scale factor cannot be told from the wheelbase) a few runs only show
    a tie, so that comparison has a 10 % margin.
    """
    pos = positions(DEFAULT_YAML)
    # The spin-calibrated wheelbase tells the gyro's scale: near the floor everywhere.
    assert_ekf_within(pos, encoder=0.25, kf=0.2, gyrodometry=0.2, gyro=1.1, perfect=1.2)
    for key, p in pos.items():
        assert p['perfect'] < p['gyro'] * 1.01, key


@pytest.mark.timeout(120)
def test_ranking_under_the_harsh_model():
    """A worse gyro: its bias ruins gyro substitution, the EKF learns it at the start."""
    pos = positions(HARSH_YAML)
    # A 2 % scale error learned in one 45 deg turn; the bias from 30 s standing.
    assert_ekf_within(pos, encoder=0.25, gyro=0.2, kf=0.5, gyrodometry=1.1, perfect=1.3)


def test_spin_test_finds_the_wheelbase_the_encoders_heading_needs():
    """10 turns by odometry, the mark read to 0.5 deg: b / radius scale to 0.05 %."""
    model = ErrorModel()
    nominal = RobotGeometry().wheel_separation_m
    wanted = nominal * model.odometry.e_b / model.odometry.radius_scale
    for seed in (1, 2, 3):
        spin = spin_test(model, seed)
        assert spin.odometry_turn_rad == pytest.approx(20.0 * 3.14159265, rel=0.002)
        assert spin.separation_m == pytest.approx(wanted, rel=0.0005)
        assert abs(spin.separation_m - nominal) > 0.01 * nominal   # it did correct
    exact = spin_test(model, 1, read_std_rad=0.0)
    assert exact.separation_m == pytest.approx(wanted, rel=0.0001)
    # The wheel diameter ratio does not enter a turn in place.
    other = ErrorModel(odometry=OdometryErrorModel(e_d=1.01))
    assert spin_test(other, 1, read_std_rad=0.0).separation_m == pytest.approx(
        nominal * other.odometry.e_b / other.odometry.radius_scale, rel=0.0002)


@pytest.mark.timeout(120)
def test_without_calibration_no_estimator_tells_the_gyro_scale_from_the_wheelbase():
    """
    Uncalibrated, scenario 2's one 45 deg turn is over-read by both sensors.

    The EKF then stays near the raw gyro (it splits the disagreement by the priors), far
    from the perfect-heading floor it reaches after the spin test.
    """
    model = ErrorModel()
    uncalibrated = summarise(run_benchmark(3, 1, model, model.estimator_config(),
                                           scenarios=(1,)))['sim2']['position_cm']
    config, spin = calibrate(model, model.estimator_config(), 1)
    assert config.wheelbase_scale_std == SPIN_WHEELBASE_STD
    calibrated = summarise(run_benchmark(3, 1, model, config, scenarios=(1,),
                                         separation_m=spin.separation_m))['sim2']['position_cm']
    assert uncalibrated['ekf'][0] > 1.5 * uncalibrated['perfect'][0]
    assert uncalibrated['ekf'][0] > 0.7 * uncalibrated['gyro'][0]
    assert calibrated['ekf'][0] < 0.6 * uncalibrated['ekf'][0]


def test_runs_are_reproducible_and_follow_the_path():
    """A seed gives the same numbers; the trace starts at the origin and ends at the goal."""
    a = simulate_run(SCENARIOS[2], 11, record=True)
    b = simulate_run(SCENARIOS[2], 11)
    assert a.position_error_m == b.position_error_m
    truth = a.trace['true']
    assert truth[0][:2] == (0.0, 0.0)
    assert truth[-1][0] == pytest.approx(3.0, abs=0.02) and abs(truth[-1][1]) < 0.02


def test_error_model_files_and_bad_keys():
    """Both shipped models load; a typo in a key is an error naming it."""
    default = ErrorModel.load(DEFAULT_YAML)
    assert default.odometry == ErrorModel().odometry and default.gyro == ErrorModel().gyro
    harsh = ErrorModel.load(HARSH_YAML)
    assert harsh.gyro.scale_factor_error > default.gyro.scale_factor_error
    assert harsh.gyro.bias_rad_s > default.gyro.bias_rad_s
    assert harsh.estimator_config().gyro_scale_std == pytest.approx(0.02)
    for bad, fragment in (({'odometry': {'e_dd': 1.0}}, 'e_dd'),
                          ({'gyro': {'bias': 1.0}}, 'bias'),
                          ({'estimator': {'gyro_noise': 1.0}}, 'gyro_noise'),
                          ({'wheels': {}}, 'wheels')):
        with pytest.raises(ValueError, match=fragment):
            ErrorModel.from_mapping(bad)


def test_targets_and_table_format():
    """The markdown table has one row per scenario and every column; targets are listed."""
    results = run_benchmark(1, 5, workers=1)
    summary = summarise(results)
    text = format_tables(summary, 1)
    assert text.count('| 1: (0, 0, 0) -> (1000 cm, 0, 0) |') == 2
    assert 'perfect heading' in text and 'paper KF' in text and '(1.00)' in text
    names = [name for name, _, _ in check_targets(summary)]
    assert len(names) == 15 and 'sim2: ekf <= 1.2 x perfect heading' in names


@pytest.mark.timeout(120)
def test_table2_command_runs_with_a_tiny_workload(tmp_path, capsys):
    """navkf_bench table2 --runs 1 with two workers, the harsh model and a plot."""
    png = tmp_path / 'table2.png'
    rc = cli.main(['table2', '--runs', '1', '--workers', '2', '--no-progress',
                   '--error-model', HARSH_YAML, '--plot', str(png)])
    out = capsys.readouterr().out
    assert rc == 0
    assert 'Table 2 (final position error, cm)' in out
    assert 'Targets (position error means):' in out
    assert png.exists() and png.stat().st_size > 10000


def test_table2_command_rejects_a_bad_error_model(tmp_path, capsys):
    """A model file with an unknown key ends the command with exit code 2."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text('gyro:\n  bias_deg_s: 1.0\n')
    assert cli.main(['table2', '--runs', '1', '--error-model', str(bad)]) == 2
    assert 'bias_deg_s' in capsys.readouterr().err


def test_filter_cost_command_runs_with_a_tiny_workload(capsys):
    """navkf_bench filter_cost prints one row per estimator and the target line."""
    assert cli.main(['filter_cost', '--cycles', '300']) == 0
    out = capsys.readouterr().out
    for mode in ('encoder', 'gyro', 'gyrodometry', 'kf', 'ekf'):
        assert f'| {mode} |' in out
    assert 'ekf median <= 50 us' in out
    rate = measure(100, modes=('ekf',), gyro_input='rate')
    assert rate['ekf'][0] > 0.0 and rate['ekf'][1] >= rate['ekf'][0]
