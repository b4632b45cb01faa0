"""
table2 and the seed paper: its figures printed next to ours, and its two worlds.

The worlds' fit itself is a benchmark (doc/benchmarks.md, "The paper's world"); here a
few fixed-seed runs check that each file still puts the encoder and encoder + gyro
columns near the paper's figures, so a change to the simulator that moves them shows.
"""

import os

from navkf_ros.bench.table2 import (
    calibrate, format_tables, SCENARIOS, simulate_run, summarise)
from navkf_ros.sim.error_models import ErrorModel
import pytest

PARAMS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'params')


def _mean_errors_cm(model_file, scenario_index, runs=3):
    model = ErrorModel.load(os.path.join(PARAMS, model_file))
    config, spin = calibrate(model, model.estimator_config(), 1)
    scenario = SCENARIOS[scenario_index]
    results = [simulate_run(scenario, 1 + 1000 * scenario_index + i, model, config,
                            separation_m=spin.separation_m) for i in range(runs)]
    return {c: 100.0 * sum(r.position_error_m[c] for r in results) / runs
            for c in ('encoder', 'gyro')}, dict(scenario.paper_cm)


@pytest.mark.parametrize('model_file, scenario_index', [
    ('error_model_paper.yaml', 0), ('error_model_paper.yaml', 1),
    ('error_model_paper_3m.yaml', 2)])
def test_paper_worlds_put_encoder_and_gyro_near_the_paper(model_file, scenario_index):
    """Three seeded runs: encoder and encoder + gyro within 20 % of the paper's figures."""
    ours, paper = _mean_errors_cm(model_file, scenario_index)
    for column in ('encoder', 'gyro'):
        assert abs(ours[column] / paper[column] - 1.0) < 0.2, (column, ours, paper)


def test_paper_figures_printed_next_to_ours():
    """Position cells of encoder, encoder + gyro and paper KF carry [paper X]."""
    model = ErrorModel.load(os.path.join(PARAMS, 'error_model_paper.yaml'))
    results = {s.key: [simulate_run(s, 1, model)] for s in SCENARIOS[2:]}
    text = format_tables(summarise(results), 1)
    position, heading = text.split('final heading error')
    row = next(line for line in position.splitlines() if line.startswith('| experiment'))
    cells = row.split('|')[2:-1]
    assert '[paper 22.91]' in cells[0] and '[paper 10.98]' in cells[1]
    assert '[paper' not in cells[2] and '[paper 6.14]' in cells[3]
    assert '[paper' not in heading
