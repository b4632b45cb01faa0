"""`navkf_bench parser` runs with a tiny workload and reports what it parsed."""

import argparse

from navkf_ros.bench import parser_throughput as parser_bench
import pytest


def _args(*argv):
    p = argparse.ArgumentParser()
    parser_bench.add_arguments(p)
    return p.parse_args(list(argv))


@pytest.mark.timeout(60)
def test_parser_bench_runs_and_prints_figures(capsys):
    assert parser_bench.run(_args('--packets', '500', '--chunks', '8', '64', '--repeat',
                                  '1')) == 0
    out = capsys.readouterr().out
    assert '1440 packets/s' in out
    assert 'packets/s' in out and '| 8 |' in out and '| 64 |' in out
    assert '| 500 | 0 | 0 |' in out  # every packet decoded, no failures, nothing skipped


@pytest.mark.timeout(60)
def test_parser_bench_with_corruption_counts_failures(capsys):
    assert parser_bench.run(_args('--packets', '2000', '--chunks', '64', '--repeat', '1',
                                  '--corrupt-rate', '0.01')) == 0
    row = [line for line in capsys.readouterr().out.splitlines()
           if line.startswith('| 64 |')][0]
    decoded, failures, skipped = (int(c) for c in row.strip('|').split('|')[-3:])
    assert 0 < decoded < 2000 and failures > 0 and skipped > 0


def test_parser_bench_rejects_bad_arguments():
    assert parser_bench.run(_args('--packets', '0')) == 2
    assert parser_bench.run(_args('--corrupt-rate', '2')) == 2


def test_parser_bench_is_a_navkf_bench_subcommand():
    from navkf_ros.bench.cli import benchmark_names
    assert 'parser' in benchmark_names()
