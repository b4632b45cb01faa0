"""scripts/flake_check.sh: runs tests N times, tables the failures, never leaves busy loops."""

import os
import re
import signal
import subprocess
import time

import pytest

pytestmark = [pytest.mark.process]

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(REPO, 'scripts', 'flake_check.sh')

TINY = """
import os


def test_passes():
    assert True


def test_fails_on_the_first_run():
    mark = os.path.join(os.path.dirname(__file__), 'ran_once')
    first = not os.path.exists(mark)
    open(mark, 'w').close()
    assert not first, 'the first run fails'


def test_slow_when_asked():
    if os.environ.get('TINY_SLOW'):
        import time
        time.sleep(2.0)
"""


def _tiny(tmp_path):
    path = tmp_path / 'test_tiny.py'
    path.write_text(TINY)
    return str(path)


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in ('FLAKE_KEEP', 'FLAKE_LOAD')}
    env['FLAKE_SKIP_BUILD'] = '1'   # the suite already runs in the built environment
    env['PYTEST_DISABLE_PLUGIN_AUTOLOAD'] = '1'   # the tiny file needs none: quicker
    env.update(extra)
    return env


def _busy_pids(text):
    found = re.search(r'busy loop\(s\) running: pids ([\d ]+)', text)
    assert found, text
    return [int(p) for p in found.group(1).split()]


def _gone(pid):
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as f:
            return b'while' not in f.read()   # the pid was reused by something else
    except OSError:
        return True


@pytest.mark.timeout(240)
def test_failures_are_tabled_per_test_and_the_busy_loops_stopped(tmp_path):
    """Two runs, one test failing in the first only: 1/2 in the table, exit 1, no loops."""
    result = subprocess.run(['bash', SCRIPT, '2', _tiny(tmp_path)], capture_output=True,
                            text=True, timeout=200, env=_env(FLAKE_LOAD='1'))
    text = result.stdout + result.stderr
    assert result.returncode == 1, text
    assert 'run 1/2: exit 1' in text and 'run 2/2: exit 0' in text, text
    assert '| test | failures/2 | first failure |' in text, text
    row = [line for line in text.splitlines() if 'test_fails_on_the_first_run' in line]
    assert len(row) == 1 and '| 1/2 |' in row[0] and 'the first run fails' in row[0], text
    assert 'test_passes' not in text, text
    pids = _busy_pids(text)
    assert len(pids) == 1
    assert all(_gone(pid) for pid in pids), pids


@pytest.mark.timeout(240)
def test_all_passing_exits_zero_and_help_prints_the_usage(tmp_path):
    """Every run passing: exit 0 and a 'no test failed' line; -h prints the usage."""
    tiny = _tiny(tmp_path)
    open(os.path.join(tmp_path, 'ran_once'), 'w').close()
    result = subprocess.run(['bash', SCRIPT, '2', tiny], capture_output=True, text=True,
                            timeout=200, env=_env())
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'no test failed in 2 run(s)' in result.stdout, result.stdout
    usage = subprocess.run(['bash', SCRIPT, '--help'], capture_output=True, text=True,
                           timeout=10)
    assert usage.returncode == 0
    assert 'flake_check.sh [N] [pytest arguments...]' in usage.stdout
    assert 'FLAKE_LOAD' in usage.stdout


@pytest.mark.timeout(240)
def test_ctrl_c_stops_the_runs_and_the_busy_loops(tmp_path):
    """Ctrl-C (SIGINT to the process group) in the middle: non-zero exit, no loops left."""
    proc = subprocess.Popen(['bash', SCRIPT, '50', _tiny(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            env=_env(FLAKE_LOAD='1', TINY_SLOW='1'))
    try:
        first = proc.stdout.readline()
        pids = _busy_pids(first)
        time.sleep(1.0)   # pytest is running its first (slow) run now
        os.killpg(proc.pid, signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    assert proc.returncode == 130 and 'interrupted' in rest, first + rest
    assert 'run 50/50' not in rest, rest
    assert all(_gone(pid) for pid in pids), pids
