"""
The benchmarks: one module (or package) per ``navkf_bench`` subcommand, and what they share.

Each benchmark module defines ``add_arguments(parser)`` and ``run(args) -> int`` and is
named in :data:`navkf_ros.bench.cli.BENCHMARKS`; the other modules (``fake_system``,
``closed_loop``, ``board_wheels``, ``turning_grid``) are the benchmarks' shared parts.
"""
