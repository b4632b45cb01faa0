"""
The seed paper's Table 2 as a Monte Carlo benchmark: every estimator, three scenarios.

The paper's two simulated runs, (0, 0, 0) -> (10 m, 0, 0) and (0, 0, 0) -> (10 m, 10 m,
45 deg), and its 3 m straight experiment, driven by a scripted velocity profile through
the simulator and the gyro model (:class:`navkf_ros.sim.sensor_feed.SensorFeed`), after
a simulated spin test calibrated the wheelbase. Printed: mean and standard deviation of
the final position and heading errors per estimator, laid out like the paper's Table 2,
and the targets checked. What is simulated and why: doc/benchmarks.md.

Modules: ``scenarios`` (paths, velocity profile), ``runs`` (one run, the spin test),
``monte_carlo`` (many runs), ``report`` (statistics, targets, tables, plot), ``command``
(the options and the printout).
"""

from navkf_ros.bench.table2.command import add_arguments, run
from navkf_ros.bench.table2.monte_carlo import run_benchmark
from navkf_ros.bench.table2.report import check_targets, format_tables, plot_runs, summarise
from navkf_ros.bench.table2.runs import (
    calibrate, COLUMNS, PERFECT, RunResult, simulate_run, spin_test, SPIN_WHEELBASE_STD,
    SpinTest)
from navkf_ros.bench.table2.scenarios import Scenario, SCENARIOS, VelocityProfile

__all__ = [
    'add_arguments', 'calibrate', 'check_targets', 'COLUMNS', 'format_tables', 'PERFECT',
    'plot_runs', 'run', 'run_benchmark', 'RunResult', 'Scenario', 'SCENARIOS',
    'simulate_run', 'spin_test', 'SPIN_WHEELBASE_STD', 'SpinTest', 'summarise',
    'VelocityProfile',
]
