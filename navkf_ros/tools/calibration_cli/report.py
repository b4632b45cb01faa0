"""navkf_setup's output: the findings table, the parameter changes, the Allan plot."""

from __future__ import annotations

import math
from typing import Any, Dict, Iterable, Mapping, Sequence

from navkf_ros.core.calibration.wiring_findings import Finding

#: diff_drive_controller's names of the UMBmark corrections
DDC_NAMES = ('left_wheel_radius_multiplier', 'right_wheel_radius_multiplier',
             'wheel_separation_multiplier')


def findings_table(findings: Sequence[Finding]) -> str:
    """Return the findings as a text table (check, status, message)."""
    rows = [('check', 'status', 'finding')] + [(f.check, f.status.upper(), f.message)
                                               for f in findings]
    width = [max(len(r[i]) for r in rows) for i in range(2)]
    lines = [f'{r[0]:<{width[0]}}  {r[1]:<{width[1]}}  {r[2]}' for r in rows]
    lines.insert(1, '-' * (width[0] + width[1] + 4 + 40))
    return '\n'.join(lines)


def params_of(findings: Iterable[Finding]) -> Dict[str, Dict[str, Any]]:
    """Merge the findings' parameter changes into one ``{node: {param: value}}``."""
    out: Dict[str, Dict[str, Any]] = {}
    for f in findings:
        for node, params in f.params.items():
            out.setdefault(node, {}).update(params)
    return out


def changes_text(update: Mapping[str, Mapping[str, Any]],
                 current: Mapping[str, Mapping[str, Any]]) -> str:
    """Return the parameter changes, one line each: ``node  param: old -> new``."""
    lines = []
    for node in sorted(update, key=lambda n: (n != '/**', n)):
        for key, value in sorted(update[node].items()):
            old = current.get(node, {}).get(key, '(default)')
            lines.append(f'  {node:<14} {key}: {_fmt(old)} -> {_fmt(value)}')
    return '\n'.join(lines) if lines else '  (no parameter to change)'


def _fmt(value: Any) -> str:
    return f'{value:.6g}' if isinstance(value, float) else str(value)


def write_allan_plot(path: str, taus_s, adev_rad_s, title: str) -> None:
    """Write the Allan deviation [deg/h] over the cluster time [s] on log-log axes."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    deg_h = [a * 3600.0 * 180.0 / math.pi for a in adev_rad_s]
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    try:
        ax.loglog(taus_s, deg_h, marker='.', label='overlapping Allan deviation')
        white = [deg_h[0] * math.sqrt(taus_s[0] / t) for t in taus_s]
        ax.loglog(taus_s, white, linestyle='--', label='white noise (slope -1/2)')
        ax.set_xlabel('cluster time tau [s]')
        ax.set_ylabel('Allan deviation [deg/h]')
        ax.set_title(title)
        ax.grid(True, which='both', alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
