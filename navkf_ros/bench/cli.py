"""
``navkf_bench``: the benchmark commands, one subcommand per benchmark module.

:data:`BENCHMARKS` names them; the other modules of this package are what the
benchmarks share (:mod:`~navkf_ros.bench.fake_system`, :mod:`~navkf_ros.bench.closed_loop`,
:mod:`~navkf_ros.bench.board_wheels`, :mod:`~navkf_ros.bench.turning_grid`).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import List, Optional

#: subcommand -> module of navkf_ros.bench (each has ``add_arguments`` and ``run``)
BENCHMARKS = {
    'calibration': 'calibration',
    'cpu': 'cpu',
    'estop': 'estop',
    'filter_cost': 'filter_cost',
    'latency': 'latency',
    'parser': 'parser_throughput',
    'robustness': 'robustness',
    'soak': 'soak',
    'table2': 'table2',
    'tracking': 'tracking',
}


def benchmark_names() -> List[str]:
    """Return the names of the available benchmark subcommands, sorted."""
    return sorted(BENCHMARKS)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser, one subparser per benchmark module."""
    parser = argparse.ArgumentParser(
        prog='navkf_bench', description='navkf_ros benchmarks: each prints its figures.')
    sub = parser.add_subparsers(dest='benchmark', metavar='BENCHMARK')
    sub.required = True
    for name in benchmark_names():
        module = importlib.import_module(f'navkf_ros.bench.{BENCHMARKS[name]}')
        doc = (module.__doc__ or '').strip().splitlines()
        p = sub.add_parser(name, help=doc[0] if doc else name,
                           description=(module.__doc__ or '').strip(),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``navkf_bench``."""
    args = build_parser().parse_args(argv)
    return int(args._run(args) or 0)


if __name__ == '__main__':
    sys.exit(main())
