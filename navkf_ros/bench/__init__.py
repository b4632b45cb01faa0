"""
Benchmarks, one module per ``navkf_bench`` subcommand.

Each module defines ``add_arguments(parser)`` and ``run(args) -> int``; ``cli`` finds
them by module name, so adding a benchmark is adding a module.
"""
