"""The table2 Monte Carlo: many seeded runs of each scenario, in worker processes."""

from __future__ import annotations

import multiprocessing
import sys
from typing import Dict, List, Optional, Sequence, Tuple

from navkf_ros.bench.table2.runs import RunResult, simulate_run
from navkf_ros.bench.table2.scenarios import SCENARIOS
from navkf_ros.core.estimators import EstimatorConfig
from navkf_ros.sim.error_models import ErrorModel


def _task(job: Tuple[int, int, int, ErrorModel, EstimatorConfig, Optional[float]]
          ) -> RunResult:
    index, run, seed0, model, config, separation_m = job
    return simulate_run(SCENARIOS[index], seed0 + 1000 * index + run, model, config,
                        separation_m=separation_m)


def run_benchmark(runs: int, seed: int = 1, model: ErrorModel = ErrorModel(),
                  config: EstimatorConfig = EstimatorConfig(), workers: int = 1,
                  progress: bool = False,
                  scenarios: Sequence[int] = tuple(range(len(SCENARIOS))),
                  separation_m: Optional[float] = None) -> Dict[str, List[RunResult]]:
    """
    Run ``runs`` Monte Carlo runs of each scenario; return the results by scenario key.

    Run ``i`` of scenario ``j`` uses seed ``seed + 1000 j + i`` whatever ``workers`` is,
    so the figures do not depend on the number of processes.
    """
    jobs = [(j, i, seed, model, config, separation_m) for j in scenarios for i in range(runs)]
    results: Dict[str, List[RunResult]] = {SCENARIOS[j].key: [] for j in scenarios}
    bar = _Progress(len(jobs), enabled=progress)
    if workers > 1 and len(jobs) > 1:
        with multiprocessing.get_context('spawn').Pool(workers) as pool:
            for res in pool.imap_unordered(_task, jobs, chunksize=2):
                results[res.scenario].append(res)
                bar.step()
    else:
        for job in jobs:
            res = _task(job)
            results[res.scenario].append(res)
            bar.step()
    bar.close()
    for lst in results.values():
        lst.sort(key=lambda r: r.seed)
    return results


class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, total: int, enabled: bool) -> None:
        self._total = total
        self._done = 0
        self._enabled = enabled and total > 0
        self._draw()

    def _draw(self) -> None:
        if not self._enabled:
            return
        width = 40
        filled = int(width * self._done / self._total)
        sys.stderr.write(f'\rtable2 [{"#" * filled}{"." * (width - filled)}] '
                         f'{self._done}/{self._total}')
        sys.stderr.flush()

    def step(self) -> None:
        self._done += 1
        self._draw()

    def close(self) -> None:
        if self._enabled:
            sys.stderr.write('\n')
            sys.stderr.flush()
