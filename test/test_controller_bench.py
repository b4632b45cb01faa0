"""``navkf_bench tracking`` runs end to end on a tiny workload and prints its table."""

import os

from navkf_ros.bench import cli
from navkf_ros.bench.tracking import run_scenario, scenarios
import pytest


@pytest.mark.timeout(120)
def test_tracking_bench_tiny_workload(capsys, tmp_path):
    """Two scaled-down scenarios, both laws: a markdown table, targets and a PNG."""
    png = os.path.join(str(tmp_path), 'paths.png')
    rc = cli.main(['tracking', '--scale', '0.1', '--scenarios', 'paper_2', 'offset',
                   '--poses', 'truth', '--plot', png])
    out = capsys.readouterr().out
    assert rc == 0
    assert '| scenario | law | pose | status |' in out
    rows = [line for line in out.splitlines() if line.startswith('| paper_2 ')
            or line.startswith('| offset ')]
    assert len(rows) == 4 and all('| succeeded |' in r for r in rows)
    assert 'offset/truth: quadratic curve cross-track RMS <= pure pursuit' in out
    assert os.path.getsize(png) > 1000


def test_tracking_bench_rejects_a_bad_scale(capsys):
    """A non-positive scale is an error exit, not a hang."""
    assert cli.main(['tracking', '--scale', '0', '--poses', 'truth']) == 2
    assert '--scale' in capsys.readouterr().out


@pytest.mark.timeout(60)
def test_estimated_pose_source_closes_the_loop():
    """With an estimator as the pose source the goal is reached in the estimated pose."""
    pytest.importorskip('navkf_ros.core.estimators')
    r = run_scenario(scenarios(0.2)['paper_2'], pose_source='gyro')
    assert r.status == 'succeeded'
    assert r.err_xy_m <= 0.01
    # The true pose differs from the estimate: the loop really used the estimator.
    assert r.true_err_xy_m != r.err_xy_m


@pytest.mark.timeout(120)
def test_turning_grid_report_runs(capsys):
    """``--turning-grid`` on a tiny grid: the pass count and the worst-case table."""
    rc = cli.main(['tracking', '--turning-grid', '--grid-distances', '0.5',
                   '--grid-step', '180', '--check'])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert 'turning grid: 4/4 goals pass' in out
    assert '| distance [m] | bearing [deg] | heading [deg] |' in out
    assert cli.main(['tracking', '--turning-grid', '--grid-step', '0']) == 2


@pytest.mark.timeout(120)
def test_tracking_bench_on_both_wheel_models(capsys):
    """``--wheels ideal`` and the default PID wheels both reach a small goal."""
    for wheels in ('ideal', 'pid'):
        rc = cli.main(['tracking', '--scale', '0.1', '--scenarios', 'paper_2', '--poses',
                       'truth', '--laws', 'quadratic_curve', '--wheels', wheels])
        out = capsys.readouterr().out
        assert rc == 0
        assert f'wheels {wheels}' in out
        assert '| paper_2 | quadratic_curve | truth | succeeded |' in out
