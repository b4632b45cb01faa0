"""``navkf_bench``: the benchmark commands (one subcommand per module of this package)."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import List, Optional

import navkf_ros.bench as bench_package

_NOT_BENCHMARKS = {'cli'}


def benchmark_names() -> List[str]:
    """Return the names of the available benchmark subcommands, sorted."""
    return sorted(
        m.name for m in pkgutil.iter_modules(bench_package.__path__)
        if not m.name.startswith('_') and m.name not in _NOT_BENCHMARKS)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser, one subparser per benchmark module."""
    parser = argparse.ArgumentParser(
        prog='navkf_bench', description='navkf_ros benchmarks: each prints its figures.')
    sub = parser.add_subparsers(dest='benchmark', metavar='BENCHMARK')
    sub.required = True
    for name in benchmark_names():
        module = importlib.import_module(f'navkf_ros.bench.{name}')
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
