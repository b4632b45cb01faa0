"""The table2 figures: statistics over the runs, the targets, the tables and the plot."""

from __future__ import annotations

import math
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from navkf_ros.bench.table2.runs import COLUMN_TITLES, COLUMNS, PERFECT, RunResult, simulate_run
from navkf_ros.bench.table2.scenarios import SCENARIOS
from navkf_ros.core.estimators import EstimatorConfig
from navkf_ros.sim.error_models import ErrorModel


def _mean_std(values: Sequence[float]) -> Tuple[float, float]:
    n = len(values)
    mean = sum(values) / n
    var = sum((v - mean) ** 2 for v in values) / (n - 1) if n > 1 else 0.0
    return mean, math.sqrt(var)


def summarise(results: Mapping[str, Sequence[RunResult]]
              ) -> Dict[str, Dict[str, Dict[str, Tuple[float, float]]]]:
    """Return ``{scenario: {'position_cm'|'heading_deg': {column: (mean, std)}}}``."""
    out: Dict[str, Dict[str, Dict[str, Tuple[float, float]]]] = {}
    for key, runs in results.items():
        pos = {c: _mean_std([100.0 * r.position_error_m[c] for r in runs]) for c in COLUMNS}
        yaw = {c: _mean_std([math.degrees(r.heading_error_rad[c]) for r in runs])
               for c in COLUMNS}
        out[key] = {'position_cm': pos, 'heading_deg': yaw}
    return out


def check_targets(summary: Mapping[str, Mapping[str, Mapping[str, Tuple[float, float]]]]
                  ) -> List[Tuple[str, bool, str]]:
    """Check the issue's targets on the position error means; ``(target, ok, detail)``."""
    checks: List[Tuple[str, bool, str]] = []
    for key, tables in summary.items():
        pos = {c: v[0] for c, v in tables['position_cm'].items()}
        ekf = pos['ekf']
        ratio = ekf / pos['encoder'] if pos['encoder'] > 0.0 else math.inf
        checks.append((f'{key}: ekf <= 0.25 x encoder', ratio <= 0.25, f'{ratio:.3f} x'))
        for other in ('kf', 'gyro', 'gyrodometry'):
            checks.append((f'{key}: ekf <= {other}', ekf <= pos[other],
                           f'{ekf:.2f} vs {pos[other]:.2f} cm'))
        floor = pos[PERFECT]
        ratio = ekf / floor if floor > 0.0 else math.inf
        checks.append((f'{key}: ekf <= 1.2 x perfect heading', ratio <= 1.2, f'{ratio:.3f} x'))
    return checks


def format_tables(summary: Mapping[str, Mapping[str, Mapping[str, Tuple[float, float]]]],
                  runs: int) -> str:
    """
    Markdown tables laid out like the paper's Table 2 (one row per scenario).

    Position cells of the columns the paper has also give the paper's figure,
    ``[paper X]`` (its Table 2, and its Table 3 for the 3 m experiment).
    """
    labels = {s.key: s.label for s in SCENARIOS}
    paper = {s.key: dict(s.paper_cm) for s in SCENARIOS}
    lines: List[str] = []
    for table, title, unit in (('position_cm', 'final position error', 'cm'),
                               ('heading_deg', 'final heading error', 'deg')):
        lines.append(f'Table 2 ({title}, {unit}): mean +- std over {runs} runs '
                     f'(ratio of means to encoder-only)')
        lines.append('')
        lines.append('| scenario | ' + ' | '.join(COLUMN_TITLES[c] for c in COLUMNS) + ' |')
        lines.append('|---|' + '---|' * len(COLUMNS))
        for key, tables in summary.items():
            cells = []
            base = tables[table]['encoder'][0]
            for c in COLUMNS:
                mean, std = tables[table][c]
                ratio = mean / base if base > 0.0 else math.nan
                cell = f'{mean:.2f} +- {std:.2f} ({ratio:.2f})'
                if table == 'position_cm' and c in paper.get(key, {}):
                    cell += f' [paper {paper[key][c]:.2f}]'
                cells.append(cell)
            lines.append(f'| {labels.get(key, key)} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    return '\n'.join(lines)


def plot_runs(path: str, model: ErrorModel, config: EstimatorConfig, seed: int,
              separation_m: Optional[float] = None) -> None:
    """Draw, for one run of each scenario, the trajectories and the error vs distance."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(SCENARIOS), figsize=(6 * len(SCENARIOS), 10))
    for j, scenario in enumerate(SCENARIOS):
        res = simulate_run(scenario, seed + 1000 * j, model, config, record=True,
                           separation_m=separation_m)
        trace = res.trace or {}
        top, bottom = axes[0][j], axes[1][j]
        truth = trace['true']
        top.plot([p[0] for p in truth], [p[1] for p in truth], 'k-', lw=2, label='true')
        for name in COLUMNS:
            pts = trace[name]
            top.plot([p[0] for p in pts], [p[1] for p in pts], lw=1, label=COLUMN_TITLES[name])
            err = [100.0 * math.hypot(p[0] - q[0], p[1] - q[1]) for p, q in zip(pts, truth)]
            bottom.plot([q[2] for q in truth], err, lw=1, label=COLUMN_TITLES[name])
        top.set_title(scenario.label)
        top.set_xlabel('x [m]')
        top.set_ylabel('y [m]')
        top.axis('equal')
        top.grid(True)
        bottom.set_xlabel('distance travelled [m]')
        bottom.set_ylabel('position error [cm]')
        bottom.set_yscale('log')
        bottom.grid(True)
    axes[0][0].legend(fontsize='small')
    axes[1][0].legend(fontsize='small')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
