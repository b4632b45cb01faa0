"""The system benchmarks run end to end (a tiny workload; figures are not asserted)."""

from harness import run_to_exit
import pytest


@pytest.mark.timeout(150)
def test_soak_command_runs_and_reports(domain_id):
    """A short soak drives at least one goal through the system and prints the table."""
    result = run_to_exit('navkf_bench', ['soak', '--minutes', '0.1', '--goal-timeout', '60'],
                         domain_id=domain_id, timeout=140)
    text = result.stdout + result.stderr
    assert 'goals reached' in text, text
    assert '| fake_hardware |' in text and '| ekf_node |' in text, text
    assert 'Nodes that died (nothing restarts them): none' in text, text
    assert result.returncode == 0, text


@pytest.mark.timeout(120)
def test_latency_command_runs_and_reports(domain_id):
    """A short latency run matches odometry to gyro packets and prints p50/p99/max."""
    result = run_to_exit('navkf_bench', ['latency', '--packets', '200', '--warmup', '1'],
                         domain_id=domain_id, timeout=110)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text
    assert '| p50 [ms] | p99 [ms] | max [ms] |' in text, text
    matched = int(text.split('(')[1].split(' packets matched')[0])
    assert matched >= 100, text
